//! The reference generator: continuity, and analytic derivatives against finite differences,
//! for every profile (shipped maneuvers plus synthetic ones), multi-turn flips and circles.

mod common;

use missions::Mission;
use missions::attitude::angle_between;
use nalgebra::Vector3;

const H: f64 = 1e-5;

/// Finite-difference checks of v, a, Ω, Ω̇ everywhere except within 2H of segment boundaries.
fn check_derivatives(m: &Mission) {
    let bounds: Vec<f64> = m
        .segments()
        .iter()
        .map(|s| s.t_start_s)
        .chain([m.duration()])
        .collect();
    let mut t = 0.0037;
    let mut checked = 0;
    while t < m.duration() {
        if bounds.iter().all(|b| (t - b).abs() > 2.0 * H) {
            let (a, r, b) = (
                m.reference_at(t - H),
                m.reference_at(t),
                m.reference_at(t + H),
            );
            let v_fd = (b.p_ned - a.p_ned) / (2.0 * H);
            let a_fd = (b.v_ned - a.v_ned) / (2.0 * H);
            let w_fd = (a.q_ned_frd.inverse() * b.q_ned_frd).scaled_axis() / (2.0 * H);
            let wd_fd = (b.omega_frd - a.omega_frd) / (2.0 * H);
            let ctx = format!("{} at t = {t:.4} (segment {})", m.name(), r.segment);
            assert!(
                (v_fd - r.v_ned).norm() < 1e-6 * (1.0 + r.v_ned.norm()),
                "{ctx}: v {v_fd} vs {}",
                r.v_ned
            );
            assert!(
                (a_fd - r.a_ned).norm() < 1e-5 * (1.0 + r.a_ned.norm()),
                "{ctx}: a {a_fd} vs {}",
                r.a_ned
            );
            assert!(
                (w_fd - r.omega_frd).norm() < 1e-6 * (1.0 + r.omega_frd.norm()),
                "{ctx}: Ω {w_fd} vs {}",
                r.omega_frd
            );
            assert!(
                (wd_fd - r.omega_dot_frd).norm() < 1e-5 * (1.0 + r.omega_dot_frd.norm()),
                "{ctx}: Ω̇ {wd_fd} vs {}",
                r.omega_dot_frd
            );
            checked += 1;
        }
        t += 0.0173;
    }
    assert!(checked > 100, "{}: only {checked} points", m.name());
}

/// Pose continuity everywhere (including boundaries); velocity and rate continuity at
/// boundaries unless `allow_rate_steps` (pure linear ramps step their rate by design).
fn check_continuity(m: &Mission, allow_rate_steps: bool) {
    let mut t = -0.5;
    let dt = 1e-3;
    let mut prev = m.reference_at(t);
    while t < m.duration() + 0.5 {
        t += dt;
        let r = m.reference_at(t);
        let max_step = (prev.v_ned.norm() + r.v_ned.norm()) * dt + 1e-9;
        assert!(
            (r.p_ned - prev.p_ned).norm() <= max_step * 1.01,
            "{}: position jump at {t}",
            m.name()
        );
        let max_turn = (prev.omega_frd.norm() + r.omega_frd.norm()) * dt + 1e-9;
        assert!(
            angle_between(&prev.q_ned_frd, &r.q_ned_frd) <= max_turn * 1.01,
            "{}: attitude jump at {t}",
            m.name()
        );
        prev = r;
    }
    for s in m.segments() {
        let (a, b) = (
            m.reference_at(s.t_start_s - 1e-9),
            m.reference_at(s.t_start_s + 1e-9),
        );
        assert!(
            (a.p_ned - b.p_ned).norm() < 1e-6 && angle_between(&a.q_ned_frd, &b.q_ned_frd) < 1e-6
        );
        if !allow_rate_steps {
            assert!(
                (a.v_ned - b.v_ned).norm() < 1e-6,
                "{}: v step at {}",
                m.name(),
                s.t_start_s
            );
            assert!(
                (a.omega_frd - b.omega_frd).norm() < 1e-6,
                "{}: Ω step at {}",
                m.name(),
                s.t_start_s
            );
            assert!(
                (a.a_ned - b.a_ned).norm() < 1e-4,
                "{}: a step at {}",
                m.name(),
                s.t_start_s
            );
        }
    }
}

#[test]
fn shipped_maneuvers_have_consistent_derivatives_and_are_continuous() {
    for f in common::maneuver_files() {
        let m = Mission::load(&f).unwrap();
        check_derivatives(&m);
        // Every shipped file blends its linear moves, so even rates are continuous.
        check_continuity(&m, false);
    }
}

/// Integrate ‖Ω‖ over a segment: the total rotation angle actually travelled.
fn travelled_angle(m: &Mission, from: f64, to: f64) -> f64 {
    let n = 20_000;
    let dt = (to - from) / n as f64;
    (0..n)
        .map(|i| {
            m.reference_at(from + (i as f64 + 0.5) * dt)
                .omega_frd
                .norm()
                * dt
        })
        .sum()
}

#[test]
fn triple_flips_rotate_1080_degrees_continuously() {
    for ax in ["x", "y", "z"] {
        let m = common::maneuver(&format!("flips_{ax}"));
        let flip = &m.segments()[1];
        let angle = travelled_angle(&m, flip.t_start_s, flip.t_end_s()).to_degrees();
        assert!((angle - 1080.0).abs() < 0.01, "flips_{ax}: {angle}°");
        // The rate is about the body axis throughout, at 1080° / (duration − one 1 s ramp) in
        // the cruise (each 1 s blend covers half a second's worth of cruise).
        let rate_deg_s = 1080.0 / (flip.duration_s - 1.0);
        let mid = m.reference_at(flip.t_start_s + flip.duration_s / 2.0);
        let axis = match ax {
            "x" => Vector3::x(),
            "y" => Vector3::y(),
            _ => Vector3::z(),
        };
        assert!(
            (mid.omega_frd - axis * rate_deg_s.to_radians()).norm() < 1e-9,
            "{:?}",
            mid.omega_frd
        );
        // Half-way through each turn the vehicle is 180° from the start.
        let q0 = m.initial_pose().1;
        // The 1 s ramp-in covers half the cruise rate × 1 s, then the rest at the cruise rate.
        let t_half = flip.t_start_s + 1.0 + (180.0 - rate_deg_s / 2.0) / rate_deg_s;
        assert!(
            (angle_between(&q0, &m.reference_at(t_half).q_ned_frd).to_degrees() - 180.0).abs()
                < 1e-6
        );
    }
}

#[test]
fn circle_stays_on_radius_and_spin_turns_720() {
    let m = common::maneuver("circle_rotating");
    let seg = &m.segments()[1];
    let centre = Vector3::new(0.0, 1.0, 0.0);
    let mut t = seg.t_start_s;
    while t <= seg.t_end_s() {
        let r = m.reference_at(t);
        assert!(((r.p_ned - centre).norm() - 1.0).abs() < 1e-9);
        assert!(r.p_ned.z.abs() < 1e-12, "horizontal");
        t += 0.01;
    }
    let angle = travelled_angle(&m, seg.t_start_s, seg.t_end_s()).to_degrees();
    assert!((angle - 720.0).abs() < 0.01, "{angle}");
    // Cruise speed 2π R / 10 s.
    let v = m.reference_at(seg.t_start_s + 11.0).v_ned.norm();
    assert!((v - std::f64::consts::TAU / 10.0).abs() < 1e-9, "{v}");
}

const HEADER: &str = "name = \"synthetic\"\ndescription = \"d\"\nreproduces = \"test\"\n[tolerance]\nposition_max_m = 0.05\nattitude_max_deg = 1.0\n";

#[test]
fn synthetic_profiles_including_spin_on_a_tilted_path() {
    // Tilted start, spin in both frames on top of attitude moves, linear with and without
    // blends, a vertical circle and a figure-eight.
    let text = format!(
        "{HEADER}
[initial]
position_ned_m = [0.5, -0.5, -1.0]
attitude = {{ rpy_deg = [20, -30, 60] }}
[[segment]]
duration_s = 5.0
profile = \"smooth\"
position_ned_m = [1.0, 0.0, -1.0]
attitude = {{ about = [1, 2, 3], rotate_deg = 400, frame = \"ned\" }}
spin = {{ axis = \"y\", rate_dps = 50, frame = \"frd\", ramp_s = 1.5 }}
[[segment]]
duration_s = 6.0
profile = \"linear\"
position_ned_m = [2.0, 1.0, -2.0]
attitude = {{ quaternion = [0.5, 0.5, -0.5, 0.5] }}
spin = {{ axis = [0, 0, 1], rate_dps = -40, frame = \"ned\" }}
[[segment]]
duration_s = 12.0
profile = \"circle\"
circle = {{ centre_ned_m = [2.0, 1.0, -1.0], radius_m = 1.0, plane = \"nd\", period_s = -5.0, ramp_s = 2.0 }}
attitude = {{ axis = \"x\", angle_deg = 170 }}
[[segment]]
duration_s = 10.0
profile = \"figure8\"
figure8 = {{ half_length_m = 1.5, half_width_m = 0.5, plane = \"ed\", turns = 1, ramp_s = 1.0 }}
spin = {{ axis = \"-x\", rate_dps = 90, frame = \"frd\" }}
[[segment]]
duration_s = 4.0
profile = \"linear\"
ramp_s = 1.0
position_ned_m = [0.0, 0.0, 0.0]
attitude = {{ rpy_deg = [0, 0, 0] }}
"
    );
    let m = Mission::from_toml_str(&text, "synthetic.toml").unwrap();
    check_derivatives(&m);
    check_continuity(&m, true);
    assert_eq!(m.duration(), 37.0);
    assert_eq!(m.reference_at(m.duration()).p_ned, Vector3::zeros());
    assert!(
        angle_between(
            &m.reference_at(m.duration()).q_ned_frd,
            &nalgebra::UnitQuaternion::identity()
        ) < 1e-9
    );
    // Initial pose held before the start.
    assert_eq!(m.reference_at(-3.0).p_ned, Vector3::new(0.5, -0.5, -1.0));
    // A linear move without blends has a constant velocity inside the segment.
    let v1 = m.reference_at(6.0).v_ned;
    let v2 = m.reference_at(10.0).v_ned;
    assert!((v1 - v2).norm() < 1e-12 && (v1 - Vector3::new(1.0, 1.0, -1.0) / 6.0).norm() < 1e-12);
}

#[test]
fn segment_lookup_and_tolerances() {
    let m = common::maneuver("translate_x");
    assert_eq!(m.segment_index_at(-1.0), 0);
    assert_eq!(m.segment_index_at(4.999), 0);
    assert_eq!(m.segment_index_at(5.0), 1);
    assert_eq!(m.segment_index_at(m.duration()), 4);
    assert_eq!(m.segment_index_at(1e9), 4);
    assert_eq!(m.reference_at(6.0).segment, 1);
    assert_eq!(m.tolerance(0).unwrap().settle_s, 2.0);
    assert_eq!(m.tolerance(1).unwrap().settle_s, 0.5);
    assert!(m.tolerance(5).is_none());
}

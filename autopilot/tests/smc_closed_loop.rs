//! Controller + allocator against a plant with the effects the nominal model leaves out:
//! first-order motors (40 ms up / 60 ms down), rate-limited servos (30 ms, 300°/s, ±360°),
//! the moving motor masses' CoG shift (0.12 kg each, 4 cm above the shaft), rotor gyroscopic
//! torque, body drag and angular damping, a 10 % inertia and 3 % mass mismatch, estimate noise
//! and one tick of estimate delay. Control at 250 Hz, physics at 1 kHz. This is the evidence
//! behind the default gains (DESIGN §8 tracking bars); the full SITL runs the same loop through
//! MAVLink.

use autopilot::allocation::{Allocator, AllocatorConfig};
use autopilot::control::{SmcConfig, SmcController};
use autopilot::model::{VehicleModel, arm_axis_frd, spin};
use autopilot::types::{Estimate, PoseReference, ROTORS};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

const CTRL_DT: f64 = 0.004;
const PHYS_PER_CTRL: usize = 4;

/// Plant parameters that differ from the nominal model.
struct Plant {
    nominal: VehicleModel,
    mass_kg: f64,
    inertia: Matrix3<f64>,
    motor_mass_kg: f64,
    motor_offset_m: f64,
    rotor_inertia: f64,
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: UnitQuaternion<f64>,
    w: Vector3<f64>,
    thrust: [f64; ROTORS],
    shaft: [f64; ROTORS],
    shaft_rate: [f64; ROTORS],
}

impl Plant {
    fn new(q: UnitQuaternion<f64>, shaft: [f64; ROTORS], thrust: [f64; ROTORS]) -> Self {
        let nominal = VehicleModel::default();
        Self {
            nominal,
            mass_kg: nominal.mass_kg * 1.03,
            inertia: Matrix3::from_diagonal(&Vector3::new(0.33, 0.28, 0.31)),
            motor_mass_kg: 0.12,
            motor_offset_m: 0.04,
            rotor_inertia: 1.5e-4,
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q,
            w: Vector3::zeros(),
            thrust,
            shaft,
            shaft_rate: [0.0; ROTORS],
        }
    }

    /// One physics step of `h` with throttle and shaft commands held.
    fn step(&mut self, throttle: &[f64; ROTORS], shaft_cmd: &[f64; ROTORS], h: f64) {
        let m = &self.nominal;
        for i in 0..ROTORS {
            let target = m.throttle_to_thrust_n(throttle[i]);
            let tau = if target > self.thrust[i] {
                m.motor.tau_up_s
            } else {
                m.motor.tau_down_s
            };
            self.thrust[i] += (target - self.thrust[i]) * (1.0 - (-h / tau).exp());
            let before = self.shaft[i];
            self.shaft[i] = m.servo.step(self.shaft[i], shaft_cmd[i], h);
            self.shaft_rate[i] = (self.shaft[i] - before) / h;
        }
        let mut f = Vector3::zeros();
        let mut tq = Vector3::zeros();
        let mut dir_sum = Vector3::zeros();
        for i in 0..ROTORS {
            let n = m.thrust_dir_frd(i, self.shaft[i]);
            let fi = self.thrust[i];
            f += n * fi;
            tq += m.unit_torque_frd(i, &n) * fi;
            // Rotor gyroscopic reaction: −J_r ω s (Ω + δ̇ a) × n.
            let omega_rotor = m.motor.thrust_to_rpm(fi) * 2.0 * PI / 60.0;
            let body_rate = self.w + arm_axis_frd(i) * self.shaft_rate[i];
            tq -= body_rate.cross(&n) * (self.rotor_inertia * omega_rotor * spin(i));
            dir_sum += n;
        }
        // Motors sit above their shafts: the CoG moves with the shaft angles, and the thrust
        // acts about the true CoG (the controller does not know this).
        let cog = dir_sum * (self.motor_mass_kg * self.motor_offset_m / self.mass_kg);
        tq -= cog.cross(&f);
        let v_b = self.q.inverse_transform_vector(&self.v);
        f += m.drag_force(&v_b);
        tq -= self.w * m.angular_damping_nms;
        let jinv = self.inertia.try_inverse().expect("inertia");
        self.w += jinv * (tq - self.w.cross(&(self.inertia * self.w))) * h;
        self.q *= UnitQuaternion::from_scaled_axis(self.w * h);
        let acc =
            self.q.transform_vector(&f) / self.mass_kg + Vector3::new(0.0, 0.0, m.gravity_m_s2);
        self.v += acc * h;
        self.p += self.v * h;
    }
}

fn gauss(rng: &mut SmallRng) -> f64 {
    // Box–Muller.
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

fn noise3(rng: &mut SmallRng, sigma: f64) -> Vector3<f64> {
    Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * sigma
}

#[derive(Debug, Default)]
struct Metrics {
    pos_rms_m: f64,
    pos_max_m: f64,
    att_rms_deg: f64,
    att_max_deg: f64,
    max_shaft_deg: f64,
}

/// Fly `reference` for `seconds`; errors are against the reference (ground truth).
fn fly(cfg: SmcConfig, reference: &dyn Fn(f64) -> PoseReference, seconds: f64) -> Metrics {
    fly_with(cfg, reference, seconds, None)
}

/// As [`fly`], with rotor `failed` (0-based) dead in the plant and removed in the allocator.
fn fly_with(
    cfg: SmcConfig,
    reference: &dyn Fn(f64) -> PoseReference,
    seconds: f64,
    failed: Option<usize>,
) -> Metrics {
    let nominal = VehicleModel::default();
    let mut ctrl = SmcController::new(cfg, nominal);
    let mut alloc = Allocator::new(nominal, AllocatorConfig::default());
    alloc.set_failed_rotor(failed);
    let r0 = reference(0.0);
    // Start in trimmed hover at the first reference: shafts and thrusts settled.
    let hover = nominal.weight_n();
    let w0 = autopilot::types::Wrench {
        force_frd: r0
            .q_ned_frd
            .inverse_transform_vector(&Vector3::new(0.0, 0.0, -hover)),
        torque_frd: Vector3::zeros(),
    };
    let mut out = alloc.allocate(&w0, None, CTRL_DT);
    for _ in 0..500 {
        out = alloc.allocate(&w0, None, CTRL_DT);
    }
    let mut plant = Plant::new(r0.q_ned_frd, out.shaft_ref_rad, out.thrust_n);
    plant.p = r0.p_ned;
    let mut rng = SmallRng::seed_from_u64(7);
    let mut m = Metrics::default();
    let n = (seconds / CTRL_DT) as usize;
    let mut delayed: Option<Estimate> = None;
    let (mut sp, mut sa) = (0.0, 0.0);
    for k in 0..n {
        let t = k as f64 * CTRL_DT;
        let r = reference(t);
        let e_p = (plant.p - r.p_ned).norm();
        let e_a = (r.q_ned_frd.inverse() * plant.q).angle().to_degrees();
        sp += e_p * e_p;
        sa += e_a * e_a;
        m.pos_max_m = m.pos_max_m.max(e_p);
        m.att_max_deg = m.att_max_deg.max(e_a);
        let measured = Estimate {
            time_us: (t * 1e6) as u64,
            p_ned: plant.p + noise3(&mut rng, 0.001),
            v_ned: plant.v + noise3(&mut rng, 0.005),
            q_ned_frd: plant.q
                * UnitQuaternion::from_scaled_axis(noise3(&mut rng, 0.1f64.to_radians())),
            omega_frd: plant.w + noise3(&mut rng, 0.005),
            attitude_valid: true,
            position_valid: true,
        };
        let est = delayed.replace(measured).unwrap_or(measured);
        let (w, _) = ctrl.update(&r, &est, CTRL_DT);
        out = alloc.allocate(&w, Some(&plant.shaft), CTRL_DT);
        ctrl.note_allocation(&out.feedback());
        let mut throttle = out.throttle;
        if let Some(f) = failed {
            throttle[f] = 0.0;
        }
        for _ in 0..PHYS_PER_CTRL {
            plant.step(&throttle, &out.shaft_rad, CTRL_DT / PHYS_PER_CTRL as f64);
        }
        for s in plant.shaft {
            m.max_shaft_deg = m.max_shaft_deg.max(s.abs().to_degrees());
        }
        assert!(plant.p.norm() < 100.0, "diverged at t = {t}");
    }
    m.pos_rms_m = (sp / n as f64).sqrt();
    m.att_rms_deg = (sa / n as f64).sqrt();
    m
}

/// Quintic 0 → 1 over `duration`: (s, ṡ, s̈).
fn quintic(t: f64, duration: f64) -> (f64, f64, f64) {
    let x = (t / duration).clamp(0.0, 1.0);
    if t <= 0.0 || t >= duration {
        return (x, 0.0, 0.0);
    }
    let s = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
    let ds = 30.0 * x * x * (1.0 - x) * (1.0 - x) / duration;
    let dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (duration * duration);
    (s, ds, dds)
}

/// Rotate about body `axis` by a quintic angle profile from 0 to `angle` starting at `t0`.
fn rotate(axis: Vector3<f64>, angle: f64, t0: f64, duration: f64, t: f64) -> PoseReference {
    let (s, ds, dds) = quintic(t - t0, duration);
    let mut r = PoseReference::hold(
        Vector3::zeros(),
        UnitQuaternion::from_scaled_axis(axis * angle * s),
    );
    r.omega_frd = axis * angle * ds;
    r.omega_dot_frd = axis * angle * dds;
    r
}

/// Continuous rotation about `axis`: rate ramps to `rate` over 1 s, holds, ramps down; `turns`
/// full turns in all.
fn flips(axis: Vector3<f64>, rate: f64, turns: f64, t: f64) -> (PoseReference, f64) {
    let ramp = 1.0;
    let total_angle = turns * 2.0 * PI;
    let cruise = (total_angle - rate * ramp) / rate;
    let (theta, dtheta, ddtheta) = if t < ramp {
        let x = t / ramp;
        (
            rate * ramp * (x * x * x - 0.5 * x * x * x * x),
            rate * (3.0 * x * x - 2.0 * x * x * x),
            rate * 6.0 * x * (1.0 - x) / ramp,
        )
    } else if t < ramp + cruise {
        (rate * ramp * 0.5 + rate * (t - ramp), rate, 0.0)
    } else if t < 2.0 * ramp + cruise {
        let x = (t - ramp - cruise) / ramp;
        let base = rate * ramp * 0.5 + rate * cruise;
        (
            base + rate * ramp * (x - x * x * x + 0.5 * x * x * x * x),
            rate * (1.0 - 3.0 * x * x + 2.0 * x * x * x),
            -rate * 6.0 * x * (1.0 - x) / ramp,
        )
    } else {
        (total_angle, 0.0, 0.0)
    };
    let mut r = PoseReference::hold(
        Vector3::zeros(),
        UnitQuaternion::from_scaled_axis(axis * theta),
    );
    r.omega_frd = axis * dtheta;
    r.omega_dot_frd = axis * ddtheta;
    (r, 2.0 * ramp + cruise)
}

fn check(name: &str, m: &Metrics, pos_rms: f64, att_rms: f64, pos_max: f64, att_max: f64) {
    println!("{name}: {m:?}");
    assert!(
        m.pos_rms_m < pos_rms,
        "{name}: position RMS {}",
        m.pos_rms_m
    );
    assert!(
        m.att_rms_deg < att_rms,
        "{name}: attitude RMS {}",
        m.att_rms_deg
    );
    assert!(
        m.pos_max_m < pos_max,
        "{name}: position max {}",
        m.pos_max_m
    );
    assert!(
        m.att_max_deg < att_max,
        "{name}: attitude max {}",
        m.att_max_deg
    );
    assert!(
        m.max_shaft_deg < 360.0,
        "{name}: shaft travel {}",
        m.max_shaft_deg
    );
}

#[test]
fn hover_rejects_the_moving_mass_disturbance() {
    let hold = |_t: f64| PoseReference::hold(Vector3::zeros(), UnitQuaternion::identity());
    let m = fly(SmcConfig::default(), &hold, 10.0);
    check("hover", &m, 0.003, 0.3, 0.01, 1.0);
}

#[test]
fn one_metre_steps_track_within_the_thesis_bound() {
    for axis in [Vector3::x(), Vector3::y(), Vector3::z()] {
        let step = move |t: f64| {
            let (s, ds, dds) = quintic(t - 0.5, 2.0);
            let mut r = PoseReference::hold(axis * s, UnitQuaternion::identity());
            r.v_ned = axis * ds;
            r.a_ned = axis * dds;
            r
        };
        let m = fly(SmcConfig::default(), &step, 5.0);
        // Thesis: < 5 cm; DESIGN §8 aim: 3 mm RMS.
        check(
            &format!("1 m step {:?}", axis.as_slice()),
            &m,
            0.005,
            0.3,
            0.02,
            1.0,
        );
    }
}

#[test]
fn eighty_five_degree_pitch_and_roll_and_upside_down() {
    for (name, axis, angle) in [
        ("pitch 85", Vector3::y(), 85f64.to_radians()),
        ("roll 85", Vector3::x(), 85f64.to_radians()),
        ("roll 180", Vector3::x(), PI),
        ("yaw 90", Vector3::z(), PI / 2.0),
    ] {
        let man = move |t: f64| rotate(axis, angle, 0.5, 4.0, t);
        let m = fly(SmcConfig::default(), &man, 8.0);
        // Thesis: < 1° on 85° manoeuvres.
        check(name, &m, 0.01, 0.5, 0.03, 1.0);
    }
}

#[test]
fn repeated_flips_keep_travel_and_track() {
    for (name, axis) in [
        ("pitch", Vector3::y()),
        ("roll", Vector3::x()),
        ("diagonal", Vector3::new(1.0, 1.0, 0.0).normalize()),
    ] {
        let (_, duration) = flips(axis, 45f64.to_radians(), 3.0, 0.0);
        let man = move |t: f64| flips(axis, 45f64.to_radians(), 3.0, t).0;
        let m = fly(SmcConfig::default(), &man, duration + 2.0);
        // control_literature §1.3 anchors during 360° flips: ≤ 3 cm and ≤ 3°.
        check(
            &format!("3 flips at 45 deg/s, {name}"),
            &m,
            0.03,
            3.0,
            0.10,
            8.0,
        );
    }
}

#[test]
fn fast_pitch_flips_stay_controlled() {
    // 90°/s (a flip in 4 s): the servos spend much of each flip swinging and the unwinds
    // overlap the reversals; tracking degrades to centimetres and several degrees but stays
    // controlled. (Oblique-axis flips at 90°/s are beyond this allocator: see the allocation
    // module docs.)
    let axis = Vector3::y();
    let (_, duration) = flips(axis, 90f64.to_radians(), 3.0, 0.0);
    let man = move |t: f64| flips(axis, 90f64.to_radians(), 3.0, t).0;
    let m = fly(SmcConfig::default(), &man, duration + 2.0);
    check("3 flips at 90 deg/s, pitch", &m, 0.06, 2.5, 0.25, 12.0);
}

#[test]
fn hover_and_step_with_one_rotor_failed() {
    for failed in [0, 4] {
        let step = move |t: f64| {
            let (s, ds, dds) = quintic(t - 0.5, 2.0);
            let axis = Vector3::new(1.0, 0.0, 0.0);
            let mut r = PoseReference::hold(axis * s, UnitQuaternion::identity());
            r.v_ned = axis * ds;
            r.a_ned = axis * dds;
            r
        };
        let m = fly_with(SmcConfig::default(), &step, 5.0, Some(failed));
        check(
            &format!("1 m step, rotor {} failed", failed + 1),
            &m,
            0.01,
            0.5,
            0.03,
            1.5,
        );
    }
}

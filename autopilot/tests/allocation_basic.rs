//! Allocation: decomposition round trip, hover split, all-attitude feasibility, saturation with
//! attitude priority, failed-rotor reconfiguration, bad input. These pin the pseudo-inverse
//! baseline (ALLOC_METHOD 0, `allocator.rs`), which also runs the failure cases of the
//! differential method; `allocation_differential.rs` tests the default method.

use autopilot::allocation::{AllocMethod, Allocator, AllocatorConfig, saturation};
use autopilot::model::VehicleModel;
use autopilot::types::{ROTORS, Wrench};
use nalgebra::{UnitQuaternion, Vector3, Vector6};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

/// The baseline configuration (the tests below are about its pipeline).
fn baseline() -> AllocatorConfig {
    AllocatorConfig {
        method: AllocMethod::Pinv,
        ..AllocatorConfig::default()
    }
}

fn allocator() -> Allocator {
    Allocator::new(VehicleModel::default(), baseline())
}

fn w6(w: &Wrench) -> Vector6<f64> {
    Vector6::new(
        w.force_frd.x,
        w.force_frd.y,
        w.force_frd.z,
        w.torque_frd.x,
        w.torque_frd.y,
        w.torque_frd.z,
    )
}

fn random_unit(rng: &mut SmallRng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

fn random_attitude(rng: &mut SmallRng) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(random_unit(rng) * rng.gen_range(0.0..std::f64::consts::PI))
}

fn gravity_wrench(m: &VehicleModel, q: &UnitQuaternion<f64>) -> Wrench {
    Wrench {
        force_frd: q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -m.weight_n())),
        torque_frd: Vector3::zeros(),
    }
}

/// The achieved wrench misses at most the demand of rotors held below the hold threshold
/// (their direction is undefined; they keep their angle and give the projection only).
fn held_bound(out: &autopilot::allocation::Allocation) -> f64 {
    let hold = AllocatorConfig::default().hold_thrust_n;
    // A unit force at the hub gives at most (1 + d + κ) in the 6-norm.
    let m = VehicleModel::default();
    let gain = 1.0 + m.arm_length_m + m.kappa_m;
    // Plus a little for rotors just above the threshold whose weight the hold has lowered.
    out.demand_n
        .iter()
        .filter(|&&d| d < hold)
        .map(|d| d * gain)
        .sum::<f64>()
        + 0.05
}

/// Run the allocator (with its own servo model) on a constant wrench until the shafts settle.
fn settle(alloc: &mut Allocator, w: &Wrench) -> autopilot::allocation::Allocation {
    let mut out = alloc.allocate(w, None, 0.004);
    for _ in 0..500 {
        out = alloc.allocate(w, None, 0.004);
    }
    out
}

#[test]
fn round_trip_over_random_wrenches() {
    let a = allocator();
    let mut rng = SmallRng::seed_from_u64(1);
    for _ in 0..2000 {
        let w = Wrench {
            force_frd: Vector3::new(
                rng.gen_range(-60.0..60.0),
                rng.gen_range(-60.0..60.0),
                rng.gen_range(-60.0..60.0),
            ),
            torque_frd: Vector3::new(
                rng.gen_range(-5.0..5.0),
                rng.gen_range(-5.0..5.0),
                rng.gen_range(-5.0..5.0),
            ),
        };
        let u = a.solve(&w);
        let back = a.effectiveness() * u;
        assert!(
            (back - w6(&w)).norm() < 1e-9 * (1.0 + w6(&w).norm()),
            "{back} vs {}",
            w6(&w)
        );
        // Minimum norm: u lies in the row space of A (no null-space component).
        let p = a.pseudo_inverse().expect("nominal pinv");
        let proj = p * (a.effectiveness() * u);
        assert!((proj - u).norm() < 1e-9 * (1.0 + u.norm()));
    }
}

#[test]
fn level_hover_uses_the_four_planar_rotors() {
    let mut a = allocator();
    let m = *a.model();
    let w = gravity_wrench(&m, &UnitQuaternion::identity());
    let out = settle(&mut a, &w);
    for i in 0..4 {
        assert!(
            (out.thrust_n[i] - 12.21).abs() < 0.01,
            "rotor {} {}",
            i + 1,
            out.thrust_n[i]
        );
        assert!(out.shaft_rad[i].abs() < 1e-9);
        assert!((out.throttle[i] - 12.21 / 34.1).abs() < 1e-3);
    }
    for i in 4..6 {
        assert!(
            out.thrust_n[i] < 1e-9,
            "rotor {} {}",
            i + 1,
            out.thrust_n[i]
        );
    }
    assert_eq!(out.saturation, 0);
    assert!((w6(&out.achieved) - w6(&w)).norm() < 1e-9);
}

#[test]
fn gravity_compensation_is_feasible_at_random_attitudes() {
    let m = VehicleModel::default();
    let mut rng = SmallRng::seed_from_u64(2);
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        let q = random_attitude(&mut rng);
        let w = gravity_wrench(&m, &q);
        let a = allocator();
        let u = a.solve(&w);
        let peak = (0..ROTORS)
            .map(|i| u[2 * i].hypot(u[2 * i + 1]))
            .fold(0.0, f64::max);
        worst = worst.max(peak);
        assert!(peak < m.motor.max_thrust_n, "{q:?}: {peak}");
    }
    // Geometry bound (control_literature §0): the worst case, gravity along an arm, puts the
    // weight on four rotors: 12.2 N each, 36 % of maximum; the pseudo-inverse stays near it.
    assert!(worst < 0.45 * m.motor.max_thrust_n, "worst {worst}");
    // And the full allocator delivers the wrench once the shafts have turned.
    for _ in 0..50 {
        let q = random_attitude(&mut rng);
        let w = gravity_wrench(&m, &q);
        let mut a = allocator();
        let out = settle(&mut a, &w);
        assert!(out.force_scale == 1.0 && out.torque_scale == 1.0);
        assert!(
            (w6(&out.achieved) - w6(&w)).norm() < held_bound(&out),
            "{q:?}"
        );
        assert!(
            out.shaft_rad
                .iter()
                .all(|d| d.abs() <= std::f64::consts::PI + 1e-9)
        );
    }
}

#[test]
fn saturation_keeps_torque_and_scales_force() {
    let mut a = allocator();
    let w = Wrench {
        force_frd: Vector3::new(0.0, 0.0, -300.0),
        torque_frd: Vector3::new(1.5, -2.0, 0.8),
    };
    let out = settle(&mut a, &w);
    assert!(out.saturation & saturation::FORCE_REDUCED != 0);
    assert!(out.saturation & saturation::THRUST_MAX != 0);
    assert!(out.saturation & saturation::TORQUE_REDUCED == 0);
    assert!(out.force_scale < 1.0 && out.force_scale > 0.3);
    assert_eq!(out.torque_scale, 1.0);
    // Torque delivered in full, force along the demanded direction, no rotor above maximum.
    assert!(
        (out.achieved.torque_frd - w.torque_frd).norm() < 1e-6,
        "{}",
        out.achieved.torque_frd
    );
    let f = out.achieved.force_frd;
    assert!((f.normalize() - w.force_frd.normalize()).norm() < 1e-6);
    assert!((f.norm() - out.force_scale * 300.0).abs() < 1e-6);
    assert!(out.thrust_n.iter().all(|&t| t <= 34.1 + 1e-9));
    assert!(out.thrust_n.iter().any(|&t| t > 34.1 - 1e-6));
    // A torque beyond any rotor's reach is scaled itself, and the force dropped first.
    let w = Wrench {
        force_frd: Vector3::new(0.0, 0.0, -49.0),
        torque_frd: Vector3::new(0.0, 60.0, 0.0),
    };
    let out = settle(&mut a, &w);
    assert!(out.saturation & saturation::TORQUE_REDUCED != 0);
    assert!(out.torque_scale < 1.0);
    assert!(out.thrust_n.iter().all(|&t| t <= 34.1 + 1e-9));
}

#[test]
fn one_rotor_out_still_hovers_at_any_attitude() {
    let m = VehicleModel::default();
    let mut rng = SmallRng::seed_from_u64(3);
    for failed in 0..ROTORS {
        for trial in 0..40 {
            let q = if trial == 0 {
                UnitQuaternion::identity()
            } else {
                random_attitude(&mut rng)
            };
            let w = gravity_wrench(&m, &q);
            let mut a = allocator();
            assert!(a.set_failed_rotor(Some(failed)));
            let u = a.solve(&w);
            assert!((a.effectiveness() * u - w6(&w)).norm() < 1e-9);
            assert_eq!(u[2 * failed], 0.0);
            assert_eq!(u[2 * failed + 1], 0.0);
            let out = settle(&mut a, &w);
            assert_eq!(out.thrust_n[failed], 0.0);
            assert!(out.saturation & saturation::ROTOR_FAILED != 0);
            let err = (w6(&out.achieved) - w6(&w)).norm();
            assert!(err < held_bound(&out), "rotor {} {q:?}: {err}", failed + 1);
            assert!(out.thrust_n.iter().all(|&t| t < m.motor.max_thrust_n));
        }
    }
    let mut a = allocator();
    assert!(!a.set_failed_rotor(Some(6)));
    assert_eq!(a.failed_rotor(), None);
}

#[test]
fn zero_demand_holds_the_shafts_and_bad_input_is_harmless() {
    let mut a = allocator();
    let m = *a.model();
    let q = UnitQuaternion::from_euler_angles(0.4, 1.0, -0.3);
    let before = settle(&mut a, &gravity_wrench(&m, &q));
    let out = a.allocate(&Wrench::zero(), None, 0.004);
    assert_eq!(out.shaft_rad, before.shaft_rad);
    assert!(out.thrust_n.iter().all(|&t| t == 0.0));
    let nan = Wrench {
        force_frd: Vector3::new(f64::NAN, 0.0, 0.0),
        torque_frd: Vector3::zeros(),
    };
    let out = a.allocate(&nan, Some(&[f64::NAN; ROTORS]), f64::NAN);
    assert!(out.thrust_n.iter().all(|&t| t == 0.0));
    assert!(out.shaft_rad.iter().all(|d| d.is_finite()));
    let inf = Wrench {
        force_frd: Vector3::new(1e300, -1e300, 1e300),
        torque_frd: Vector3::new(1e300, 0.0, 0.0),
    };
    let out = a.allocate(&inf, None, 0.004);
    assert!(
        out.thrust_n
            .iter()
            .all(|&t| t.is_finite() && (0.0..=34.1).contains(&t))
    );
    assert!(out.shaft_rad.iter().all(|d| d.is_finite()));
}

#[test]
fn thrust_follows_the_measured_shaft_not_the_command() {
    let m = VehicleModel::default();
    let w = gravity_wrench(&m, &UnitQuaternion::identity());
    // Plain decomposition with projection (no weighting, no residual passes): a shaft measured
    // 60° off gives u·n(δ_meas) = 12.21 cos 60°.
    let plain = AllocatorConfig {
        min_weight: 1.0,
        residual_passes: 0,
        ..baseline()
    };
    let mut a = Allocator::new(m, plain);
    settle(&mut a, &w);
    let meas = [60f64.to_radians(), 0.0, 0.0, 0.0, 0.0, 0.0];
    let out = a.allocate(&w, Some(&meas), 0.004);
    assert!(
        (out.thrust_n[0] - 12.21 * 0.5).abs() < 0.01,
        "{}",
        out.thrust_n[0]
    );
    assert!(out.shaft_rad[0].abs() < 60f64.to_radians());
    let (f, t) = m.rotor_wrench_frd(&out.thrust_n, &meas);
    assert!((f - out.achieved.force_frd).norm() < 1e-9);
    assert!((t - out.achieved.torque_frd).norm() < 1e-9);
    let plain_err = (w6(&out.achieved) - w6(&w)).norm();
    // Beyond 90° off, the rotor would push the wrong way: zero thrust.
    let meas_far = [120f64.to_radians(), 0.0, 0.0, 0.0, 0.0, 0.0];
    let out = a.allocate(&w, Some(&meas_far), 0.004);
    assert_eq!(out.thrust_n[0], 0.0);
    assert!(out.saturation & saturation::SERVO_RATE != 0);

    // Default (alignment weighting and residual passes): the misaligned rotor hands its share
    // to the others, and the achieved wrench (still the true one for the measured angles)
    // is far closer to the command.
    let mut a = allocator();
    settle(&mut a, &w);
    let out = a.allocate(&w, Some(&meas), 0.004);
    let (f, t) = m.rotor_wrench_frd(&out.thrust_n, &meas);
    assert!((f - out.achieved.force_frd).norm() < 1e-9);
    assert!((t - out.achieved.torque_frd).norm() < 1e-9);
    let err = (w6(&out.achieved) - w6(&w)).norm();
    assert!(out.weight[0] < 0.1, "{:?}", out.weight);
    assert!(err < 0.75 * plain_err, "{err} vs {plain_err}");
    // A servo stuck at 60°: within 1.2 s the other shafts have turned to cover (rotor 5
    // swings through 180° to do it).
    let mut meas = meas;
    let mut out = a.allocate(&w, Some(&meas), 0.004);
    for _ in 0..300 {
        for (i, angle) in meas.iter_mut().enumerate().skip(1) {
            *angle = m.servo.step(*angle, out.shaft_rad[i], 0.004);
        }
        out = a.allocate(&w, Some(&meas), 0.004);
    }
    let (f, t) = m.rotor_wrench_frd(&out.thrust_n, &meas);
    let err = ((f - w.force_frd).norm().powi(2) + (t - w.torque_frd).norm().powi(2)).sqrt();
    assert!(err < 0.05 * plain_err, "stuck servo: {err} vs {plain_err}");
    let out = a.allocate(&w, Some(&meas_far), 0.004);
    assert_eq!(out.thrust_n[0], 0.0);
}

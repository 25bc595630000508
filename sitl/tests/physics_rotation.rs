//! Rotational dynamics: torque-free conservation laws and singularity-free full rotations.

use std::f64::consts::{PI, TAU};

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use sitl::airframe::Airframe;
use sitl::sim::{Simulator, VehicleState};

/// No gravity, drag, damping or ground; optional asymmetric inertia.
fn torque_free_airframe(inertia: [f64; 3], products: [f64; 3]) -> Airframe {
    let mut a = Airframe::default();
    a.environment.gravity_m_s2 = 0.0;
    a.aero.drag_cda_m2 = 0.0;
    a.aero.angular_damping_nm_s = 0.0;
    a.ground.enabled = false;
    a.body.inertia_diag_kg_m2 = inertia;
    a.body.inertia_products_kg_m2 = products;
    a
}

fn tensor(a: &Airframe) -> Matrix3<f64> {
    let [ixx, iyy, izz] = a.body.inertia_diag_kg_m2;
    let [ixy, ixz, iyz] = a.body.inertia_products_kg_m2;
    Matrix3::new(ixx, -ixy, -ixz, -ixy, iyy, -iyz, -ixz, -iyz, izz)
}

#[test]
fn torque_free_rotation_conserves_energy_and_angular_momentum_for_60_s() {
    let a = torque_free_airframe([0.20, 0.30, 0.40], [0.01, -0.005, 0.02]);
    let j = tensor(&a);
    // Mostly about the intermediate axis: the tennis-racket instability flips it repeatedly,
    // a demanding trajectory for the integrator.
    let omega0 = Vector3::new(0.05, 3.0, 0.05);
    let start = VehicleState {
        p_ned: Vector3::new(1.0, 2.0, -3.0),
        v_ned: Vector3::zeros(),
        q_ned_frd: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
        omega_frd: omega0,
    };
    let mut sim = Simulator::new(a, 5, 1000.0)
        .expect("sim")
        .with_initial_state(&start);
    let energy = |s: &VehicleState| 0.5 * s.omega_frd.dot(&(j * s.omega_frd));
    let momentum = |s: &VehicleState| s.q_ned_frd * (j * s.omega_frd);
    let (e0, l0) = (energy(&start), momentum(&start));
    let (mut max_de, mut max_dl) = (0.0f64, 0.0f64);
    let mut min_wy = f64::MAX;
    for _ in 0..60_000 {
        sim.step();
        let s = sim.state();
        max_de = max_de.max((energy(&s) - e0).abs() / e0);
        max_dl = max_dl.max((momentum(&s) - l0).norm() / l0.norm());
        min_wy = min_wy.min(s.omega_frd.y);
        assert!((s.q_ned_frd.quaternion().norm() - 1.0).abs() < 1e-12);
    }
    println!("60 s torque-free: max |ΔE|/E = {max_de:.2e}, max |ΔL|/|L| = {max_dl:.2e}");
    // Stated bounds: relative 1e-10 over 60 s at 1 kHz (RK4 local error ~ (|Ω| dt)^5).
    assert!(max_de < 1e-10, "energy drift {max_de:e}");
    assert!(max_dl < 1e-10, "momentum drift {max_dl:e}");
    // The intermediate-axis flip really happened (Ω_y changed sign).
    assert!(min_wy < -2.0, "no flip: min Ω_y {min_wy}");
    // Nothing translates without forces.
    assert_eq!(sim.state().p_ned, start.p_ned);
}

#[test]
fn full_turn_about_each_axis_returns_to_start_without_singularity() {
    for axis in 0..3 {
        let a = torque_free_airframe([0.30, 0.30, 0.30], [0.0; 3]);
        let mut omega = Vector3::zeros();
        omega[axis] = TAU / 2.0; // one full turn in 2 s
        let mut sim = Simulator::new(a, 5, 1000.0)
            .expect("sim")
            .with_initial_state(&VehicleState {
                omega_frd: omega,
                ..VehicleState::at_rest(Vector3::new(0.0, 0.0, -10.0))
            });
        for k in 1..=2000u32 {
            sim.step();
            let q = sim.state().q_ned_frd;
            assert!((q.quaternion().norm() - 1.0).abs() < 1e-12);
            // The attitude is exactly the rotation by Ω t about the axis, through ±90° pitch too.
            let expected = UnitQuaternion::from_scaled_axis(omega * (f64::from(k) * 1e-3));
            assert!(q.angle_to(&expected) < 1e-9, "axis {axis} step {k}: {q:?}");
            if k == 500 || k == 1500 {
                // A quarter turn: for the y axis this is the Euler-angle singularity (θ = ±90°).
                let (_, pitch, _) = q.euler_angles();
                if axis == 1 {
                    assert!((pitch.abs() - PI / 2.0).abs() < 1e-4, "pitch {pitch}");
                }
            }
        }
        let q = sim.state().q_ned_frd;
        assert!(
            q.angle() < 1e-9,
            "axis {axis}: {} rad left after a full turn",
            q.angle()
        );
        assert!((sim.state().omega_frd - omega).norm() < 1e-12);
    }
}

#[test]
fn tumbling_with_gravity_and_ground_keeps_a_unit_quaternion() {
    // A fast tumble dropped onto the ground: contact and rotation coupled; q stays unit,
    // the vehicle comes to rest on the ground.
    let mut sim = Simulator::new(Airframe::default(), 2, 1000.0).expect("sim");
    sim.set_state(&VehicleState {
        p_ned: Vector3::new(0.0, 0.0, -1.0),
        v_ned: Vector3::new(0.5, 0.0, 0.0),
        q_ned_frd: UnitQuaternion::from_euler_angles(1.0, 0.5, 0.2),
        omega_frd: Vector3::new(8.0, -5.0, 3.0),
    });
    for _ in 0..10_000 {
        sim.step();
        let s = sim.state();
        assert!((s.q_ned_frd.quaternion().norm() - 1.0).abs() < 1e-12);
        assert!(s.p_ned.iter().all(|x| x.is_finite()));
    }
    let t = sim.truth();
    assert!(
        t.on_ground && t.v_ned.norm() < 1e-3 && t.omega_frd.norm() < 1e-3,
        "{t:?}"
    );
}

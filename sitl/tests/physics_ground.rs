//! Ground contact: a disarmed vehicle rests (IMU reads −g), take-off and touch-down are real.

use nalgebra::Vector3;
use sitl::airframe::Airframe;
use sitl::sim::{ActuatorCommand, Simulator};

const G: f64 = 9.80665;

fn hover_throttle(sim: &Simulator, factor: f64) -> f64 {
    let m = sim.airframe().body.mass_kg;
    sim.thrust_curve().command_for_thrust(factor * m * G / 4.0)
}

fn quad_command(throttle: f64) -> ActuatorCommand {
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[..4].fill(throttle);
    cmd
}

#[test]
fn resting_vehicle_reads_minus_g_and_does_not_move() {
    let mut sim = Simulator::new(Airframe::default(), 7, 1000.0).expect("sim");
    let z0 = sim.truth().p_ned.z;
    assert!(
        (z0 + 0.45).abs() < 1e-3,
        "rests with its centre one cage radius up: {z0}"
    );
    assert_eq!(z0, sim.rest_z_m());
    assert!(sim.truth().on_ground);
    let mut sum = Vector3::zeros();
    let n = 250;
    for _ in 0..n {
        sim.step_n(4);
        // The noise-free specific force is exactly the support force.
        let sf = sim.specific_force_frd();
        assert!((sf - Vector3::new(0.0, 0.0, -G)).norm() < 1e-9, "sf {sf}");
        let f = sim.sample_sensors();
        let (_, accel_bias) = sim.imu_biases();
        sum += f.imu.accel_frd - accel_bias;
    }
    let mean = sum / f64::from(n);
    // White noise σ per 250 Hz sample = 9.81e-4·√250 = 0.0155 m/s²; 5σ of the mean of 250.
    let bound = 5.0 * 9.81e-4 * 250f64.sqrt() / f64::from(n).sqrt();
    assert!(
        (mean.z + G).abs() < bound,
        "mean z {} (bound {bound})",
        mean.z
    );
    assert!(mean.x.abs() < bound && mean.y.abs() < bound, "mean {mean}");
    // No jitter and no creep: the state is an exact equilibrium.
    let t = sim.truth();
    assert!(
        (t.p_ned - Vector3::new(0.0, 0.0, z0)).norm() < 1e-9,
        "{}",
        t.p_ned
    );
    assert!(t.v_ned.norm() < 1e-9 && t.omega_frd.norm() < 1e-12);
    assert!(t.on_ground);
}

#[test]
fn take_off_climb_descend_and_touch_down_without_bounce() {
    let mut sim = Simulator::new(Airframe::default(), 1, 1000.0).expect("sim");
    let rest_z = sim.rest_z_m();
    // 1.2 × hover thrust for 1.5 s: lift-off once the rotors have spun up.
    sim.set_command(&quad_command(hover_throttle(&sim, 1.2)));
    let mut lift_off_us = None;
    for _ in 0..1500 {
        sim.step();
        if lift_off_us.is_none() && !sim.truth().on_ground {
            lift_off_us = Some(sim.time_us());
        }
    }
    let lift_off_us = lift_off_us.expect("lifted off");
    // Thrust crosses the weight after ≈ τ·ln(1.2/0.2) = 72 ms of spin-up (τ_up = 40 ms).
    assert!(
        (50_000..150_000).contains(&lift_off_us),
        "lift-off at {lift_off_us} µs"
    );
    let t = sim.truth();
    assert!(t.p_ned.z < -1.0 && t.v_ned.z < -0.5, "climbing: {t:?}");
    assert!(sim.ground_normal_force_n() == 0.0);
    // Descend at 0.9 × hover thrust until touch-down.
    sim.set_command(&quad_command(hover_throttle(&sim, 0.9)));
    let mut touch_us = None;
    for _ in 0..10_000 {
        sim.step();
        if sim.truth().on_ground {
            touch_us = Some(sim.time_us());
            break;
        }
    }
    let touch_us = touch_us.expect("touched down");
    assert!(touch_us > lift_off_us + 1_000_000);
    // Disarm; the vehicle stays on the ground (no bounce) and settles at rest.
    sim.set_command(&ActuatorCommand::default());
    for _ in 0..3000 {
        sim.step();
        assert!(sim.truth().on_ground, "bounced at {} µs", sim.time_us());
    }
    let t = sim.truth();
    assert!(
        (t.p_ned.z - rest_z).abs() < 1e-4,
        "z {} rest {rest_z}",
        t.p_ned.z
    );
    assert!(t.v_ned.norm() < 1e-4, "v {}", t.v_ned);
    // Vertical flight with balanced rotors: no horizontal motion, no rotation.
    assert!(t.p_ned.xy().norm() < 1e-9 && t.q_ned_frd.angle() < 1e-9);
}

#[test]
fn friction_holds_a_pushed_vehicle() {
    // Tilt rotors 1 and 3 slightly so the thrust has a small horizontal part while the vertical
    // part stays far below the weight: static friction must hold it in place.
    let mut sim = Simulator::new(Airframe::default(), 1, 1000.0).expect("sim");
    let mut cmd = quad_command(hover_throttle(&sim, 0.3));
    cmd.shaft_rad[0] = 0.3;
    cmd.shaft_rad[2] = -0.3;
    sim.set_command(&cmd);
    sim.step_n(3000);
    let t = sim.truth();
    // Horizontal push ≈ 2 × 3.7 N × sin 0.3 ≈ 2.2 N ≪ μ N ≈ 0.8 × 37 N.
    assert!(t.on_ground);
    assert!(t.v_ned.norm() < 1e-3, "v {}", t.v_ned);
    assert!(t.p_ned.xy().norm() < 1e-3, "crept to {}", t.p_ned);
}

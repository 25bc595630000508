//! Free fall and hover: the translational dynamics against closed-form expectations.

use nalgebra::Vector3;
use sitl::airframe::Airframe;
use sitl::sim::{ActuatorCommand, Simulator, VehicleState};

const G: f64 = 9.80665;

#[test]
fn free_fall_follows_half_g_t_squared_and_the_imu_reads_zero() {
    let mut a = Airframe::default();
    a.ground.enabled = false;
    a.aero.drag_cda_m2 = 0.0;
    let z0 = -500.0;
    let mut sim = Simulator::new(a, 3, 1000.0)
        .expect("sim")
        .with_initial_state(&VehicleState::at_rest(Vector3::new(0.0, 0.0, z0)));
    let mut noise_sum = Vector3::zeros();
    let samples = 750;
    for k in 1..=samples {
        sim.step_n(4);
        let t = f64::from(k) * 0.004;
        let truth = sim.truth();
        let z_expected = z0 + 0.5 * G * t * t;
        // RK4 is exact for constant acceleration: only rounding remains.
        assert!(
            (truth.p_ned.z - z_expected).abs() < 1e-9,
            "t {t}: z {} vs {z_expected}",
            truth.p_ned.z
        );
        assert!((truth.v_ned.z - G * t).abs() < 1e-10);
        assert!(truth.p_ned.xy().norm() == 0.0);
        assert!((truth.a_ned - Vector3::new(0.0, 0.0, G)).norm() < 1e-9);
        assert!(!truth.on_ground);
        assert!(
            sim.specific_force_frd().norm() < 1e-12,
            "sf {}",
            sim.specific_force_frd()
        );
        let f = sim.sample_sensors();
        noise_sum += f.imu.accel_frd - sim.imu_biases().1;
    }
    // Accelerometer reads ~0 in free fall (mean of white noise, 5σ bound).
    let mean = noise_sum / f64::from(samples);
    let bound = 5.0 * 9.81e-4 * 250f64.sqrt() / f64::from(samples).sqrt();
    assert!(mean.amax() < bound, "mean accel {mean} bound {bound}");
}

#[test]
fn free_fall_with_drag_approaches_terminal_velocity() {
    let mut a = Airframe::default();
    a.ground.enabled = false;
    let k = 0.5 * a.environment.air_density_kg_m3 * a.aero.drag_cda_m2;
    let v_terminal = (a.body.mass_kg * G / k).sqrt();
    let mut sim = Simulator::new(a, 3, 1000.0)
        .expect("sim")
        .with_initial_state(&VehicleState::at_rest(Vector3::new(0.0, 0.0, -5000.0)));
    sim.step_n(30_000);
    // v(t) = v_T tanh(g t / v_T); at 30 s that is v_T to 1e-6.
    let v = sim.truth().v_ned.z;
    assert!(
        (v - v_terminal).abs() < 1e-3 * v_terminal,
        "v {v}, terminal {v_terminal}"
    );
    // The IMU then reads drag = weight: −g on body z (FRD, level): specific force upward.
    assert!((sim.specific_force_frd().z + G).abs() < 1e-2);
}

/// Four rotors at the level-hover allocation (DESIGN §5: 12.21 N each, δ = 0).
fn hover_command(sim: &Simulator) -> (ActuatorCommand, f64) {
    let m = sim.airframe().body.mass_kg;
    let per_rotor = m * G / 4.0;
    assert!(
        (per_rotor - 12.21).abs() < 0.005,
        "hover thrust {per_rotor}"
    );
    let throttle = sim.thrust_curve().command_for_thrust(per_rotor);
    // The thesis table is k = 0.00463 N/RPM: 12.21 N ↔ ≈ 2637 RPM ↔ 35.8 % command.
    assert!(
        (throttle * 7372.0 - 12.21 / 0.00463).abs() < 15.0,
        "throttle {throttle}"
    );
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[..4].fill(throttle);
    (cmd, throttle)
}

#[test]
fn level_hover_allocation_holds_altitude_and_attitude() {
    let mut sim = Simulator::new(Airframe::default(), 11, 1000.0).expect("sim");
    let (cmd, throttle) = hover_command(&sim);
    let start = VehicleState::at_rest(Vector3::new(0.0, 0.0, -3.0));
    sim.set_state(&start);
    let rpm = throttle * sim.thrust_curve().max_rpm();
    sim.set_actuator_state(&[rpm, rpm, rpm, rpm, 0.0, 0.0], &[0.0; 6]);
    sim.set_command(&cmd);
    // The moving masses are symmetric at δ = 0 (trimmed CoG): no disturbance torque; drag and
    // reaction torques cancel pairwise. The state is an exact equilibrium (drift bound 1 nm).
    assert!(sim.cog_offset_frd_m().norm() < 1e-15);
    let mut max_drift = 0.0f64;
    for _ in 0..5 {
        sim.step_n(1000);
        let t = sim.truth();
        max_drift = max_drift.max((t.p_ned - start.p_ned).norm());
        assert!(
            (t.p_ned - start.p_ned).norm() < 1e-9,
            "drifted to {} at {} µs",
            t.p_ned,
            t.time_us
        );
        assert!(t.q_ned_frd.angle() < 1e-6 && t.omega_frd.norm() < 1e-6);
        let thrust: f64 = t.actuators.thrust_n.iter().sum();
        assert!((thrust - 4.98 * G).abs() < 1e-3, "total thrust {thrust}");
    }
    println!("5 s level hover: max position drift {max_drift:.3e} m");
}

#[test]
fn hover_from_the_ground_climbs_then_holds_when_commanded() {
    // Spin up on the ground at 1.1 × hover, climb, then hover: vertical speed decays to ~0
    // only through drag (no controller here), so check the climb and that the attitude stays
    // level and the vehicle does not drift sideways.
    let mut sim = Simulator::new(Airframe::default(), 11, 1000.0).expect("sim");
    let (mut cmd, throttle) = hover_command(&sim);
    let lift = sim.thrust_curve().command_for_thrust(1.1 * 4.98 * G / 4.0);
    cmd.throttle[..4].fill(lift);
    sim.set_command(&cmd);
    sim.step_n(2000);
    cmd.throttle[..4].fill(throttle);
    sim.set_command(&cmd);
    sim.step_n(2000);
    let t = sim.truth();
    assert!(t.p_ned.z < -1.0 && !t.on_ground, "climbed: {}", t.p_ned);
    // Drag opposes the remaining climb rate: it decelerates (a_z > 0 in NED).
    assert!(t.v_ned.z < 0.0 && t.a_ned.z > 0.0);
    assert!(t.p_ned.xy().norm() < 1e-9 && t.q_ned_frd.angle() < 1e-9);
}

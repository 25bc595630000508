//! Rotors, shaft servos and moving masses against DESIGN §2/§3 and §7.
//!
//! Each rotor's expected force and torque directions are written out by hand from the DESIGN
//! §2 conventions (not recomputed with the simulator's geometry code).

use std::f64::consts::FRAC_PI_2;

use nalgebra::Vector3;
use sitl::airframe::{Airframe, ThrustModel};
use sitl::sim::{ActuatorCommand, Simulator, VehicleState};

const G: f64 = 9.80665;

/// Weightless, dragless, undamped, no ground, motor masses on the shaft axis (no CoG motion).
fn bench_airframe() -> Airframe {
    let mut a = Airframe::default();
    a.environment.gravity_m_s2 = 0.0;
    a.aero.drag_cda_m2 = 0.0;
    a.aero.angular_damping_nm_s = 0.0;
    a.ground.enabled = false;
    a.rotors.motor_cog_height_m = 0.0;
    a
}

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

/// Run one step with rotor `i` alone at steady `rpm` and shaft `delta`; return (F/m, Ω̇).
fn one_rotor(
    a: &Airframe,
    i: usize,
    rpm: f64,
    delta: f64,
    omega: Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let mut sim = Simulator::new(a.clone(), 0, 1000.0).expect("sim");
    sim.set_state(&VehicleState {
        omega_frd: omega,
        ..VehicleState::at_rest(v(0.0, 0.0, -10.0))
    });
    let mut rpms = [0.0; 6];
    rpms[i] = rpm;
    let mut shafts = [0.0; 6];
    shafts[i] = delta;
    sim.set_actuator_state(&rpms, &shafts);
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[i] = rpm / a.rotors.max_rpm;
    cmd.shaft_rad[i] = delta;
    sim.set_command(&cmd);
    sim.step();
    let w_dot = (sim.state().omega_frd - omega) / 1e-3;
    (sim.specific_force_frd(), w_dot)
}

#[test]
fn rotor_by_rotor_force_and_torque_directions() {
    let a = bench_airframe();
    let (m, j, d, kappa) = (a.body.mass_kg, 0.30, 0.35, 0.02);
    // rotor: (n at δ = 0, n at δ = 90°, spin s) from DESIGN §2 (a_i: +x, −y, −x, +y, −z, +z).
    let table = [
        (v(0., 0., -1.), v(0., 1., 0.), 1.0, v(1., 0., 0.)),
        (v(0., 0., -1.), v(1., 0., 0.), -1.0, v(0., -1., 0.)),
        (v(0., 0., -1.), v(0., -1., 0.), 1.0, v(-1., 0., 0.)),
        (v(0., 0., -1.), v(-1., 0., 0.), -1.0, v(0., 1., 0.)),
        (v(1., 0., 0.), v(0., -1., 0.), 1.0, v(0., 0., -1.)),
        (v(1., 0., 0.), v(0., 1., 0.), -1.0, v(0., 0., 1.)),
    ];
    // Hand-derived lever torque directions d a_i × n_i at δ = 0 (pitch up for the front rotor,
    // roll right for the left rotor, nose down for the top rotor pushing forward, ...) and 90°.
    let lever0 = [
        v(0., 1., 0.),
        v(1., 0., 0.),
        v(0., -1., 0.),
        v(-1., 0., 0.),
        v(0., -1., 0.),
        v(0., 1., 0.),
    ];
    let lever90 = [
        v(0., 0., 1.),
        v(0., 0., 1.),
        v(0., 0., 1.),
        v(0., 0., 1.),
        v(-1., 0., 0.),
        v(-1., 0., 0.),
    ];
    let rpm = 4000.0;
    let f = 4000.0 * 0.00463; // ≈ thesis k·RPM
    for (i, (n0, n90, s, arm)) in table.iter().enumerate() {
        for (delta, n, lever) in [(0.0, n0, lever0[i]), (FRAC_PI_2, n90, lever90[i])] {
            let (sf, w_dot) = one_rotor(&a, i, rpm, delta, Vector3::zeros());
            let thrust = sf.norm() * m;
            assert!((thrust - f).abs() < 0.05, "rotor {} thrust {thrust}", i + 1);
            assert!(
                (sf / sf.norm() - n).norm() < 1e-9,
                "rotor {} δ {delta}: F along {sf}",
                i + 1
            );
            // The lever really is d a_i × F.
            assert!((arm.cross(n) - lever).norm() < 1e-12);
            // Expected torque: lever d f (a × n) plus reaction −s κ f n; gyro terms vanish
            // (Ω = 0, δ̇ = 0, ω̇ = 0).
            let expected = lever * (d * thrust) - n * (s * kappa * thrust);
            let got = w_dot * j;
            assert!(
                (got - expected).norm() < 1e-3 * expected.norm(),
                "rotor {} δ {delta}: M {got} expected {expected}",
                i + 1
            );
            // Reaction sign: s = +1 rotors push the body opposite to n about n.
            assert!(
                (got.dot(n) + s * kappa * thrust).abs() < 1e-3,
                "rotor {} reaction {}",
                i + 1,
                got.dot(n)
            );
        }
    }
}

#[test]
fn gyroscopic_torque_is_minus_omega_cross_rotor_momentum() {
    let a = bench_airframe();
    let (jr, j) = (a.rotors.rotor_inertia_kg_m2, 0.30);
    // Rotor 1 at δ = 0: s = +1, n = −z, so H = J_r ω (0, 0, −1). Body pitching at 1 rad/s:
    // −Ω × H = −(0, 1, 0) × (0, 0, −J_r ω) = (J_r ω, 0, 0): a roll torque.
    let rpm = 5000.0;
    let w = rpm * std::f64::consts::TAU / 60.0;
    let (_, w_dot_still) = one_rotor(&a, 0, rpm, 0.0, Vector3::zeros());
    let (_, w_dot_pitching) = one_rotor(&a, 0, rpm, 0.0, v(0.0, 1.0, 0.0));
    let roll = (w_dot_pitching.x - w_dot_still.x) * j;
    assert!(
        (roll - jr * w).abs() < 0.02 * jr * w,
        "gyro roll torque {roll} vs {}",
        jr * w
    );
}

#[test]
fn shaft_rate_and_spin_up_reaction_torques() {
    let a = bench_airframe();
    let (jr, j) = (a.rotors.rotor_inertia_kg_m2, 0.30);
    // Rotor 5 (a = −z, e1 = +x, s = +1) spinning at 5000 RPM, shaft slewing at the rate limit:
    // −J_r ω s δ̇ (a × n) with a × n = e2 = −y at δ = 0  →  +J_r ω δ̇ about +y.
    let rpm = 5000.0;
    let w = rpm * std::f64::consts::TAU / 60.0;
    let run = |shaft_cmd: f64| {
        let mut sim = Simulator::new(a.clone(), 0, 1000.0).expect("sim");
        sim.set_state(&VehicleState::at_rest(v(0.0, 0.0, -10.0)));
        sim.set_actuator_state(&[0.0, 0.0, 0.0, 0.0, rpm, 0.0], &[0.0; 6]);
        let mut cmd = ActuatorCommand::default();
        cmd.throttle[4] = rpm / a.rotors.max_rpm;
        cmd.shaft_rad[4] = shaft_cmd;
        sim.set_command(&cmd);
        sim.step();
        (
            sim.state().omega_frd * (j / 1e-3),
            sim.truth().actuators.shaft_rad[4],
        )
    };
    let (m_still, _) = run(0.0);
    let (m_slew, d1) = run(3.0);
    let rate = d1 / 1e-3;
    assert!(
        (rate - 300f64.to_radians()).abs() < 1e-9,
        "rate-limited slew {rate}"
    );
    let dy = m_slew.y - m_still.y;
    let expected = jr * w * rate;
    // The lever torque also turns by the half-step angle (0.15°), hence 3 % tolerance.
    assert!(
        (dy - expected).abs() < 0.03 * expected,
        "shaft-rate torque {dy} vs {expected}"
    );

    // Spin-up from rest: −J_r ω̇ s n about +x (n = +x, s = +1), plus the drag reaction −κ f.
    let mut sim = Simulator::new(a.clone(), 0, 1000.0).expect("sim");
    sim.set_state(&VehicleState::at_rest(v(0.0, 0.0, -10.0)));
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[4] = 1.0;
    sim.set_command(&cmd);
    sim.step();
    let rpm1 = sim.truth().actuators.rpm[4];
    let w_dot = rpm1 * std::f64::consts::TAU / 60.0 / 1e-3;
    let mx = sim.state().omega_frd.x * (j / 1e-3);
    let f_mid = 0.5 * sim.truth().actuators.thrust_n[4];
    let expected = -jr * w_dot - 0.02 * f_mid;
    assert!(
        (mx - expected).abs() < 0.02 * expected.abs(),
        "spin-up torque {mx} vs {expected}"
    );
}

#[test]
fn rotor_speed_lags_with_separate_up_and_down_time_constants() {
    let mut sim = Simulator::new(Airframe::default(), 0, 1000.0).expect("sim");
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[0] = 0.5;
    sim.set_command(&cmd);
    sim.step_n(40); // τ_up = 40 ms
    let rpm = sim.truth().actuators.rpm[0];
    let target = 0.5 * 7372.0;
    assert!(
        (rpm / target - (1.0 - (-1.0f64).exp())).abs() < 1e-3,
        "after τ_up: {rpm}"
    );
    sim.step_n(460);
    assert!((sim.truth().actuators.rpm[0] - target).abs() < 0.05); // e^{-12.5} of 3686 RPM
    cmd.throttle[0] = 0.0;
    sim.set_command(&cmd);
    sim.step_n(60); // τ_down = 60 ms
    let rpm = sim.truth().actuators.rpm[0];
    assert!(
        (rpm / target - (-1.0f64).exp()).abs() < 2e-3,
        "after τ_down: {rpm}"
    );
}

#[test]
fn thrust_follows_the_table_and_the_quadratic_alternative_and_saturates() {
    let sim = Simulator::new(Airframe::default(), 0, 1000.0).expect("sim");
    let c = sim.thrust_curve();
    // Appendix A rows: 50 % → 3686 RPM → 1739.6 g; 100 % → 7372 RPM → 34.1 N (saturated).
    assert!((c.thrust_n(3686.0) - 1.7396 * G).abs() < 1e-9);
    assert!((c.thrust_n(3686.0 + 36.86) - (1.7396 + 0.5 * 0.0348) * G).abs() < 1e-9);
    assert_eq!(c.thrust_n(7372.0), 34.1);
    assert_eq!(c.thrust_n(9000.0), 34.1);
    assert_eq!(c.thrust_n(-5.0), 0.0);
    assert!((c.thrust_n(c.rpm_for_thrust(12.21)) - 12.21).abs() < 1e-9);
    let mut a = Airframe::default();
    a.rotors.thrust_model = ThrustModel::Quadratic;
    let sim = Simulator::new(a, 0, 1000.0).expect("sim");
    let c = sim.thrust_curve();
    assert!((c.thrust_n(3686.0) - 34.1 / 4.0).abs() < 1e-3);
    // The physical law needs 4410 RPM for hover, the linear table 2637 (control_literature §3.1).
    assert!((c.rpm_for_thrust(12.21) - 4410.0).abs() < 5.0);
}

#[test]
fn servo_lag_rate_limit_and_travel_limit() {
    let mut sim = Simulator::new(Airframe::default(), 0, 1000.0).expect("sim");
    let shaft = |sim: &Simulator| sim.truth().actuators.shaft_rad[2];
    let mut cmd = ActuatorCommand::default();
    // Small step (5°): linear first-order response, 63.2 % after τ = 30 ms.
    cmd.shaft_rad[2] = 5f64.to_radians();
    sim.set_command(&cmd);
    sim.step_n(30);
    let frac = shaft(&sim) / 5f64.to_radians();
    assert!(
        (frac - (1.0 - (-1.0f64).exp())).abs() < 2e-3,
        "lag fraction {frac}"
    );
    // Large step (to +360°): rate limited at 300 °/s, never beyond the travel.
    cmd.shaft_rad[2] = 400f64.to_radians(); // beyond travel: clamped to 360°
    sim.set_command(&cmd);
    assert_eq!(sim.command().shaft_rad[2], 360f64.to_radians());
    let mut max_rate = 0.0f64;
    let mut prev = shaft(&sim);
    for _ in 0..2000 {
        sim.step();
        let now = shaft(&sim);
        max_rate = max_rate.max((now - prev).abs() / 1e-3);
        prev = now;
        assert!(now <= 360f64.to_radians() + 1e-12);
    }
    assert!(
        (max_rate - 300f64.to_radians()).abs() < 1e-9,
        "max rate {} °/s",
        max_rate.to_degrees()
    );
    assert!(
        (shaft(&sim) - 360f64.to_radians()).abs() < 1e-6,
        "at travel end: {}",
        shaft(&sim).to_degrees()
    );
    // From +360° to −360° goes the long way round (continuous angle, cable wrap): after 1 s
    // it has moved 300°, and takes ≥ 2.4 s for the 720°.
    cmd.shaft_rad[2] = -360f64.to_radians();
    sim.set_command(&cmd);
    sim.step_n(1000);
    assert!(
        (shaft(&sim).to_degrees() - 60.0).abs() < 1e-6,
        "{}",
        shaft(&sim).to_degrees()
    );
    sim.step_n(1300);
    assert!(shaft(&sim).to_degrees() > -360.0 + 1e-3);
    sim.step_n(700);
    assert!((shaft(&sim).to_degrees() + 360.0).abs() < 1e-3);
}

#[test]
fn turning_a_shaft_moves_the_cog_as_predicted_and_pitches_the_hover() {
    let a = Airframe::default();
    let k = a.rotors.motor_mass_kg * a.rotors.motor_cog_height_m / a.body.mass_kg;
    let mut sim = Simulator::new(a.clone(), 0, 1000.0).expect("sim");
    assert!(sim.cog_offset_frd_m().norm() < 1e-15, "trimmed at δ = 0");
    // Rotor 5 (top, e1 = +x, e2 = −y) turned 90°: its motor moves from +x·h to −y·h.
    sim.set_actuator_state(&[0.0; 6], &[0.0, 0.0, 0.0, 0.0, FRAC_PI_2, 0.0]);
    assert!(
        (sim.cog_offset_frd_m() - v(-k, -k, 0.0)).norm() < 1e-12,
        "{}",
        sim.cog_offset_frd_m()
    );
    // Turned 180°: the motor is behind the shaft: CoG 2k ≈ 1.93 mm aft.
    sim.set_actuator_state(&[0.0; 6], &[0.0, 0.0, 0.0, 0.0, std::f64::consts::PI, 0.0]);
    let c = sim.cog_offset_frd_m();
    assert!((c - v(-2.0 * k, 0.0, 0.0)).norm() < 1e-12);
    assert!((c.x + 1.928e-3).abs() < 1e-5);

    // In level hover the aft CoG is a nose-up disturbance torque m g·|c_x| (the thesis's
    // "weight of motor 5"): Ω̇_y = m g 2k / J_yy.
    let throttle = sim
        .thrust_curve()
        .command_for_thrust(a.body.mass_kg * G / 4.0);
    let rpm = throttle * 7372.0;
    sim.set_state(&VehicleState::at_rest(v(0.0, 0.0, -5.0)));
    sim.set_actuator_state(
        &[rpm, rpm, rpm, rpm, 0.0, 0.0],
        &[0.0, 0.0, 0.0, 0.0, std::f64::consts::PI, 0.0],
    );
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[..4].fill(throttle);
    cmd.shaft_rad[4] = std::f64::consts::PI;
    sim.set_command(&cmd);
    sim.step_n(100);
    let expected = a.body.mass_kg * G * 2.0 * k / 0.30 * 0.1;
    let wy = sim.state().omega_frd.y;
    assert!(
        (wy - expected).abs() < 0.03 * expected,
        "pitch rate after 0.1 s {wy} vs {expected}"
    );
}

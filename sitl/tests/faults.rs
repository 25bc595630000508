//! Fault injection on the simulator (sitl::faults): every fault against a fault-free twin with
//! the same seed, so each test sees exactly what the fault changed and nothing else.

use mavlink_ext::airball::{HilSensorUpdatedFlags, MavMessage, MavResult};
use nalgebra::Vector3;
use sitl::airframe::Airframe;
use sitl::faults::{FaultChange, Faults};
use sitl::server::messages::{FIELDS_ACCEL, FIELDS_GYRO, HeldSensors, hil_sensor};
use sitl::sim::{ActuatorCommand, SensorFrame, Simulator, VehicleState};

const G: f64 = 9.80665;

/// A simulator hovering 3 m up on rotors 1-4 (δ = 0), already at hover speed.
fn hovering(seed: u64) -> (Simulator, ActuatorCommand) {
    let mut sim = Simulator::new(Airframe::default(), seed, 1000.0).expect("sim");
    let throttle = sim
        .thrust_curve()
        .command_for_thrust(sim.airframe().body.mass_kg * G / 4.0);
    let rpm = throttle * sim.thrust_curve().max_rpm();
    sim.set_state(&VehicleState::at_rest(Vector3::new(0.0, 0.0, -3.0)));
    sim.set_actuator_state(&[rpm, rpm, rpm, rpm, 0.0, 0.0], &[0.0; 6]);
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[..4].fill(throttle);
    sim.set_command(&cmd);
    (sim, cmd)
}

/// One 250 Hz exchange: four physics steps, then a sensor frame.
fn frame(sim: &mut Simulator) -> SensorFrame {
    sim.step_n(4);
    sim.sample_sensors()
}

#[test]
fn a_dropped_sensor_disappears_and_returns_without_changing_the_rest() {
    type Field = fn(&SensorFrame) -> bool;
    let cases: [(FaultChange, FaultChange, Field); 4] = [
        (FaultChange::Mag(true), FaultChange::Mag(false), |f| {
            f.mag_gauss_frd.is_some()
        }),
        (FaultChange::Baro(true), FaultChange::Baro(false), |f| {
            f.baro.is_some()
        }),
        (FaultChange::Gps(true), FaultChange::Gps(false), |f| {
            f.gps.is_some()
        }),
        (FaultChange::Mocap(true), FaultChange::Mocap(false), |f| {
            f.mocap.is_some()
        }),
    ];
    for (off, on, present) in cases {
        let (mut faulty, _) = hovering(5);
        let (mut clean, _) = hovering(5);
        let (mut seen_before, mut seen_during, mut seen_after) = (0, 0, 0);
        for k in 0..750 {
            if k == 250 {
                faulty.apply_fault(off);
            }
            if k == 500 {
                faulty.apply_fault(on);
            }
            let (a, b) = (frame(&mut faulty), frame(&mut clean));
            match k {
                0..250 => seen_before += usize::from(present(&a)),
                250..500 => seen_during += usize::from(present(&a)),
                _ => seen_after += usize::from(present(&a)),
            }
            // The sensor is only hidden: the plant, the IMU and the other sensors are the
            // twin's, and the hidden one is the twin's again once restored.
            assert_eq!(a.imu, b.imu, "{off:?} frame {k}");
            assert_eq!(a.actuators, b.actuators);
            if !(250..500).contains(&k) {
                assert_eq!(a, b, "{off:?} frame {k}");
            }
        }
        assert!(
            seen_before > 0 && seen_after > 0,
            "{off:?}: {seen_before} {seen_after}"
        );
        assert_eq!(seen_during, 0, "{off:?} still reported during the dropout");
        println!("{off:?}: {seen_before} samples before, 0 during, {seen_after} after");
    }
}

#[test]
fn a_dropped_imu_group_is_nan_and_leaves_hil_sensor_without_its_bits() {
    let (mut sim, _) = hovering(6);
    let mut held = HeldSensors::default();
    let bits = |m: &MavMessage| match m {
        MavMessage::HIL_SENSOR(h) => h.fields_updated.bits(),
        _ => panic!("not HIL_SENSOR"),
    };
    let f = frame(&mut sim);
    let all = bits(&hil_sensor(&f, &mut held));
    assert_eq!(
        all & (FIELDS_ACCEL | FIELDS_GYRO),
        FIELDS_ACCEL | FIELDS_GYRO
    );

    sim.apply_fault(FaultChange::Gyro(true));
    let f = frame(&mut sim);
    assert!(f.imu.gyro_frd.iter().all(|x| x.is_nan()));
    assert!(f.imu.accel_frd.iter().all(|x| x.is_finite()));
    let b = bits(&hil_sensor(&f, &mut held));
    assert_eq!(b & FIELDS_GYRO, 0);
    assert_eq!(b & FIELDS_ACCEL, FIELDS_ACCEL);

    sim.apply_fault(FaultChange::Accel(true));
    assert!(sim.faults().imu_off());
    let f = frame(&mut sim);
    assert!(f.imu.accel_frd.iter().all(|x| x.is_nan()));
    let b = HilSensorUpdatedFlags::from_bits_retain(bits(&hil_sensor(&f, &mut held)));
    assert_eq!(b.bits() & (FIELDS_ACCEL | FIELDS_GYRO), 0);

    let mut none = sim.faults();
    none.set_imu_off(false);
    sim.set_faults(none);
    let f = frame(&mut sim);
    assert!(
        f.imu
            .gyro_frd
            .iter()
            .chain(f.imu.accel_frd.iter())
            .all(|x| x.is_finite())
    );
}

#[test]
fn a_failed_rotor_spins_down_with_its_lag_and_spins_up_when_restored() {
    let (mut sim, _) = hovering(7);
    let rpm0 = sim.truth().actuators.rpm[0];
    sim.set_rotor_failed(0, true);
    assert!(sim.faults().rotor_off[0]);
    // Spin-down time constant 60 ms (airframe): after 60 ms ≈ e⁻¹ of the speed is left.
    for _ in 0..15 {
        frame(&mut sim);
    }
    let rpm = sim.truth().actuators.rpm;
    let left = rpm[0] / rpm0;
    assert!((left - (-1.0f64).exp()).abs() < 0.05, "{left}");
    // The command is still there (the autopilot does not know), the rotor ignores it; the
    // other rotors still follow theirs.
    assert!(sim.command().throttle[0] > 0.3);
    for r in &rpm[1..4] {
        assert!((r - rpm0).abs() < 1e-6 * rpm0, "{r} vs {rpm0}");
    }
    for _ in 0..60 {
        frame(&mut sim);
    }
    assert!(sim.truth().actuators.rpm[0] < 0.01 * rpm0);
    // The lost thrust shows in the truth: without rotor 1 (+x arm) the nose drops (negative
    // pitch rate; positive is nose up).
    assert!(sim.truth().omega_frd.y < -0.5, "{}", sim.truth().omega_frd);
    sim.set_rotor_failed(0, false);
    for _ in 0..75 {
        frame(&mut sim);
    }
    let back = sim.truth().actuators.rpm[0];
    assert!((back - rpm0).abs() < 0.01 * rpm0, "{back} vs {rpm0}");
}

#[test]
fn a_stuck_servo_holds_its_shaft_whatever_the_command() {
    let (mut sim, mut cmd) = hovering(8);
    // Move shaft 2 to 20°, stick it, then ask every shaft for −30°.
    cmd.shaft_rad[1] = 20f64.to_radians();
    sim.set_command(&cmd);
    for _ in 0..100 {
        frame(&mut sim);
    }
    let held = sim.truth().actuators.shaft_rad[1];
    assert!((held - 20f64.to_radians()).abs() < 1e-3, "{held}");
    sim.set_servo_stuck(1, true);
    cmd.shaft_rad = [(-30f64).to_radians(); 6];
    sim.set_command(&cmd);
    for _ in 0..100 {
        let f = frame(&mut sim);
        assert_eq!(f.actuators.shaft_rad[1], held, "the stuck shaft moved");
    }
    let shafts = sim.truth().actuators.shaft_rad;
    for (i, s) in shafts.iter().enumerate().filter(|(i, _)| *i != 1) {
        assert!(
            (s + 30f64.to_radians()).abs() < 1e-3,
            "shaft {} at {s}",
            i + 1
        );
    }
    // Released, it follows its command again.
    sim.set_servo_stuck(1, false);
    for _ in 0..100 {
        frame(&mut sim);
    }
    assert!((sim.truth().actuators.shaft_rad[1] + 30f64.to_radians()).abs() < 1e-3);
}

#[test]
fn inject_failure_answers_like_px4_and_reset_clears_every_fault() {
    let (mut sim, _) = hovering(9);
    let ok = MavResult::MAV_RESULT_ACCEPTED;
    assert_eq!(sim.inject_failure(101.0, 1.0, 2.0), ok); // motor 2 off
    assert_eq!(sim.inject_failure(102.0, 2.0, 5.0), ok); // servo 5 stuck
    assert_eq!(sim.inject_failure(6.0, 1.0, 0.0), ok); // mocap (VIO) off
    assert_eq!(sim.inject_failure(0.0, 1.0, 0.0), ok); // gyro off
    let f = sim.faults();
    assert!(f.rotor_off[1] && f.servo_stuck[4] && f.mocap_off && f.gyro_off && !f.accel_off);
    assert_eq!(
        sim.inject_failure(8.0, 1.0, 0.0),
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    assert_eq!(
        sim.inject_failure(101.0, 1.0, 9.0),
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(sim.faults(), f, "a refused request changes nothing");
    assert_eq!(sim.inject_failure(101.0, 0.0, 0.0), ok); // every motor back
    assert!(!sim.faults().rotor_off.iter().any(|&r| r));
    sim.reset();
    assert_eq!(sim.faults(), Faults::none());
}

#[test]
fn inject_failure_on_the_hil_link_is_applied_and_acknowledged() {
    use mavlink_ext::airball::{COMMAND_LONG_DATA, MavCmd};
    use sitl::server::codec::{FrameParser, FrameWriter};
    use sitl::server::ingress::HilIngress;
    use sitl::server::lockstep::{CommandWatchdog, LockstepState};

    let (mut sim, _) = hovering(10);
    let mut cmd = ActuatorCommand::default();
    let mut watchdog = CommandWatchdog::new(200_000);
    let mut hil_state = None;
    let mut out = FrameWriter::new(1, 200);
    let mut lockstep = LockstepState::new(4000);
    // As the autopilot would send it: PX4 forwards INJECT_FAILURE to its simulator.
    let mut w = FrameWriter::new(1, 1);
    for (p1, p2, p3) in [(102.0, 2.0, 3.0), (4.0, 1.0, 0.0), (5.0, 1.0, 0.0)] {
        w.push(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_INJECT_FAILURE,
            param1: p1,
            param2: p2,
            param3: p3,
            ..Default::default()
        }));
    }
    let mut p = FrameParser::new();
    p.push(&w.out);
    while let Some(frame) = p.next_frame() {
        let mut ingress = HilIngress {
            cmd: &mut cmd,
            watchdog: &mut watchdog,
            hil_state: &mut hil_state,
            out: &mut out,
        };
        assert_eq!(ingress.handle(frame, &mut sim, &mut lockstep), None);
    }
    assert!(sim.faults().servo_stuck[2] && sim.faults().gps_off);
    let mut acks = FrameParser::new();
    acks.push(&out.out);
    let results: Vec<_> = std::iter::from_fn(|| acks.next_frame())
        .filter_map(|f| match f.msg {
            MavMessage::COMMAND_ACK(a) => Some((a.result, a.target_system, a.target_component)),
            _ => None,
        })
        .collect();
    assert_eq!(
        results,
        vec![
            (MavResult::MAV_RESULT_ACCEPTED, 1, 1),
            (MavResult::MAV_RESULT_ACCEPTED, 1, 1),
            (MavResult::MAV_RESULT_UNSUPPORTED, 1, 1),
        ]
    );
}

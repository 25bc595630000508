//! Sensors: rates, noise levels, mocap latency, geodesy, and seeded determinism.

use std::collections::VecDeque;

use nalgebra::{UnitQuaternion, Vector3};
use sitl::airframe::Airframe;
use sitl::sim::{ActuatorCommand, SensorFrame, Simulator, TruthState, VehicleState};

const G: f64 = 9.80665;

/// A command profile exercising rotors and shafts: take off, tilt shafts, throttle changes.
fn profile(t_s: f64) -> ActuatorCommand {
    let mut cmd = ActuatorCommand::default();
    let base = if t_s < 1.0 { 0.42 } else { 0.36 };
    cmd.throttle[..4].fill(base);
    cmd.throttle[4] = 0.05 * (t_s * 3.0).sin().abs();
    cmd.shaft_rad[0] = 0.2 * (t_s * 2.0).sin();
    cmd.shaft_rad[4] = 1.5 * t_s.min(1.0);
    cmd
}

/// Fly `profile` for `seconds` at 250 Hz exchanges; every frame and truth.
fn fly(seed: u64, seconds: f64) -> Vec<(SensorFrame, TruthState)> {
    let mut sim = Simulator::new(Airframe::default(), seed, 1000.0).expect("sim");
    let mut out = Vec::new();
    let n = (seconds * 250.0) as usize;
    for _ in 0..n {
        sim.set_command(&profile(sim.time_us() as f64 * 1e-6));
        sim.step_n(4);
        out.push((sim.sample_sensors(), sim.truth()));
    }
    out
}

#[test]
fn same_seed_is_bit_identical_and_different_seeds_differ_only_in_noise() {
    let a = fly(42, 3.0);
    let b = fly(42, 3.0);
    assert_eq!(a.len(), 750);
    for (k, ((fa, ta), (fb, tb))) in a.iter().zip(&b).enumerate() {
        // PartialEq on f64 is exact: bit-identical (no NaNs anywhere).
        assert_eq!(fa, fb, "frame {k}");
        assert_eq!(ta, tb, "truth {k}");
    }
    // The open-loop profile really flew (lifts off, then tips over and tumbles: a chaotic
    // trajectory with ground contacts, the hardest case for reproducibility).
    assert!(a.iter().any(|(_, t)| !t.on_ground && t.p_ned.z < -0.6));
    let last = a.last().map(|(_, t)| *t).expect("frames");
    assert!(last.p_ned.xy().norm() > 1.0 && last.q_ned_frd.angle() > 0.5);
    let c = fly(43, 3.0);
    let differing = a
        .iter()
        .zip(&c)
        .filter(|((fa, _), (fc, _))| fa.imu != fc.imu)
        .count();
    assert_eq!(
        differing,
        a.len(),
        "every IMU sample differs with another seed"
    );
    // The plant itself is noise-free: the truth does not depend on the seed.
    assert!(a.iter().zip(&c).all(|((_, ta), (_, tc))| ta == tc));
}

#[test]
fn sensor_rates_and_mocap_latency() {
    let mut sim = Simulator::new(Airframe::default(), 9, 1000.0).expect("sim");
    let mut history: VecDeque<(u64, Vector3<f64>)> = VecDeque::new();
    let (mut mag, mut baro, mut gps, mut mocap) = (0, 0, 0, 0);
    let mut last_gps_us = None;
    for _ in 0..1000 {
        sim.set_command(&profile(sim.time_us() as f64 * 1e-6));
        for _ in 0..4 {
            sim.step();
            history.push_back((sim.time_us(), sim.truth().p_ned));
        }
        let f = sim.sample_sensors();
        mag += usize::from(f.mag_gauss_frd.is_some());
        baro += usize::from(f.baro.is_some());
        if f.gps.is_some() {
            gps += 1;
            // Due at 0, 100 ms, 200 ms, ...: the first fix comes with the first frame (4 ms).
            if let Some(prev) = last_gps_us {
                assert_eq!(
                    f.time_us - prev,
                    if prev == 4_000 { 96_000 } else { 100_000 }
                );
            }
            last_gps_us = Some(f.time_us);
        }
        if let Some(m) = f.mocap {
            mocap += 1;
            // Delivered no earlier than the 10 ms latency, no later than one exchange after.
            let age = f.time_us - m.measured_time_us;
            assert!((10_000..14_000).contains(&age), "mocap age {age} µs");
            // It is the pose of its measurement time (mm-level noise).
            let truth = history
                .iter()
                .find(|(t, _)| *t == m.measured_time_us)
                .map(|(_, p)| *p);
            let truth = truth.expect("measured at a physics step");
            assert!(
                (m.p_ned - truth).norm() < 6e-3,
                "mocap error {}",
                (m.p_ned - truth).norm()
            );
        }
    }
    // 4 s at 250 Hz exchanges: mag 100 Hz and mocap 100 Hz deliver on every 10 ms boundary
    // passed (at 4 ms granularity: 400 of 1000 frames), baro 50 Hz, GPS 10 Hz.
    assert!((399..=401).contains(&mag), "mag {mag}");
    assert!((199..=201).contains(&baro), "baro {baro}");
    assert!((40..=41).contains(&gps), "gps {gps}");
    assert!((395..=401).contains(&mocap), "mocap {mocap}");
}

#[test]
fn imu_noise_matches_the_density_and_grows_with_rotor_speed() {
    let a = Airframe::default();
    let imu = a.sensors.imu;
    // Hover in the air (equilibrium) so the truth is constant and only noise varies.
    let std_of = |spinning: bool| {
        let mut sim = Simulator::new(a.clone(), 21, 1000.0).expect("sim");
        let mut cmd = ActuatorCommand::default();
        if spinning {
            let thr = sim
                .thrust_curve()
                .command_for_thrust(a.body.mass_kg * G / 4.0);
            let rpm = thr * 7372.0;
            sim.set_state(&VehicleState::at_rest(Vector3::new(0.0, 0.0, -5.0)));
            sim.set_actuator_state(&[rpm, rpm, rpm, rpm, 0.0, 0.0], &[0.0; 6]);
            cmd.throttle[..4].fill(thr);
        }
        sim.set_command(&cmd);
        let n = 5000;
        let (mut s2g, mut s2a) = (Vector3::zeros(), Vector3::zeros());
        for _ in 0..n {
            sim.step_n(4);
            let truth_w = sim.state().omega_frd;
            let truth_sf = sim.specific_force_frd();
            let f = sim.sample_sensors();
            let (bg, ba) = sim.imu_biases();
            s2g += (f.imu.gyro_frd - truth_w - bg).map(|x| x * x);
            s2a += (f.imu.accel_frd - truth_sf - ba).map(|x| x * x);
        }
        (
            (s2g / f64::from(n)).map(f64::sqrt),
            (s2a / f64::from(n)).map(f64::sqrt),
        )
    };
    let fs_sqrt = 250f64.sqrt();
    let (g_rest, a_rest) = std_of(false);
    for k in 0..3 {
        let eg = imu.gyro_noise_density_rad_s_rthz * fs_sqrt;
        let ea = imu.accel_noise_density_m_s2_rthz * fs_sqrt;
        assert!(
            (g_rest[k] / eg - 1.0).abs() < 0.05,
            "gyro σ {} vs {eg}",
            g_rest[k]
        );
        assert!(
            (a_rest[k] / ea - 1.0).abs() < 0.05,
            "accel σ {} vs {ea}",
            a_rest[k]
        );
    }
    // Hover: rotors 1-4 at 35.8 % speed → vibration level 4 × 0.358² / 6 = 0.0855.
    let (g_fly, a_fly) = std_of(true);
    let level = 4.0 * (2637.0f64 / 7372.0).powi(2) / 6.0;
    for k in 0..3 {
        let eg = imu
            .gyro_noise_density_rad_s_rthz
            .hypot(imu.gyro_vibration_density_rad_s_rthz * level)
            * fs_sqrt;
        let ea = imu
            .accel_noise_density_m_s2_rthz
            .hypot(imu.accel_vibration_density_m_s2_rthz * level)
            * fs_sqrt;
        assert!(
            (g_fly[k] / eg - 1.0).abs() < 0.06,
            "flying gyro σ {} vs {eg}",
            g_fly[k]
        );
        assert!(
            (a_fly[k] / ea - 1.0).abs() < 0.06,
            "flying accel σ {} vs {ea}",
            a_fly[k]
        );
    }
}

#[test]
fn magnetometer_baro_and_gps_read_the_home_environment() {
    let mut sim = Simulator::new(Airframe::default(), 4, 1000.0).expect("sim");
    // Yawed 90° to the east in the air at 20 m above the ground.
    let q = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    sim.set_state(&VehicleState {
        q_ned_frd: q,
        ..VehicleState::at_rest(Vector3::new(100.0, -50.0, -20.0))
    });
    let mut a = sim.airframe().clone();
    a.environment.gravity_m_s2 = 0.0; // hold still without rotors
    let mut sim2 = Simulator::new(a, 4, 1000.0)
        .expect("sim")
        .with_initial_state(&sim.state());
    let (mut mag, mut alt, mut gps) = (Vector3::zeros(), 0.0, Vector3::zeros());
    let (mut nm, mut nb, mut ng) = (0.0, 0.0, 0.0);
    let mut pressure = 0.0;
    for _ in 0..2500 {
        sim2.step_n(4);
        let f = sim2.sample_sensors();
        if let Some(m) = f.mag_gauss_frd {
            mag += m;
            nm += 1.0;
        }
        if let Some(b) = f.baro {
            alt += b.pressure_alt_m;
            pressure += b.abs_pressure_hpa;
            nb += 1.0;
        }
        if let Some(g) = f.gps {
            gps += Vector3::new(g.lat_deg, g.lon_deg, g.alt_m);
            ng += 1.0;
        }
    }
    // Field N 0.24, E −0.04, D 0.40 seen with the nose east: body x = east, body y = south.
    let mag = mag / nm;
    assert!(
        (mag - Vector3::new(-0.04, -0.24, 0.40)).norm() < 1e-3,
        "mag {mag}"
    );
    // 20 m above a 10 m AMSL home → 30 m pressure altitude; ISA 1009.6 hPa there.
    assert!((alt / nb - 30.0).abs() < 0.05, "baro alt {}", alt / nb);
    assert!(
        (pressure / nb - 1009.65).abs() < 0.05,
        "pressure {}",
        pressure / nb
    );
    let gps = gps / ng;
    assert!(
        ((gps.x - 28.0653) * 110_850.0 - 100.0).abs() < 0.5,
        "lat {}",
        gps.x
    );
    assert!(
        ((gps.y + 80.6236) * 98_250.0 + 50.0).abs() < 0.5,
        "lon {}",
        gps.y
    );
    assert!((gps.z - 30.0).abs() < 0.5, "gps alt {}", gps.z);
    let t = sim2.truth();
    assert!((t.lat_lon_alt.2 - 30.0).abs() < 1e-9);
}

#[test]
fn reset_returns_to_the_initial_state_and_noise_sequence() {
    let mut sim = Simulator::new(Airframe::default(), 77, 1000.0).expect("sim");
    let first = {
        sim.step_n(4);
        sim.sample_sensors()
    };
    sim.set_command(&profile(0.0));
    sim.step_n(2000);
    assert!(!sim.truth().on_ground);
    sim.reset();
    assert_eq!(sim.time_us(), 0);
    assert!(sim.truth().on_ground && sim.truth().p_ned.z == sim.rest_z_m());
    sim.step_n(4);
    assert_eq!(sim.sample_sensors(), first);
}

#[test]
fn bad_rates_are_errors_not_panics() {
    assert!(Simulator::new(Airframe::default(), 0, f64::NAN).is_err());
    assert!(Simulator::new(Airframe::default(), 0, 0.0).is_err());
    assert!(Simulator::new(Airframe::default(), 0, 1e7).is_err());
    // The stiff ground contact needs ≥ ~620 Hz; 250 Hz is refused with a clear message.
    let e = Simulator::new(Airframe::default(), 0, 250.0).expect_err("too coarse for contact");
    assert!(e.to_string().contains("ground contact"), "{e}");
    // Without ground any supported rate works.
    let mut a = Airframe::default();
    a.ground.enabled = false;
    assert!(Simulator::new(a, 0, 250.0).is_ok());
    // An airframe edited into nonsense in code is refused too.
    let mut a = Airframe::default();
    a.body.mass_kg = -1.0;
    assert!(Simulator::new(a, 0, 1000.0).is_err());
    // Non-finite commands are sanitised.
    let mut sim = Simulator::new(Airframe::default(), 0, 1000.0).expect("sim");
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[0] = f64::NAN;
    cmd.shaft_rad[1] = f64::INFINITY;
    sim.set_command(&cmd);
    sim.step_n(10);
    assert!(sim.truth().p_ned.iter().all(|x| x.is_finite()));
    assert_eq!(sim.command().throttle[0], 0.0);
}

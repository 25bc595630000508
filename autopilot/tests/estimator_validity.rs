//! Estimator validity flags on dropouts, bad input, time jumps, and the cost of one update.

mod estimator_common;

use std::time::Instant;

use autopilot::estimator::{Estimator, EstimatorConfig};
use autopilot::types::SensorInputs;
use estimator_common::*;

const MOCAP_NO_GPS: Feed = Feed {
    mocap: true,
    gps: false,
    mag_baro: true,
};

/// Run until `time_s` of sim time.
fn run_to(rig: &mut Rig, time_s: f64, feed: Feed) {
    while (rig.sim.time_us() as f64) * 1e-6 < time_s {
        rig.tick(feed);
    }
}

#[test]
fn position_goes_invalid_half_a_second_after_mocap_stops() {
    let mut rig = Rig::new(21, EstimatorConfig::default());
    run_to(&mut rig, 3.0, MOCAP_NO_GPS);
    assert!(rig.last.position_valid && rig.last.attitude_valid);
    // The last pose delivered before the dropout was measured ≈ 10 ms before its arrival.
    let mut last_mocap_meas_us = 0;
    let mut invalid_at = None;
    while rig.sim.time_us() < 5_000_000 {
        let (e, _) = rig.tick(Feed::IMU_ONLY);
        if last_mocap_meas_us == 0 {
            last_mocap_meas_us = 2_990_000; // dropped from t = 3.0 s on; measured ≤ 2.99 s
        }
        if !e.position_valid && invalid_at.is_none() {
            invalid_at = Some(e.time_us);
        }
        // Attitude survives: accelerometer tilt, and heading on the gyro with a bounded σ.
        assert!(e.attitude_valid, "attitude at {} µs", e.time_us);
    }
    let invalid_at = invalid_at.expect("position went invalid");
    let age = (invalid_at - last_mocap_meas_us) as f64 * 1e-6;
    println!(
        "position invalid {:.3} s after the last mocap measurement",
        age
    );
    assert!((0.49..=0.53).contains(&age), "{age}");
}

#[test]
fn fallback_sensors_keep_attitude_valid_and_mocap_returns() {
    let mut rig = Rig::new(22, EstimatorConfig::default());
    run_to(&mut rig, 2.0, MOCAP_NO_GPS);
    // Mocap lost, accelerometer + magnetometer + baro remain: attitude stays valid, position not.
    let no_mocap = Feed {
        mocap: false,
        gps: false,
        mag_baro: true,
    };
    run_to(&mut rig, 4.0, no_mocap);
    assert!(rig.last.attitude_valid && !rig.last.position_valid);
    let c0 = rig.est.counters();
    assert!(
        c0.mag_fused > 0 && c0.tilt_fused > 0 && c0.baro_fused > 0,
        "{c0:?}"
    );
    // Mocap back: valid again at once, and accurate again quickly.
    let (e, _) = loop {
        let r = rig.tick(MOCAP_NO_GPS);
        if r.0.position_valid {
            break r;
        }
        assert!(rig.sim.time_us() < 4_100_000, "position did not come back");
    };
    assert!(e.attitude_valid);
    let err = rig.run(1.0, 0.2, MOCAP_NO_GPS, |_, _| {});
    err.print("after mocap returns");
    assert!(err.pos_mm.max < 3.0 && err.att_deg.max < 0.1, "{err:?}");
}

#[test]
fn gps_takes_over_from_mocap_without_a_gap() {
    let mut rig = Rig::new(23, EstimatorConfig::default());
    run_to(&mut rig, 3.0, Feed::ALL);
    let mut worst_mm: f64 = 0.0;
    while rig.sim.time_us() < 8_000_000 {
        let (e, t) = rig.tick(Feed::NO_MOCAP);
        assert!(
            e.position_valid && e.attitude_valid,
            "gap at {} µs",
            e.time_us
        );
        worst_mm = worst_mm.max((e.p_ned - t.p_ned).norm() * 1e3);
    }
    println!("mocap → GPS hand-over: worst position error {worst_mm:.1} mm over 5 s");
    assert!(worst_mm < 600.0);
    assert!(rig.est.counters().gps_fused > 40);
}

#[test]
fn imu_only_is_never_valid() {
    let mut rig = Rig::new(24, EstimatorConfig::default());
    for _ in 0..500 {
        let (e, _) = rig.tick(Feed::IMU_ONLY);
        assert!(!e.position_valid, "no position source");
        assert!(!e.attitude_valid, "no heading source");
    }
}

#[test]
fn non_finite_inputs_are_ignored_and_counted() {
    let mut rig = Rig::new(25, EstimatorConfig::default());
    let mut errors = Errors::default();
    for k in 0..2500u32 {
        rig.sim.step_n(STEPS_PER_TICK);
        let frame = rig.sim.sample_sensors();
        let mut inputs: SensorInputs = to_inputs(&frame, &rig.home);
        if k % 97 == 50 {
            inputs.imu.gyro_frd.y = f64::NAN;
        }
        if let Some(m) = inputs.mocap.as_mut().filter(|_| k % 13 == 5) {
            m.p_ned.x = f64::INFINITY;
        }
        if let Some(m) = inputs.mag.as_mut().filter(|_| k % 7 == 0) {
            m.field_frd.z = f64::NAN;
        }
        let e = rig.est.update(&inputs);
        assert!(e.p_ned.iter().chain(e.v_ned.iter()).all(|x| x.is_finite()));
        assert!(e.q_ned_frd.coords.iter().all(|x| x.is_finite()));
        if k > 250 && e.time_us == frame.time_us {
            errors.add(&e, &rig.sim.truth());
        }
    }
    let c = rig.est.counters();
    println!("with NaN/Inf sprinkled in: {c:?}");
    errors.print("rest, mocap, with bad samples");
    assert!(c.bad_imu >= 25 && c.bad_samples >= 20, "{c:?}");
    assert!(
        errors.pos_mm.max < 3.0 && errors.att_deg.max < 0.1,
        "{errors:?}"
    );
}

#[test]
fn time_going_backwards_restarts() {
    let mut rig = Rig::new(26, EstimatorConfig::default());
    run_to(&mut rig, 2.0, Feed::ALL);
    assert!(rig.last.position_valid);
    let mut inputs = to_inputs(&rig.sim.sample_sensors(), &rig.home);
    inputs.imu.time_us = 1_000_000;
    inputs.mocap = None;
    let e = rig.est.update(&inputs);
    assert!(!e.position_valid && !e.attitude_valid);
    let c = rig.est.counters();
    assert_eq!((c.time_regressions, c.resets), (1, 1));
}

#[test]
fn one_update_is_cheap() {
    // Time the estimator alone over a flight with every sensor (mocap at 100 Hz, GPS 10 Hz).
    let mut rig = Rig::new(27, EstimatorConfig::default());
    rig.start_in_air(&airborne_state());
    let hover = hover_throttle(&rig.sim);
    let mut cmd = tumble_command(hover);
    let mut frames = Vec::with_capacity(1500);
    while rig.sim.time_us() < 6_000_000 {
        cmd(rig.sim.time_us() as f64 * 1e-6, &mut rig.sim);
        rig.sim.step_n(STEPS_PER_TICK);
        frames.push(to_inputs(&rig.sim.sample_sensors(), &rig.home));
    }
    let mut est = Estimator::new(EstimatorConfig::default());
    let mut worst = 0.0f64;
    let t0 = Instant::now();
    for f in &frames {
        let t = Instant::now();
        std::hint::black_box(est.update(std::hint::black_box(f)));
        worst = worst.max(t.elapsed().as_secs_f64());
    }
    let mean_us = t0.elapsed().as_secs_f64() / frames.len() as f64 * 1e6;
    let profile = if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    };
    println!(
        "Estimator::update ({profile} build): mean {mean_us:.2} µs, worst {:.1} µs over {} ticks",
        worst * 1e6,
        frames.len()
    );
    // The control tick budget is 5 µs in release; debug builds (opt-level 1 here) get slack.
    let limit = if cfg!(debug_assertions) { 40.0 } else { 2.0 };
    assert!(mean_us < limit, "{mean_us} µs");
}

/// Tick until the position first reads valid; returns that estimate's time [s] and its error [m].
fn first_valid_position(rig: &mut Rig, feed_at: impl Fn(f64) -> Feed, limit_s: f64) -> (f64, f64) {
    loop {
        let t = rig.sim.time_us() as f64 * 1e-6;
        assert!(t < limit_s, "position never became valid");
        let (e, truth) = rig.tick(feed_at(t));
        if e.position_valid {
            return (e.time_us as f64 * 1e-6, (e.p_ned - truth.p_ned).norm());
        }
    }
}

#[test]
fn gps_alone_places_the_estimate_only_after_its_check_time() {
    let mut rig = Rig::new(24, EstimatorConfig::default());
    let (t, err) = first_valid_position(&mut rig, |_| Feed::NO_MOCAP, 3.0);
    println!("GPS only: position valid at {t:.3} s, {err:.3} m off");
    // EKF_GPS_CHK_T 1 s from the first fix (sim time 0), then the next 10 Hz fix.
    assert!((1.0..=1.15).contains(&t), "{t}");
    assert!(rig.est.counters().gps_held >= 9, "{:?}", rig.est.counters());
}

#[test]
fn a_late_mocap_stream_not_gps_gives_the_first_valid_position_on_the_ground() {
    // The flake this guards against: GPS (0.3 m, and its height ~0.5 m off the resting sphere)
    // placed the estimate before mocap started, and a ground station took that as the resting
    // pose. Mocap starts 0.3 s after GPS here.
    let mut rig = Rig::new(25, EstimatorConfig::default());
    let (t, err) = first_valid_position(
        &mut rig,
        |t| if t < 0.3 { Feed::NO_MOCAP } else { Feed::ALL },
        3.0,
    );
    println!(
        "mocap from 0.3 s: position valid at {t:.3} s, {:.2} mm off",
        err * 1e3
    );
    assert!(t < 0.4 && err < 0.005, "t {t}, error {err} m");
    assert_eq!(rig.est.counters().gps_fused, 0);
}

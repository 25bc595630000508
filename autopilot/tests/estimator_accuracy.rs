//! Estimator accuracy against the simulator's ground truth, with the simulator's noise figures.
//!
//! Run with `--nocapture` to see the measured RMS / max errors.

mod estimator_common;

use autopilot::estimator::EstimatorConfig;
use estimator_common::*;

#[test]
fn at_rest_on_the_ground_with_mocap() {
    let mut rig = Rig::new(11, EstimatorConfig::default());
    let e = rig.run(10.0, 1.0, Feed::ALL, |_, _| {});
    e.print("rest, mocap");
    assert!(rig.last.attitude_valid && rig.last.position_valid);
    // Bounds: below the mocap's own noise (1 mm, 0.05°) — the filter averages it.
    assert!(
        e.att_deg.rms() < 0.025 && e.att_deg.max < 0.05,
        "{:?}",
        e.att_deg
    );
    assert!(e.rate_deg_s.rms() < 0.3, "{:?}", e.rate_deg_s);
    assert!(e.pos_mm.rms() < 1.0 && e.pos_mm.max < 2.5, "{:?}", e.pos_mm);
    assert!(e.vel_mm_s.rms() < 6.0, "{:?}", e.vel_mm_s);
}

#[test]
fn at_rest_gps_only() {
    let mut rig = Rig::new(12, EstimatorConfig::default());
    let e = rig.run(20.0, 5.0, Feed::NO_MOCAP, |_, _| {});
    e.print("rest, GPS + baro + mag + accel (no mocap)");
    assert!(rig.last.attitude_valid && rig.last.position_valid);
    // Tilt and a horizontal accelerometer bias are indistinguishable at rest (0.05 m/s² ≈ 0.3°);
    // heading from the magnetometer; position at the GPS noise (0.3 m / 0.5 m vertical).
    // (Seeds 100–107 measured: attitude RMS 0.38–1.08°, position RMS 66–96 mm.)
    assert!(
        e.att_deg.rms() < 1.5 && e.att_deg.max < 2.0,
        "{:?}",
        e.att_deg
    );
    assert!(e.pos_mm.rms() < 200.0, "{:?}", e.pos_mm);
    assert!(e.vel_mm_s.rms() < 80.0, "{:?}", e.vel_mm_s);
}

#[test]
fn tumbling_flight_with_mocap() {
    let mut rig = Rig::new(13, EstimatorConfig::default());
    rig.start_in_air(&airborne_state());
    let hover = hover_throttle(&rig.sim);
    let e = rig.run(6.0, 1.0, Feed::ALL, tumble_command(hover));
    e.print("tumbling flight, mocap (10 ms latency, compensated)");
    // (Seeds 100–107 measured: attitude RMS 0.013–0.019°, position RMS 0.58–0.67 mm.)
    let t = rig.sim.truth();
    assert!(!t.on_ground, "still flying at the end");
    assert!(rig.last.attitude_valid && rig.last.position_valid);
    assert!(
        e.att_deg.rms() < 0.04 && e.att_deg.max < 0.08,
        "{:?}",
        e.att_deg
    );
    // Rate error is the gyro's vibration noise on a 4 ms sample (≈ 0.9°/s at this rotor speed).
    assert!(e.rate_deg_s.rms() < 1.5, "{:?}", e.rate_deg_s);
    assert!(e.pos_mm.rms() < 1.5 && e.pos_mm.max < 3.0, "{:?}", e.pos_mm);
    assert!(e.vel_mm_s.rms() < 12.0, "{:?}", e.vel_mm_s);
}

#[test]
fn latency_compensation_matters_in_flight() {
    let hover;
    let compensated = {
        let mut rig = Rig::new(14, EstimatorConfig::default());
        rig.start_in_air(&airborne_state());
        hover = hover_throttle(&rig.sim);
        rig.run(6.0, 1.0, Feed::ALL, tumble_command(hover))
    };
    // Same flight, but the mocap pose is taken as measured when it arrives.
    let naive_cfg = EstimatorConfig {
        mocap_stamped: false,
        mocap_delay_s: 0.0,
        ..Default::default()
    };
    let naive = {
        let mut rig = Rig::new(14, naive_cfg);
        rig.start_in_air(&airborne_state());
        rig.run(6.0, 1.0, Feed::ALL, tumble_command(hover))
    };
    compensated.print("flight, latency compensated");
    naive.print("flight, latency ignored");
    // 10 ms at ≈ 1 rad/s and ≈ 2–5 m/s: uncompensated, the lag shows up in full.
    assert!(naive.att_deg.rms() > 10.0 * compensated.att_deg.rms());
    assert!(naive.pos_mm.rms() > 10.0 * compensated.pos_mm.rms());
}

#[test]
fn tumbling_flight_gps_only() {
    // An in-air start: the estimator has no ground phase in which GPS could pass its
    // EKF_GPS_CHK_T hold, and accelerometer tilt is wrong under thrust, so GPS is taken at once.
    let cfg = EstimatorConfig {
        gps_check_s: 0.0,
        ..Default::default()
    };
    let mut rig = Rig::new(15, cfg);
    rig.start_in_air(&airborne_state());
    let hover = hover_throttle(&rig.sim);
    let e = rig.run(6.0, 2.0, Feed::NO_MOCAP, tumble_command(hover));
    e.print("tumbling flight, GPS + baro + mag + accel (no mocap)");
    // The fallback: tilt from GPS velocity changes (delta-velocity matching) and heading from
    // the magnetometer, while the thrust direction swings through large angles.
    // (Seeds 100–107 measured: attitude RMS 1.6–3.2°, max ≤ 4.9°, position RMS 59–349 mm.)
    assert!(
        e.att_deg.rms() < 4.0 && e.att_deg.max < 6.0,
        "{:?}",
        e.att_deg
    );
    assert!(e.pos_mm.rms() < 500.0, "{:?}", e.pos_mm);
    assert!(e.vel_mm_s.rms() < 250.0, "{:?}", e.vel_mm_s);
}

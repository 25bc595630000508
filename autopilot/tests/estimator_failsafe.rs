//! The estimator's recovery and failsafe in closed loop: the real simulator, the real vehicle
//! loop and (for the failsafe) the real MAVLink core and runtime, whose STATUSTEXT and
//! HEARTBEAT are decoded as a ground station sees them.
//!
//! GPS is withheld (a mocap-only lab: with GPS the estimator falls back to it, as after a
//! mocap dropout). Every number is printed; run with `--nocapture`.

mod common;
mod link_support;

use autopilot::commander::{Event, FlightMode};
use autopilot::estimator::MOCAP_FAILED_TEXT;
use autopilot::link::{CoreConfig, GcsCore, GeoPoint, LinkKind};
use autopilot::params::{ParamPersistence, ParamStore};
use autopilot::plant::geo::Home;
use autopilot::runtime::Runtime;
use autopilot::types::{PoseReference, SensorInputs};
use common::{Rig, SUBSTEPS, to_inputs};
use link_support::decoded;
use mavlink_ext::airball::{MavMessage, MavModeFlag, MavSeverity};
use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use sitl::sim::ActuatorCommand;

/// Hover height [m].
const HOVER_M: f64 = 2.0;

/// Armed in offboard, hovering level `HOVER_M` up; returns the hover point (NED).
fn hovering(seed: u64) -> (Rig, Vector3<f64>) {
    let mut rig = Rig::new(seed);
    rig.arm_offboard();
    let ground = rig.vehicle.status().estimate.p_ned;
    let hover = ground - Vector3::z() * HOVER_M;
    rig.climb_to(hover, 3.0);
    // Only the events of the test itself count.
    rig.vehicle.take_events().for_each(drop);
    (rig, hover)
}

/// One vehicle-loop tick with the hover point streamed and the inputs edited by `edit`
/// (GPS always withheld). Returns the commander events of the tick.
fn tick_with(
    rig: &mut Rig,
    hover: Vector3<f64>,
    edit: &mut dyn FnMut(&mut SensorInputs),
) -> Vec<Event> {
    let now = rig.now_us();
    rig.vehicle
        .set_pose_target(now, PoseReference::hold(hover, UnitQuaternion::identity()));
    rig.sim.step_n(SUBSTEPS);
    let frame = rig.sim.sample_sensors();
    let mut inputs = to_inputs(&Home::default(), &frame);
    inputs.gps = None;
    edit(&mut inputs);
    let out = rig.vehicle.step(frame.time_us, &inputs);
    rig.sim
        .set_command(&ActuatorCommand::from_controls(&out.to_controls()));
    rig.vehicle.take_events().collect()
}

fn tilt_deg(q: &UnitQuaternion<f64>) -> f64 {
    (q * Vector3::z()).angle(&Vector3::z()).to_degrees()
}

/// Issue 12's fly-away: the velocity estimate wrong by ~10 m/s (here from a 0.3 s mocap gap
/// during which the accelerometer reads 33 m/s² too much downward) and mocap back. The
/// estimate says the vehicle drops at 10 m/s; the controller climbs against it. On main the
/// position-only re-alignment never recovered the velocity and the vehicle climbed away in
/// OFFBOARD; now the refused axes are re-initialised from the mocap track and the vehicle
/// returns to its hover point without a failsafe.
#[test]
fn a_velocity_estimate_wrong_by_ten_m_s_recovers_and_the_vehicle_returns() {
    let (mut rig, hover) = hovering(31);
    let t0 = rig.now_us();
    let glitch_end = t0 + 300_000;
    let mut worst_v_err: f64 = 0.0;
    let mut climb_m: f64 = 0.0;
    let mut tilt_max: f64 = 0.0;
    let mut events = Vec::new();
    let mut fused_again_at = None;
    while rig.now_us() < t0 + 6_000_000 {
        let now = rig.now_us();
        let mut edit = |i: &mut SensorInputs| {
            if now < glitch_end {
                i.mocap = None;
                i.imu.accel_frd.z += 33.0;
            }
        };
        events.extend(tick_with(&mut rig, hover, &mut edit));
        let truth = rig.truth();
        let est = rig.vehicle.status().estimate;
        worst_v_err = worst_v_err.max((est.v_ned - truth.v_ned).norm());
        climb_m = climb_m.max(hover.z - truth.p_ned.z);
        tilt_max = tilt_max.max(tilt_deg(&truth.q_ned_frd));
        if fused_again_at.is_none() && now > glitch_end && (est.v_ned - truth.v_ned).norm() < 0.1 {
            fused_again_at = Some(now);
        }
    }
    let truth = rig.truth();
    let c = rig.vehicle.estimator_counters();
    let recovered_s = fused_again_at.map(|t| (t - glitch_end) as f64 * 1e-6);
    let end_err = (truth.p_ned - hover).norm();
    println!(
        "velocity error up to {worst_v_err:.1} m/s; estimate within 0.1 m/s {recovered_s:?} s \
         after mocap returned; climbed {climb_m:.2} m above the hover point, tilt max \
         {tilt_max:.1}°, {end_err:.3} m off at the end; resets {} refused {} failures {}; \
         mode {:?}",
        c.mocap_resets,
        c.mocap_rejected,
        c.mocap_failures,
        rig.vehicle.mode()
    );
    assert!(worst_v_err > 8.0, "the glitch did not corrupt the velocity");
    let recovered_s = recovered_s.expect("the velocity estimate never recovered");
    assert!(recovered_s < 0.3, "{recovered_s} s");
    assert!(c.mocap_resets >= 1 && c.mocap_failures == 0, "{c:?}");
    assert_eq!(rig.vehicle.mode(), FlightMode::Offboard);
    assert!(rig.vehicle.armed());
    assert!(end_err < 0.05, "{end_err} m from the hover point");
    assert!(climb_m < 5.0, "climbed {climb_m} m");
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, Event::Failsafe(_) | Event::Critical(_))),
        "{events:?}"
    );
}

/// A mocap frame shifted by 0.3 m north (an origin re-calibrated in flight): the refused axis
/// is re-initialised after EKF_MOCAP_RST_T, the vehicle follows the new frame, no failsafe.
#[test]
fn a_shifted_mocap_frame_resets_one_axis_and_flies_on() {
    let (mut rig, hover) = hovering(32);
    let t0 = rig.now_us();
    let mut events = Vec::new();
    let mut invalid_ticks = 0;
    while rig.now_us() < t0 + 3_000_000 {
        let mut edit = |i: &mut SensorInputs| {
            if let Some(m) = &mut i.mocap {
                m.p_ned.x += 0.3;
            }
        };
        events.extend(tick_with(&mut rig, hover, &mut edit));
        invalid_ticks += usize::from(!rig.vehicle.status().estimate.position_valid);
    }
    let c = rig.vehicle.estimator_counters();
    let truth = rig.truth();
    // The vehicle now holds the hover point of the shifted frame: 0.3 m south in truth.
    let err = (truth.p_ned + Vector3::new(0.3, 0.0, 0.0) - hover).norm();
    println!(
        "frame shift: resets {} refused {} failures {}; {err:.4} m from the shifted hover \
         point; invalid ticks {invalid_ticks}",
        c.mocap_resets, c.mocap_rejected, c.mocap_failures
    );
    assert_eq!((c.mocap_resets, c.mocap_failures), (1, 0));
    assert_eq!(invalid_ticks, 0);
    assert!(err < 0.02, "{err}");
    assert_eq!(rig.vehicle.mode(), FlightMode::Offboard);
    assert!(events.is_empty(), "{events:?}");
}

/// Garbage mocap (every pose displaced at random by up to ±0.5 m) in hover, through the
/// runtime and the MAVLink core: a CRITICAL STATUSTEXT, HEARTBEAT in AUTO.LAND (flown as
/// PX4's Descend without a position), the landing detected and the vehicle disarmed, level
/// and near where it was.
#[test]
fn contradictory_mocap_is_reported_and_the_vehicle_lands() {
    let (rig, hover) = hovering(33);
    let Rig {
        mut sim, vehicle, ..
    } = rig;
    let home = Home::default();
    let mut rt = Runtime::new(
        vehicle,
        GeoPoint {
            lat_deg: home.lat_deg,
            lon_deg: home.lon_deg,
            alt_m: home.alt_m,
        },
    );
    let mut core = GcsCore::new(
        CoreConfig::default(),
        &[LinkKind::Gcs],
        ParamStore::new(),
        ParamPersistence::disabled(),
    );
    let mut rng = SmallRng::seed_from_u64(5);
    let t0 = sim.time_us();
    let mut critical_at = None;
    let mut land_at = None;
    let mut disarm_at = None;
    let mut tilt_max: f64 = 0.0;
    let mut drift_max: f64 = 0.0;
    let mut texts = Vec::new();
    while sim.time_us() < t0 + 12_000_000 && disarm_at.is_none() {
        let now = sim.time_us();
        rt.vehicle
            .set_pose_target(now, PoseReference::hold(hover, UnitQuaternion::identity()));
        sim.step_n(SUBSTEPS);
        let frame = sim.sample_sensors();
        let mut inputs = to_inputs(&home, &frame);
        inputs.gps = None;
        if let Some(m) = &mut inputs.mocap {
            m.p_ned += Vector3::from_fn(|_, _| rng.gen_range(-0.5..0.5));
        }
        let out = rt.step(frame.time_us, &inputs);
        sim.set_command(&ActuatorCommand::from_controls(&out.to_controls()));
        core.step(frame.time_us, &[], &mut rt);
        let t = (frame.time_us - t0) as f64 * 1e-6;
        for (_, m) in decoded(&core.outbox().drain().collect::<Vec<_>>()) {
            match m {
                MavMessage::STATUSTEXT(s) => {
                    let text = s.text.to_str().unwrap_or("").to_owned();
                    if s.severity == MavSeverity::MAV_SEVERITY_CRITICAL && text == MOCAP_FAILED_TEXT
                    {
                        critical_at.get_or_insert(t);
                    }
                    texts.push((t, text));
                }
                MavMessage::HEARTBEAT(h) => {
                    if h.custom_mode == FlightMode::Land.px4_custom_mode() {
                        land_at.get_or_insert(t);
                    }
                    if land_at.is_some()
                        && !h
                            .base_mode
                            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
                    {
                        disarm_at.get_or_insert(t);
                    }
                }
                _ => {}
            }
        }
        let truth = sim.truth();
        tilt_max = tilt_max.max(tilt_deg(&truth.q_ned_frd));
        drift_max = drift_max.max((truth.p_ned.xy() - hover.xy()).norm());
    }
    let c = rt.vehicle.estimator_counters();
    println!(
        "garbage mocap: CRITICAL text at {critical_at:?} s, LAND at {land_at:?} s, disarmed at \
         {disarm_at:?} s; tilt max {tilt_max:.1}°, horizontal drift max {drift_max:.2} m; \
         {c:?}\n{texts:?}"
    );
    let critical_at = critical_at.expect("no CRITICAL STATUSTEXT");
    // EKF_MOCAP_FAIL_T (0.4 s) after the first refused pose, which is 10 ms old on arrival.
    assert!((0.38..0.5).contains(&critical_at), "{critical_at}");
    let land_at = land_at.expect("no LAND");
    assert!(
        land_at >= critical_at && land_at < critical_at + 0.1,
        "{land_at}"
    );
    assert!(disarm_at.is_some(), "did not land and disarm: {texts:?}");
    assert!(sim.truth().p_ned.z > -0.6, "not on the ground");
    assert!(tilt_max < 10.0 && drift_max < 1.0);
    assert!(rt.vehicle.estimator_status().mocap_failed);
    assert_eq!(c.mocap_failures, 1);
    assert_eq!(c.mocap_resets, 0, "re-initialised from garbage");
}

/// With GPS, garbage mocap: reported, the commander lands (the position was invalid the
/// moment mocap failed), and GPS, not the garbage, carries the landing.
#[test]
fn contradictory_mocap_with_gps_lands_on_gps() {
    let (mut rig, hover) = hovering(34);
    let mut rng = SmallRng::seed_from_u64(6);
    let t0 = rig.now_us();
    let mut events = Vec::new();
    let mut drift_max: f64 = 0.0;
    let mut tilt_max: f64 = 0.0;
    let mut est_err_max: f64 = 0.0;
    let mut valid_again_at = None;
    let mut failed_at = None;
    while rig.now_us() < t0 + 12_000_000 && rig.vehicle.armed() {
        let now = rig.now_us();
        rig.vehicle
            .set_pose_target(now, PoseReference::hold(hover, UnitQuaternion::identity()));
        rig.sim.step_n(SUBSTEPS);
        let frame = rig.sim.sample_sensors();
        let mut inputs = to_inputs(&Home::default(), &frame);
        if let Some(m) = &mut inputs.mocap {
            m.p_ned += Vector3::from_fn(|_, _| rng.gen_range(-0.5..0.5));
        }
        let out = rig.vehicle.step(frame.time_us, &inputs);
        rig.sim
            .set_command(&ActuatorCommand::from_controls(&out.to_controls()));
        events.extend(rig.vehicle.take_events());
        let t = (frame.time_us - t0) as f64 * 1e-6;
        let est = rig.vehicle.status().estimate;
        if rig.vehicle.estimator_status().mocap_failed {
            failed_at.get_or_insert(t);
        }
        if failed_at.is_some() && est.position_valid {
            valid_again_at.get_or_insert(t);
        }
        let truth = rig.truth();
        if est.position_valid {
            est_err_max = est_err_max.max((est.p_ned - truth.p_ned).norm());
        }
        tilt_max = tilt_max.max(tilt_deg(&truth.q_ned_frd));
        drift_max = drift_max.max((truth.p_ned.xy() - hover.xy()).norm());
    }
    let c = rig.vehicle.estimator_counters();
    println!(
        "garbage mocap + GPS: failed at {failed_at:?} s, position valid again (GPS) at \
         {valid_again_at:?} s, estimate error max while valid {est_err_max:.2} m, drift max \
         {drift_max:.2} m, tilt max {tilt_max:.1}°, armed {} mode {:?}; {c:?}\n{events:?}",
        rig.vehicle.armed(),
        rig.vehicle.mode()
    );
    assert!(
        events.contains(&Event::Critical(MOCAP_FAILED_TEXT)),
        "{events:?}"
    );
    assert!(
        events.contains(&Event::ModeChanged(FlightMode::Land)),
        "{events:?}"
    );
    assert!(valid_again_at.is_some(), "GPS never took over");
    assert!(!rig.vehicle.armed(), "did not land and disarm");
    assert!(est_err_max < 1.0 && drift_max < 1.5 && tilt_max < 10.0);
}

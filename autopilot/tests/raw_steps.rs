//! Large raw offboard steps, flown in process against the real simulator.
//!
//! A client may send, once and then held, a setpoint far from where the vehicle is, with all
//! its derivatives zero: an AIRBALL_POSE_SETPOINT 3 m or 10 m away, a
//! SET_POSITION_TARGET_LOCAL_NED with position and zero velocity fields, or an attitude half a
//! turn away. PX4 flies any reachable position setpoint at its speed and acceleration limits
//! (every setpoint goes through its trajectory generator, `FlightTaskManualAcceleration` /
//! `PositionSmoothing`) and holds it; it never diverges. These tests hold such setpoints from a
//! 3 m hover through the Vehicle's own offboard inputs (what `runtime` hands it for the MAVLink
//! messages) and judge the true pose: it arrives within 5 cm and 1°, overshoots little, does not
//! fly faster than the configured limits allow, and never leaves the neighbourhood of the path.

mod common;

use autopilot::guidance::offboard::PositionTarget;
use autopilot::types::PoseReference;
use autopilot::vehicle::VehicleConfig;
use common::Rig;
use nalgebra::{UnitQuaternion, Vector3};
use sitl::airframe::Airframe;

/// What one held step did, on ground truth.
#[derive(Debug)]
struct StepFlight {
    /// Time from the step until the pose stayed within 5 cm and 1° for good [s].
    arrival_s: Option<f64>,
    /// Largest travel past the target along the step direction [m].
    overshoot_m: f64,
    /// Largest distance from the target at any time [m] (divergence check).
    max_dist_m: f64,
    /// Largest true speed [m/s].
    peak_speed_mps: f64,
    /// Largest true body rate [rad/s].
    peak_rate_radps: f64,
    /// Final position and attitude error [m], [°].
    final_err: (f64, f64),
}

/// Hover 3 m up, level, in offboard; returns the rig and the hover point.
fn hover() -> (Rig, Vector3<f64>) {
    hover_with(VehicleConfig::default())
}

/// The vehicle with guidance told never to shape a setpoint with derivatives: the raw step
/// reaches the controller as sent (what the controller must survive on its own).
fn unshaped() -> VehicleConfig {
    let mut cfg = VehicleConfig::default();
    let s = &mut cfg.guidance.steps;
    s.jump_m = f64::INFINITY;
    s.jump_mps = f64::INFINITY;
    s.jump_rad = f64::INFINITY;
    s.jump_radps = f64::INFINITY;
    cfg
}

fn hover_with(cfg: VehicleConfig) -> (Rig, Vector3<f64>) {
    let mut rig = Rig::with(Airframe::default(), 5, cfg);
    rig.arm_offboard();
    let ground = rig.vehicle.status().estimate.p_ned;
    let origin = ground + Vector3::new(0.0, 0.0, -3.0);
    rig.climb_to(origin, 4.0);
    (rig, origin)
}

/// Hold `send` (called every tick, like a client streaming the same setpoint) for `seconds`
/// and measure the flight toward `target_p`, `target_q`.
fn hold(
    rig: &mut Rig,
    target_p: Vector3<f64>,
    target_q: UnitQuaternion<f64>,
    seconds: f64,
    mut send: impl FnMut(&mut Rig),
) -> StepFlight {
    let start = rig.truth().p_ned;
    let dir = (target_p - start).try_normalize(1e-9);
    let t0 = rig.now_us();
    let trace = std::env::var_os("RAW_STEPS_TRACE").is_some();
    let mut f = StepFlight {
        arrival_s: None,
        overshoot_m: 0.0,
        max_dist_m: 0.0,
        peak_speed_mps: 0.0,
        peak_rate_radps: 0.0,
        final_err: (0.0, 0.0),
    };
    while rig.now_us() < t0 + (seconds * 1e6) as u64 {
        send(rig);
        rig.tick();
        let t = (rig.now_us() - t0) as f64 * 1e-6;
        let truth = rig.truth();
        let ep = (truth.p_ned - target_p).norm();
        let ea = truth.q_ned_frd.angle_to(&target_q).to_degrees();
        if ep < 0.05 && ea < 1.0 {
            f.arrival_s.get_or_insert(t);
        } else {
            f.arrival_s = None;
        }
        if let Some(d) = dir {
            f.overshoot_m = f.overshoot_m.max((truth.p_ned - target_p).dot(&d));
        }
        f.max_dist_m = f.max_dist_m.max(ep);
        f.peak_speed_mps = f.peak_speed_mps.max(truth.v_ned.norm());
        f.peak_rate_radps = f.peak_rate_radps.max(truth.omega_frd.norm());
        f.final_err = (ep, ea);
        // RAW_STEPS_TRACE=1 prints the flight every 0.25 s (how the mechanism was found).
        if trace && (rig.now_us() - t0) % 250_000 < 4000 {
            let st = rig.vehicle.status();
            let al = st.allocation;
            println!(
                "t {t:5.2} p {:7.2?} v {:6.2?} ref {:7.2?} vref {:5.2?} F {:7.1?} ach {:7.1?} fs {:.2} ts {:.2} sat {:#x} dF {:5.1?} att {:5.1}°",
                (truth.p_ned - target_p).as_slice(),
                truth.v_ned.as_slice(),
                (st.reference.p_ned - target_p).as_slice(),
                st.reference.v_ned.as_slice(),
                st.wrench.force_frd.as_slice(),
                al.map(|a| a.achieved.force_frd)
                    .unwrap_or_default()
                    .as_slice(),
                al.map_or(0.0, |a| a.force_scale),
                al.map_or(0.0, |a| a.torque_scale),
                al.map_or(0, |a| a.saturation),
                st.smc.force_dist_ned.as_slice(),
                ea,
            );
        }
    }
    println!("{f:?}");
    f
}

/// A pose setpoint with every derivative zero: the raw step a client sends.
fn raw_pose(p_ned: Vector3<f64>, q_ned_frd: UnitQuaternion<f64>) -> PoseReference {
    PoseReference::hold(p_ned, q_ned_frd)
}

/// The common bounds: arrived by `arrive_by_s`, little overshoot, no faster than the guidance
/// speed limit allows (plus the tracking error of the controller), never farther from the
/// target than where it started (plus a little).
fn assert_flown(f: &StepFlight, distance_m: f64, arrive_by_s: f64) {
    let arrival = f.arrival_s.unwrap_or(f64::INFINITY);
    assert!(
        arrival < arrive_by_s,
        "not arrived in {arrive_by_s} s: {f:?}"
    );
    assert!(f.overshoot_m < 0.05, "overshoot {:.3} m", f.overshoot_m);
    // The reference speed limit is 1 m/s (SmootherConfig); the vehicle tracks it to millimetres.
    assert!(
        f.peak_speed_mps < 1.2,
        "peak speed {:.2} m/s",
        f.peak_speed_mps
    );
    assert!(
        f.max_dist_m < distance_m + 0.1,
        "left the path: {:.2} m from the target",
        f.max_dist_m
    );
}

#[test]
fn a_raw_3_m_pose_step_is_flown_and_held() {
    let (mut rig, origin) = hover();
    let target = origin + Vector3::new(3.0, 0.0, 0.0);
    let sp = raw_pose(target, UnitQuaternion::identity());
    let f = hold(&mut rig, target, UnitQuaternion::identity(), 12.0, |rig| {
        let now = rig.now_us();
        rig.vehicle.set_pose_target(now, sp);
    });
    assert_flown(&f, 3.0, 8.0);
}

#[test]
fn a_raw_10_m_pose_step_with_a_climb_is_flown_and_held() {
    let (mut rig, origin) = hover();
    // 6 m north and 8 m up: the case that climbed away at 10 m/s.
    let target = origin + Vector3::new(6.0, 0.0, -8.0);
    let sp = raw_pose(target, UnitQuaternion::identity());
    let f = hold(&mut rig, target, UnitQuaternion::identity(), 18.0, |rig| {
        let now = rig.now_us();
        rig.vehicle.set_pose_target(now, sp);
    });
    assert_flown(&f, 10.0, 15.0);
}

#[test]
fn a_raw_10_m_position_target_with_zero_velocity_is_flown_and_held() {
    let (mut rig, origin) = hover();
    let target = origin + Vector3::new(0.0, 10.0, 0.0);
    // SET_POSITION_TARGET_LOCAL_NED with position and velocity used, velocity zero, yaw 0.
    let sp = PositionTarget {
        p_ned: [Some(target.x), Some(target.y), Some(target.z)],
        v_ned: [Some(0.0); 3],
        a_ned: [None; 3],
        yaw_rad: Some(0.0),
        yaw_rate_radps: None,
        stamp_ms: None,
    };
    let f = hold(&mut rig, target, UnitQuaternion::identity(), 18.0, |rig| {
        let now = rig.now_us();
        rig.vehicle.set_position_target(now, sp);
    });
    assert_flown(&f, 10.0, 15.0);
}

#[test]
fn a_raw_180_degree_attitude_step_is_flown_and_held() {
    let (mut rig, origin) = hover();
    let q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let sp = raw_pose(origin, q);
    let f = hold(&mut rig, origin, q, 8.0, |rig| {
        let now = rig.now_us();
        rig.vehicle.set_pose_target(now, sp);
    });
    let arrival = f.arrival_s.unwrap_or(f64::INFINITY);
    assert!(arrival < 5.0, "not arrived: {f:?}");
    // The reference rate limit is 1.5 rad/s (SmootherConfig::max_rate_radps).
    assert!(
        f.peak_rate_radps < 2.0,
        "peak rate {:.2} rad/s",
        f.peak_rate_radps
    );
    assert!(f.max_dist_m < 0.1, "position left: {:.3} m", f.max_dist_m);
}

#[test]
fn a_raw_3_m_pose_step_with_a_half_turn_is_flown_and_held() {
    let (mut rig, origin) = hover();
    let target = origin + Vector3::new(3.0, 0.0, -3.0);
    let q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let sp = raw_pose(target, q);
    let f = hold(&mut rig, target, q, 14.0, |rig| {
        let now = rig.now_us();
        rig.vehicle.set_pose_target(now, sp);
    });
    assert_flown(&f, 18f64.sqrt(), 10.0);
    assert!(
        f.peak_rate_radps < 2.0,
        "peak rate {:.2} rad/s",
        f.peak_rate_radps
    );
}

/// The controller alone, fed the raw steps unshaped: saturated for seconds, it must still
/// fly there and stop, not diverge.
fn unshaped_step(offset: Vector3<f64>, q: UnitQuaternion<f64>, seconds: f64) -> StepFlight {
    let (mut rig, origin) = hover_with(unshaped());
    let target = origin + offset;
    let sp = raw_pose(target, q);
    hold(&mut rig, target, q, seconds, |rig| {
        let now = rig.now_us();
        rig.vehicle.set_pose_target(now, sp);
    })
}

#[test]
fn unshaped_raw_steps_saturate_the_controller_without_diverging() {
    // 3 m up is the case that climbed through the target and fell away tumbling with the
    // linear surface alone (it asked to brake at λ²|e|, more than 1 g: every shaft had to
    // swing half a turn, and while they swung there was no force and no torque).
    for offset in [
        Vector3::new(3.0, 0.0, 0.0),
        Vector3::new(0.0, 0.0, -3.0),
        Vector3::new(6.0, 0.0, -8.0),
    ] {
        let f = unshaped_step(offset, UnitQuaternion::identity(), 12.0);
        let d = offset.norm();
        assert!(f.arrival_s.is_some_and(|t| t < 8.0), "{d} m: {f:?}");
        assert!(f.max_dist_m < d + 0.1, "{d} m: diverged {f:?}");
        assert!(f.overshoot_m < 0.05, "{d} m: {f:?}");
        // SMC_POS_VMAX 2 m/s plus the reaching transient.
        assert!(f.peak_speed_mps < 2.5, "{d} m: {f:?}");
    }
    let q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let f = unshaped_step(Vector3::zeros(), q, 10.0);
    assert!(f.arrival_s.is_some_and(|t| t < 8.0), "180°: {f:?}");
    assert!(f.max_dist_m < 1.0, "180°: {f:?}");
}

#[test]
fn a_raw_velocity_step_is_ramped_and_then_flown() {
    let (mut rig, _) = hover();
    // SET_POSITION_TARGET_LOCAL_NED velocity only, 2 m/s north, from a hover.
    let sp = PositionTarget {
        v_ned: [Some(2.0), Some(0.0), Some(0.0)],
        yaw_rad: Some(0.0),
        ..PositionTarget::default()
    };
    let (mut peak, mut peak_att) = (0.0f64, 0.0f64);
    let mut v_end = Vector3::zeros();
    for k in 0..2500 {
        let now = rig.now_us();
        rig.vehicle.set_position_target(now, sp);
        rig.tick();
        let t = rig.truth();
        peak = peak.max(t.v_ned.norm());
        peak_att = peak_att.max(t.q_ned_frd.angle().to_degrees());
        if k > 2250 {
            v_end = t.v_ned;
        }
    }
    println!("velocity step: peak {peak:.2} m/s, attitude {peak_att:.2}°, end {v_end:.3?}");
    assert!(
        (v_end - Vector3::new(2.0, 0.0, 0.0)).norm() < 0.05,
        "{v_end}"
    );
    // Ramped at the smoother's acceleration, without overshooting the commanded speed.
    assert!(peak < 2.1, "peak {peak:.2} m/s");
    assert!(peak_att < 5.0, "attitude {peak_att:.2}°");
}

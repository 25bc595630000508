//! Offboard setpoints: PX4 type-mask and frame semantics, validation and refusal counting.

mod link_support;

use autopilot::link::wire::Writer;
use autopilot::link::{OffboardSetpoint, Refusal, RxFrame, SetpointFrame};
use link_support::*;
use mavlink_ext::airball::*;
use nalgebra::{UnitQuaternion, Vector3};

fn sptln(
    frame_id: u8,
    mask: u16,
    pos: [f32; 3],
    vel: [f32; 3],
    acc: [f32; 3],
    yaw: f32,
    yaw_rate: f32,
) -> RxFrame {
    // By hand, so frame values the dialect lacks can be sent too.
    let mut w = Writer::default();
    w.u32(0);
    for v in pos.iter().chain(&vel).chain(&acc) {
        w.f32(*v);
    }
    w.f32(yaw).f32(yaw_rate).u16(mask).u8(1).u8(1).u8(frame_id);
    RxFrame::from_raw(CLIENT.0, CLIENT.1, 84, &w.0)
}

fn last_trajectory(h: &Harness) -> autopilot::link::TrajectorySetpoint {
    match h.veh.setpoints.last() {
        Some((_, OffboardSetpoint::Trajectory(t))) => *t,
        other => panic!("expected a trajectory setpoint, got {other:?}"),
    }
}

#[test]
fn mavsdk_type_masks_in_local_ned() {
    let mut h = Harness::new();
    h.now_us = 1_234_000;
    // set_position_ned: 0x09F8 — position + yaw.
    h.send(sptln(
        1,
        2552,
        [1.0, 2.0, -3.0],
        [9.0; 3],
        [9.0; 3],
        0.5,
        9.0,
    ));
    let t = last_trajectory(&h);
    assert_eq!(t.position_ned, [Some(1.0), Some(2.0), Some(-3.0)]);
    assert_eq!(t.velocity_ned, [None; 3]);
    assert_eq!(t.accel_ned, [None; 3]);
    assert_eq!((t.yaw_rad, t.yaw_rate_rad_s), (Some(0.5), None));
    assert_eq!(t.frame, SetpointFrame::LocalNed);
    assert_eq!(
        h.veh.setpoints.last().unwrap().0,
        1_234_000,
        "stamped with the receive time"
    );
    // set_velocity_ned 0x09C7, set_position_velocity_ned 0x09C0, acceleration only 0x0C3F.
    h.send(sptln(
        1,
        2503,
        [9.0; 3],
        [1.0, 0.0, -0.5],
        [9.0; 3],
        0.0,
        0.0,
    ));
    let t = last_trajectory(&h);
    assert_eq!(
        (t.position_ned, t.velocity_ned),
        ([None; 3], [Some(1.0), Some(0.0), Some(-0.5)])
    );
    h.send(sptln(1, 2496, [1.0; 3], [2.0; 3], [9.0; 3], 0.0, 0.0));
    let t = last_trajectory(&h);
    assert!(
        t.position_ned.iter().all(Option::is_some) && t.velocity_ned.iter().all(Option::is_some)
    );
    h.send(sptln(
        1,
        3135,
        [9.0; 3],
        [9.0; 3],
        [0.0, 1.0, 0.0],
        0.0,
        0.0,
    ));
    let t = last_trajectory(&h);
    assert_eq!(
        (t.accel_ned, t.yaw_rad, t.yaw_rate_rad_s),
        ([Some(0.0), Some(1.0), Some(0.0)], None, None)
    );
    // Per-axis partial setpoints are allowed: x, y position + z velocity.
    h.send(sptln(
        1,
        0b1111_1101_1100,
        [1.0, 2.0, 9.0],
        [9.0, 9.0, -1.0],
        [9.0; 3],
        0.0,
        0.0,
    ));
    let t = last_trajectory(&h);
    assert_eq!(
        (t.position_ned, t.velocity_ned),
        ([Some(1.0), Some(2.0), None], [None, None, Some(-1.0)])
    );
    assert_eq!(h.core.offboard_stats().accepted, 5);
}

#[test]
fn body_ned_rotates_velocity_by_heading_and_never_carries_position() {
    let mut h = Harness::new();
    // Vehicle yawed 90° (facing east), pitched 30°: body forward velocity goes east, level.
    h.veh.snap.estimate.q_ned_frd = UnitQuaternion::from_euler_angles(
        0.0,
        std::f64::consts::FRAC_PI_6,
        std::f64::consts::FRAC_PI_2,
    );
    // MAVSDK set_velocity_body: 0x05C7 (velocity + yaw rate).
    h.send(sptln(
        8,
        1479,
        [0.0; 3],
        [1.0, 0.0, 0.0],
        [0.0; 3],
        0.0,
        0.3,
    ));
    let t = last_trajectory(&h);
    let v = t.velocity_ned;
    assert!(
        v[0].unwrap().abs() < 1e-9
            && (v[1].unwrap() - 1.0).abs() < 1e-9
            && v[2].unwrap().abs() < 1e-9,
        "{v:?}"
    );
    assert_eq!(
        (t.frame, t.yaw_rate_rad_s),
        (SetpointFrame::BodyNed, Some(0.30000001192092896))
    );
    // MAVProxy `velocity x y z`: mask 4039 has FORCE set with acceleration ignored — accepted.
    h.send(sptln(
        8,
        4039,
        [0.0; 3],
        [0.0, 1.0, 0.0],
        [0.0; 3],
        0.0,
        0.0,
    ));
    assert!(last_trajectory(&h).velocity_ned[0].is_some());
    // MAVProxy `position x y z` (BODY_NED, position only): PX4 refuses it as empty.
    let n = h.veh.setpoints.len();
    h.send(sptln(
        8,
        3576,
        [1.0, 0.0, 0.0],
        [0.0; 3],
        [0.0; 3],
        0.0,
        0.0,
    ));
    assert_eq!(h.veh.setpoints.len(), n);
    assert_eq!(h.core.offboard_stats().refused_for(Refusal::Empty), 1);
}

#[test]
fn bad_setpoints_are_refused_counted_and_never_delivered() {
    let mut h = Harness::new();
    let cases: &[(RxFrame, Refusal)] = &[
        (
            sptln(1, 2552, [f32::NAN, 0.0, 0.0], [0.0; 3], [0.0; 3], 0.0, 0.0),
            Refusal::NonFinite,
        ),
        (
            sptln(1, 2552, [2e4, 0.0, 0.0], [0.0; 3], [0.0; 3], 0.0, 0.0),
            Refusal::PositionRange,
        ),
        (
            sptln(1, 2503, [0.0; 3], [0.0, 60.0, 0.0], [0.0; 3], 0.0, 0.0),
            Refusal::VelocityRange,
        ),
        (
            sptln(1, 2552, [0.0; 3], [0.0; 3], [0.0; 3], f32::INFINITY, 0.0),
            Refusal::NonFinite,
        ),
        (
            sptln(7, 2552, [0.0; 3], [0.0; 3], [0.0; 3], 0.0, 0.0),
            Refusal::UnsupportedFrame,
        ),
        (
            sptln(9, 2552, [0.0; 3], [0.0; 3], [0.0; 3], 0.0, 0.0),
            Refusal::UnsupportedFrame,
        ),
        // A frame value the dialect does not even know: still decoded and refused.
        (
            sptln(200, 2552, [0.0; 3], [0.0; 3], [0.0; 3], 0.0, 0.0),
            Refusal::UnsupportedFrame,
        ),
        (
            sptln(
                1,
                0x0C3F & !512 | 512,
                [0.0; 3],
                [0.0; 3],
                [1.0; 3],
                0.0,
                0.0,
            ),
            Refusal::ForceUnsupported,
        ),
        (
            sptln(1, 0x0FFF, [0.0; 3], [0.0; 3], [0.0; 3], 0.0, 0.0),
            Refusal::Empty,
        ),
    ];
    for (f, _) in cases {
        h.send(f.clone());
    }
    assert!(h.veh.setpoints.is_empty(), "{:?}", h.veh.setpoints);
    let s = h.core.offboard_stats();
    for r in [
        Refusal::NonFinite,
        Refusal::PositionRange,
        Refusal::VelocityRange,
        Refusal::UnsupportedFrame,
        Refusal::ForceUnsupported,
        Refusal::Empty,
    ] {
        let expected = cases.iter().filter(|(_, c)| *c == r).count() as u64;
        assert_eq!(s.refused_for(r), expected, "{r:?}");
    }
    assert_eq!(s.refused_total(), cases.len() as u64);
    // NaN in an *ignored* field is fine.
    h.send(sptln(
        1,
        2552,
        [1.0, 1.0, 1.0],
        [f32::NAN; 3],
        [f32::NAN; 3],
        0.0,
        f32::NAN,
    ));
    assert_eq!(h.veh.setpoints.len(), 1);
    // For another vehicle: neither delivered nor a refusal.
    let mut w = Writer::default();
    w.u32(0);
    for _ in 0..11 {
        w.f32(0.0);
    }
    w.u16(2552).u8(9).u8(1).u8(1);
    h.send(RxFrame::from_raw(245, 190, 84, &w.0));
    assert_eq!(
        (h.veh.setpoints.len(), h.core.offboard_stats().not_for_us),
        (1, 1)
    );
}

#[test]
fn refusal_texts_are_rate_limited() {
    let mut h = Harness::new();
    let mut texts_seen = 0;
    for _ in 0..20 {
        h.now_us += 50_000; // a 20 Hz stream of bad setpoints for 1 s
        let out = h.send(sptln(1, 2552, [f32::NAN; 3], [0.0; 3], [0.0; 3], 0.0, 0.0));
        texts_seen += texts(&out).len();
    }
    assert_eq!(texts_seen, 1);
    assert_eq!(h.core.offboard_stats().refused_for(Refusal::NonFinite), 20);
}

fn attitude(mask: u8, q: [f32; 4], rates: [f32; 3], thrust: f32, thrust_body: [f32; 3]) -> RxFrame {
    frame(&MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        time_boot_ms: 0,
        q,
        body_roll_rate: rates[0],
        body_pitch_rate: rates[1],
        body_yaw_rate: rates[2],
        thrust,
        target_system: 1,
        target_component: 1,
        type_mask: AttitudeTargetTypemask::from_bits_retain(mask),
        thrust_body,
    }))
}

#[test]
fn attitude_targets_follow_px4_masks() {
    let mut h = Harness::new();
    let q = UnitQuaternion::from_euler_angles(0.0, 1.4835, 0.0); // 85° pitch (thesis maneuver)
    let qa = [q.w as f32, q.i as f32, q.j as f32, q.k as f32];
    let get = |h: &Harness| match h.veh.setpoints.last() {
        Some((_, OffboardSetpoint::Attitude(a))) => *a,
        other => panic!("{other:?}"),
    };
    // MAVSDK set_attitude: mask 7, thrust 0.5 → thrust along body −z.
    h.send(attitude(7, qa, [0.0; 3], 0.5, [0.0; 3]));
    let a = get(&h);
    assert!(a.q_ned_frd.unwrap().angle_to(&q) < 1e-6);
    assert_eq!(a.body_rate_frd, [None; 3]);
    assert_eq!(a.thrust_frd, Some(Vector3::new(0.0, 0.0, -0.5)));
    // A 6-DOF client: THRUST_BODY_SET carries a 3-D thrust.
    h.send(attitude(7 | 32, qa, [0.0; 3], 0.0, [0.2, -0.1, -0.4]));
    let t = get(&h).thrust_frd.unwrap();
    assert!((t - Vector3::new(0.2, -0.1, -0.4)).norm() < 1e-6);
    // MAVSDK set_attitude_rate: mask 0x80 → rates, no attitude; yaw rate alone is not a rate setpoint.
    h.send(attitude(128, [0.0; 4], [0.1, 0.2, 0.3], 0.6, [0.0; 3]));
    let a = get(&h);
    assert!(a.q_ned_frd.is_none() && a.has_body_rates());
    h.send(attitude(128 | 3, [0.0; 4], [0.0, 0.0, 0.3], 0.6, [0.0; 3]));
    assert!(!get(&h).has_body_rates());
    // Refusals: non-unit quaternion, thrust > 1, NaN rate that is used.
    let n = h.veh.setpoints.len();
    h.send(attitude(7, [0.9, 0.9, 0.0, 0.0], [0.0; 3], 0.5, [0.0; 3]));
    h.send(attitude(7, qa, [0.0; 3], 1.5, [0.0; 3]));
    h.send(attitude(128, [0.0; 4], [f32::NAN, 0.0, 0.0], 0.5, [0.0; 3]));
    assert_eq!(h.veh.setpoints.len(), n);
    let s = h.core.offboard_stats();
    assert_eq!(
        (
            s.refused_for(Refusal::BadQuaternion),
            s.refused_for(Refusal::ThrustRange),
            s.refused_for(Refusal::NonFinite)
        ),
        (1, 1, 1)
    );
}

#[test]
fn airball_pose_setpoint_carries_a_full_pose() {
    let mut h = Harness::new();
    let q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.3); // upside down
    let m = AIRBALL_POSE_SETPOINT_DATA {
        time_boot_ms: 0,
        x: 1.0,
        y: -1.0,
        z: -2.0,
        vx: 0.1,
        vy: 0.0,
        vz: 0.0,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.5,
        type_mask: AirballPoseTypeMask::AIRBALL_POSE_IGNORE_ACCELERATION,
        target_system: 1,
        target_component: 1,
    };
    h.send(frame(&MavMessage::AIRBALL_POSE_SETPOINT(m.clone())));
    let Some((_, OffboardSetpoint::Pose(p))) = h.veh.setpoints.last() else {
        panic!()
    };
    assert_eq!(p.position_ned, Some(Vector3::new(1.0, -1.0, -2.0)));
    assert!(p.accel_ned.is_none());
    assert!(p.q_ned_frd.unwrap().angle_to(&q) < 1e-6);
    assert!((p.omega_frd.unwrap().z - 0.5).abs() < 1e-9);
    let bad = AIRBALL_POSE_SETPOINT_DATA { q: [0.0; 4], ..m };
    h.send(frame(&MavMessage::AIRBALL_POSE_SETPOINT(bad)));
    assert_eq!(
        h.core.offboard_stats().refused_for(Refusal::BadQuaternion),
        1
    );
}

//! Commands, HEARTBEAT encoding, message requests and rates, service messages (PING, TIMESYNC,
//! FTP), through the protocol core with a fake clock and a fake vehicle.

mod link_support;

use autopilot::link::streams::id;
use autopilot::link::wire::{Payload, encode_v2, parse_datagram};
use autopilot::link::{Dest, Px4Mode, VehicleCommand, mav_cmd, mav_result};
use link_support::*;
use mavlink_ext::airball::*;

fn heartbeats(out: &[autopilot::link::Outgoing]) -> Vec<HEARTBEAT_DATA> {
    decoded(out)
        .into_iter()
        .filter_map(|(_, m)| match m {
            MavMessage::HEARTBEAT(h) => Some(h),
            _ => None,
        })
        .collect()
}

#[test]
fn heartbeat_is_px4_hexarotor_and_follows_arming_at_once() {
    let mut h = Harness::new();
    // 1 Hz on both links.
    let out = h.advance(3_000_000, 4_000);
    let hb = heartbeats(&out);
    assert_eq!(hb.len(), 6, "3 s × 1 Hz × 2 links");
    let b = &hb[0];
    assert_eq!(b.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(b.mavtype, MavType::MAV_TYPE_HEXAROTOR);
    assert_eq!(b.mavlink_version, 3);
    assert_eq!(
        b.custom_mode, 0x0304_0000,
        "AUTO.LOITER: main 4 << 16 | sub 3 << 24"
    );
    assert_eq!(
        b.base_mode.bits(),
        1 | 4 | 8 | 16,
        "CUSTOM_MODE_ENABLED + AUTO|GUIDED|STABILIZE, not armed"
    );
    assert_eq!(b.system_status, MavState::MAV_STATE_STANDBY);

    let out = h.send(cmd_long(
        mav_cmd::COMPONENT_ARM_DISARM,
        [1.0, NAN, NAN, NAN, NAN, NAN, NAN],
    ));
    let a = acks(&out);
    assert_eq!(a.len(), 1);
    assert_eq!(
        (a[0].command, a[0].result, a[0].target),
        (400, mav_result::ACCEPTED, CLIENT)
    );
    assert_eq!(a[0].dest, Dest::Link(0));
    let hb = heartbeats(&out);
    assert_eq!(hb.len(), 1, "one immediate heartbeat, to every link");
    assert_eq!(with_id(&out, 0)[0].dest, Dest::All);
    assert_eq!(hb[0].base_mode.bits() & 128, 128, "SAFETY_ARMED");
    assert_eq!(hb[0].system_status, MavState::MAV_STATE_ACTIVE);
    // No change, no extra heartbeat.
    assert!(heartbeats(&h.advance(100_000, 4_000)).is_empty());
}

#[test]
fn arm_disarm_force_denial_and_retries() {
    let mut h = Harness::new();
    h.veh.arm_denied = Some("Arming denied: no position");
    let out = h.send(cmd_long(400, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(acks(&out)[0].result, mav_result::TEMPORARILY_REJECTED);
    assert!(
        texts(&out).iter().any(|t| t.contains("no position")),
        "{:?}",
        texts(&out)
    );
    assert!(!h.veh.snap.armed);
    // Force (PX4/MAVLink magic 21196) skips the checks.
    h.now_us += 2_000_000;
    let out = h.send(cmd_long(400, [1.0, 21196.0, NAN, NAN, NAN, NAN, NAN]));
    assert_eq!(acks(&out)[0].result, mav_result::ACCEPTED);
    assert!(h.veh.snap.armed);
    assert_eq!(
        h.veh.commands.last().map(|c| c.1),
        Some(VehicleCommand::Arm { force: true })
    );
    // p1 other than 0/1 → DENIED without reaching the vehicle.
    let n = h.veh.commands.len();
    assert_eq!(
        acks(&h.send(cmd_long(400, [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])))[0].result,
        mav_result::DENIED
    );
    assert_eq!(h.veh.commands.len(), n);
    // A take-off, then its retry 0.3 s later: answered from the cache, not restarted.
    let takeoff = cmd_long(22, [NAN; 7]);
    assert_eq!(
        acks(&h.send(takeoff.clone()))[0].result,
        mav_result::ACCEPTED
    );
    h.now_us += 300_000;
    assert_eq!(
        acks(&h.send(takeoff.clone()))[0].result,
        mav_result::ACCEPTED
    );
    assert_eq!(
        h.veh.commands.len(),
        n + 1,
        "retry did not reach the vehicle"
    );
    assert_eq!(h.core.command_stats().duplicates, 1);
    // Outside the window it is a new command again.
    h.now_us += 1_500_000;
    h.send(takeoff);
    assert_eq!(h.veh.commands.len(), n + 2);
    // Arming is always re-evaluated (state can change under a cached answer).
    let disarm = cmd_long(400, [0.0; 7]);
    h.send(disarm.clone());
    h.send(disarm);
    assert_eq!(h.veh.commands.len(), n + 4);
}

#[test]
fn unknown_command_ids_are_decoded_by_hand_and_answered_unsupported() {
    let mut h = Harness::new();
    // 33333 is not in the dialect: the dialect refuses the whole COMMAND_LONG.
    let f = cmd_long(33333, [1.0; 7]);
    assert!(f.decode().is_err());
    let a = acks(&h.send(f));
    assert_eq!(a.len(), 1);
    assert_eq!(
        (a[0].command, a[0].result, a[0].target),
        (33333, mav_result::UNSUPPORTED, CLIENT)
    );
    let a = acks(&h.send(cmd_int(33334, 0, [0.0; 4], 0, 0, 0.0)));
    assert_eq!(
        (a[0].command, a[0].result),
        (33334, mav_result::UNSUPPORTED)
    );
    // A known command the vehicle does not implement (CONDITION_YAW 115) too.
    assert_eq!(
        acks(&h.send(cmd_long(115, [0.0; 7])))[0].result,
        mav_result::UNSUPPORTED
    );
    assert_eq!(h.core.command_stats().unsupported, 3);
    // Not addressed to us (system 7): no answer at all.
    let mut w = autopilot::link::wire::Writer::default();
    for _ in 0..7 {
        w.f32(0.0);
    }
    w.u16(400).u8(7).u8(1).u8(0);
    let out = h.send(autopilot::link::RxFrame::from_raw(245, 190, 76, &w.0));
    assert!(acks(&out).is_empty());
}

#[test]
fn request_message_sends_then_acks_and_refuses_what_it_lacks() {
    let mut h = Harness::new();
    let out = h.send(cmd_long(
        mav_cmd::REQUEST_MESSAGE,
        [148.0, NAN, NAN, NAN, NAN, NAN, NAN],
    ));
    let pos_msg = out
        .iter()
        .position(|o| o.payload.msg_id == 148)
        .expect("AUTOPILOT_VERSION");
    let pos_ack = out
        .iter()
        .position(|o| o.payload.msg_id == 77)
        .expect("ACK");
    assert!(pos_msg < pos_ack, "message first, then the ACK (PX4)");
    let Ok(MavMessage::AUTOPILOT_VERSION(v)) = out[pos_msg].payload.decode() else {
        panic!()
    };
    let caps = v.capabilities.bits();
    for bit in [4u64, 8, 16, 64, 128, 2048, 8192, 16384, 32768] {
        assert_eq!(caps & bit, bit, "capability {bit}");
    }
    assert_eq!(caps & 32, 0, "FTP is only NAKed, not advertised");
    assert_eq!(v.flight_sw_version >> 16, 0x010F, "PX4 1.15");
    assert_eq!(acks(&out)[0].result, mav_result::ACCEPTED);
    // AVAILABLE_MODES (435) and COMPONENT_METADATA (397): UNSUPPORTED at once (QGC connect).
    for m in [435.0, 397.0] {
        assert_eq!(
            acks(&h.send(cmd_long(512, [m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])))[0].result,
            mav_result::UNSUPPORTED
        );
    }
    // HOME_POSITION via REQUEST_MESSAGE and GET_HOME_POSITION; the legacy capability request.
    for f in [
        cmd_long(512, [242.0, NAN, NAN, NAN, NAN, NAN, NAN]),
        cmd_long(mav_cmd::GET_HOME_POSITION, [0.0; 7]),
    ] {
        let out = h.send(f);
        assert_eq!(with_id(&out, 242).len(), 1);
        assert_eq!(acks(&out)[0].result, mav_result::ACCEPTED);
    }
    let out = h.send(cmd_long(
        mav_cmd::REQUEST_AUTOPILOT_CAPABILITIES,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    assert_eq!(with_id(&out, 148).len(), 1);
    // Home unknown → FAILED, not silence.
    h.veh.snap.home = None;
    assert_eq!(
        acks(&h.send(cmd_long(410, [0.0; 7])))[0].result,
        mav_result::FAILED
    );
}

#[test]
fn set_message_interval_changes_the_rate_on_that_link() {
    let mut h = Harness::new();
    let count = |out: &[autopilot::link::Outgoing], link: usize| {
        out.iter()
            .filter(|o| o.payload.msg_id == id::ATTITUDE && o.dest == Dest::Link(link))
            .count()
    };
    let out = h.advance(1_000_000, 4_000);
    assert_eq!(count(&out, 0), 50, "GCS link: PX4 SITL 50 Hz");
    assert_eq!(count(&out, 1), 100, "onboard link: 100 Hz");
    let out = h.send(cmd_long(
        mav_cmd::SET_MESSAGE_INTERVAL,
        [30.0, 100_000.0, NAN, NAN, NAN, NAN, NAN],
    ));
    assert_eq!(acks(&out)[0].result, mav_result::ACCEPTED);
    let out = h.advance(1_000_000, 4_000);
    assert!(
        (10..=11).contains(&count(&out, 0)),
        "10 Hz now, got {}",
        count(&out, 0)
    );
    assert_eq!(count(&out, 1), 100, "the other link is unchanged");
    // GET_MESSAGE_INTERVAL reports it.
    let out = h.send(cmd_long(
        mav_cmd::GET_MESSAGE_INTERVAL,
        [30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    let Some((_, MavMessage::MESSAGE_INTERVAL(mi))) = decoded(&out)
        .into_iter()
        .find(|(_, m)| matches!(m, MavMessage::MESSAGE_INTERVAL(_)))
    else {
        panic!()
    };
    assert_eq!((mi.message_id, mi.interval_us), (30, 100_000));
    // −1 disables; HIGHRES_IMU can be enabled on the GCS link; unknown ids FAIL.
    h.send(cmd_long(511, [30.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(count(&h.advance(500_000, 4_000), 0), 0);
    assert_eq!(
        acks(&h.send(cmd_long(511, [9999.0, 1000.0, 0.0, 0.0, 0.0, 0.0, 0.0])))[0].result,
        mav_result::FAILED
    );
    h.veh.snap.imu = Some(autopilot::types::ImuSample {
        time_us: 0,
        accel_frd: nalgebra::Vector3::new(0.0, 0.0, -9.81),
        gyro_frd: nalgebra::Vector3::zeros(),
    });
    h.send(cmd_long(511, [105.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    let out = h.advance(1_000_000, 4_000);
    assert_eq!(
        out.iter()
            .filter(|o| o.payload.msg_id == 105 && o.dest == Dest::Link(0))
            .count(),
        50
    );
}

#[test]
fn takeoff_land_and_modes_in_px4_semantics() {
    let mut h = Harness::new();
    // MAVSDK: every param NaN → MIS_TAKEOFF_ALT (None).
    h.send(cmd_long(mav_cmd::NAV_TAKEOFF, [NAN; 7]));
    assert_eq!(
        h.veh.commands.last().map(|c| c.1),
        Some(VehicleCommand::Takeoff {
            alt_above_home_m: None,
            yaw_rad: None
        })
    );
    // QGC: p7 is AMSL; home is at 10 m AMSL.
    h.send(cmd_long(22, [-1.0, 0.0, 0.0, NAN, NAN, NAN, 15.0]));
    assert_eq!(
        h.veh.commands.last().map(|c| c.1),
        Some(VehicleCommand::Takeoff {
            alt_above_home_m: Some(5.0),
            yaw_rad: None
        })
    );
    h.send(cmd_long(
        mav_cmd::NAV_LAND,
        [0.0, 0.0, 0.0, NAN, NAN, NAN, NAN],
    ));
    assert_eq!(h.veh.snap.mode, Px4Mode::AUTO_LAND);
    // MAVSDK Offboard.start() without a setpoint stream → TEMPORARILY_REJECTED.
    let out = h.send(cmd_long(
        mav_cmd::DO_SET_MODE,
        [1.0, 6.0, 0.0, NAN, NAN, NAN, NAN],
    ));
    assert_eq!(acks(&out)[0].result, mav_result::TEMPORARILY_REJECTED);
    // With a fresh setpoint it is accepted and the heartbeat shows OFFBOARD at once.
    let mut sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    };
    sp.type_mask = PositionTargetTypemask::from_bits_retain(2552);
    h.send(frame(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)));
    let out = h.send(cmd_long(176, [1.0, 6.0, 0.0, NAN, NAN, NAN, NAN]));
    assert_eq!(acks(&out)[0].result, mav_result::ACCEPTED);
    assert_eq!(heartbeats(&out)[0].custom_mode, 0x0006_0000);
    // QGC's PX4 plugin: the SET_MODE message with the full custom_mode; ACKed as 176.
    #[allow(deprecated)] // superseded in the spec, but it is what QGC sends to PX4
    let set_mode = MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: 0x0304_0000,
        target_system: 1,
        base_mode: MavModeFlag::from_bits_retain(1 | 128 | 16 | 8 | 4),
    });
    let out = h.send(frame(&set_mode));
    assert_eq!(h.veh.snap.mode, Px4Mode::AUTO_LOITER);
    assert_eq!(
        (acks(&out)[0].command, acks(&out)[0].result),
        (176, mav_result::ACCEPTED)
    );
    // Unknown AUTO sub mode → DENIED; pymavlink's base flags 29 with main/sub work.
    assert_eq!(
        acks(&h.send(cmd_long(176, [1.0, 4.0, 77.0, 0.0, 0.0, 0.0, 0.0])))[0].result,
        mav_result::DENIED
    );
    h.send(cmd_long(176, [29.0, 4.0, 5.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(h.veh.snap.mode, Px4Mode::AUTO_RTL);
    // Termination.
    h.send(cmd_long(
        mav_cmd::DO_FLIGHTTERMINATION,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    assert_eq!(h.veh.snap.mode, Px4Mode::TERMINATION);
}

#[test]
fn ping_timesync_and_ftp_nak() {
    let mut h = Harness::new();
    #[allow(deprecated)]
    let ping = MavMessage::PING(PING_DATA {
        time_usec: 1234,
        seq: 7,
        target_system: 0,
        target_component: 0,
    });
    #[allow(deprecated)]
    let Some((_, MavMessage::PING(p))) = decoded(&h.send(frame(&ping))).into_iter().next() else {
        panic!("no ping reply")
    };
    #[allow(deprecated)]
    let fields = (p.time_usec, p.seq, p.target_system, p.target_component);
    assert_eq!(fields, (1234, 7, CLIENT.0, CLIENT.1));

    h.now_us = 5_000_000;
    let ts = MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 42,
        target_system: 0,
        target_component: 0,
    });
    let out = h.send(frame(&ts));
    let Some((_, MavMessage::TIMESYNC(t))) = decoded(&out)
        .into_iter()
        .find(|(_, m)| matches!(m, MavMessage::TIMESYNC(_)))
    else {
        panic!()
    };
    assert_eq!((t.tc1, t.ts1), (5_000_000_000, 42));

    // MAVProxy opens @PARAM/param.pck: NAK FileNotFound, seq + 1, so it falls back quickly.
    let mut payload = [0u8; 251];
    payload[0] = 9;
    payload[3] = 4; // OpenFileRO
    let ftp = MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: 1,
        target_component: 1,
        payload,
    });
    let Some((_, MavMessage::FILE_TRANSFER_PROTOCOL(r))) =
        decoded(&h.send(frame(&ftp))).into_iter().next()
    else {
        panic!()
    };
    assert_eq!(
        (r.payload[0], r.payload[3], r.payload[5], r.payload[12]),
        (10, 129, 4, 10)
    );
    assert_eq!((r.target_system, r.target_component), CLIENT);
}

#[test]
fn v1_frames_bad_crc_and_unknown_ids_are_counted_not_lost() {
    let mut h = Harness::new();
    // A pymavlink script that speaks first talks MAVLink 1.
    let mut raw = mavlink_ext::MAVLinkV1MessageRaw::new();
    let req = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 0,
        param_id: "MIS_TAKEOFF_ALT".into(),
    });
    raw.serialize_message(
        mavlink_ext::MavHeader {
            system_id: 255,
            component_id: 0,
            sequence: 0,
        },
        &req,
    );
    let mut dgram = raw.raw_bytes().to_vec();
    let mut bad = Vec::new();
    encode_v2(&mut bad, 0, 255, 0, &Payload::from_message(&req));
    bad[11] ^= 0xFF;
    dgram.extend_from_slice(&bad);
    let mut unknown = Vec::new();
    encode_v2(&mut unknown, 0, 255, 0, &Payload::from_raw(4242, &[1]));
    dgram.extend_from_slice(&unknown);
    let mut frames = Vec::new();
    h.core.begin(&h.veh);
    parse_datagram(&dgram, |r| match r {
        Ok(f) => frames.push(f),
        Err(e) => h.core.frame_error(0, e),
    });
    for f in &frames {
        h.core.handle_frame(h.now_us, 0, f, &mut h.veh);
    }
    h.core.finish(h.now_us, &mut h.veh);
    let out: Vec<_> = h.core.outbox().drain().collect();
    assert_eq!(
        with_id(&out, 22).len(),
        1,
        "the v1 PARAM_REQUEST_READ was answered"
    );
    let rx = h.core.link(0).unwrap().rx;
    assert_eq!((rx.bad_crc, rx.unknown_msg), (1, 1));
}

#[test]
fn first_poll_sends_autopilot_version_once_unsolicited() {
    use autopilot::link::{CoreConfig, FakeVehicle, GcsCore, LinkKind};
    use autopilot::params::{ParamPersistence, ParamStore};
    let mut core = GcsCore::new(
        CoreConfig::default(),
        &[LinkKind::Gcs],
        ParamStore::new(),
        ParamPersistence::disabled(),
    );
    let mut veh = FakeVehicle::new();
    core.step(0, &[], &mut veh);
    let first: Vec<_> = core.outbox().drain().collect();
    assert_eq!(with_id(&first, 148).len(), 1);
    assert_eq!(with_id(&first, 148)[0].dest, Dest::All);
    assert_eq!(with_id(&first, 0).len(), 1, "and a heartbeat at once");
    core.step(4_000, &[], &mut veh);
    assert!(with_id(&core.outbox().drain().collect::<Vec<_>>(), 148).is_empty());
}

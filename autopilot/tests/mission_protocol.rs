//! The mission protocol: upload with retries and timeouts (sim time), download, clear, set
//! current, refusals, fence/rally storage, MISSION_CURRENT and MISSION_ITEM_REACHED.

mod link_support;

use autopilot::link::wire::Reader;
use autopilot::link::{Outgoing, RxFrame, mav_result};
use autopilot::mission::{MissionItem, MissionType, cmd, frame as mframe, plan_crc, result};
use link_support::*;
use mavlink_ext::airball::*;

fn item(seq: u16, command: u16, frame: u8, x: i32, y: i32, z: f32) -> MissionItem {
    MissionItem {
        seq,
        frame,
        command,
        current: u8::from(seq == 0),
        autocontinue: true,
        params: [0.0, 0.2, 0.0, f32::NAN],
        x,
        y,
        z,
        mission_type: MissionType::Mission,
    }
}

fn plan() -> Vec<MissionItem> {
    let mut pose = item(2, cmd::AIRBALL_NAV_POSE, mframe::LOCAL_NED, 10_000, 0, -2.0);
    pose.params = [0.0, 1.0, 0.0, 0.0]; // upside down
    vec![
        item(
            0,
            cmd::NAV_TAKEOFF,
            mframe::GLOBAL_RELATIVE_ALT_INT,
            0,
            0,
            2.0,
        ),
        item(1, cmd::NAV_WAYPOINT, mframe::LOCAL_NED, 10_000, 5_000, -2.0),
        pose,
        item(
            3,
            cmd::NAV_LAND,
            mframe::GLOBAL_RELATIVE_ALT_INT,
            280_653_000,
            -806_236_000,
            0.0,
        ),
    ]
}

/// Items as wire bytes (NaN params, e.g. QGC's yaw, compare equal bit for bit).
fn wire(items: &[MissionItem]) -> Vec<Vec<u8>> {
    items.iter().map(|i| i.encode_int(0, 0)).collect()
}

fn count_msg(n: u16, t: MavMissionType) -> RxFrame {
    frame(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        mission_type: t,
        opaque_id: 0,
    }))
}

fn item_frame(it: &MissionItem) -> RxFrame {
    RxFrame::from_raw(CLIENT.0, CLIENT.1, 73, &it.encode_int(1, 1))
}

/// (seq, mission_type) of MISSION_REQUEST_INT messages sent.
fn requests(out: &[Outgoing]) -> Vec<(u16, u8)> {
    out.iter()
        .filter(|o| o.payload.msg_id == 51)
        .map(|o| {
            let r = Reader(&o.payload.bytes);
            (r.u16(0), r.u8(4))
        })
        .collect()
}

/// (result, mission_type, opaque_id) of MISSION_ACKs sent.
fn mission_acks(out: &[Outgoing]) -> Vec<(u8, u8, u32)> {
    out.iter()
        .filter(|o| o.payload.msg_id == 47)
        .map(|o| {
            let r = Reader(&o.payload.bytes);
            assert_eq!((r.u8(0), r.u8(1)), CLIENT, "ACK addressed to the uploader");
            (r.u8(2), r.u8(3), r.u32(4))
        })
        .collect()
}

fn upload(h: &mut Harness, items: &[MissionItem]) -> Vec<Outgoing> {
    let mut out = h.send(count_msg(
        items.len() as u16,
        MavMissionType::MAV_MISSION_TYPE_MISSION,
    ));
    for it in items {
        h.now_us += 10_000;
        out.extend(h.send(item_frame(it)));
    }
    out
}

#[test]
fn upload_requests_each_item_and_acks_with_the_plan_crc() {
    let mut h = Harness::new();
    let items = plan();
    let out = upload(&mut h, &items);
    assert_eq!(requests(&out), vec![(0, 0), (1, 0), (2, 0), (3, 0)]);
    assert_eq!(
        mission_acks(&out),
        vec![(result::ACCEPTED, 0, plan_crc(&items))]
    );
    assert_eq!(wire(&h.veh.mission), wire(&items));
    assert_eq!(wire(h.core.mission_items()), wire(&items));
    // MISSION_CURRENT goes out at once with the new total and id.
    let Some((_, MavMessage::MISSION_CURRENT(c))) = decoded(&out)
        .into_iter()
        .find(|(_, m)| matches!(m, MavMessage::MISSION_CURRENT(_)))
    else {
        panic!()
    };
    assert_eq!((c.total, c.mission_id), (4, plan_crc(&items)));
    // Typed views for the executor.
    let o = h.veh.snap.origin;
    assert_eq!(
        items[1].position_ned(&o, o.alt_m),
        Some([Some(1.0), Some(0.5), Some(-2.0)])
    );
    assert_eq!(
        items[0].position_ned(&o, o.alt_m),
        Some([None, None, Some(-2.0)]),
        "take-off here, 2 m above home"
    );
    assert!(items[2].attitude().is_some());
}

#[test]
fn a_lost_request_is_resent_after_250_ms_and_silence_times_out_after_5_s() {
    let mut h = Harness::new();
    let items = plan();
    let out = h.send(count_msg(4, MavMissionType::MAV_MISSION_TYPE_MISSION));
    assert_eq!(requests(&out), vec![(0, 0)]);
    // Pretend that request was lost: nothing for 200 ms, then the retry.
    assert!(requests(&h.advance(200_000, 4_000)).is_empty());
    assert_eq!(requests(&h.advance(60_000, 4_000)), vec![(0, 0)]);
    assert_eq!(h.core.mission().stats().request_retries, 1);
    // The client answers now; the upload completes normally.
    for it in &items {
        h.now_us += 5_000;
        h.send(item_frame(it));
    }
    assert_eq!(h.core.mission_items().len(), 4);
    // A duplicate of an earlier item (answer to both requests) is harmless.
    assert_eq!(h.core.mission().stats().uploads_accepted, 1);

    // Second upload that goes silent after item 0: re-requests, then a timeout at 5 s.
    let out = h.send(count_msg(4, MavMissionType::MAV_MISSION_TYPE_MISSION));
    assert_eq!(requests(&out), vec![(0, 0)]);
    h.send(item_frame(&items[0]));
    let out = h.advance(5_100_000, 10_000);
    assert!(requests(&out).len() >= 15, "re-requested every 250 ms");
    assert!(requests(&out).iter().all(|&(s, _)| s == 1));
    assert_eq!(
        mission_acks(&out),
        vec![(result::OPERATION_CANCELLED, 0, 0)]
    );
    assert!(texts(&out).iter().any(|t| t.contains("timeout")));
    assert!(!h.core.mission().uploading());
    assert_eq!(h.core.mission_items().len(), 4, "the old plan is kept");
}

#[test]
fn out_of_order_items_and_a_repeated_count() {
    let mut h = Harness::new();
    let items = plan();
    h.send(count_msg(4, MavMissionType::MAV_MISSION_TYPE_MISSION));
    // Item 2 before 0: the expected seq is requested again.
    assert_eq!(requests(&h.send(item_frame(&items[2]))), vec![(0, 0)]);
    h.send(item_frame(&items[0]));
    // The client repeats MISSION_COUNT (it missed our request): the transfer restarts at 0.
    assert_eq!(
        requests(&h.send(count_msg(4, MavMissionType::MAV_MISSION_TYPE_MISSION))),
        vec![(0, 0)]
    );
    for it in &items {
        h.send(item_frame(it));
    }
    assert_eq!(wire(h.core.mission_items()), wire(&items));
}

#[test]
fn download_returns_exactly_what_was_uploaded_int_and_legacy() {
    let mut h = Harness::new();
    let items = plan();
    upload(&mut h, &items);
    let out = h.send(frame(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    )));
    let Some((_, MavMessage::MISSION_COUNT(c))) = decoded(&out).into_iter().next() else {
        panic!()
    };
    assert_eq!((c.count, c.opaque_id), (4, plan_crc(&items)));
    for it in &items {
        let req = frame(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: it.seq,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }));
        let out = h.send(req);
        let got = with_id(&out, 73);
        assert_eq!(got.len(), 1);
        let f = RxFrame::from_raw(1, 1, 73, &got[0].payload.bytes[..got[0].payload.len]);
        let back = MissionItem::decode_int(&f);
        assert_eq!(back.item.params[..3], it.params[..3]);
        assert_eq!(
            (
                back.item.x,
                back.item.y,
                back.item.z,
                back.item.command,
                back.item.frame
            ),
            (it.x, it.y, it.z, it.command, it.frame)
        );
        assert_eq!((back.target_system, back.target_component), CLIENT);
    }
    // Legacy MISSION_REQUEST → MISSION_ITEM (float x/y).
    #[allow(deprecated)]
    let req = frame(&MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
        seq: 1,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    let out = h.send(req);
    let got = with_id(&out, 39);
    let r = Reader(&got[0].payload.bytes);
    assert_eq!((r.f32(16), r.f32(20)), (1.0, 0.5), "local x/y in metres");
    // Beyond the end: INVALID_SEQUENCE.
    let req = frame(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 9,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert_eq!(
        mission_acks(&h.send(req)),
        vec![(result::INVALID_SEQUENCE, 0, 0)]
    );
}

#[test]
fn clear_set_current_and_refusals() {
    let mut h = Harness::new();
    upload(&mut h, &plan());
    // MISSION_SET_CURRENT (superseded by the command, still sent by QGC) and DO_SET_MISSION_CURRENT.
    #[allow(deprecated)]
    let set_current = MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
        seq: 2,
        target_system: 1,
        target_component: 1,
    });
    let out = h.send(frame(&set_current));
    assert_eq!(h.veh.snap.mission.current_seq, 2);
    let Some((_, MavMessage::MISSION_CURRENT(c))) = decoded(&out)
        .into_iter()
        .find(|(_, m)| matches!(m, MavMessage::MISSION_CURRENT(_)))
    else {
        panic!()
    };
    assert_eq!(c.seq, 2);
    assert_eq!(
        acks(&h.send(cmd_long(224, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])))[0].result,
        mav_result::ACCEPTED
    );
    assert_eq!(h.veh.snap.mission.current_seq, 1);
    assert_eq!(
        acks(&h.send(cmd_long(224, [7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])))[0].result,
        mav_result::DENIED
    );
    // Refusals end the upload with the matching MISSION_ACK and keep the old plan.
    h.send(count_msg(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
    let out = h.send(item_frame(&item(0, cmd::NAV_WAYPOINT, 7, 0, 0, 0.0)));
    assert_eq!(mission_acks(&out), vec![(2, 0, 0)], "UNSUPPORTED_FRAME");
    h.send(count_msg(1, MavMissionType::MAV_MISSION_TYPE_MISSION));
    let out = h.send(item_frame(&item(0, 33_333, mframe::LOCAL_NED, 0, 0, 0.0)));
    assert_eq!(
        mission_acks(&out),
        vec![(result::UNSUPPORTED, 0, 0)],
        "a command id the dialect lacks"
    );
    let out = h.send(count_msg(5000, MavMissionType::MAV_MISSION_TYPE_MISSION));
    assert_eq!(mission_acks(&out), vec![(result::NO_SPACE, 0, 0)]);
    assert_eq!(h.core.mission_items().len(), 4);
    // The vehicle may refuse a plan.
    h.veh.accept_missions = false;
    let out = upload(&mut h, &plan()[..2]);
    assert_eq!(mission_acks(&out).last().map(|a| a.0), Some(result::DENIED));
    assert_eq!(h.core.mission_items().len(), 4);
    h.veh.accept_missions = true;
    // Clear.
    let out = h.send(frame(&MavMessage::MISSION_CLEAR_ALL(
        MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    )));
    assert_eq!(mission_acks(&out), vec![(result::ACCEPTED, 0, 0)]);
    assert!(h.core.mission_items().is_empty() && h.veh.mission.is_empty());
    // Count 0 is an immediate, accepted clear too.
    upload(&mut h, &plan());
    assert_eq!(
        mission_acks(&h.send(count_msg(0, MavMissionType::MAV_MISSION_TYPE_MISSION))),
        vec![(result::ACCEPTED, 0, 0)]
    );
    assert!(h.core.mission_items().is_empty());
}

#[test]
fn second_uploader_is_refused_while_busy_and_fence_is_stored_apart() {
    let mut h = Harness::new();
    let items = plan();
    h.send(count_msg(4, MavMissionType::MAV_MISSION_TYPE_MISSION));
    let other = RxFrame::from_message(
        255,
        190,
        &MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 1,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }),
    );
    let out = h.send(other);
    let r = Reader(&with_id(&out, 47)[0].payload.bytes);
    assert_eq!((r.u8(0), r.u8(2)), (255, result::ERROR));
    for it in &items {
        h.send(item_frame(it));
    }
    assert_eq!(
        h.core.mission_items().len(),
        4,
        "the first upload completed"
    );
    // A fence polygon (type 1) does not touch the mission.
    let mut v = item(0, 5001, mframe::GLOBAL_INT, 280_653_000, -806_236_000, 0.0);
    v.params = [4.0, 0.0, 0.0, 0.0];
    v.mission_type = MissionType::Fence;
    h.send(count_msg(1, MavMissionType::MAV_MISSION_TYPE_FENCE));
    let out = h.send(item_frame(&v));
    assert_eq!(mission_acks(&out)[0].0, result::ACCEPTED);
    assert_eq!(h.core.mission().items(MissionType::Fence).len(), 1);
    assert_eq!(h.core.mission_items().len(), 4);
    assert_eq!(
        h.veh.mission_updates, 1,
        "fence uploads do not reach the mission executor"
    );
}

#[test]
fn item_reached_is_reported_when_the_vehicle_reaches_it() {
    let mut h = Harness::new();
    upload(&mut h, &plan());
    h.veh.snap.mission.reached_seq = Some(1);
    h.veh.snap.mission.reached_count = 1;
    let out = h.poll();
    let reached: Vec<u16> = decoded(&out)
        .into_iter()
        .filter_map(|(_, m)| match m {
            MavMessage::MISSION_ITEM_REACHED(r) => Some(r.seq),
            _ => None,
        })
        .collect();
    assert_eq!(reached, vec![1]);
    assert!(with_id(&h.poll(), 46).is_empty(), "once per event");
}

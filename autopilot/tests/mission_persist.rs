//! The mission file and MISSION_ACK meaning durable: an upload is acknowledged only once the
//! save writer thread has the plan on disk; a write that fails answers MAV_MISSION_ERROR with a
//! STATUSTEXT naming the file and the OS error, and restores the plans (and the vehicle's
//! mission) that are on disk.

mod link_support;
mod save_hold;

use std::fs;

use autopilot::link::wire::Reader;
use autopilot::link::{CoreConfig, GeoPoint, Outgoing, RxFrame};
use autopilot::mission::{
    MissionFile, MissionItem, MissionLoad, MissionType, cmd, frame as mframe, plan_crc, result,
};
use autopilot::params::{ParamPersistence, ParamStore};
use link_support::*;
use mavlink_ext::airball::*;
use save_hold::{Hold, SETTLE, scratch};

fn waypoint(seq: u16, north_m: f64) -> MissionItem {
    let o = GeoPoint::FLORIDA_TECH;
    MissionItem {
        seq,
        frame: mframe::GLOBAL_RELATIVE_ALT_INT,
        command: cmd::NAV_WAYPOINT,
        current: u8::from(seq == 0),
        autocontinue: true,
        params: [0.0, 0.2, 0.0, f32::NAN],
        x: ((o.lat_deg + north_m / 111_111.0) * 1e7) as i32,
        y: (o.lon_deg * 1e7) as i32,
        z: 2.0,
        mission_type: MissionType::Mission,
    }
}

fn wire(items: &[MissionItem]) -> Vec<Vec<u8>> {
    items.iter().map(|i| i.encode_int(0, 0)).collect()
}

/// (result, mission_type, opaque_id) of MISSION_ACKs sent.
fn mission_acks(out: &[Outgoing]) -> Vec<(u8, u8, u32)> {
    out.iter()
        .filter(|o| o.payload.msg_id == 47)
        .map(|o| {
            let r = Reader(&o.payload.bytes);
            (r.u8(2), r.u8(3), r.u32(4))
        })
        .collect()
}

fn upload(h: &mut Harness, items: &[MissionItem]) -> Vec<Outgoing> {
    let mut out = h.send(frame(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    })));
    for it in items {
        h.now_us += 10_000;
        out.extend(h.send(RxFrame::from_raw(
            CLIENT.0,
            CLIENT.1,
            73,
            &it.encode_int(1, 1),
        )));
    }
    out
}

fn settle(h: &mut Harness) -> Vec<Outgoing> {
    assert!(h.core.settle_saves(SETTLE, &mut h.veh), "a save hung");
    h.poll()
}

/// A harness whose mission file is `<dir>/params.toml.mission`, written by `writer`.
fn harness(dir: &std::path::Path, writer: Option<autopilot::params::SaveWriter>) -> Harness {
    let mut h = Harness::with(
        CoreConfig::default(),
        ParamStore::new(),
        ParamPersistence::disabled(),
    );
    let path = dir.join("params.toml.mission");
    let origin = GeoPoint::FLORIDA_TECH;
    let (file, load) = match writer {
        Some(w) => MissionFile::open_with(path, &origin, 1e4, Ok(w)),
        None => MissionFile::open(path, &origin, 1e4),
    };
    assert!(matches!(load, MissionLoad::NoFile), "{load:?}");
    h.core.install_mission_file(file, None, &mut h.veh);
    h
}

fn stored(dir: &std::path::Path) -> Vec<MissionItem> {
    let (_, load) = MissionFile::open(
        dir.join("params.toml.mission"),
        &GeoPoint::FLORIDA_TECH,
        1e4,
    );
    match load {
        MissionLoad::Loaded(p) => p[0].clone(),
        other => panic!("{other:?}"),
    }
}

#[test]
fn an_upload_is_acknowledged_only_once_its_plan_is_on_disk() {
    let dir = scratch("mis-held");
    let (hold, writer) = Hold::new(&dir);
    let mut h = harness(&dir, Some(writer));
    let plan = vec![waypoint(0, 1.0), waypoint(1, 2.0)];
    hold.arm();
    let mut out = upload(&mut h, &plan);
    hold.wait_held();
    // In the vehicle at once (sim-time deterministic), but not acknowledged: not on disk yet.
    assert_eq!(wire(&h.veh.mission), wire(&plan));
    for _ in 0..5 {
        h.now_us += 4_000;
        out.extend(h.poll());
    }
    assert!(mission_acks(&out).is_empty(), "{:?}", mission_acks(&out));
    assert_eq!(h.core.mission().pending_acks(), 1);
    hold.release();
    let out = settle(&mut h);
    assert_eq!(
        mission_acks(&out),
        vec![(result::ACCEPTED, 0, plan_crc(&plan))]
    );
    assert_eq!(wire(&stored(&dir)), wire(&plan));
    assert_eq!(h.core.mission().stats().uploads_accepted, 1);
}

#[test]
fn an_upload_whose_write_fails_is_refused_and_the_plan_on_disk_kept() {
    let dir = scratch("mis-fail");
    let mut h = harness(&dir, None);
    let first = vec![waypoint(0, 1.0), waypoint(1, 2.0)];
    upload(&mut h, &first);
    let out = settle(&mut h);
    assert_eq!(
        mission_acks(&out),
        vec![(result::ACCEPTED, 0, plan_crc(&first))]
    );
    let good = fs::read_to_string(dir.join("params.toml.mission")).unwrap();
    // The next write cannot create its temporary file.
    fs::create_dir(dir.join(".params.toml.mission.tmp")).unwrap();
    let second = vec![waypoint(0, 5.0), waypoint(1, 6.0), waypoint(2, 7.0)];
    let mut out = upload(&mut h, &second);
    out.extend(settle(&mut h));
    assert_eq!(mission_acks(&out), vec![(result::ERROR, 0, 0)]);
    let t = texts(&out).join("");
    assert!(
        t.contains("Mission not saved")
            && t.contains(".params.toml.mission.tmp")
            && t.contains("os error"),
        "{t}"
    );
    // Memory, the vehicle and the file all hold the first plan.
    assert_eq!(wire(h.core.mission_items()), wire(&first));
    assert_eq!(wire(&h.veh.mission), wire(&first));
    assert_eq!(
        h.core.mission().plan_id(MissionType::Mission),
        plan_crc(&first)
    );
    assert_eq!(
        fs::read_to_string(dir.join("params.toml.mission")).unwrap(),
        good
    );
    assert_eq!(h.core.mission().file().stats().save_errors, 1);
    assert_eq!(h.core.mission().stats().uploads_failed, 1);
    // A clear that cannot be saved is refused as well.
    let mut out = h.send(frame(&MavMessage::MISSION_CLEAR_ALL(
        MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
        },
    )));
    out.extend(settle(&mut h));
    assert_eq!(mission_acks(&out), vec![(result::ERROR, 255, 0)]);
    assert_eq!(wire(h.core.mission_items()), wire(&first));
    // Cause removed: the next upload is saved and acknowledged.
    fs::remove_dir(dir.join(".params.toml.mission.tmp")).unwrap();
    upload(&mut h, &second);
    let out = settle(&mut h);
    assert_eq!(
        mission_acks(&out),
        vec![(result::ACCEPTED, 0, plan_crc(&second))]
    );
    assert_eq!(wire(&stored(&dir)), wire(&second));
}

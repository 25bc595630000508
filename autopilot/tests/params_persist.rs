//! Parameter persistence: save → reload, corrupt files kept and reported, atomic replacement,
//! and the acknowledgement meaning durable: a PARAM_VALUE leaves only once the save writer
//! thread has the value on disk, a set whose write fails is refused and rolled back, sets made
//! while a write is in flight coalesce into the next one.

mod link_support;
mod save_hold;

use std::fs;
use std::path::PathBuf;

use autopilot::link::wire::Writer;
use autopilot::link::{CoreConfig, Dest, Outgoing};
use autopilot::params::{
    LoadOutcome, ParamFileError, ParamPersistence, ParamStore, ParamValue, load_file, save_file,
};
use link_support::*;
use mavlink_ext::airball::MavMessage;
use save_hold::{Hold, SETTLE};

/// A fresh directory under the system temp dir (emptied at the start, kept after for debugging).
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("airball-h4-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// PARAM_SET `name` = `value` (REAL32) from the test client.
fn param_set(name: &[u8], value: f32) -> autopilot::link::RxFrame {
    let mut w = Writer::default();
    w.f32(value).u8(1).u8(1);
    let mut id = [0u8; 16];
    id[..name.len()].copy_from_slice(name);
    w.0.extend_from_slice(&id);
    w.u8(9);
    autopilot::link::RxFrame::from_raw(CLIENT.0, CLIENT.1, 23, &w.0)
}

#[test]
fn save_then_reload_round_trips_non_default_values() {
    let dir = scratch("roundtrip");
    let path = dir.join("params.toml");
    let mut s = ParamStore::new();
    s.set("COM_OF_LOSS_T", ParamValue::Float(0.35)).unwrap();
    s.set("NAV_DLL_ACT", ParamValue::Int32(2)).unwrap();
    s.set("SMC_ATT_K", ParamValue::Float(1.0e-3)).unwrap();
    s.set("HOME_LAT", ParamValue::Float(47.397_742)).unwrap();
    save_file(&path, &s).unwrap();
    let text = fs::read_to_string(&path).unwrap();
    assert!(
        text.contains("NAV_DLL_ACT = 2") && !text.contains("MIS_TAKEOFF_ALT"),
        "{text}"
    );
    let mut back = ParamStore::new();
    let report = load_file(&path, &mut back).unwrap();
    assert_eq!(report.applied, 4);
    assert_eq!(back, s, "bit-exact floats after the round trip");
    let (p, outcome) = ParamPersistence::open(&path, &mut ParamStore::new());
    assert!(matches!(outcome, LoadOutcome::Loaded(_)) && !p.is_blocked());
}

#[test]
fn bad_entries_are_reported_and_the_rest_applied() {
    let dir = scratch("entries");
    let path = dir.join("params.toml");
    fs::write(&path, "[params]\nCOM_OF_LOSS_T = 3.0\nNOT_A_PARAM = 1\nMIS_TAKEOFF_ALT = 500.0\nMAV_SYS_ID = \"x\"\n").unwrap();
    let mut s = ParamStore::new();
    let (_, outcome) = ParamPersistence::open(&path, &mut s);
    let LoadOutcome::Loaded(r) = outcome else {
        panic!("{outcome:?}")
    };
    assert_eq!(r.applied, 1);
    assert_eq!(r.unknown, vec!["NOT_A_PARAM".to_owned()]);
    assert_eq!(r.rejected.len(), 2);
    assert_eq!(s.get_f32("COM_OF_LOSS_T"), Some(3.0));
    assert_eq!(
        s.get_f32("MIS_TAKEOFF_ALT"),
        Some(2.5),
        "out-of-range entry keeps the default"
    );
}

/// Wait for every write in flight or due, then one poll: what it sent.
fn settle(h: &mut Harness) -> Vec<Outgoing> {
    assert!(h.core.settle_saves(SETTLE, &mut h.veh), "a save hung");
    h.poll()
}

/// (destination, name, value) of the PARAM_VALUEs sent (REAL32 parameters).
fn values(out: &[Outgoing]) -> Vec<(Dest, String, f32)> {
    decoded(out)
        .into_iter()
        .filter_map(|(d, m)| match m {
            MavMessage::PARAM_VALUE(v) => Some((
                d,
                v.param_id.to_str().unwrap_or("?").to_owned(),
                v.param_value,
            )),
            _ => None,
        })
        .collect()
}

fn on_disk(path: &std::path::Path) -> ParamStore {
    let mut back = ParamStore::new();
    load_file(path, &mut back).expect("parameter file readable");
    back
}

#[test]
fn corrupt_file_keeps_defaults_is_reported_and_never_overwritten() {
    let dir = scratch("corrupt");
    let path = dir.join("params.toml");
    let garbage = "[params\nCOM_OF_LOSS_T = = 3\n\u{0}\u{1}";
    fs::write(&path, garbage).unwrap();
    let mut s = ParamStore::new();
    let (persistence, outcome) = ParamPersistence::open(&path, &mut s);
    assert!(
        matches!(outcome, LoadOutcome::Failed(ParamFileError::Corrupt { .. })),
        "{outcome:?}"
    );
    assert!(persistence.is_blocked());
    assert_eq!(s, ParamStore::new(), "defaults kept");
    // A ground station changes a parameter: refused (it could not be saved), the default
    // echoed, reported, file untouched.
    let mut h = Harness::with(CoreConfig::default(), s, persistence);
    let mut w = Writer::default();
    w.f32(2.0).u8(1).u8(1);
    let mut id = [0u8; 16];
    id[..13].copy_from_slice(b"COM_OF_LOSS_T");
    w.0.extend_from_slice(&id);
    w.u8(9);
    let out = h.send(autopilot::link::RxFrame::from_raw(
        CLIENT.0, CLIENT.1, 23, &w.0,
    ));
    assert_eq!(h.core.params().get_f32("COM_OF_LOSS_T"), Some(1.0));
    assert!(h.veh.param_changes.is_empty(), "the vehicle never saw it");
    assert!(
        texts(&out).iter().any(|t| t.contains("not saving")),
        "{:?}",
        texts(&out)
    );
    assert_eq!(
        values(&out),
        vec![(Dest::Link(0), "COM_OF_LOSS_T".to_owned(), 1.0)]
    );
    assert_eq!(fs::read_to_string(&path).unwrap(), garbage);
    assert_eq!(h.core.param_protocol().persistence().stats().blocked, 1);
    assert_eq!(h.core.param_protocol().stats().set_unsaved, 1);
}

#[test]
fn changes_through_the_protocol_persist() {
    let dir = scratch("protocol");
    let path = dir.join("params.toml");
    let mut s = ParamStore::new();
    let (persistence, outcome) = ParamPersistence::open(&path, &mut s);
    assert!(matches!(outcome, LoadOutcome::NoFile));
    let mut h = Harness::with(CoreConfig::default(), s, persistence);
    h.send(param_set(b"MIS_TAKEOFF_ALT", 4.0));
    let out = settle(&mut h);
    assert_eq!(
        values(&out),
        vec![(Dest::All, "MIS_TAKEOFF_ALT".to_owned(), 4.0)]
    );
    assert_eq!(on_disk(&path).get_f32("MIS_TAKEOFF_ALT"), Some(4.0));
}

#[test]
fn save_is_atomic_temp_then_rename() {
    let dir = scratch("atomic");
    let path = dir.join("params.toml");
    let mut s = ParamStore::new();
    s.set("COM_OF_LOSS_T", ParamValue::Float(5.0)).unwrap();
    save_file(&path, &s).unwrap();
    let good = fs::read_to_string(&path).unwrap();
    // Success leaves no temp file behind.
    let names: Vec<String> = fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["params.toml".to_owned()]);
    // Make the temp file impossible to create (a directory sits at its path): the save fails
    // and the previous file is intact — it is never truncated in place.
    fs::create_dir(dir.join(".params.toml.tmp")).unwrap();
    s.set("COM_OF_LOSS_T", ParamValue::Float(7.0)).unwrap();
    assert!(save_file(&path, &s).is_err());
    assert_eq!(fs::read_to_string(&path).unwrap(), good);
    fs::remove_dir(dir.join(".params.toml.tmp")).unwrap();
    save_file(&path, &s).unwrap();
    let mut back = ParamStore::new();
    load_file(&path, &mut back).unwrap();
    assert_eq!(back.get_f32("COM_OF_LOSS_T"), Some(7.0));
}

#[test]
fn a_burst_of_sets_in_one_poll_is_written_once_and_acknowledged_after_the_write() {
    let dir = scratch("burst");
    let path = dir.join("params.toml");
    let mut s = ParamStore::new();
    let (persistence, _) = ParamPersistence::open(&path, &mut s);
    let mut h = Harness::with(CoreConfig::default(), s, persistence);
    let frames = vec![
        (0, param_set(b"MIS_TAKEOFF_ALT", 4.0)),
        (0, param_set(b"COM_OF_LOSS_T", 0.5)),
        (0, param_set(b"MPC_LAND_SPEED", 0.4)),
    ];
    h.core.step(h.now_us, &frames, &mut h.veh);
    // In effect at once (the vehicle saw it in this poll), acknowledged only when on disk.
    assert_eq!(h.core.params().get_f32("COM_OF_LOSS_T"), Some(0.5));
    assert_eq!(h.veh.param_changes.len(), 3);
    assert_eq!(h.core.param_protocol().pending_acks(), 3);
    let out = settle(&mut h);
    assert_eq!(
        h.core.param_protocol().persistence().stats().saves,
        1,
        "three accepted sets, one file write"
    );
    assert_eq!(values(&out).len(), 3, "{:?}", values(&out));
    let back = on_disk(&path);
    assert_eq!(back.get_f32("MIS_TAKEOFF_ALT"), Some(4.0));
    assert_eq!(back.get_f32("COM_OF_LOSS_T"), Some(0.5));
    assert_eq!(back.get_f32("MPC_LAND_SPEED"), Some(0.4));
    // A poll with no change writes nothing.
    h.poll();
    settle(&mut h);
    assert_eq!(h.core.param_protocol().persistence().stats().saves, 1);
}

#[test]
fn a_set_whose_write_fails_is_refused_rolled_back_and_explained() {
    let dir = scratch("fails");
    let path = dir.join("params.toml");
    let mut s = ParamStore::new();
    let (persistence, _) = ParamPersistence::open(&path, &mut s);
    let mut h = Harness::with(CoreConfig::default(), s, persistence);
    h.send(param_set(b"MIS_TAKEOFF_ALT", 4.0));
    settle(&mut h);
    let good = fs::read_to_string(&path).unwrap();
    // The temporary file cannot be created (a directory sits at its path; this fails for
    // root too, unlike a read-only directory).
    fs::create_dir(dir.join(".params.toml.tmp")).unwrap();
    h.send(param_set(b"MIS_TAKEOFF_ALT", 5.0));
    assert_eq!(
        h.core.params().get_f32("MIS_TAKEOFF_ALT"),
        Some(5.0),
        "tentative"
    );
    let changes_before = h.veh.param_changes.len();
    let out = settle(&mut h);
    // Refused: the value on disk echoed to the requester, nothing broadcast as accepted.
    assert_eq!(
        values(&out),
        vec![(Dest::Link(0), "MIS_TAKEOFF_ALT".to_owned(), 4.0)]
    );
    let t = texts(&out).join("");
    assert!(
        t.contains("not saved") && t.contains(".params.toml.tmp") && t.contains("os error"),
        "{t}"
    );
    // Rolled back in memory and in the vehicle; the file is what it was.
    assert_eq!(h.core.params().get_f32("MIS_TAKEOFF_ALT"), Some(4.0));
    assert_eq!(
        h.veh.param_changes[changes_before..],
        ["MIS_TAKEOFF_ALT".to_owned()]
    );
    assert_eq!(fs::read_to_string(&path).unwrap(), good);
    let p = h.core.param_protocol();
    assert_eq!(
        (p.stats().set_unsaved, p.persistence().stats().save_errors),
        (1, 1)
    );
    // And in the 1 Hz loop-health report: one write done, one failed, one set refused.
    let health: Vec<(String, i32)> = decoded(&h.advance(1_100_000, 100_000))
        .into_iter()
        .filter_map(|(d, m)| match m {
            MavMessage::NAMED_VALUE_INT(v) if d == Dest::Link(0) => {
                Some((v.name.to_str().unwrap_or("?").to_owned(), v.value))
            }
            _ => None,
        })
        .collect();
    for want in [("SAVE_OK", 1), ("SAVE_FAIL", 1), ("PRM_REFUSE", 1)] {
        assert!(
            health.iter().any(|(n, v)| (n.as_str(), *v) == want),
            "{want:?} not in {health:?}"
        );
    }
    // The cause removed, the next set is saved and acknowledged.
    fs::remove_dir(dir.join(".params.toml.tmp")).unwrap();
    h.send(param_set(b"MIS_TAKEOFF_ALT", 6.0));
    let out = settle(&mut h);
    assert_eq!(
        values(&out),
        vec![(Dest::All, "MIS_TAKEOFF_ALT".to_owned(), 6.0)]
    );
    assert_eq!(on_disk(&path).get_f32("MIS_TAKEOFF_ALT"), Some(6.0));
}

#[test]
fn a_parameter_path_in_a_missing_directory_refuses_every_set() {
    let dir = scratch("nodir");
    // The parent is a regular file: ENOTDIR for everyone, root included.
    fs::write(dir.join("plain"), b"").unwrap();
    let path = dir.join("plain").join("params.toml");
    let mut s = ParamStore::new();
    let (persistence, outcome) = ParamPersistence::open(&path, &mut s);
    assert!(matches!(outcome, LoadOutcome::NoFile), "{outcome:?}");
    let mut h = Harness::with(CoreConfig::default(), s, persistence);
    h.send(param_set(b"COM_OF_LOSS_T", 2.0));
    let out = settle(&mut h);
    assert_eq!(
        values(&out),
        vec![(Dest::Link(0), "COM_OF_LOSS_T".to_owned(), 1.0)]
    );
    assert!(
        texts(&out).join("").contains("Not a directory"),
        "{:?}",
        texts(&out)
    );
    assert_eq!(h.core.params().get_f32("COM_OF_LOSS_T"), Some(1.0));
    assert_eq!(
        h.veh.offboard_loss_s, 1.0,
        "the vehicle has the default back"
    );
}

#[test]
fn an_empty_parameter_file_is_an_empty_table_and_saves_work_after_it() {
    let dir = scratch("empty");
    let path = dir.join("params.toml");
    for text in ["", "\n  \n", "# nothing yet\n"] {
        fs::write(&path, text).unwrap();
        let mut s = ParamStore::new();
        let (persistence, outcome) = ParamPersistence::open(&path, &mut s);
        assert!(
            matches!(outcome, LoadOutcome::Loaded(ref r) if r.applied == 0),
            "{text:?}: {outcome:?}"
        );
        assert!(!persistence.is_blocked(), "{text:?}");
        assert_eq!(s, ParamStore::new());
        let mut h = Harness::with(CoreConfig::default(), s, persistence);
        h.send(param_set(b"MIS_TAKEOFF_ALT", 4.0));
        let out = settle(&mut h);
        assert_eq!(values(&out).len(), 1, "{text:?}: acknowledged");
        assert_eq!(on_disk(&path).get_f32("MIS_TAKEOFF_ALT"), Some(4.0));
    }
    // A file with other tables but no [params] is still not ours to overwrite.
    fs::write(&path, "[mission]\nx = 1\n").unwrap();
    let (p, outcome) = ParamPersistence::open(&path, &mut ParamStore::new());
    assert!(p.is_blocked(), "{outcome:?}");
}

#[test]
fn sets_during_a_held_write_are_not_acknowledged_and_coalesce_into_one_write() {
    let dir = scratch("held");
    let path = dir.join("params.toml");
    let (hold, writer) = Hold::new(&dir);
    let mut s = ParamStore::new();
    let (persistence, _) = ParamPersistence::open_with(&path, &mut s, Ok(writer));
    let mut h = Harness::with(CoreConfig::default(), s, persistence);
    hold.arm();
    h.send(param_set(b"MIS_TAKEOFF_ALT", 4.0));
    let tmp = hold.wait_held();
    // The write is inside its window: temporary written and fsynced, not renamed.
    assert!(
        fs::read_to_string(&tmp)
            .unwrap()
            .contains("MIS_TAKEOFF_ALT = 4.0")
    );
    assert!(!path.exists());
    // While it is held, polls go on, nothing is acknowledged, and later sets wait.
    let mut out = Vec::new();
    for (name, v) in [
        (&b"COM_OF_LOSS_T"[..], 0.5),
        (b"MPC_LAND_SPEED", 0.4),
        (b"COM_OF_LOSS_T", 0.6),
    ] {
        h.now_us += 4_000;
        out.extend(h.send(param_set(name, v)));
        out.extend(h.poll());
    }
    assert!(
        values(&out).is_empty(),
        "acknowledged before durable: {:?}",
        values(&out)
    );
    assert_eq!(h.core.param_protocol().pending_acks(), 4);
    assert_eq!(
        h.core.params().get_f32("COM_OF_LOSS_T"),
        Some(0.6),
        "in effect"
    );
    hold.release();
    let out = settle(&mut h);
    // All four acknowledged in order; two writes: the held one and one for the three sets
    // made while it was in flight.
    let names: Vec<(String, f32)> = values(&out).into_iter().map(|(_, n, v)| (n, v)).collect();
    assert_eq!(
        names,
        vec![
            ("MIS_TAKEOFF_ALT".to_owned(), 4.0),
            ("COM_OF_LOSS_T".to_owned(), 0.5),
            ("MPC_LAND_SPEED".to_owned(), 0.4),
            ("COM_OF_LOSS_T".to_owned(), 0.6),
        ]
    );
    assert_eq!(h.core.param_protocol().persistence().stats().saves, 2);
    let back = on_disk(&path);
    assert_eq!(back.get_f32("COM_OF_LOSS_T"), Some(0.6));
    assert_eq!(back.get_f32("MPC_LAND_SPEED"), Some(0.4));
    assert!(!tmp.exists());
}

//! Parameter persistence: save → reload, corrupt files kept and reported, atomic replacement.

mod link_support;

use std::fs;
use std::path::PathBuf;

use autopilot::link::CoreConfig;
use autopilot::link::wire::Writer;
use autopilot::params::{
    LoadOutcome, ParamFileError, ParamPersistence, ParamStore, ParamValue, load_file, save_file,
};
use link_support::*;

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
    // A ground station changes a parameter: applied in memory, reported, file untouched.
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
    assert_eq!(h.core.params().get_f32("COM_OF_LOSS_T"), Some(2.0));
    assert!(
        texts(&out).iter().any(|t| t.contains("not saving")),
        "{:?}",
        texts(&out)
    );
    assert_eq!(fs::read_to_string(&path).unwrap(), garbage);
    assert_eq!(h.core.param_protocol().persistence().stats().blocked, 1);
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
    let mut back = ParamStore::new();
    load_file(&path, &mut back).unwrap();
    assert_eq!(back.get_f32("MIS_TAKEOFF_ALT"), Some(4.0));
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
fn a_burst_of_sets_in_one_poll_is_written_once_before_it_is_acknowledged() {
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
    let saves = h.core.param_protocol().persistence().stats().saves;
    assert_eq!(saves, 1, "three accepted sets, one file write");
    // The acknowledgements are still queued: the values were on disk before they could leave.
    let acks = h.core.outbox().drain().count();
    assert!(acks >= 3, "{acks} PARAM_VALUEs queued");
    let mut back = ParamStore::new();
    load_file(&path, &mut back).unwrap();
    assert_eq!(back.get_f32("MIS_TAKEOFF_ALT"), Some(4.0));
    assert_eq!(back.get_f32("COM_OF_LOSS_T"), Some(0.5));
    assert_eq!(back.get_f32("MPC_LAND_SPEED"), Some(0.4));
    // A poll with no change writes nothing.
    h.poll();
    assert_eq!(h.core.param_protocol().persistence().stats().saves, 1);
}

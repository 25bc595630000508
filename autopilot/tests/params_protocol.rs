//! The parameter protocol: list streaming, reads, sets with validation, bytewise encoding.

mod link_support;

use autopilot::link::wire::Writer;
use autopilot::link::{Dest, RxFrame};
use autopilot::params::{ParamStore, ParamValue, params, wire_type};
use link_support::*;
use mavlink_ext::airball::*;

fn values(out: &[autopilot::link::Outgoing]) -> Vec<(Dest, PARAM_VALUE_DATA)> {
    decoded(out)
        .into_iter()
        .filter_map(|(d, m)| match m {
            MavMessage::PARAM_VALUE(v) => Some((d, v)),
            _ => None,
        })
        .collect()
}

fn set(name: &str, value: f32, t: u8) -> RxFrame {
    // By hand: param_type may be a value the dialect enum lacks.
    let mut w = Writer::default();
    w.f32(value).u8(1).u8(1);
    let mut id = [0u8; 16];
    id[..name.len()].copy_from_slice(name.as_bytes());
    w.0.extend_from_slice(&id);
    w.u8(t);
    RxFrame::from_raw(CLIENT.0, CLIENT.1, 23, &w.0)
}

fn read(name: &str, index: i16) -> RxFrame {
    frame(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: index,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
    }))
}

#[test]
fn request_list_streams_every_parameter_once_paced() {
    let mut h = Harness::new();
    let n = ParamStore::new().len();
    assert!(n > 50, "registry has {n}");
    let first = h.send(frame(&MavMessage::PARAM_REQUEST_LIST(
        PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 0,
        },
    )));
    let burst = values(&first).len();
    assert!(
        burst > 0 && burst < n,
        "paced, not one burst ({burst} of {n})"
    );
    let rest = h.advance(1_000_000, 4_000);
    let mut seen = vec![0u32; n];
    for (dest, v) in values(&first).into_iter().chain(values(&rest)) {
        assert_eq!(dest, Dest::Link(0), "list goes back on the requesting link");
        assert_eq!(usize::from(v.param_count), n);
        seen[usize::from(v.param_index)] += 1;
        let def = &params()[usize::from(v.param_index)];
        assert_eq!(v.param_id.to_str().unwrap(), def.name);
    }
    assert!(
        seen.iter().all(|&c| c == 1),
        "each index exactly once: {seen:?}"
    );
    // Streamed within the first ~50 ms of sim time, by PX4-like pacing.
    assert!(h.core.param_protocol().stats().values_sent as usize == n);
}

#[test]
fn read_by_name_and_index_with_bytewise_ints() {
    let mut h = Harness::new();
    let v = values(&h.send(read("MIS_TAKEOFF_ALT", -1)));
    assert_eq!(v.len(), 1);
    let (_, p) = &v[0];
    assert_eq!(
        (p.param_value, p.param_type),
        (2.5, MavParamType::MAV_PARAM_TYPE_REAL32)
    );
    let idx = ParamStore::new().index_of("MIS_TAKEOFF_ALT").unwrap();
    assert_eq!(usize::from(p.param_index), idx, "real index in the reply");
    // By index (name ignored): SYS_AUTOSTART is an INT32 sent bytewise.
    let i = ParamStore::new().index_of("SYS_AUTOSTART").unwrap() as i16;
    let (_, p) = values(&h.send(read("", i))).remove(0);
    assert_eq!(p.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
    assert_eq!(
        p.param_value.to_bits(),
        52000,
        "bytewise: the int's bytes in the float"
    );
    assert_eq!(p.param_id.to_str().unwrap(), "SYS_AUTOSTART");
    // Unknown name / index: no reply, counted.
    assert!(values(&h.send(read("NO_SUCH_PARAM", -1))).is_empty());
    assert!(values(&h.send(read("", 30_000))).is_empty());
    assert_eq!(h.core.param_protocol().stats().read_unknown, 2);
}

#[test]
fn set_accepts_valid_values_and_answers_refusals_with_the_old_value() {
    let mut h = Harness::new();
    // Valid float: broadcast to every link, the vehicle is told.
    let out = h.send(set("COM_OF_LOSS_T", 2.5, wire_type::REAL32));
    let v = values(&out);
    assert_eq!(v.len(), 1);
    assert_eq!((v[0].0, v[0].1.param_value), (Dest::All, 2.5));
    assert_eq!(h.veh.param_changes, vec!["COM_OF_LOSS_T".to_owned()]);
    assert_eq!(h.veh.offboard_loss_s, 2.5);
    assert_eq!(h.core.params().get_f32("COM_OF_LOSS_T"), Some(2.5));
    // Out of range: old value back to the requester, STATUSTEXT, counted.
    let out = h.send(set("COM_OF_LOSS_T", 100.0, wire_type::REAL32));
    let v = values(&out);
    assert_eq!((v[0].0, v[0].1.param_value), (Dest::Link(0), 2.5));
    assert!(texts(&out)[0].contains("out of range"));
    // Wrong type: 1.5 for an INT32 parameter, and INT32 wire type for a float parameter.
    let v = values(&h.send(set("MAV_SYS_ID", 1.5, wire_type::REAL32)));
    assert_eq!(v[0].1.param_value.to_bits(), 1);
    let v = values(&h.send(set("COM_OF_LOSS_T", f32::from_bits(3), wire_type::INT32)));
    assert_eq!(v[0].1.param_value, 2.5);
    // param_type 0 is not a MAV_PARAM_TYPE at all: still answered.
    let v = values(&h.send(set("COM_OF_LOSS_T", 3.0, 0)));
    assert_eq!(v[0].1.param_value, 2.5);
    let s = h.core.param_protocol().stats();
    assert_eq!(
        (s.sets_accepted, s.set_out_of_range, s.set_wrong_type),
        (1, 1, 3)
    );
    assert_eq!(
        h.veh.param_changes.len(),
        1,
        "refusals do not notify the vehicle"
    );
    // Integers: pymavlink sends REAL32 3.0 (C-cast), MAVProxy sends bytewise INT32.
    h.send(set("NAV_DLL_ACT", 3.0, wire_type::REAL32));
    assert_eq!(h.core.params().get_i32("NAV_DLL_ACT"), Some(3));
    let (_, p) = values(&h.send(set("NAV_DLL_ACT", f32::from_bits(5), wire_type::INT32))).remove(0);
    assert_eq!(
        h.core.params().get("NAV_DLL_ACT"),
        Some(ParamValue::Int32(5))
    );
    assert_eq!(
        (p.param_value.to_bits(), p.param_type),
        (5, MavParamType::MAV_PARAM_TYPE_INT32)
    );
    // Unknown name: nothing to echo, a STATUSTEXT instead.
    let out = h.send(set("NOPE", 1.0, wire_type::REAL32));
    assert!(values(&out).is_empty() && texts(&out)[0].contains("unknown parameter"));
}

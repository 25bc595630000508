//! The Air-Ball MAVLink dialect.
//!
//! `message_definitions/airball.xml` includes `common.xml` (vendored beside it with
//! `standard.xml` and `minimal.xml`) and adds the Air-Ball messages: actuator status, controller
//! status, a full 6-DOF pose setpoint, and the `MAV_CMD_AIRBALL_NAV_POSE` mission command.
//! `build.rs` generates the Rust types with `mavlink-bindgen` (MAVLink 2 extension fields on).
//! The Python tests generate their pymavlink module from the same XML, so nothing drifts.

#![allow(missing_docs, clippy::all, unused_imports)]

#[allow(
    missing_docs,
    clippy::all,
    clippy::unwrap_used,
    non_camel_case_types,
    unused,
    deprecated
)]
mod generated {
    include!(concat!(env!("OUT_DIR"), "/mod.rs"));
}

pub use generated::*;

pub mod seal;
pub use mavlink_core::*;

/// Path of the dialect XML, for tools that generate bindings of their own (pymavlink).
pub const DIALECT_XML: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/message_definitions/airball.xml"
);

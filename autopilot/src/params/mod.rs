//! Parameters: the registry of every tunable ([`params()`]), the live values ([`ParamStore`]),
//! their atomic file persistence ([`ParamPersistence`], written off the control loop by the
//! [`SaveWriter`] thread) and the MAVLink parameter protocol
//! ([`ParamProtocol`], PX4 flavour with bytewise integer encoding).
//!
//! The vehicle loop reads values with [`ParamStore::get_f32`] / [`ParamStore::get_i32`] and
//! maps them into its `Copy` configs; [`crate::link::VehicleApi::param_changed`] tells it when
//! a ground station changed one.

mod encode;
mod persist;
mod protocol;
mod registry;
mod store;
mod writer;

pub use encode::{decode_set, encode_bytewise, wire_type};
pub use persist::{
    LoadOutcome, LoadReport, ParamFileError, ParamPersistence, PersistStats, load_file, render,
    save_file, write_atomic, write_atomic_mode,
};
pub use protocol::{ParamProtocol, ParamStats, ParamStreamConfig, param_name};
pub use registry::{BASE_PARAMS, ParamDef, ParamKind, params};
pub use store::{ParamError, ParamStore, ParamValue};
pub use writer::{Done, HOLD_ENV, QUEUE_DEPTH, Render, SaveSlot, SaveWriter, SubmitError};

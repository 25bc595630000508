//! Missions: the MAVLink mission protocol (upload, download, clear, set current) and the
//! stored plans the onboard executor flies.
//!
//! [`MissionProtocol`] is a pure state machine driven by [`crate::link::GcsServer`] with vehicle
//! time; [`MissionItem`] keeps each item in its MISSION_ITEM_INT wire form (downloads return
//! exactly what was uploaded) and offers typed views ([`MissionItem::position_ned`],
//! [`MissionItem::attitude`]) for execution. See `protocol` for the behaviour and its sources.

mod item;
mod persist;
mod protocol;

pub use item::{ItemError, ItemMsg, MissionItem, MissionType, cmd, frame, plan_crc};
pub use persist::{MissionFile, MissionFileStats, MissionLoad, Plans, mission_path_for_params};
pub use protocol::{MissionConfig, MissionProtocol, MissionStats, result};

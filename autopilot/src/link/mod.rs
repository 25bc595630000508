//! MAVLink links to ground stations and APIs, persona `px4` (reference/mavlink_compat.md §0–§10).
//!
//! Architecture: the vehicle loop is synchronous and runs on vehicle (sim) time, so the links are
//! too. [`GcsServer::poll`] drains non-blocking UDP sockets, hands every frame to the pure
//! protocol core ([`GcsCore`]), and sends what the core queued plus the telemetry due at `now_us`.
//! All protocol logic — commands, parameters, missions, offboard setpoints, telemetry rates — is
//! in the core and is tested without sockets against [`FakeVehicle`].
//!
//! The vehicle side of the contract is [`VehicleApi`] (what the links ask for) and
//! [`VehicleSnapshot`] (what they report).
//!
//! What a client sees (PX4 SITL behaviour):
//! - HEARTBEAT at 1 Hz from sysid 1+i / compid 1, autopilot PX4 (12), type HEXAROTOR (13),
//!   CUSTOM_MODE_ENABLED always, PX4 `custom_mode` encoding, plus one at once on every arming,
//!   mode or status change; sent unsolicited to the default remote before any peer appears.
//! - MAVLink 2 out (own sequence per link), v1 and v2 in; frames with a bad CRC, unknown ids
//!   and garbage are counted ([`RxStats`]), never silently lost: a COMMAND whose id the dialect
//!   lacks is still answered UNSUPPORTED.
//! - MAVLink 2 signing ([`signing`], policy in [`ingress`]): SETUP_SIGNING from the trusted
//!   link, every frame signed while a key is set, MAV_SIGN_CFG for unsigned frames, key and
//!   timestamp persisted ([`signing_store`]); SYSID_ENFORCE/SYSID_MYGCS for writes.
//! - Bounded ingress: at most [`RxBudget`] per link per poll and
//!   [`CoreConfig::max_frames_per_datagram`] per datagram, so a flood cannot starve the control
//!   loop; loop health (deadline misses, deferred reads, refusals) as NAMED_VALUE_INT.
//! - COMMAND_LONG/INT and SET_MODE → COMMAND_ACK to the sender; PARAM_* with bytewise ints;
//!   MISSION_* upload/download/clear/set-current for mission, fence and rally; PING, TIMESYNC,
//!   FTP NAK; telemetry at PX4's default rates, changed by SET_MESSAGE_INTERVAL.

mod commands;
mod core;
mod egress;
mod failure;
mod fake;
pub mod fuzzing;
pub mod geo;
pub mod ingress;
pub mod outbox;
mod pace;
#[cfg(test)]
mod security_tests;
mod server;
mod services;
pub mod setpoint;
pub mod signing;
pub mod signing_store;
pub mod streams;
pub mod telemetry;
mod udp;
pub mod vehicle;
pub mod wire;

pub use commands::{CommandIn, decode_mode, mav_cmd, mav_result};
pub use core::{CommandStats, CoreConfig, GcsCore, LinkState, RxStats};
pub use fake::FakeVehicle;
pub use geo::GeoPoint;
pub use ingress::{RxBudget, SetupLink};
pub use outbox::{Dest, LinkId, Outbox, Outgoing};
pub use server::{BindError, GcsServer, LinkConfig};
pub use setpoint::{
    AttitudeSetpoint, Axes, OffboardSetpoint, OffboardStats, PoseSetpoint, Refusal, SetpointFrame,
    SetpointLimits, TrajectorySetpoint,
};
pub use signing::{SecretKey, Signing};
pub use signing_store::{SigningLoad, SigningStore, StoredSigning};
pub use streams::LinkKind;
pub use udp::{TxStats, UdpEndpoint};
pub use vehicle::{
    ActuatorStatus, BatteryState, CommandResult, ControllerStatus, GpsState, HomeRequest,
    LandedState, MissionProgress, MissionRunState, PlantAck, PlantCommand, Px4Mode, SensorBits,
    SensorHealth, Severity, StatusText, SystemStatus, VehicleApi, VehicleCommand, VehicleSnapshot,
};
pub use wire::{FrameError, ParsedFrame, Payload, RxFrame};

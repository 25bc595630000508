//! The plant link: lockstep HIL exchange with the simulator or the vehicle's I/O board.
//!
//! The protocol is PX4's "Simulator MAVLink API" (reference/mavlink_compat.md §14.1): the
//! simulator listens on TCP 4560 + instance and the autopilot connects as the client
//! (`--sim tcp:HOST:PORT`); on the vehicle an I/O board speaks the same messages over a serial
//! port (`--io serial:DEVICE:BAUD`). Per lockstep frame the plant sends, in order, HIL_GPS (when
//! due), ODOMETRY (motion capture, when due), AIRBALL_ACTUATOR_STATUS and HIL_SENSOR last; the
//! HIL_SENSOR `time_usec` is the autopilot's clock. The autopilot answers every frame with one
//! HIL_ACTUATOR_CONTROLS (lockstep flag), and the plant steps.
//!
//! - [`spec`]: [`PlantSpec`], parsed from the command-line strings;
//! - [`geo`]: [`Home`] and the flat-earth map from HIL_GPS to local NED;
//! - [`convert`]: message ↔ sample conversions (pure);
//! - [`link`]: [`PlantLink`], the connection with `recv_frame` / `send_actuators`.

pub mod convert;
pub mod geo;
pub mod link;
pub mod spec;
mod transport;

use std::time::Duration;

pub use geo::Home;
pub use link::{PlantCounters, PlantLink, PlantLinkConfig};
pub use spec::{PlantSpec, SpecError};

/// What can go wrong on the plant link.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// The transport could not be opened.
    #[error("plant link {spec}: cannot connect: {reason}")]
    Connect {
        /// The spec being opened.
        spec: String,
        /// The OS's or driver's reason.
        reason: String,
    },
    /// The simulator did not accept a connection within the connect timeout.
    #[error("plant link {spec}: no simulator after {waited:?} ({reason})")]
    ConnectTimeout {
        /// The spec being opened.
        spec: String,
        /// How long we tried.
        waited: Duration,
        /// The last connection error.
        reason: String,
    },
    /// The peer closed the link or the transport failed; call [`PlantLink::reconnect`].
    #[error("plant link disconnected: {0}")]
    Disconnected(String),
    /// No complete frame within the receive timeout; the link is still usable.
    #[error("plant link: no frame within the receive timeout")]
    Timeout,
    /// A frame arrived with non-finite sensor values and was refused: treat it as a sensor
    /// dropout (still answer with actuator outputs at `time_us` to keep the lockstep going).
    #[error("plant link: frame at {time_us} µs refused (non-finite sensor values)")]
    InvalidFrame {
        /// The refused frame's time [µs].
        time_us: u64,
    },
    /// `reconnect` on a link built from an already open stream.
    #[error("plant link: opened from a stream, it cannot reconnect by itself")]
    NotReconnectable,
}

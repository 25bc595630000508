//! Ports of one instance (DESIGN §1), all on 127.0.0.1, as the Python harness
//! (`tests/harness/processes.py`) and PX4 SITL number them.

use std::net::{Ipv4Addr, SocketAddr};

/// Largest instance number the simulator accepts.
pub const MAX_INSTANCE: u16 = 99;

/// The ports of instance `i`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ports {
    /// Instance number (0..=99).
    pub instance: u16,
}

fn localhost(port: u16) -> SocketAddr {
    (Ipv4Addr::LOCALHOST, port).into()
}

impl Ports {
    /// Ports of `instance`.
    pub fn new(instance: u16) -> Self {
        Self { instance }
    }

    /// Simulator TCP port the autopilot connects to: 4560+i.
    pub fn sim_tcp(&self) -> u16 {
        4560 + self.instance
    }

    /// Ground-truth UDP port the simulator sends to: 19410+i.
    pub fn truth_udp(&self) -> u16 {
        19410 + self.instance
    }

    /// Autopilot's own API-link port: 14580+i.
    pub fn api_local(&self) -> u16 {
        14580 + self.instance
    }

    /// Where the autopilot sends its API link, and where a ground station listens
    /// (MAVSDK's `udpin://0.0.0.0:14540`): 14540+i.
    pub fn api_remote(&self) -> u16 {
        14540 + self.instance
    }

    /// Autopilot's own GCS-link port: 18570+i.
    pub fn gcs_local(&self) -> u16 {
        18570 + self.instance
    }

    /// Where the autopilot's GCS link goes by default (every instance, as PX4): 14550.
    pub fn gcs_default(&self) -> u16 {
        14550
    }

    /// A per-instance GCS port for tests (14450+i), so a test never hears another instance.
    pub fn gcs_isolated(&self) -> u16 {
        14450 + self.instance
    }

    /// Socket address the runner binds for the API link.
    pub fn api_listen_addr(&self) -> SocketAddr {
        localhost(self.api_remote())
    }

    /// The autopilot's API-link address (until a datagram tells otherwise).
    pub fn api_vehicle_addr(&self) -> SocketAddr {
        localhost(self.api_local())
    }

    /// Socket address the runner binds for ground truth.
    pub fn truth_listen_addr(&self) -> SocketAddr {
        localhost(self.truth_udp())
    }

    /// MAVLink system id of the instance's autopilot: 1+i.
    pub fn system_id(&self) -> u8 {
        u8::try_from(1 + self.instance).unwrap_or(u8::MAX)
    }
}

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

/// Instances whose port ranges do not overlap each other (API remotes 14541–14579, API links
/// 14581–14619) and whose API remote is not QGroundControl's 14550 (instance 10); instance 0 is
/// left to a vehicle started by hand. The Python harness (`tests/harness/instances.py`) leases
/// from the same pool through the same lock files.
pub fn lease_pool() -> impl Iterator<Item = u16> {
    (1..=39).filter(|&i| i != 10)
}

/// The ports of one instance held for a test: one lock per port (a Linux abstract-namespace
/// Unix socket named `airball-port-<port>`, shared with the Python harness, so a cargo test
/// and a pytest run on one machine never pick the same port; the kernel frees it when the
/// holder exits, however it exits) plus a check that every port could be bound on 127.0.0.1
/// right before. Dropping the lease releases the locks. A process that does not take the
/// locks may still bind a port after the check; callers retry on another lease when a binary
/// reports "Address already in use" ([`bind_failure`]).
#[derive(Debug)]
pub struct PortLease {
    /// The leased instance's ports.
    pub ports: Ports,
    _locks: Vec<std::os::unix::net::UnixDatagram>,
}

impl Ports {
    /// Every port of the instance with whether it is TCP (the simulator's) or UDP.
    pub fn all(&self) -> [(u16, bool); 6] {
        [
            (self.sim_tcp(), true),
            (self.truth_udp(), false),
            (self.api_local(), false),
            (self.api_remote(), false),
            (self.gcs_local(), false),
            (self.gcs_isolated(), false),
        ]
    }

    /// Lease the first instance of `pool` (tried from a start that differs per process, and
    /// with `avoid` last) whose ports are unlocked and free; `None` when there is none.
    pub fn lease(pool: impl IntoIterator<Item = u16>, avoid: &[u16]) -> Option<PortLease> {
        let pool: Vec<u16> = pool.into_iter().collect();
        if pool.is_empty() {
            return None;
        }
        let start = std::process::id() as usize % pool.len();
        let mut order: Vec<u16> = pool[start..]
            .iter()
            .chain(&pool[..start])
            .copied()
            .collect();
        order.sort_by_key(|i| avoid.contains(i));
        order.into_iter().find_map(try_lease)
    }
}

/// The lock of `port`: binding the abstract socket name succeeds for one holder at a time.
pub fn lock_port(port: u16) -> Option<std::os::unix::net::UnixDatagram> {
    use std::os::linux::net::SocketAddrExt;
    let name = format!("airball-port-{port}");
    let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).ok()?;
    std::os::unix::net::UnixDatagram::bind_addr(&addr).ok()
}

fn try_lease(instance: u16) -> Option<PortLease> {
    let ports = Ports::new(instance);
    let mut locks = Vec::new();
    for (port, tcp) in ports.all() {
        locks.push(lock_port(port)?);
        if !port_free(port, tcp) {
            return None;
        }
    }
    Some(PortLease {
        ports,
        _locks: locks,
    })
}

/// Whether `port` can be bound on 127.0.0.1 now (TCP as `TcpListener` binds, with
/// SO_REUSEADDR; UDP without, so that a pymavlink `udpin` socket counts as taken).
pub fn port_free(port: u16, tcp: bool) -> bool {
    let addr = localhost(port);
    if tcp {
        std::net::TcpListener::bind(addr).is_ok()
    } else {
        std::net::UdpSocket::bind(addr).is_ok()
    }
}

/// Whether a process's output says a port was taken (EADDRINUSE).
pub fn bind_failure(output: &str) -> bool {
    output.contains("Address already in use") || output.contains("os error 98")
}

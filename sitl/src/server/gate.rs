//! The sim-time gate: a ground station that is part of the lockstep.
//!
//! The simulator is in lockstep with the autopilot only (DESIGN §1). A ground station that flies
//! the vehicle from the same machine at `--speed-factor max` is not: when the host stops it for
//! 100 ms, hundreds of milliseconds of sim time pass without its setpoints and the autopilot's
//! offboard-loss timeout fires. `airball fly` therefore holds the simulator: started with
//! `--gate HOST:PORT`, the simulator sends no HIL_SENSOR stamped later than the time the ground
//! station last allowed, so the vehicle never runs more than the station's lead past its
//! setpoint stream, whatever the scheduler does. This is a simulator's "run until t" control (as
//! Gazebo's world-control step or AirSim's `simContinueForTime`), not part of the PX4 simulator
//! API, and off unless asked for.
//!
//! The gate lives in the simulator, next to the physics it holds, rather than in a proxy on the
//! autopilot's link: a proxy adds two thread wake-ups and two TCP hops to every exchange, and
//! the exchange is what bounds the speed across processes (DESIGN §8).
//!
//! Wire format (UDP on loopback, little-endian, 16 bytes):
//!
//! - ground station → simulator, ALLOW: `b"ABGA"`, `seq: u32`, `allowed_us: u64`
//!   ([`OPEN`] = let everything through). Datagrams with a sequence number older than the last
//!   one applied are ignored, so a reordered "open" cannot undo a later limit.
//! - simulator → ground station, STATUS: `b"ABGS"`, `escapes: u32`, `held_us: u64` (wall time
//!   held in all); sent once when the gate starts (so the station learns where to send) and
//!   after every hold.
//!
//! A gate held for longer than [`GATE_ESCAPE`] of wall time opens by itself for that frame (and
//! counts it), so a ground station that stopped sending can slow a run but never deadlock it.
//! A station whose socket is gone (the kernel answers our status with "connection refused",
//! e.g. after the station was killed) releases the gate for good: the simulator runs on as
//! without a gate.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// Gate value meaning "open".
pub const OPEN: u64 = u64::MAX;
/// Wall time after which a held frame goes out anyway.
pub const GATE_ESCAPE: Duration = Duration::from_millis(500);
/// Length of both datagrams [bytes].
pub const DATAGRAM_LEN: usize = 16;
const ALLOW_MAGIC: &[u8; 4] = b"ABGA";
const STATUS_MAGIC: &[u8; 4] = b"ABGS";

/// An ALLOW datagram: sequence number and allowed sim time [µs].
pub fn encode_allow(seq: u32, allowed_us: u64) -> [u8; DATAGRAM_LEN] {
    let mut b = [0u8; DATAGRAM_LEN];
    b[..4].copy_from_slice(ALLOW_MAGIC);
    b[4..8].copy_from_slice(&seq.to_le_bytes());
    b[8..].copy_from_slice(&allowed_us.to_le_bytes());
    b
}

/// Decode an ALLOW datagram into (seq, allowed_us); `None` for anything else.
pub fn decode_allow(b: &[u8]) -> Option<(u32, u64)> {
    decode(b, ALLOW_MAGIC)
}

/// A STATUS datagram: frames that escaped and wall time held in all [µs].
pub fn encode_status(escapes: u32, held_us: u64) -> [u8; DATAGRAM_LEN] {
    let mut b = [0u8; DATAGRAM_LEN];
    b[..4].copy_from_slice(STATUS_MAGIC);
    b[4..8].copy_from_slice(&escapes.to_le_bytes());
    b[8..].copy_from_slice(&held_us.to_le_bytes());
    b
}

/// Decode a STATUS datagram into (escapes, held_us); `None` for anything else.
pub fn decode_status(b: &[u8]) -> Option<(u32, u64)> {
    decode(b, STATUS_MAGIC)
}

fn decode(b: &[u8], magic: &[u8; 4]) -> Option<(u32, u64)> {
    if b.len() != DATAGRAM_LEN || &b[..4] != magic {
        return None;
    }
    let a = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
    let mut v = [0u8; 8];
    v.copy_from_slice(&b[8..]);
    Some((a, u64::from_le_bytes(v)))
}

/// Whether sequence number `new` is later than `last` (wrapping, RFC 1982 style).
fn is_newer(new: u32, last: u32) -> bool {
    new != last && new.wrapping_sub(last) < 1 << 31
}

/// What the gate did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GateStats {
    /// Frames that had to wait.
    pub holds: u64,
    /// Frames that went out after [`GATE_ESCAPE`] without being allowed.
    pub escapes: u64,
    /// Wall time frames waited in all [µs].
    pub held_us: u64,
    /// Whether the station went away (its port closed), which opened the gate for good.
    pub station_gone: bool,
    /// ALLOW datagrams applied.
    pub updates: u64,
}

/// The simulator's end of the gate: a UDP socket connected to the ground station.
#[derive(Debug)]
pub struct SimGate {
    socket: UdpSocket,
    allowed_us: u64,
    last_seq: Option<u32>,
    nonblocking: bool,
    stats: GateStats,
}

impl SimGate {
    /// Bind an ephemeral port on the station's address family, connect it to `station` (so only
    /// the station's datagrams are read) and say hello with a STATUS. The gate starts open.
    pub fn connect(station: SocketAddr) -> io::Result<Self> {
        let lo: std::net::IpAddr = if station.is_ipv4() {
            std::net::Ipv4Addr::LOCALHOST.into()
        } else {
            std::net::Ipv6Addr::LOCALHOST.into()
        };
        Self::connect_from(lo, station)
    }

    /// [`SimGate::connect`] from an ephemeral port on `bind_ip` (the simulator's `--bind`);
    /// refused when `bind_ip` cannot reach `station` ([`crate::truth::local_for`]).
    pub fn connect_from(bind_ip: std::net::IpAddr, station: SocketAddr) -> io::Result<Self> {
        let local = crate::truth::local_for(bind_ip, station)
            .map_err(|m| io::Error::new(io::ErrorKind::InvalidInput, m))?;
        let socket = UdpSocket::bind(local)?;
        socket.connect(station)?;
        socket.set_nonblocking(true)?;
        let gate = Self {
            socket,
            allowed_us: OPEN,
            last_seq: None,
            nonblocking: true,
            stats: GateStats::default(),
        };
        gate.send_status();
        Ok(gate)
    }

    /// The local address (the station learns it from the hello).
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Counters so far.
    pub fn stats(&self) -> GateStats {
        self.stats
    }

    /// The latest allowed sim time [µs] ([`OPEN`] when open).
    pub fn allowed_us(&self) -> u64 {
        self.allowed_us
    }

    fn send_status(&self) {
        let escapes = u32::try_from(self.stats.escapes).unwrap_or(u32::MAX);
        // Best effort: a station that is gone cannot be told, and needs not be.
        let _ = self
            .socket
            .send(&encode_status(escapes, self.stats.held_us));
    }

    fn apply(&mut self, b: &[u8]) {
        let Some((seq, allowed)) = decode_allow(b) else {
            return;
        };
        if self.last_seq.is_some_and(|last| !is_newer(seq, last)) {
            return;
        }
        self.last_seq = Some(seq);
        self.allowed_us = allowed;
        self.stats.updates += 1;
    }

    /// The station is gone: open for good.
    fn release(&mut self) {
        self.stats.station_gone = true;
        self.allowed_us = OPEN;
    }

    fn set_nonblocking(&mut self, on: bool) -> io::Result<()> {
        if self.nonblocking != on {
            self.socket.set_nonblocking(on)?;
            self.nonblocking = on;
        }
        Ok(())
    }

    /// Apply every datagram waiting, without blocking.
    fn drain(&mut self) {
        if self.set_nonblocking(true).is_err() {
            return;
        }
        let mut buf = [0u8; 64];
        // Bounded: a flood cannot keep the simulator here.
        for _ in 0..256 {
            match self.socket.recv(&mut buf) {
                Ok(n) => self.apply(&buf[..n]),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {
                    self.release();
                    return;
                }
                // WouldBlock: nothing more to read now.
                Err(_) => return,
            }
        }
    }

    /// Return once a frame stamped `t_us` may go out: at once when allowed, else after waiting
    /// for the station (at most [`GATE_ESCAPE`]). Returns whether it had to wait.
    pub fn wait_for(&mut self, t_us: u64) -> bool {
        // While the gate is closed its limit only rises until the station reopens it, so a
        // frame inside the known limit needs no syscall; while open, look every frame, or a
        // new limit would be missed.
        if self.stats.station_gone || (t_us <= self.allowed_us && self.allowed_us != OPEN) {
            return false;
        }
        self.drain();
        if t_us <= self.allowed_us {
            return false;
        }
        let start = Instant::now();
        self.stats.holds += 1;
        let mut buf = [0u8; 64];
        while t_us > self.allowed_us {
            let left = GATE_ESCAPE.saturating_sub(start.elapsed());
            if left.is_zero() {
                self.stats.escapes += 1;
                break;
            }
            if self.set_nonblocking(false).is_err()
                || self.socket.set_read_timeout(Some(left)).is_err()
            {
                // Cannot block on the socket: poll it politely until the escape time.
                std::thread::sleep(Duration::from_micros(200));
                self.drain();
                continue;
            }
            match self.socket.recv(&mut buf) {
                Ok(n) => self.apply(&buf[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock
                            | io::ErrorKind::TimedOut
                            | io::ErrorKind::Interrupted
                    ) => {}
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => self.release(),
                // Anything else would repeat: wait out the escape without spinning.
                Err(_) => std::thread::sleep(Duration::from_millis(1)),
            }
        }
        // Later datagrams may already be queued: take them now, not one per frame.
        self.drain();
        self.stats.held_us += u64::try_from(start.elapsed().as_micros()).unwrap_or(u64::MAX);
        if !self.stats.station_gone {
            self.send_status();
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn station() -> UdpSocket {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        s
    }

    #[test]
    fn datagrams_round_trip_and_junk_is_refused() {
        assert_eq!(decode_allow(&encode_allow(7, 123_456)), Some((7, 123_456)));
        assert_eq!(decode_status(&encode_status(2, 99)), Some((2, 99)));
        assert_eq!(decode_status(&encode_allow(7, 1)), None);
        assert_eq!(decode_allow(&encode_allow(7, 1)[..15]), None);
        assert_eq!(decode_allow(b"ABGAxxxxxxxxxxxxxxxx"), None);
    }

    #[test]
    fn sequence_numbers_wrap() {
        assert!(is_newer(1, 0));
        assert!(is_newer(0, u32::MAX));
        assert!(!is_newer(5, 5));
        assert!(!is_newer(4, 5));
    }

    #[test]
    fn frames_wait_for_the_allowed_time_and_stale_datagrams_are_ignored() {
        let st = station();
        let mut g = SimGate::connect(st.local_addr().unwrap()).unwrap();
        let mut buf = [0u8; 64];
        let (n, from) = st.recv_from(&mut buf).unwrap();
        assert_eq!(decode_status(&buf[..n]), Some((0, 0)), "hello");
        assert_eq!(from, g.local_addr().unwrap());
        assert!(!g.wait_for(1_000_000), "open at start");
        st.send_to(&encode_allow(1, 20_000), from).unwrap();
        // A reordered, older datagram must not reopen the gate.
        st.send_to(&encode_allow(0, OPEN), from).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert!(!g.wait_for(20_000));
        assert_eq!(g.allowed_us(), 20_000);
        let sender = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            st.send_to(&encode_allow(2, 40_000), from).unwrap();
            st
        });
        let t = Instant::now();
        assert!(g.wait_for(24_000), "held");
        let waited = t.elapsed();
        assert!(waited >= Duration::from_millis(25), "{waited:?}");
        assert!(waited < GATE_ESCAPE, "{waited:?}");
        let st = sender.join().unwrap();
        let s = g.stats();
        assert_eq!((s.holds, s.escapes), (1, 0));
        assert!(s.held_us >= 25_000);
        let n = st.recv(&mut buf).unwrap();
        let (escapes, held) = decode_status(&buf[..n]).unwrap();
        assert_eq!((escapes, held), (0, s.held_us), "status after the hold");
    }

    #[test]
    fn a_gate_left_closed_opens_by_itself() {
        let st = station();
        let mut g = SimGate::connect(st.local_addr().unwrap()).unwrap();
        let from = g.local_addr().unwrap();
        st.send_to(&encode_allow(1, 0), from).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let t = Instant::now();
        assert!(g.wait_for(4000));
        assert!(t.elapsed() >= GATE_ESCAPE - Duration::from_millis(5));
        assert_eq!(g.stats().escapes, 1);
    }

    #[test]
    fn a_station_that_went_away_releases_the_gate() {
        let st = station();
        let mut g = SimGate::connect(st.local_addr().unwrap()).unwrap();
        let from = g.local_addr().unwrap();
        st.send_to(&encode_allow(1, 0), from).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        drop(st);
        // The hold's status after the escape is refused: the gate opens for good. One hold,
        // one escape; afterwards no frame waits (counted by the gate, not timed on the wall
        // clock, so a loaded machine cannot fail it).
        assert!(g.wait_for(4000));
        assert_eq!((g.stats().holds, g.stats().escapes), (1, 1));
        std::thread::sleep(Duration::from_millis(20));
        assert!(!g.wait_for(8000));
        assert!(g.stats().station_gone);
        for k in 3..100 {
            assert!(!g.wait_for(k * 4000));
        }
        assert_eq!(
            (g.stats().holds, g.stats().escapes),
            (1, 1),
            "no wait after"
        );
    }
}

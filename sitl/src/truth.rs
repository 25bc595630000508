//! Ground truth over UDP for viewers and tests.
//!
//! At a fixed rate of sim time (default 50 Hz) the simulator sends HIL_STATE_QUATERNION
//! (attitude, rates, lat/lon/alt, NED velocity) and ODOMETRY (float NED position, attitude, body
//! velocity and rates) to `127.0.0.1:19410+instance`, like PX4's SIH display link
//! (reference/mavlink_compat.md §1.1). One MAVLink 2 frame per datagram, from sysid 1 / compid
//! 200, from an unconnected socket: nobody has to listen, and send errors (ECONNREFUSED from a
//! closed port) are counted and otherwise ignored.
//!
//! The socket is bound to the simulator's `--bind` address (127.0.0.1 by default, like every
//! other socket of the process), on an ephemeral port.
//!
//! The same socket takes commands back, so that a test listening for ground truth can inject
//! faults by replying to the datagrams' source (pymavlink's `udpin` does that by itself):
//! COMMAND_LONG `MAV_CMD_INJECT_FAILURE` (420) is applied to the simulator ([`crate::faults`])
//! and answered with COMMAND_ACK to the sender — but only when the simulator was started with
//! `--allow-failure-injection` ([`TruthConfig::allow_failure_injection`]) and the sender is on
//! loopback; otherwise it is answered MAV_RESULT_DENIED and counted
//! ([`TruthStream::denied_injections`]). A fault switched on from the network would take a
//! rotor off a flying vehicle behind the autopilot's back (its own path, relayed on the HIL
//! link, is gated by SYS_FAILURE_EN). Any other command is answered MAV_RESULT_UNSUPPORTED.
//! Commands are read whenever a ground-truth sample goes out (50 Hz of sim time by default,
//! also while no autopilot is connected), so they take effect within one truth period — or,
//! with the Air-Ball extension param4 = sim time [s] (this socket only, [`crate::faults`]),
//! exactly at the first physics step at or after that time, acknowledged (ACCEPTED =
//! scheduled) at once.

use std::io;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};

use mavlink_ext::airball::{MavCmd, MavMessage, MavResult};

use crate::server::codec::{FrameParser, FrameWriter};
use crate::server::lockstep::Every;
use crate::server::messages;
use crate::sim::{Simulator, TruthState};

/// First ground-truth UDP port; instance `i` uses this + `i`.
pub const TRUTH_BASE_PORT: u16 = 19410;
/// Default ground-truth rate [Hz of sim time].
pub const DEFAULT_TRUTH_RATE_HZ: f64 = 50.0;
/// Datagrams read per [`TruthStream::poll_commands`] call (bounds the work a flood can cause).
const MAX_COMMANDS_PER_POLL: usize = 16;

/// Ground-truth destination and rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthConfig {
    /// Destination (default 127.0.0.1:19410+instance).
    pub addr: SocketAddr,
    /// Rate [Hz of sim time] (default 50).
    pub rate_hz: f64,
    /// Local address the socket binds (the simulator's `--bind`, default 127.0.0.1).
    pub bind_ip: IpAddr,
    /// Obey MAV_CMD_INJECT_FAILURE from loopback senders (`--allow-failure-injection`, for
    /// tests); `false` (default) answers every one MAV_RESULT_DENIED.
    pub allow_failure_injection: bool,
}

impl TruthConfig {
    /// Loopback defaults: bound to 127.0.0.1, sending to `addr` at the default rate, failure
    /// injection off.
    pub fn loopback(addr: SocketAddr) -> Self {
        Self {
            addr,
            rate_hz: DEFAULT_TRUTH_RATE_HZ,
            bind_ip: Ipv4Addr::LOCALHOST.into(),
            allow_failure_injection: false,
        }
    }
}

/// The local address (ephemeral port) a socket bound to `bind_ip` uses to reach `dest`, or why
/// it cannot: the address families differ, or `bind_ip` is loopback and `dest` is not (the
/// kernel would refuse every send).
pub fn local_for(bind_ip: IpAddr, dest: SocketAddr) -> Result<SocketAddr, String> {
    if bind_ip.is_ipv4() != dest.is_ipv4() {
        return Err(format!(
            "{dest} is not the address family of the bind address {bind_ip}"
        ));
    }
    if bind_ip.is_loopback() && !is_loopback(dest.ip()) {
        return Err(format!(
            "{dest} is not reachable from the bind address {bind_ip} (loopback): \
             pass --bind with an address of the interface that reaches it"
        ));
    }
    if dest.port() == 0 {
        return Err(format!("{dest}: port 0 is no destination"));
    }
    Ok(SocketAddr::new(bind_ip, 0))
}

/// Why MAV_CMD_INJECT_FAILURE from `from` is refused on the truth socket, if it is.
pub fn injection_denial(allowed: bool, from: IpAddr) -> Option<&'static str> {
    if !allowed {
        Some("the simulator was not started with --allow-failure-injection")
    } else if !is_loopback(from) {
        Some("the sender is not on loopback")
    } else {
        None
    }
}

/// Loopback, including IPv4-mapped IPv6 loopback (`::ffff:127.0.0.1`).
pub fn is_loopback(ip: IpAddr) -> bool {
    match ip {
        IpAddr::V4(v4) => v4.is_loopback(),
        IpAddr::V6(v6) => {
            v6.is_loopback() || v6.to_ipv4_mapped().is_some_and(|v4| v4.is_loopback())
        }
    }
}

/// Sends ground truth at a fixed rate of sim time.
pub struct TruthStream {
    socket: UdpSocket,
    addr: SocketAddr,
    schedule: Every,
    writer: FrameWriter,
    parser: FrameParser,
    sent: u64,
    send_errors: u64,
    commands: u64,
    allow_failure_injection: bool,
    denied_injections: u64,
    /// Sender and reason of the latest denied injection, until [`TruthStream::take_denial`].
    last_denial: Option<(SocketAddr, &'static str)>,
}

impl TruthStream {
    /// Bind an ephemeral port on `config.bind_ip` ([`local_for`]). The first sample is due at
    /// sim time 0 (i.e. at the first frame).
    pub fn new(config: &TruthConfig) -> io::Result<Self> {
        let invalid = |m: String| io::Error::new(io::ErrorKind::InvalidInput, m);
        crate::server::limits::TRUTH_RATE_HZ
            .check("truth rate [Hz]", config.rate_hz)
            .map_err(|e| invalid(e.to_string()))?;
        let local = local_for(config.bind_ip, config.addr).map_err(invalid)?;
        let socket = UdpSocket::bind(local)?;
        // Never let a full socket buffer stall the physics.
        socket.set_nonblocking(true)?;
        let interval_us = (1e6 / config.rate_hz).round() as u64;
        Ok(Self {
            socket,
            addr: config.addr,
            schedule: Every::new(interval_us, 0),
            writer: FrameWriter::new(1, 200),
            parser: FrameParser::new(),
            sent: 0,
            send_errors: 0,
            commands: 0,
            allow_failure_injection: config.allow_failure_injection,
            denied_injections: 0,
            last_denial: None,
        })
    }

    /// The socket's own address (the bind address and its ephemeral port).
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// MAV_CMD_INJECT_FAILUREs answered MAV_RESULT_DENIED (injection not allowed, or a sender
    /// off loopback).
    pub fn denied_injections(&self) -> u64 {
        self.denied_injections
    }

    /// The sender and reason of the latest denied injection, once (for the log).
    pub fn take_denial(&mut self) -> Option<(SocketAddr, &'static str)> {
        self.last_denial.take()
    }

    /// Destination address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Whether a sample is due at sim time `now_us` (consumes the slot when it is).
    pub fn due(&mut self, now_us: u64) -> bool {
        self.schedule.due(now_us)
    }

    /// Send one sample (HIL_STATE_QUATERNION, then ODOMETRY).
    pub fn send(&mut self, truth: &TruthState) {
        for msg in [
            messages::hil_state_quaternion(truth),
            messages::truth_odometry(truth),
        ] {
            self.writer.out.clear();
            self.writer.push(&msg);
            match self.socket.send_to(&self.writer.out, self.addr) {
                Ok(_) => self.sent += 1,
                // ECONNREFUSED (nobody listening), EAGAIN (buffer full): drop, keep going.
                Err(_) => self.send_errors += 1,
            }
        }
    }

    /// Send one message (e.g. a STATUSTEXT) to the ground-truth destination.
    pub fn send_message(&mut self, msg: &MavMessage) {
        self.writer.out.clear();
        self.writer.push(msg);
        match self.socket.send_to(&self.writer.out, self.addr) {
            Ok(_) => self.sent += 1,
            Err(_) => self.send_errors += 1,
        }
    }

    /// Datagrams sent.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Datagrams that failed to send (nobody listening, buffer full).
    pub fn send_errors(&self) -> u64 {
        self.send_errors
    }

    /// COMMAND_LONGs received and answered.
    pub fn commands(&self) -> u64 {
        self.commands
    }

    /// Read the commands waiting on the socket (non-blocking), apply MAV_CMD_INJECT_FAILURE to
    /// `sim` and answer each COMMAND_LONG with a COMMAND_ACK to its sender. Garbage is skipped.
    /// Returns the number of commands handled.
    pub fn poll_commands(&mut self, sim: &mut Simulator) -> usize {
        let mut handled = 0;
        let mut buf = [0u8; 512];
        for _ in 0..MAX_COMMANDS_PER_POLL {
            let (n, from) = match self.socket.recv_from(&mut buf) {
                Ok(r) => r,
                // WouldBlock: nothing more; ECONNREFUSED from an earlier send: ignore.
                Err(_) => break,
            };
            self.parser.push(&buf[..n]);
            while let Some(frame) = self.parser.next_frame() {
                let MavMessage::COMMAND_LONG(c) = frame.msg else {
                    continue;
                };
                let result = if c.command == MavCmd::MAV_CMD_INJECT_FAILURE {
                    match injection_denial(self.allow_failure_injection, from.ip()) {
                        // param4: the Air-Ball application time (crate::faults docs).
                        None => sim.inject_failure_at(c.param1, c.param2, c.param3, c.param4),
                        Some(why) => {
                            self.denied_injections += 1;
                            self.last_denial = Some((from, why));
                            MavResult::MAV_RESULT_DENIED
                        }
                    }
                } else {
                    MavResult::MAV_RESULT_UNSUPPORTED
                };
                let to = (frame.header.system_id as u8, frame.header.component_id);
                self.writer.out.clear();
                self.writer
                    .push(&messages::command_ack(c.command, result, to));
                if self.socket.send_to(&self.writer.out, from).is_err() {
                    self.send_errors += 1;
                }
                self.commands += 1;
                handled += 1;
            }
        }
        // A datagram is one frame: never let a truncated one stall the next.
        self.parser.clear();
        handled
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::server::codec::FrameParser;
    use crate::sim::ActuatorFeedback;
    use mavlink_ext::airball::MavMessage;
    use nalgebra::{UnitQuaternion, Vector3};
    use std::time::Duration;

    #[test]
    fn sends_both_messages_and_ignores_a_closed_port() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let mut t = TruthStream::new(&TruthConfig::loopback(rx.local_addr().unwrap())).unwrap();
        let truth = TruthState {
            time_us: 20_000,
            p_ned: Vector3::new(0.25, -0.5, -1.5),
            v_ned: Vector3::zeros(),
            a_ned: Vector3::zeros(),
            q_ned_frd: UnitQuaternion::identity(),
            omega_frd: Vector3::zeros(),
            lat_lon_alt: (28.0, -80.0, 11.5),
            actuators: ActuatorFeedback::default(),
            on_ground: false,
        };
        assert!(t.due(0) && !t.due(16_000) && t.due(20_000));
        t.send(&truth);
        let mut p = FrameParser::new();
        let mut buf = [0u8; 512];
        for _ in 0..2 {
            let n = rx.recv(&mut buf).unwrap();
            p.push(&buf[..n]);
        }
        let a = p.next_frame().unwrap();
        let b = p.next_frame().unwrap();
        assert!(matches!(a.msg, MavMessage::HIL_STATE_QUATERNION(h) if h.alt == 11_500));
        assert!(matches!(b.msg, MavMessage::ODOMETRY(o) if o.x == 0.25 && o.z == -1.5));
        assert_eq!((a.header.system_id, a.header.component_id), (1, 200));
        drop(rx);
        // The port is closed now: sending must not fail the stream.
        for _ in 0..3 {
            t.send(&truth);
        }
        assert_eq!(t.sent() + t.send_errors(), 8);
    }

    #[test]
    fn inject_failure_on_the_truth_socket_is_applied_and_acknowledged() {
        use crate::airframe::Airframe;
        use mavlink_ext::airball::COMMAND_LONG_DATA;
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let mut t = TruthStream::new(&TruthConfig {
            allow_failure_injection: true,
            ..TruthConfig::loopback(rx.local_addr().unwrap())
        })
        .unwrap();
        let mut sim = Simulator::new(Airframe::default(), 1, 1000.0).unwrap();
        t.send(&sim.truth());
        let mut buf = [0u8; 512];
        // The listener learns the simulator's address from the truth it receives.
        let (_, sim_addr) = rx.recv_from(&mut buf).unwrap();
        let _ = rx.recv_from(&mut buf).unwrap();
        let mut w = FrameWriter::new(255, 190);
        let cmd = |command, p1, p2, p3| {
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command,
                param1: p1,
                param2: p2,
                param3: p3,
                target_system: 1,
                target_component: 200,
                ..Default::default()
            })
        };
        w.push(&cmd(MavCmd::MAV_CMD_INJECT_FAILURE, 101.0, 1.0, 3.0));
        rx.send_to(&w.out, sim_addr).unwrap();
        w.out.clear();
        w.push(&cmd(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0));
        rx.send_to(&w.out, sim_addr).unwrap();
        rx.send_to(b"garbage that is no frame", sim_addr).unwrap();
        // Loopback delivery is immediate, but give the kernel a moment under load.
        let mut handled = 0;
        for _ in 0..100 {
            handled += t.poll_commands(&mut sim);
            if handled >= 2 {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(handled, 2);
        assert!(sim.faults().rotor_off[2]);
        let mut p = FrameParser::new();
        for _ in 0..2 {
            let n = rx.recv(&mut buf).unwrap();
            p.push(&buf[..n]);
        }
        let acks: Vec<_> = std::iter::from_fn(|| p.next_frame())
            .filter_map(|f| match f.msg {
                MavMessage::COMMAND_ACK(a) => Some((a.command, a.result, a.target_system)),
                _ => None,
            })
            .collect();
        assert_eq!(
            acks,
            vec![
                (
                    MavCmd::MAV_CMD_INJECT_FAILURE,
                    MavResult::MAV_RESULT_ACCEPTED,
                    255
                ),
                (
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    MavResult::MAV_RESULT_UNSUPPORTED,
                    255
                ),
            ]
        );
        assert_eq!(t.commands(), 2);
    }

    #[test]
    fn injection_is_denied_unless_allowed_and_from_loopback() {
        use crate::airframe::Airframe;
        use mavlink_ext::airball::COMMAND_LONG_DATA;
        let lan: IpAddr = [192, 168, 1, 20].into();
        let lo: IpAddr = Ipv4Addr::LOCALHOST.into();
        let mapped: IpAddr = "::ffff:127.0.0.1".parse().unwrap();
        assert!(injection_denial(false, lo).is_some());
        assert!(injection_denial(true, lan).is_some());
        assert_eq!(injection_denial(true, lo), None);
        assert_eq!(injection_denial(true, mapped), None);
        // Through the socket, without the flag: DENIED, counted, nothing applied.
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let mut t = TruthStream::new(&TruthConfig::loopback(rx.local_addr().unwrap())).unwrap();
        assert_eq!(
            t.local_addr().unwrap().ip(),
            lo,
            "bound to the bind address"
        );
        let mut sim = Simulator::new(Airframe::default(), 1, 1000.0).unwrap();
        let mut w = FrameWriter::new(255, 190);
        w.push(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_INJECT_FAILURE,
            param1: 101.0,
            param2: 1.0,
            param3: 3.0,
            ..Default::default()
        }));
        rx.send_to(&w.out, t.local_addr().unwrap()).unwrap();
        let mut handled = 0;
        for _ in 0..100 {
            handled += t.poll_commands(&mut sim);
            if handled >= 1 {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(handled, 1);
        assert!(!sim.faults().rotor_off[2]);
        assert_eq!(t.denied_injections(), 1);
        assert!(
            t.take_denial()
                .is_some_and(|(_, why)| why.contains("--allow-failure-injection"))
        );
        let mut buf = [0u8; 512];
        let n = rx.recv(&mut buf).unwrap();
        let mut p = FrameParser::new();
        p.push(&buf[..n]);
        assert!(matches!(
            p.next_frame().map(|f| f.msg),
            Some(MavMessage::COMMAND_ACK(a)) if a.result == MavResult::MAV_RESULT_DENIED
        ));
    }

    #[test]
    fn the_local_address_must_reach_the_destination() {
        let lo: IpAddr = Ipv4Addr::LOCALHOST.into();
        let any: IpAddr = Ipv4Addr::UNSPECIFIED.into();
        let lan: SocketAddr = "192.168.1.20:19410".parse().unwrap();
        let lo_dest: SocketAddr = "127.0.0.1:19410".parse().unwrap();
        assert_eq!(local_for(lo, lo_dest), Ok("127.0.0.1:0".parse().unwrap()));
        assert!(local_for(lo, lan).unwrap_err().contains("not reachable"));
        assert_eq!(local_for(any, lan), Ok("0.0.0.0:0".parse().unwrap()));
        assert!(local_for(lo, "[::1]:19410".parse().unwrap()).is_err());
        assert!(local_for(lo, "127.0.0.1:0".parse().unwrap()).is_err());
    }
}

//! Ground truth over UDP for viewers and tests.
//!
//! At a fixed rate of sim time (default 50 Hz) the simulator sends HIL_STATE_QUATERNION
//! (attitude, rates, lat/lon/alt, NED velocity) and ODOMETRY (float NED position, attitude, body
//! velocity and rates) to `127.0.0.1:19410+instance`, like PX4's SIH display link
//! (reference/mavlink_compat.md §1.1). One MAVLink 2 frame per datagram, from sysid 1 / compid
//! 200, from an unconnected socket: nobody has to listen, and send errors (ECONNREFUSED from a
//! closed port) are counted and otherwise ignored.
//!
//! The same socket takes commands back, so that a test listening for ground truth can inject
//! faults by replying to the datagrams' source (pymavlink's `udpin` does that by itself):
//! COMMAND_LONG `MAV_CMD_INJECT_FAILURE` (420) is applied to the simulator ([`crate::faults`])
//! and answered with COMMAND_ACK to the sender; any other command is answered
//! MAV_RESULT_UNSUPPORTED. Commands are read whenever a ground-truth sample goes out (50 Hz of
//! sim time by default, also while no autopilot is connected), so they take effect within one
//! truth period.

use std::io;
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, UdpSocket};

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
}

impl TruthStream {
    /// Bind an ephemeral local socket of the destination's address family. The first sample is
    /// due at sim time 0 (i.e. at the first frame).
    pub fn new(config: &TruthConfig) -> io::Result<Self> {
        if !(config.rate_hz.is_finite() && config.rate_hz > 0.0) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("truth rate {} Hz must be positive", config.rate_hz),
            ));
        }
        let local: SocketAddr = match config.addr {
            SocketAddr::V4(_) => (Ipv4Addr::UNSPECIFIED, 0).into(),
            SocketAddr::V6(_) => (Ipv6Addr::UNSPECIFIED, 0).into(),
        };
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
        })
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
                    sim.inject_failure(c.param1, c.param2, c.param3)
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
        let mut t = TruthStream::new(&TruthConfig {
            addr: rx.local_addr().unwrap(),
            rate_hz: 50.0,
        })
        .unwrap();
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
            addr: rx.local_addr().unwrap(),
            rate_hz: 50.0,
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
}

//! COMMAND_LONG with COMMAND_ACK, one command in flight at a time, resent (with an incremented
//! `confirmation`, as the MAVLink command protocol asks) when no acknowledgement arrives.
//!
//! The acknowledgement timeout is in wall time: an ACK is held up by the link and the
//! processes, not by the simulation.

use std::time::{Duration, Instant};

use mavlink_ext::airball::{COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult};

/// Magic `param2` of MAV_CMD_COMPONENT_ARM_DISARM that forces arming or disarming.
pub const FORCE_ARM_DISARM: f32 = 21196.0;

/// A command and its seven parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Command id.
    pub cmd: MavCmd,
    /// `param1` … `param7`.
    pub params: [f32; 7],
}

impl Command {
    /// Arm (MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1).
    pub fn arm() -> Self {
        Self {
            cmd: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        }
    }

    /// Disarm; `force` disarms in flight too.
    pub fn disarm(force: bool) -> Self {
        let p2 = if force { FORCE_ARM_DISARM } else { 0.0 };
        Self {
            cmd: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            params: [0.0, p2, 0.0, 0.0, 0.0, 0.0, 0.0],
        }
    }

    /// MAV_CMD_DO_SET_MODE with the PX4 custom (main, sub) mode (param1 = 1: custom mode).
    pub fn set_mode(main: u8, sub: u8) -> Self {
        Self {
            cmd: MavCmd::MAV_CMD_DO_SET_MODE,
            params: [1.0, main.into(), sub.into(), 0.0, 0.0, 0.0, 0.0],
        }
    }

    /// MAV_CMD_NAV_LAND where the vehicle is.
    pub fn land() -> Self {
        let nan = f32::NAN;
        Self {
            cmd: MavCmd::MAV_CMD_NAV_LAND,
            params: [0.0, 0.0, 0.0, nan, nan, nan, nan],
        }
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: stream message `msg_id` at `rate_hz`.
    pub fn message_interval(msg_id: u32, rate_hz: f64) -> Self {
        Self {
            cmd: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            params: [
                msg_id as f32,
                (1e6 / rate_hz) as f32,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            ],
        }
    }

    /// The COMMAND_LONG carrying it.
    pub fn to_message(
        &self,
        target_system: u8,
        target_component: u8,
        confirmation: u8,
    ) -> MavMessage {
        let p = self.params;
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command: self.cmd,
            target_system,
            target_component,
            confirmation,
        })
    }
}

/// How a command ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// The vehicle answered.
    Ack(MavResult),
    /// No acknowledgement after every resend.
    NoAck,
}

/// What the command link wants done now.
#[derive(Debug, Clone, PartialEq)]
pub enum Poll {
    /// Nothing in flight.
    Idle,
    /// Waiting for the acknowledgement.
    Waiting,
    /// Send this COMMAND_LONG again (boxed: a MavMessage is large).
    Resend(Box<MavMessage>),
    /// The command in flight finished (reported once).
    Finished(Command, Outcome),
}

#[derive(Debug, Clone, Copy)]
struct InFlight {
    cmd: Command,
    sent_at: Instant,
    sends: u8,
    result: Option<MavResult>,
}

/// One command at a time to one component.
#[derive(Debug, Clone)]
pub struct CommandLink {
    target_system: u8,
    target_component: u8,
    ack_timeout: Duration,
    max_sends: u8,
    in_flight: Option<InFlight>,
}

impl CommandLink {
    /// Commands to `target_system`/`target_component`, resent after `ack_timeout` without an
    /// answer, `max_sends` times in all.
    pub fn new(
        target_system: u8,
        target_component: u8,
        ack_timeout: Duration,
        max_sends: u8,
    ) -> Self {
        Self {
            target_system,
            target_component,
            ack_timeout,
            max_sends: max_sends.max(1),
            in_flight: None,
        }
    }

    /// Start `cmd` (dropping any command still in flight); returns the message to send.
    pub fn start(&mut self, cmd: Command, now: Instant) -> MavMessage {
        self.in_flight = Some(InFlight {
            cmd,
            sent_at: now,
            sends: 1,
            result: None,
        });
        cmd.to_message(self.target_system, self.target_component, 0)
    }

    /// Whether a command is in flight or finished but not yet reported.
    pub fn busy(&self) -> bool {
        self.in_flight.is_some()
    }

    /// Note an acknowledgement. IN_PROGRESS restarts the wait; other results finish the
    /// command. Acknowledgements of other commands are ignored.
    pub fn on_ack(&mut self, ack: &COMMAND_ACK_DATA, now: Instant) {
        let Some(f) = self.in_flight.as_mut() else {
            return;
        };
        if ack.command != f.cmd.cmd || f.result.is_some() {
            return;
        }
        if ack.result == MavResult::MAV_RESULT_IN_PROGRESS {
            f.sent_at = now;
        } else {
            f.result = Some(ack.result);
        }
    }

    /// Advance: resend, report the end, or wait.
    pub fn poll(&mut self, now: Instant) -> Poll {
        let Some(f) = self.in_flight.as_mut() else {
            return Poll::Idle;
        };
        if let Some(result) = f.result {
            let cmd = f.cmd;
            self.in_flight = None;
            return Poll::Finished(cmd, Outcome::Ack(result));
        }
        if now.duration_since(f.sent_at) < self.ack_timeout {
            return Poll::Waiting;
        }
        if f.sends >= self.max_sends {
            let cmd = f.cmd;
            self.in_flight = None;
            return Poll::Finished(cmd, Outcome::NoAck);
        }
        f.sends += 1;
        f.sent_at = now;
        Poll::Resend(Box::new(f.cmd.to_message(
            self.target_system,
            self.target_component,
            f.sends - 1,
        )))
    }
}

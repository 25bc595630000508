//! The HIL link's ingress: what one decoded frame from the autopilot does to the simulator.
//!
//! This is the whole per-frame logic of the link, kept free of sockets so that the session loop
//! ([`super::Server`]'s connection handling) and the fuzz harness run the same code:
//!
//! - HIL_ACTUATOR_CONTROLS latches the actuator command (all zero unless `mode` has
//!   SAFETY_ARMED), feeds the command watchdog and, once lockstep takes part, yields a
//!   lockstep [`Reply`] (step, or drain a reply to a frame sent while freewheeling);
//! - COMMAND_LONG / COMMAND_INT are answered with a COMMAND_ACK at once; supported are
//!   SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION and (COMMAND_LONG) MAV_CMD_INJECT_FAILURE
//!   ([`crate::faults`]); the link is point-to-point, so every command is ours whatever its
//!   target ids;
//! - everything else (HEARTBEAT included: PX4's first HEARTBEAT is only a wake-up) is ignored.
//!
//! Protocol: PX4 user guide "Simulation" and Gazebo Classic's `gazebo_mavlink_interface.cpp`
//! (reference/mavlink_compat.md §14.1).
//!
//! [`fuzzing`] drives this ingress with arbitrary bytes ([`fuzz_hil`], the fuzz target's and
//! the replay tests' harness).

pub mod fuzzing;

pub use fuzzing::{HilFuzzReport, fuzz_hil};

use mavlink_ext::airball::{HilActuatorControlsFlags, MavCmd, MavMessage, MavModeFlag, MavResult};

use super::HIL_STATE_QUATERNION_ID;
use super::codec::{Frame, FrameWriter};
use super::lockstep::{CommandWatchdog, Every, LockstepState, Reply};
use super::messages;
use crate::sim::{ActuatorCommand, Simulator};

/// The link state one frame can change, borrowed from its owner (the server, or a test or fuzz
/// harness) for the duration of [`HilIngress::handle`].
///
/// It borrows rather than owns because the server keeps these fields next to the physics it
/// steps with them (the watchdog and the latched command are read every control period).
pub struct HilIngress<'a> {
    /// The command in force (after the arming rule); zeroed by the owner when the watchdog
    /// expires.
    pub cmd: &'a mut ActuatorCommand,
    /// Told about every actuator command, in sim time.
    pub watchdog: &'a mut CommandWatchdog,
    /// HIL_STATE_QUATERNION schedule on the TCP link; `None` while not requested.
    pub hil_state: &'a mut Option<Every>,
    /// COMMAND_ACKs are appended here (the owner writes them out).
    pub out: &'a mut FrameWriter,
}

impl HilIngress<'_> {
    /// Apply one frame from the autopilot to `sim` and the borrowed link state.
    ///
    /// Returns the lockstep reply for a HIL_ACTUATOR_CONTROLS that takes part in lockstep (the
    /// lockstep flag is set, or lockstep has already started on `lockstep`), `None` for
    /// everything else. Never panics on any frame content.
    pub fn handle(
        &mut self,
        frame: Frame,
        sim: &mut Simulator,
        lockstep: &mut LockstepState,
    ) -> Option<Reply> {
        let from = (frame.header.system_id as u8, frame.header.component_id);
        match frame.msg {
            MavMessage::HIL_ACTUATOR_CONTROLS(a) => {
                let armed = a.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                *self.cmd = if armed {
                    ActuatorCommand::from_controls(&a.controls)
                } else {
                    ActuatorCommand::default()
                };
                sim.set_command(self.cmd);
                self.watchdog.on_command(sim.time_us());
                let lockstep_flag = a
                    .flags
                    .contains(HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP);
                (lockstep_flag || lockstep.is_active()).then(|| lockstep.on_controls(a.time_usec))
            }
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_INJECT_FAILURE => {
                // Fault injection (crate::faults), as PX4's simulator takes it on this link.
                let result = sim.inject_failure(c.param1, c.param2, c.param3);
                self.out
                    .push(&messages::command_ack(c.command, result, from));
                None
            }
            MavMessage::COMMAND_LONG(c) => {
                self.on_command(c.command, c.param1, c.param2, from, sim);
                None
            }
            MavMessage::COMMAND_INT(c) => {
                self.on_command(c.command, c.param1, c.param2, from, sim);
                None
            }
            // HEARTBEAT and anything else: nothing to do. PX4's first HEARTBEAT is only a
            // wake-up; frames flow from the connection on.
            _ => None,
        }
    }

    /// Answer a command to `from` (system id, component id). Only SET_MESSAGE_INTERVAL for
    /// HIL_STATE_QUATERNION is supported: param2 −1 stops it, 0 sends it every frame (Gazebo
    /// sends ground truth at full rate), a positive value is the interval [µs].
    fn on_command(
        &mut self,
        command: MavCmd,
        param1: f32,
        param2: f32,
        from: (u8, u8),
        sim: &Simulator,
    ) {
        let result = if command != MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
            || param1 != HIL_STATE_QUATERNION_ID
        {
            MavResult::MAV_RESULT_UNSUPPORTED
        } else if param2 == -1.0 {
            *self.hil_state = None;
            MavResult::MAV_RESULT_ACCEPTED
        } else if param2 == 0.0 {
            *self.hil_state = Some(Every::new(0, sim.time_us()));
            MavResult::MAV_RESULT_ACCEPTED
        } else if param2.is_finite() && param2 > 0.0 {
            *self.hil_state = Some(Every::new(param2.round() as u64, sim.time_us()));
            MavResult::MAV_RESULT_ACCEPTED
        } else {
            MavResult::MAV_RESULT_DENIED
        };
        self.out.push(&messages::command_ack(command, result, from));
    }
}

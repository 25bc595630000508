//! Ending a flight: the land command (NAV_LAND, then DO_SET_MODE AUTO.LAND), the wait for the
//! disarm (disarm by command, then forced, after `land_timeout`), and aborts to it.

use std::time::Instant;

use mavlink_ext::airball::MavResult;

use super::phases::{MODE_SETTLE_US, Phase, secs_us};
use super::{Flight, FlightError, Track};
use crate::runner::command::{Command, Outcome};
use crate::runner::setpoint::PoseSetpoint;
use crate::runner::vehicle::px4;

impl Flight<'_> {
    pub(super) fn land(
        &mut self,
        mode_fallback: bool,
        sent: bool,
        now: Instant,
        finished: Option<(Command, Outcome)>,
    ) -> Result<Phase, FlightError> {
        if let Some((_, outcome)) = finished {
            if outcome == Outcome::Ack(MavResult::MAV_RESULT_ACCEPTED) {
                // The autopilot flies the landing; setpoints would only fight it.
                self.track = Track::None;
                self.sent.clear();
                self.progress.phase("landing: waiting for the disarm");
                return Ok(Phase::WaitDisarm {
                    since_us: self.clock.now_us().unwrap_or(0),
                    stage: 0,
                });
            }
            if mode_fallback {
                return Err(FlightError::Aborted(format!(
                    "landing refused (NAV_LAND and AUTO.LAND: {outcome:?}){}",
                    self.vehicle.recent_texts()
                )));
            }
            self.warn(format!(
                "NAV_LAND: {outcome:?}; trying DO_SET_MODE AUTO.LAND"
            ));
            return Ok(Phase::Land {
                mode_fallback: true,
                sent: false,
            });
        }
        if !sent || !self.cmd.busy() {
            let cmd = if mode_fallback {
                Command::set_mode(px4::MAIN_AUTO, px4::SUB_LAND)
            } else {
                Command::land()
            };
            let msg = self.cmd.start(cmd, now);
            self.send(&msg)?;
        }
        Ok(Phase::Land {
            mode_fallback,
            sent: true,
        })
    }

    pub(super) fn wait_disarm(
        &mut self,
        since_us: u64,
        stage: u8,
        now: Instant,
        finished: Option<(Command, Outcome)>,
    ) -> Result<Phase, FlightError> {
        let now_us = self.clock.now_us().unwrap_or(0);
        let disarmed = self
            .vehicle
            .heartbeat
            .is_some_and(|h| !h.armed && h.at_us.is_some_and(|t| t >= since_us));
        if disarmed {
            self.progress.phase("landed and disarmed");
            return Ok(Phase::Done);
        }
        let timeout_us = since_us + secs_us(self.cfg.land_timeout_s);
        let mut stage = stage;
        if let Some((_, outcome)) = finished
            && outcome != Outcome::Ack(MavResult::MAV_RESULT_ACCEPTED)
        {
            if stage >= 2 {
                return Err(FlightError::Aborted(format!(
                    "the vehicle did not disarm after landing (forced disarm: {outcome:?})"
                )));
            }
            self.warn(format!("disarm: {outcome:?}; forcing"));
            let msg = self.cmd.start(Command::disarm(true), now);
            self.send(&msg)?;
            stage = 2;
        }
        if stage == 0 && now_us >= timeout_us {
            self.warn(format!(
                "no disarm {:.0} s after the land command; disarming",
                self.cfg.land_timeout_s
            ));
            let msg = self.cmd.start(Command::disarm(false), now);
            self.send(&msg)?;
            stage = 1;
        }
        if now_us >= timeout_us + 10_000_000 {
            return Err(FlightError::Timeout(
                "the vehicle did not disarm after landing".to_string(),
            ));
        }
        Ok(Phase::WaitDisarm { since_us, stage })
    }

    /// Why the vehicle is no longer flying our setpoints (disarmed, or another mode), judged on
    /// a heartbeat received long enough after the vehicle was armed and in OFFBOARD.
    pub(super) fn offboard_lost(&self) -> Option<String> {
        let hb = self.vehicle.heartbeat?;
        if hb.at_us? < self.engaged_at_us + MODE_SETTLE_US {
            return None;
        }
        if !hb.armed {
            Some(format!(
                "the vehicle disarmed{}",
                self.vehicle.recent_texts()
            ))
        } else if px4::decode(hb.custom_mode).0 != px4::MAIN_OFFBOARD {
            Some(format!(
                "the vehicle left OFFBOARD for {}{}",
                px4::name(hb.custom_mode),
                self.vehicle.recent_texts()
            ))
        } else {
            None
        }
    }

    /// Record the failure and land if the vehicle may be flying; otherwise end here.
    pub(super) fn abort(&mut self, reason: String) -> Result<Phase, FlightError> {
        self.progress.println(&format!("aborting: {reason}"));
        if !(self.armed_once || self.vehicle.armed()) {
            return Err(FlightError::Aborted(reason));
        }
        self.failure.get_or_insert(FlightError::Aborted(reason));
        if let (Some((_, p, _)), Some((_, q)), Some(t)) = (
            self.vehicle.local_position,
            self.vehicle.attitude,
            self.clock.now_us(),
        ) {
            // Hold where it is until the landing is accepted.
            self.track = Track::Hold(PoseSetpoint::hold(t, p, q));
            self.schedule.reset();
        }
        self.progress.end_mission();
        self.progress.phase("landing after an abort");
        Ok(Phase::Land {
            mode_fallback: false,
            sent: false,
        })
    }
}

//! COMMAND_LONG / COMMAND_INT / SET_MODE handling, PX4 semantics (mavlink_compat.md §4, §5.1).
//!
//! Every command addressed to us gets exactly one COMMAND_ACK, sent to the requester with the
//! extension target fields filled (MAVSDK matches on them), including commands whose id the
//! dialect does not know: those are decoded by hand from the raw payload (the dialect refuses
//! the whole message) and answered UNSUPPORTED. Unset parameters arrive as NaN (MAVSDK, QGC)
//! or 0 (pymavlink) and mean "default/current". Identical retries of an accepted command with
//! side effects inside [`super::CoreConfig::dedupe_window_us`] are re-acknowledged without
//! re-executing (clients resend with the same `confirmation`; a takeoff is never restarted by a
//! retry).

use mavlink_ext::airball::{MESSAGE_INTERVAL_DATA, MavMessage};

use super::core::{CachedAck, GcsCore};
use super::geo::GeoPoint;
use super::outbox::{Dest, LinkId};
use super::streams::{IntervalError, id};
use super::telemetry::{self, TelemetryContext};
use super::vehicle::{CommandResult, HomeRequest, Px4Mode, Severity, VehicleApi, VehicleCommand};
use super::wire::{Reader, RxFrame, Writer};
use crate::mission::MissionType;

/// MAV_RESULT values.
pub mod mav_result {
    /// ACCEPTED.
    pub const ACCEPTED: u8 = 0;
    /// TEMPORARILY_REJECTED.
    pub const TEMPORARILY_REJECTED: u8 = 1;
    /// DENIED.
    pub const DENIED: u8 = 2;
    /// UNSUPPORTED.
    pub const UNSUPPORTED: u8 = 3;
    /// FAILED.
    pub const FAILED: u8 = 4;
}
use mav_result::*;

/// MAV_CMD ids handled here.
pub mod mav_cmd {
    /// NAV_LOITER_UNLIM.
    pub const NAV_LOITER_UNLIM: u16 = 17;
    /// NAV_RETURN_TO_LAUNCH.
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    /// NAV_LAND.
    pub const NAV_LAND: u16 = 21;
    /// NAV_TAKEOFF.
    pub const NAV_TAKEOFF: u16 = 22;
    /// DO_SET_MODE.
    pub const DO_SET_MODE: u16 = 176;
    /// DO_CHANGE_SPEED.
    pub const DO_CHANGE_SPEED: u16 = 178;
    /// DO_SET_HOME.
    pub const DO_SET_HOME: u16 = 179;
    /// DO_FLIGHTTERMINATION.
    pub const DO_FLIGHTTERMINATION: u16 = 185;
    /// DO_REPOSITION.
    pub const DO_REPOSITION: u16 = 192;
    /// DO_SET_MISSION_CURRENT.
    pub const DO_SET_MISSION_CURRENT: u16 = 224;
    /// PREFLIGHT_REBOOT_SHUTDOWN.
    pub const PREFLIGHT_REBOOT_SHUTDOWN: u16 = 246;
    /// MISSION_START.
    pub const MISSION_START: u16 = 300;
    /// COMPONENT_ARM_DISARM.
    pub const COMPONENT_ARM_DISARM: u16 = 400;
    /// GET_HOME_POSITION.
    pub const GET_HOME_POSITION: u16 = 410;
    /// GET_MESSAGE_INTERVAL.
    pub const GET_MESSAGE_INTERVAL: u16 = 510;
    /// SET_MESSAGE_INTERVAL.
    pub const SET_MESSAGE_INTERVAL: u16 = 511;
    /// REQUEST_MESSAGE.
    pub const REQUEST_MESSAGE: u16 = 512;
    /// REQUEST_PROTOCOL_VERSION.
    pub const REQUEST_PROTOCOL_VERSION: u16 = 519;
    /// REQUEST_AUTOPILOT_CAPABILITIES.
    pub const REQUEST_AUTOPILOT_CAPABILITIES: u16 = 520;
}
use mav_cmd::*;

/// Force magic numbers for COMPONENT_ARM_DISARM p2: MAVLink/PX4 21196, ArduPilot 2989 (MAVProxy).
const FORCE_MAGIC: [f64; 2] = [21196.0, 2989.0];

/// A command, decoded by hand from COMMAND_LONG (76) or COMMAND_INT (75).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandIn {
    /// MAV_CMD id (possibly unknown to the dialect).
    pub command: u16,
    /// Params 1-7; for COMMAND_INT p5/p6 = x/y × 1e-7 (NaN when INT32_MAX) and p7 = z.
    pub params: [f64; 7],
    /// COMMAND_INT frame.
    pub frame: Option<u8>,
    /// Target system.
    pub target_system: u8,
    /// Target component.
    pub target_component: u8,
}

impl CommandIn {
    /// Decode message 76 or 75.
    pub fn decode(f: &RxFrame) -> Self {
        let r = Reader(&f.payload);
        let mut params = [0.0; 7];
        for (i, p) in params.iter_mut().take(4).enumerate() {
            *p = f64::from(r.f32(4 * i));
        }
        let frame = if f.msg_id == 75 {
            let deg = |v: i32| {
                if v == i32::MAX {
                    f64::NAN
                } else {
                    f64::from(v) * 1e-7
                }
            };
            params[4] = deg(r.i32(16));
            params[5] = deg(r.i32(20));
            params[6] = f64::from(r.f32(24));
            Some(r.u8(32))
        } else {
            for (i, p) in params.iter_mut().enumerate().skip(4) {
                *p = f64::from(r.f32(4 * i));
            }
            None
        };
        Self {
            command: r.u16(28),
            params,
            frame,
            target_system: r.u8(30),
            target_component: r.u8(31),
        }
    }
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn map_result(r: CommandResult) -> (u8, Option<&'static str>) {
    match r {
        CommandResult::Accepted => (ACCEPTED, None),
        CommandResult::TemporarilyRejected(s) => (TEMPORARILY_REJECTED, Some(s)),
        CommandResult::Denied(s) => (DENIED, Some(s)),
        CommandResult::Failed(s) => (FAILED, Some(s)),
        CommandResult::Unsupported => (UNSUPPORTED, None),
    }
}

/// DO_SET_MODE p1..p3 (or SET_MODE base_mode/custom_mode) → a PX4 mode, or None (DENIED).
pub fn decode_mode(base_mode: u8, main: u8, sub: u8) -> Option<Px4Mode> {
    const CUSTOM: u8 = 1;
    const AUTO: u8 = 4;
    const GUIDED: u8 = 8;
    const STABILIZE: u8 = 16;
    const MANUAL_INPUT: u8 = 64;
    if base_mode & CUSTOM != 0 {
        return Px4Mode { main, sub }.normalized();
    }
    // Legacy base_mode rules (Commander.cpp): AUTO → MISSION, MANUAL_INPUT+GUIDED → POSCTL, ...
    if base_mode & AUTO != 0 {
        Some(Px4Mode::AUTO_MISSION)
    } else if base_mode & MANUAL_INPUT != 0 {
        Some(if base_mode & GUIDED != 0 {
            Px4Mode::POSCTL
        } else if base_mode & STABILIZE != 0 {
            Px4Mode::STABILIZED
        } else {
            Px4Mode::MANUAL
        })
    } else {
        None
    }
}

impl GcsCore {
    pub(super) fn ack(&mut self, link: LinkId, to: (u8, u8), command: u16, result: u8) {
        let mut w = Writer::default();
        w.u16(command).u8(result).u8(0).i32(0).u8(to.0).u8(to.1);
        self.out.send_raw(Dest::Link(link), 77, &w.0);
    }

    pub(super) fn handle_command_frame(
        &mut self,
        now_us: u64,
        link: LinkId,
        f: &RxFrame,
        vehicle: &mut dyn VehicleApi,
    ) {
        let c = CommandIn::decode(f);
        if !self.for_us(c.target_system, c.target_component) {
            if let Some(l) = self.links.get_mut(link) {
                l.rx.not_for_us += 1;
            }
            return;
        }
        let src = (f.sys_id, f.comp_id);
        self.commands.received += 1;
        if c.command == super::failure::INJECT_FAILURE {
            // Answered by the simulator, relayed later (`failure`), or refused now.
            if let super::failure::Handover::Now(result) =
                self.inject_failure(now_us, link, src, c.params, vehicle)
            {
                self.ack(link, src, c.command, result);
            }
            return;
        }
        let result = self.run_command(now_us, link, src, &c, vehicle);
        if result == UNSUPPORTED {
            self.commands.unsupported += 1;
        }
        self.ack(link, src, c.command, result);
    }

    /// SET_MODE message (QGC PX4 plugin): the same as DO_SET_MODE, acknowledged as 176 like PX4.
    pub(super) fn handle_set_mode_msg(
        &mut self,
        now_us: u64,
        link: LinkId,
        src: (u8, u8),
        base_mode: u8,
        custom_mode: u32,
        vehicle: &mut dyn VehicleApi,
    ) {
        self.commands.received += 1;
        let m = Px4Mode::from_custom_mode(custom_mode);
        let c = CommandIn {
            command: DO_SET_MODE,
            params: [
                f64::from(base_mode),
                f64::from(m.main),
                f64::from(m.sub),
                0.0,
                0.0,
                0.0,
                0.0,
            ],
            frame: None,
            target_system: self.cfg.system_id,
            target_component: self.cfg.component_id,
        };
        let result = self.run_command(now_us, link, src, &c, vehicle);
        self.ack(link, src, DO_SET_MODE, result);
    }

    /// Pass a command to the vehicle and report refusals. Accepted commands with side effects
    /// (take-off, mission start, reposition, …) are cached for the retry window, so a client's
    /// retry is re-acknowledged without restarting anything. Arm, disarm and mode changes are
    /// idempotent in the vehicle and always re-evaluated, as are refusals ("temporarily
    /// rejected" must be able to succeed on the next try, e.g. OFFBOARD once setpoints flow).
    fn forward(
        &mut self,
        now_us: u64,
        link: LinkId,
        src: (u8, u8),
        c: &CommandIn,
        cmd: VehicleCommand,
        vehicle: &mut dyn VehicleApi,
    ) -> u8 {
        let cacheable = !matches!(
            cmd,
            VehicleCommand::Arm { .. } | VehicleCommand::Disarm { .. } | VehicleCommand::SetMode(_)
        );
        let key = (src.0, src.1, c.command, c.params.map(f64::to_bits));
        let window = self.cfg.dedupe_window_us;
        self.cmd_cache
            .retain(|e| now_us.saturating_sub(e.at_us) < window);
        if cacheable && let Some(hit) = self.cmd_cache.iter().find(|e| e.key == key) {
            self.commands.duplicates += 1;
            return hit.result;
        }
        let (result, reason) = map_result(vehicle.command(now_us, cmd));
        self.vehicle_touched = true;
        if let Some(text) = reason {
            self.out
                .status_text(Dest::Link(link), Severity::Critical, text);
        }
        if cacheable && result == ACCEPTED {
            if self.cmd_cache.len() >= 8 {
                self.cmd_cache.pop_front();
            }
            self.cmd_cache.push_back(CachedAck {
                key,
                at_us: now_us,
                result,
            });
        }
        result
    }

    fn home_alt(&self) -> f64 {
        self.snap.home.map_or(self.snap.origin.alt_m, |h| h.alt_m)
    }

    fn relative_frame(c: &CommandIn) -> bool {
        matches!(c.frame, Some(3) | Some(6))
    }

    /// Send a one-shot message for REQUEST_MESSAGE & co.; false if unavailable now.
    fn send_now(&mut self, link: LinkId, msg_id: u32) -> bool {
        let ctx = TelemetryContext {
            snap: &self.snap,
            params: self.params.store(),
            system_id: self.cfg.system_id,
            mission_count: self.mission.items(MissionType::Mission).len() as u16,
            plan_ids: [MissionType::Mission, MissionType::Fence, MissionType::Rally]
                .map(|t| self.mission.plan_id(t)),
        };
        match telemetry::build(msg_id, &ctx) {
            Some(m) => {
                self.out.send(Dest::Link(link), &m);
                true
            }
            None => false,
        }
    }

    fn run_command(
        &mut self,
        now_us: u64,
        link: LinkId,
        src: (u8, u8),
        c: &CommandIn,
        vehicle: &mut dyn VehicleApi,
    ) -> u8 {
        let p = c.params;
        let msg_id =
            |v: f64| (v.is_finite() && v >= 0.0 && v <= f64::from(u32::MAX)).then_some(v as u32);
        match c.command {
            COMPONENT_ARM_DISARM => {
                let force = FORCE_MAGIC.contains(&p[1]);
                let cmd = if p[0] == 1.0 {
                    VehicleCommand::Arm { force }
                } else if p[0] == 0.0 {
                    VehicleCommand::Disarm { force }
                } else {
                    return DENIED;
                };
                self.forward(now_us, link, src, c, cmd, vehicle)
            }
            NAV_TAKEOFF => {
                // PX4: p7 AMSL (COMMAND_INT with a relative frame: above home); NaN → MIS_TAKEOFF_ALT.
                let alt_above_home_m = finite(p[6]).map(|z| {
                    if Self::relative_frame(c) {
                        z
                    } else {
                        z - self.home_alt()
                    }
                });
                let yaw_rad = finite(p[3]).map(f64::to_radians);
                self.forward(
                    now_us,
                    link,
                    src,
                    c,
                    VehicleCommand::Takeoff {
                        alt_above_home_m,
                        yaw_rad,
                    },
                    vehicle,
                )
            }
            NAV_LAND => self.forward(now_us, link, src, c, VehicleCommand::Land, vehicle),
            NAV_RETURN_TO_LAUNCH => self.forward(
                now_us,
                link,
                src,
                c,
                VehicleCommand::ReturnToLaunch,
                vehicle,
            ),
            NAV_LOITER_UNLIM => self.forward(
                now_us,
                link,
                src,
                c,
                VehicleCommand::SetMode(Px4Mode::AUTO_LOITER),
                vehicle,
            ),
            DO_SET_MODE => {
                let byte = |v: f64| {
                    if v.is_finite() {
                        v.clamp(0.0, 255.0) as u8
                    } else {
                        0
                    }
                };
                match decode_mode(byte(p[0]), byte(p[1]), byte(p[2])) {
                    Some(mode) => {
                        self.forward(now_us, link, src, c, VehicleCommand::SetMode(mode), vehicle)
                    }
                    None => {
                        self.out.status_text(
                            Dest::Link(link),
                            Severity::Critical,
                            "Unsupported mode",
                        );
                        DENIED
                    }
                }
            }
            DO_FLIGHTTERMINATION => {
                if p[0] > 0.5 {
                    self.forward(now_us, link, src, c, VehicleCommand::Terminate, vehicle)
                } else {
                    FAILED
                }
            }
            MISSION_START => {
                let n = self.mission.items(MissionType::Mission).len();
                if n == 0 {
                    self.out.status_text(
                        Dest::Link(link),
                        Severity::Critical,
                        "Mission start: no mission",
                    );
                    return DENIED;
                }
                let first_item = match finite(p[0]) {
                    Some(v) if v >= 0.0 && (v as usize) < n => Some(v as u16),
                    Some(_) => return DENIED,
                    None => None,
                };
                self.forward(
                    now_us,
                    link,
                    src,
                    c,
                    VehicleCommand::MissionStart { first_item },
                    vehicle,
                )
            }
            DO_SET_MISSION_CURRENT => match finite(p[0]) {
                Some(v) if v >= 0.0 && v <= f64::from(u16::MAX) => {
                    self.vehicle_touched = true;
                    if self
                        .mission
                        .set_current(link, v as u16, vehicle, &mut self.out)
                    {
                        ACCEPTED
                    } else {
                        DENIED
                    }
                }
                _ => DENIED,
            },
            DO_SET_HOME => {
                let req = if p[0] == 1.0 {
                    HomeRequest::Current
                } else {
                    match (finite(p[4]), finite(p[5]), finite(p[6])) {
                        (Some(lat), Some(lon), Some(alt))
                            if lat.abs() <= 90.0 && lon.abs() <= 180.0 =>
                        {
                            HomeRequest::At(GeoPoint {
                                lat_deg: lat,
                                lon_deg: lon,
                                alt_m: alt,
                            })
                        }
                        _ => return DENIED,
                    }
                };
                self.forward(now_us, link, src, c, VehicleCommand::SetHome(req), vehicle)
            }
            DO_REPOSITION => {
                let origin = self.snap.origin;
                let (north_m, east_m) = match (finite(p[4]), finite(p[5])) {
                    (Some(lat), Some(lon)) if lat.abs() <= 90.0 && lon.abs() <= 180.0 => {
                        let n = origin.to_ned(&GeoPoint {
                            lat_deg: lat,
                            lon_deg: lon,
                            alt_m: origin.alt_m,
                        });
                        (Some(n.x), Some(n.y))
                    }
                    _ => (None, None),
                };
                let alt_amsl = finite(p[6]).map(|z| {
                    if Self::relative_frame(c) {
                        z + self.home_alt()
                    } else {
                        z
                    }
                });
                let cmd = VehicleCommand::Reposition {
                    north_m,
                    east_m,
                    down_m: alt_amsl.map(|a| origin.alt_m - a),
                    // PX4 (and MAVSDK for PX4) put the heading in radians here.
                    yaw_rad: finite(p[3]),
                    change_mode: finite(p[1]).is_some_and(|f| (f as u32) & 1 != 0),
                };
                self.forward(now_us, link, src, c, cmd, vehicle)
            }
            DO_CHANGE_SPEED => match finite(p[1]) {
                Some(v) if v >= 0.0 => self.forward(
                    now_us,
                    link,
                    src,
                    c,
                    VehicleCommand::ChangeSpeed { speed_m_s: v },
                    vehicle,
                ),
                // −1 / NaN: "no change".
                _ => ACCEPTED,
            },
            PREFLIGHT_REBOOT_SHUTDOWN => {
                if p[0] == 1.0 {
                    self.forward(now_us, link, src, c, VehicleCommand::Reboot, vehicle)
                } else if p[0] == 2.0 {
                    self.forward(now_us, link, src, c, VehicleCommand::Shutdown, vehicle)
                } else {
                    // 0 / NaN: nothing asked of the autopilot itself.
                    ACCEPTED
                }
            }
            REQUEST_MESSAGE => match msg_id(p[0]) {
                Some(m) if telemetry::requestable(m) => {
                    // PX4 sends the message first, then the ACK.
                    if self.send_now(link, m) {
                        ACCEPTED
                    } else {
                        FAILED
                    }
                }
                _ => UNSUPPORTED,
            },
            REQUEST_AUTOPILOT_CAPABILITIES => {
                self.send_now(link, id::AUTOPILOT_VERSION);
                ACCEPTED
            }
            REQUEST_PROTOCOL_VERSION => {
                self.send_now(link, id::PROTOCOL_VERSION);
                ACCEPTED
            }
            GET_HOME_POSITION => {
                if self.send_now(link, id::HOME_POSITION) {
                    ACCEPTED
                } else {
                    FAILED
                }
            }
            SET_MESSAGE_INTERVAL => {
                let Some(m) = msg_id(p[0]) else { return DENIED };
                let Some(l) = self.links.get_mut(link) else {
                    return FAILED;
                };
                match l.streams.set_interval(now_us, m, p[1]) {
                    Ok(()) => ACCEPTED,
                    Err(IntervalError::UnknownMessage) => FAILED,
                    Err(IntervalError::BadInterval) => DENIED,
                }
            }
            GET_MESSAGE_INTERVAL => {
                let Some(m) = msg_id(p[0]) else { return DENIED };
                let interval_us = match self.links.get(link).and_then(|l| l.streams.interval_us(m))
                {
                    Some(Some(us)) => i32::try_from(us).unwrap_or(i32::MAX),
                    Some(None) => -1,
                    None => 0,
                };
                let reply = MESSAGE_INTERVAL_DATA {
                    interval_us,
                    message_id: m.min(u32::from(u16::MAX)) as u16,
                };
                self.out
                    .send(Dest::Link(link), &MavMessage::MESSAGE_INTERVAL(reply));
                ACCEPTED
            }
            _ => UNSUPPORTED,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_decoding_follows_px4() {
        assert_eq!(decode_mode(1, 6, 0), Some(Px4Mode::OFFBOARD));
        assert_eq!(decode_mode(29, 4, 3), Some(Px4Mode::AUTO_LOITER));
        assert_eq!(decode_mode(1, 4, 0), Some(Px4Mode::AUTO_MISSION));
        assert_eq!(decode_mode(1, 4, 77), None);
        assert_eq!(decode_mode(1, 42, 0), None);
        assert_eq!(decode_mode(4, 0, 0), Some(Px4Mode::AUTO_MISSION));
        assert_eq!(decode_mode(64 | 8, 0, 0), Some(Px4Mode::POSCTL));
        assert_eq!(decode_mode(64 | 16, 0, 0), Some(Px4Mode::STABILIZED));
        assert_eq!(decode_mode(0, 6, 0), None);
    }
}

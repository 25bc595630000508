//! Commander: arming, flight modes and failsafes.
//!
//! The commander is a pure state machine, driven once per control tick with the vehicle time
//! and a [`Context`] snapshot (estimate validity, setpoint freshness, link health, landed
//! state). It decides *which* setpoint source flies the vehicle; the guidance stage turns that
//! decision into a pose reference.
//!
//! Vocabulary (PX4's, so ground stations see what they expect):
//! - *arm state*: disarmed or armed; motors are zero when disarmed;
//! - *mode*: the PX4 navigation state, encoded in HEARTBEAT `custom_mode` as
//!   `main << 16 | sub << 24` ([`FlightMode::px4_custom_mode`]);
//! - *failsafe*: a forced mode change on offboard setpoint loss (`COM_OF_LOSS_T`, then
//!   `COM_OBL_ACT`), GCS link loss (`COM_DL_LOSS_T`, then `NAV_DLL_ACT`), an invalid estimate
//!   (land if attitude survives, otherwise disarm: a landing without a position is flown as
//!   PX4's Descend, [`descend`]), or plant link loss (disarm);
//! - *actuator failure* (found by [`crate::health`]): a critical event, then Hold (the
//!   reconfigured allocation keeps the attitude and the position), or Land when the
//!   remaining authority is not enough; PX4's `COM_ACT_FAIL_ACT` offers the same choices.

pub mod descend;
mod modes;

pub use modes::{FailsafeAction, FlightMode};

/// A take-off target further than this from home [m] is a client error (p7 = ±1e9), refused
/// rather than flown or floored.
pub const MAX_TAKEOFF_ALT_M: f64 = 10_000.0;

/// Commander configuration (Copy; built from parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommanderConfig {
    /// Offboard setpoint loss timeout [µs] (PX4 `COM_OF_LOSS_T`, default 1 s).
    pub offboard_loss_timeout_us: u64,
    /// Action after offboard loss (PX4 `COM_OBL_ACT`; default Hold, since there is no RC).
    pub offboard_loss_action: FailsafeAction,
    /// GCS heartbeat loss timeout [µs] (PX4 `COM_DL_LOSS_T`, default 10 s); 0 disables.
    pub gcs_loss_timeout_us: u64,
    /// Action after GCS loss (PX4 `NAV_DLL_ACT`; default disabled as in PX4 SITL).
    pub gcs_loss_action: FailsafeAction,
    /// Disarm this long after landing is detected [µs] (PX4 `COM_DISARM_LAND`, 2 s);
    /// `u64::MAX` never (a negative parameter).
    pub disarm_after_land_us: u64,
    /// Disarm this long after arming when no take-off followed [µs] (`COM_DISARM_PRFLT`, 10 s);
    /// `u64::MAX` never (a negative parameter).
    pub disarm_preflight_us: u64,
    /// Take-off climb above the arming altitude [m] (`MIS_TAKEOFF_ALT`, 2.5 m).
    pub takeoff_alt_m: f64,
    /// Loss of plant frames longer than this [µs] disarms (the vehicle cannot be controlled).
    pub plant_loss_timeout_us: u64,
}

impl Default for CommanderConfig {
    fn default() -> Self {
        Self {
            offboard_loss_timeout_us: 1_000_000,
            offboard_loss_action: FailsafeAction::Hold,
            gcs_loss_timeout_us: 0,
            gcs_loss_action: FailsafeAction::None,
            disarm_after_land_us: 2_000_000,
            disarm_preflight_us: 10_000_000,
            takeoff_alt_m: 2.5,
            plant_loss_timeout_us: 500_000,
        }
    }
}

/// What the commander needs to know about the rest of the vehicle each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Context {
    /// The attitude estimate is valid.
    pub attitude_valid: bool,
    /// The position estimate is valid.
    pub position_valid: bool,
    /// Time of the last valid offboard setpoint [µs], if any was ever received.
    pub last_offboard_us: Option<u64>,
    /// Time of the last GCS heartbeat [µs], if any.
    pub last_gcs_heartbeat_us: Option<u64>,
    /// The land detector reports the vehicle on the ground.
    pub landed: bool,
    /// The active take-off has reached its altitude.
    pub takeoff_done: bool,
    /// The onboard mission has finished (its last item reached).
    pub mission_done: bool,
    /// A mission with at least one item is stored.
    pub mission_available: bool,
}

/// A request to the commander (from a link, the mission executor or a test).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// Arm; `force` skips the pre-arm checks (MAVLink param2 = 21196).
    Arm {
        /// Skip checks.
        force: bool,
    },
    /// Disarm; without `force` it is refused in flight.
    Disarm {
        /// Disarm even in flight.
        force: bool,
    },
    /// Switch to a mode.
    SetMode(FlightMode),
    /// Take off to `alt_above_home_m` (None: `MIS_TAKEOFF_ALT` above the current altitude).
    Takeoff {
        /// Target height above home [m].
        alt_above_home_m: Option<f64>,
    },
    /// Land at the current position.
    Land,
    /// Flight termination: motors off at once.
    Terminate,
}

/// Why a request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Refused now, may succeed later (MAV_RESULT_TEMPORARILY_REJECTED).
    TemporarilyRejected(&'static str),
    /// Refused in this state (MAV_RESULT_DENIED).
    Denied(&'static str),
}

impl Refusal {
    /// The human-readable reason (for STATUSTEXT).
    pub fn reason(&self) -> &'static str {
        match self {
            Self::TemporarilyRejected(r) | Self::Denied(r) => r,
        }
    }
}

/// A notable commander event, kept for STATUSTEXT and logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// Armed.
    Armed,
    /// Disarmed, with the reason.
    Disarmed(&'static str),
    /// Mode changed.
    ModeChanged(FlightMode),
    /// A failsafe fired, with the reason.
    Failsafe(&'static str),
    /// A critical fault was found (STATUSTEXT severity CRITICAL), with the operator message.
    Critical(&'static str),
}

/// The commander state machine.
#[derive(Debug, Clone)]
pub struct Commander {
    cfg: CommanderConfig,
    armed: bool,
    mode: FlightMode,
    armed_at_us: u64,
    landed_since_us: Option<u64>,
    /// Airborne at least once since arming (auto-disarm on landing needs it).
    has_flown: bool,
    takeoff_target_m: Option<f64>,
    terminated: bool,
    events: [Option<Event>; 8],
    n_events: usize,
    /// Incremented whenever the arm state or mode changes (heartbeat on change).
    generation: u32,
}

impl Commander {
    /// A disarmed commander in Hold.
    pub fn new(cfg: CommanderConfig) -> Self {
        Self {
            cfg,
            armed: false,
            mode: FlightMode::Hold,
            armed_at_us: 0,
            landed_since_us: None,
            has_flown: false,
            takeoff_target_m: None,
            terminated: false,
            events: [None; 8],
            n_events: 0,
            generation: 0,
        }
    }

    /// Replace the configuration (parameters changed).
    pub fn set_config(&mut self, cfg: CommanderConfig) {
        self.cfg = cfg;
    }

    /// The configuration in use.
    pub fn config(&self) -> &CommanderConfig {
        &self.cfg
    }

    /// Motors armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Current mode.
    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    /// Changes whenever arm state or mode changes.
    pub fn generation(&self) -> u32 {
        self.generation
    }

    /// Flight termination latched (cleared only by disarm + re-arm).
    pub fn terminated(&self) -> bool {
        self.terminated
    }

    /// The pending take-off target height above home [m], if a take-off was requested.
    pub fn takeoff_target_m(&self) -> Option<f64> {
        self.takeoff_target_m
    }

    /// Drain the events recorded since the last call.
    pub fn take_events(&mut self) -> impl Iterator<Item = Event> + '_ {
        let n = std::mem::take(&mut self.n_events);
        self.events[..n].iter_mut().filter_map(Option::take)
    }

    fn record(&mut self, e: Event) {
        if self.n_events < self.events.len() {
            self.events[self.n_events] = Some(e);
            self.n_events += 1;
        }
        self.generation = self.generation.wrapping_add(1);
    }

    fn set_mode(&mut self, mode: FlightMode) {
        if mode != self.mode {
            self.mode = mode;
            self.record(Event::ModeChanged(mode));
        }
    }

    fn disarm(&mut self, reason: &'static str) {
        if self.armed {
            self.armed = false;
            self.has_flown = false;
            self.landed_since_us = None;
            self.takeoff_target_m = None;
            self.record(Event::Disarmed(reason));
        }
        if matches!(self.mode, FlightMode::Land | FlightMode::Takeoff) {
            self.set_mode(FlightMode::Hold);
        }
    }

    fn offboard_fresh(&self, now_us: u64, ctx: &Context) -> bool {
        ctx.last_offboard_us
            .is_some_and(|t| now_us.saturating_sub(t) <= self.cfg.offboard_loss_timeout_us)
    }

    /// Handle a request; `Ok` means accepted.
    pub fn request(&mut self, now_us: u64, req: Request, ctx: &Context) -> Result<(), Refusal> {
        match req {
            Request::Arm { force } => {
                if self.armed {
                    return Ok(());
                }
                if !force {
                    if !ctx.attitude_valid || !ctx.position_valid {
                        return Err(Refusal::TemporarilyRejected(
                            "Arming denied: estimate not valid",
                        ));
                    }
                    if self.mode == FlightMode::Offboard && !self.offboard_fresh(now_us, ctx) {
                        return Err(Refusal::TemporarilyRejected(
                            "Arming denied: no offboard setpoint stream",
                        ));
                    }
                    if self.mode == FlightMode::Mission && !ctx.mission_available {
                        return Err(Refusal::TemporarilyRejected("Arming denied: no mission"));
                    }
                }
                self.armed = true;
                self.terminated = false;
                self.armed_at_us = now_us;
                self.has_flown = false;
                self.landed_since_us = None;
                self.record(Event::Armed);
                Ok(())
            }
            Request::Disarm { force } => {
                if !force && self.armed && !ctx.landed {
                    return Err(Refusal::Denied("Disarming denied: not landed"));
                }
                self.disarm(if force { "forced" } else { "commanded" });
                Ok(())
            }
            Request::SetMode(mode) => self.try_mode(now_us, mode, ctx),
            Request::Takeoff { alt_above_home_m } => {
                if alt_above_home_m.is_some_and(|a| a.abs() > MAX_TAKEOFF_ALT_M) {
                    return Err(Refusal::Denied("Takeoff denied: altitude out of range"));
                }
                if !ctx.position_valid {
                    return Err(Refusal::TemporarilyRejected("Takeoff denied: no position"));
                }
                self.takeoff_target_m = alt_above_home_m;
                self.set_mode(FlightMode::Takeoff);
                Ok(())
            }
            Request::Land => {
                if !ctx.attitude_valid {
                    return Err(Refusal::TemporarilyRejected("Land denied: no attitude"));
                }
                self.set_mode(FlightMode::Land);
                Ok(())
            }
            Request::Terminate => {
                self.terminated = true;
                self.disarm("flight termination");
                self.record(Event::Failsafe("flight termination"));
                Ok(())
            }
        }
    }

    fn try_mode(&mut self, now_us: u64, mode: FlightMode, ctx: &Context) -> Result<(), Refusal> {
        match mode {
            FlightMode::Offboard if !self.offboard_fresh(now_us, ctx) => Err(
                Refusal::TemporarilyRejected("Switching to Offboard is currently not available"),
            ),
            FlightMode::Offboard if !ctx.position_valid => Err(Refusal::TemporarilyRejected(
                "Offboard needs a valid position estimate",
            )),
            FlightMode::Mission if !ctx.mission_available => {
                Err(Refusal::TemporarilyRejected("No mission available"))
            }
            FlightMode::Hold | FlightMode::Takeoff | FlightMode::Rtl if !ctx.position_valid => Err(
                Refusal::TemporarilyRejected("Mode needs a valid position estimate"),
            ),
            FlightMode::Takeoff => {
                self.takeoff_target_m = None;
                self.set_mode(mode);
                Ok(())
            }
            FlightMode::Unsupported => Err(Refusal::Denied("Unsupported mode")),
            _ => {
                self.set_mode(mode);
                Ok(())
            }
        }
    }

    /// Run once per control tick: failsafes, land detection, take-off completion, auto-disarm.
    pub fn update(&mut self, now_us: u64, ctx: &Context) {
        if !self.armed {
            return;
        }
        if !ctx.landed {
            self.has_flown = true;
        }
        // Estimate loss: without attitude nothing can fly; without position, land level.
        if !ctx.attitude_valid {
            self.record(Event::Failsafe("attitude estimate lost"));
            self.disarm("attitude estimate lost");
            return;
        }
        if !ctx.position_valid && self.mode != FlightMode::Land {
            self.record(Event::Failsafe("position estimate lost: landing"));
            self.set_mode(FlightMode::Land);
        }
        if self.mode == FlightMode::Offboard && !self.offboard_fresh(now_us, ctx) {
            self.record(Event::Failsafe("offboard setpoints lost"));
            self.apply_action(self.cfg.offboard_loss_action);
        }
        if self.cfg.gcs_loss_timeout_us > 0
            && self.cfg.gcs_loss_action != FailsafeAction::None
            && self.mode.is_gcs_loss_relevant()
            && ctx
                .last_gcs_heartbeat_us
                .is_some_and(|t| now_us.saturating_sub(t) > self.cfg.gcs_loss_timeout_us)
        {
            self.record(Event::Failsafe("GCS link lost"));
            self.apply_action(self.cfg.gcs_loss_action);
        }
        if self.mode == FlightMode::Takeoff && ctx.takeoff_done {
            self.set_mode(FlightMode::Hold);
        }
        if self.mode == FlightMode::Mission && ctx.mission_done {
            self.set_mode(FlightMode::Hold);
        }
        // Auto-disarm: after a landing, or when armed on the ground without taking off.
        if ctx.landed {
            let landed_for_us = now_us - *self.landed_since_us.get_or_insert(now_us);
            let landing_done = (self.has_flown || self.mode == FlightMode::Land)
                && landed_for_us >= self.cfg.disarm_after_land_us;
            let idle_on_ground = !self.has_flown
                && !matches!(
                    self.mode,
                    FlightMode::Takeoff | FlightMode::Offboard | FlightMode::Mission
                )
                && now_us.saturating_sub(self.armed_at_us) >= self.cfg.disarm_preflight_us;
            if landing_done {
                self.disarm("landed");
            } else if idle_on_ground {
                self.disarm("no take-off after arming");
            }
        } else {
            self.landed_since_us = None;
        }
    }

    /// An actuator fault was found and the allocation reconfigured around it: report it, and
    /// hold the position unless already landing (or with `land`, when the reconfiguration is
    /// known not to suffice, land at once).
    pub fn actuator_failure(&mut self, text: &'static str, land: bool) {
        self.record(Event::Critical(text));
        if !self.armed {
            return;
        }
        if land {
            self.failsafe(FailsafeAction::Land, "actuator failure: landing");
        } else if !matches!(self.mode, FlightMode::Land | FlightMode::Termination) {
            self.failsafe(FailsafeAction::Hold, "actuator failure: holding position");
        }
    }

    /// The estimator declared an aiding source contradictory (its position estimate is now
    /// invalid): report it (STATUSTEXT severity CRITICAL). The action is the position-loss
    /// failsafe of [`Commander::update`], which sees the invalid estimate.
    pub fn estimator_failure(&mut self, text: &'static str) {
        self.record(Event::Critical(text));
    }

    /// A failsafe decided outside the commander (health stage): record it and act, unless the
    /// action would change nothing (already in that mode, or disarmed).
    pub fn failsafe(&mut self, action: FailsafeAction, why: &'static str) {
        if !self.armed {
            return;
        }
        let already = match action {
            FailsafeAction::Hold => self.mode == FlightMode::Hold,
            FailsafeAction::Land => self.mode == FlightMode::Land,
            FailsafeAction::Rtl => self.mode == FlightMode::Rtl,
            FailsafeAction::None => true,
            FailsafeAction::Terminate | FailsafeAction::Disarm => false,
        };
        if !already {
            self.record(Event::Failsafe(why));
            self.apply_action(action);
        }
    }

    /// The plant link stopped delivering frames: nothing can be controlled.
    pub fn plant_lost(&mut self) {
        if self.armed {
            self.record(Event::Failsafe("plant link lost"));
            self.disarm("plant link lost");
        }
    }

    fn apply_action(&mut self, action: FailsafeAction) {
        match action {
            FailsafeAction::None => {}
            FailsafeAction::Hold => self.set_mode(FlightMode::Hold),
            FailsafeAction::Land => self.set_mode(FlightMode::Land),
            FailsafeAction::Rtl => self.set_mode(FlightMode::Rtl),
            FailsafeAction::Terminate => {
                self.terminated = true;
                self.disarm("failsafe termination");
            }
            FailsafeAction::Disarm => self.disarm("failsafe disarm"),
        }
    }
}

#[cfg(test)]
mod tests;

//! The vehicle's clock as a ground station sees it, and when to send setpoints on it.
//!
//! The autopilot's clock is the simulator's (lockstep, DESIGN §1), and the simulator is in
//! lockstep with the autopilot only, not with us: at `--speed-factor max` hundreds of simulated
//! seconds pass per wall second. So every decision of the flight is taken on the vehicle clock
//! as read from telemetry time stamps, never on the wall clock (which only bounds how long we
//! wait for a stuck process).

use mavlink_ext::airball::MavMessage;

/// The sim time [µs] a telemetry message is stamped with, for the messages whose stamp is the
/// time since boot (not UNIX time). Our own setpoints echoed back do not count.
pub fn telemetry_time_us(msg: &MavMessage) -> Option<u64> {
    let ms = |t: u32| Some(u64::from(t) * 1000);
    match msg {
        MavMessage::ATTITUDE(m) => ms(m.time_boot_ms),
        MavMessage::ATTITUDE_QUATERNION(m) => ms(m.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(m) => ms(m.time_boot_ms),
        MavMessage::GLOBAL_POSITION_INT(m) => ms(m.time_boot_ms),
        MavMessage::SYSTEM_TIME(m) => ms(m.time_boot_ms),
        MavMessage::AIRBALL_ACTUATOR_STATUS(m) => Some(m.time_usec),
        MavMessage::AIRBALL_CONTROLLER_STATUS(m) => Some(m.time_usec),
        _ => None,
    }
}

/// The latest vehicle time seen [µs]; never goes back (UDP may reorder).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VehicleClock {
    now_us: Option<u64>,
}

impl VehicleClock {
    /// Note a stamp; true when the clock advanced.
    pub fn observe(&mut self, stamp_us: u64) -> bool {
        match self.now_us {
            Some(now) if stamp_us <= now => false,
            _ => {
                self.now_us = Some(stamp_us);
                true
            }
        }
    }

    /// Vehicle time [µs], `None` before the first stamp.
    pub fn now_us(&self) -> Option<u64> {
        self.now_us
    }
}

/// When to send the next setpoint and which vehicle time to stamp it with.
///
/// A setpoint is sent when the vehicle clock has advanced by `interval` since the last one, and
/// stamped `lookahead` ahead of the clock: it reaches the autopilot a little later (wall latency
/// × speed factor), and the autopilot extrapolates a pose setpoint from its stamp to its own
/// time with the velocity, acceleration and body rate it carries, so a stamp slightly ahead
/// keeps that extrapolation short. After a stall the schedule restarts from the current time
/// instead of sending a burst of stale setpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SetpointSchedule {
    interval_us: u64,
    lookahead_us: u64,
    next_due_us: Option<u64>,
}

impl SetpointSchedule {
    /// `rate_hz` setpoints per second of vehicle time, stamped `lookahead_s` ahead. The rate is
    /// clamped to at most one per µs; a non-finite or non-positive rate means one per 20 ms.
    pub fn new(rate_hz: f64, lookahead_s: f64) -> Self {
        let interval_us = if rate_hz.is_finite() && rate_hz > 0.0 {
            (1e6 / rate_hz).round().max(1.0) as u64
        } else {
            20_000
        };
        let lookahead_us = if lookahead_s.is_finite() && lookahead_s > 0.0 {
            (lookahead_s * 1e6).round() as u64
        } else {
            0
        };
        Self {
            interval_us,
            lookahead_us,
            next_due_us: None,
        }
    }

    /// Interval between setpoints [µs of vehicle time].
    pub fn interval_us(&self) -> u64 {
        self.interval_us
    }

    /// Lookahead [µs].
    pub fn lookahead_us(&self) -> u64 {
        self.lookahead_us
    }

    /// At vehicle time `now_us`: the stamp [µs] of the setpoint to send now, rounded to the
    /// millisecond the message carries, or `None` when none is due.
    pub fn due(&mut self, now_us: u64) -> Option<u64> {
        if self.next_due_us.is_some_and(|due| now_us < due) {
            return None;
        }
        self.next_due_us = Some(now_us + self.interval_us);
        Some(round_to_ms(now_us + self.lookahead_us))
    }

    /// Make the next call to [`SetpointSchedule::due`] send at once (new setpoint source).
    pub fn reset(&mut self) {
        self.next_due_us = None;
    }
}

/// `t_us` rounded to the nearest millisecond, in µs.
pub fn round_to_ms(t_us: u64) -> u64 {
    (t_us + 500) / 1000 * 1000
}

/// A `time_boot_ms` field for vehicle time `t_us` (wraps after 49.7 days, as the field does).
pub fn time_boot_ms(t_us: u64) -> u32 {
    ((t_us + 500) / 1000 % (1 << 32)) as u32
}

/// Mission time [s] of vehicle time `t_us` for a mission started at `t0_us`.
pub fn mission_time_s(t_us: u64, t0_us: u64) -> f64 {
    (t_us as f64 - t0_us as f64) * 1e-6
}

/// Fires when a span of vehicle time has passed or, failing that, a span of wall time: for
/// things the vehicle must see regularly in its own time (our heartbeat) that must not stop
/// when the simulation is slow or paused.
#[derive(Debug, Clone, Copy)]
pub struct DualTimer {
    sim_interval_us: u64,
    wall_interval: std::time::Duration,
    last_sim_us: Option<u64>,
    last_wall: Option<std::time::Instant>,
}

impl DualTimer {
    /// Every `sim_interval_s` of vehicle time or `wall_interval_s` of wall time.
    pub fn new(sim_interval_s: f64, wall_interval_s: f64) -> Self {
        Self {
            sim_interval_us: (sim_interval_s.max(0.0) * 1e6) as u64,
            wall_interval: std::time::Duration::from_secs_f64(wall_interval_s.max(0.0)),
            last_sim_us: None,
            last_wall: None,
        }
    }

    /// Whether it fires now (and restart it when it does).
    pub fn fire(&mut self, sim_us: Option<u64>, wall: std::time::Instant) -> bool {
        let sim_due = match (sim_us, self.last_sim_us) {
            (Some(now), Some(last)) => now >= last + self.sim_interval_us,
            _ => false,
        };
        let wall_due = self
            .last_wall
            .is_none_or(|last| wall.duration_since(last) >= self.wall_interval);
        if sim_due || wall_due {
            self.last_sim_us = sim_us;
            self.last_wall = Some(wall);
            true
        } else {
            if self.last_sim_us.is_none() {
                self.last_sim_us = sim_us;
            }
            false
        }
    }
}

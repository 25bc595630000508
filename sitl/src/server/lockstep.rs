//! Lockstep bookkeeping, the command watchdog, sim-time schedules and wall-clock pacing.
//!
//! Lockstep follows PX4's "Lockstep Sequence" (PX4 user guide, Gazebo Classic simulation):
//! the simulator freewheels until the first HIL_ACTUATOR_CONTROLS with the lockstep flag, then
//! steps once per actuator message. Gazebo's motor timeout (`gazebo_mavlink_interface.cpp`,
//! 0.2 s) zeroes the motors when commands stop while freewheeling.

use std::time::{Duration, Instant};

/// What to do with a lockstep HIL_ACTUATOR_CONTROLS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reply {
    /// Latch it, step the physics one control period and send the next frame.
    Step,
    /// Latch it but do not step: it answers a frame sent while freewheeling, and the answers to
    /// the later frames already in flight are still to come.
    Drain,
}

/// Per-connection lockstep state.
#[derive(Debug, Clone, Copy)]
pub struct LockstepState {
    period_us: u64,
    active: bool,
    first_freewheel_us: Option<u64>,
    last_sent_us: u64,
    drain_left: u64,
    stale_replies: u64,
}

impl LockstepState {
    /// Freewheeling, for a control period of `period_us`.
    pub fn new(period_us: u64) -> Self {
        Self {
            period_us,
            active: false,
            first_freewheel_us: None,
            last_sent_us: 0,
            drain_left: 0,
            stale_replies: 0,
        }
    }

    /// Lockstep replies (after the drain) that named an earlier frame than the last one sent:
    /// the exchange ran with a frame in flight, so the physics stepped on commands one period
    /// old. Zero on a healthy link (clients that do not echo the time are not counted).
    pub fn stale_replies(&self) -> u64 {
        self.stale_replies
    }

    /// Whether lockstep has started on this connection.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// A frame with HIL_SENSOR time `time_us` went out.
    pub fn on_frame_sent(&mut self, time_us: u64) {
        if !self.active && self.first_freewheel_us.is_none() {
            self.first_freewheel_us = Some(time_us);
        }
        self.last_sent_us = time_us;
    }

    /// A HIL_ACTUATOR_CONTROLS that takes part in lockstep (the flag is set, or lockstep has
    /// started) with `time_usec`. Once lockstep runs, every actuator message is one exchange.
    ///
    /// At the switch from freewheel, several frames may be in flight. PX4 stamps its actuator
    /// message with its clock, which in lockstep is the last HIL_SENSOR time; if the first reply
    /// names an earlier freewheel frame, the replies to the frames after it are drained without
    /// stepping, so that the exchange does not run permanently behind by the frames in flight.
    /// A client that does not echo the time (0 or its own clock) simply steps on every reply.
    pub fn on_controls(&mut self, time_usec: u64) -> Reply {
        if !self.active {
            self.active = true;
            if let Some(first) = self.first_freewheel_us
                && time_usec != 0
                && (first..self.last_sent_us).contains(&time_usec)
                && self.period_us > 0
            {
                self.drain_left = (self.last_sent_us - time_usec).div_ceil(self.period_us);
            }
        }
        if self.drain_left > 0 {
            self.drain_left -= 1;
            Reply::Drain
        } else {
            if time_usec != 0 && time_usec < self.last_sent_us {
                self.stale_replies += 1;
            }
            Reply::Step
        }
    }
}

/// Zeroes the motors when actuator commands stop for `timeout_us` of sim time.
#[derive(Debug, Clone, Copy)]
pub struct CommandWatchdog {
    timeout_us: u64,
    last_command_us: Option<u64>,
}

impl CommandWatchdog {
    /// A watchdog that has not seen a command yet (so it reads as expired).
    pub fn new(timeout_us: u64) -> Self {
        Self {
            timeout_us,
            last_command_us: None,
        }
    }

    /// A command arrived at sim time `now_us`.
    pub fn on_command(&mut self, now_us: u64) {
        self.last_command_us = Some(now_us);
    }

    /// Whether the last command is older than the timeout at sim time `now_us`.
    pub fn expired(&self, now_us: u64) -> bool {
        self.last_command_us
            .is_none_or(|t| now_us.saturating_sub(t) >= self.timeout_us)
    }
}

/// Fires once per `interval_us` of sim time, drift-free.
#[derive(Debug, Clone, Copy)]
pub struct Every {
    interval_us: u64,
    next_us: u64,
}

impl Every {
    /// First due at `start_us`. An interval of 0 fires on every call.
    pub fn new(interval_us: u64, start_us: u64) -> Self {
        Self {
            interval_us,
            next_us: start_us,
        }
    }

    /// Whether it is due at `now_us` (and if so, schedule the next time).
    pub fn due(&mut self, now_us: u64) -> bool {
        if now_us < self.next_us {
            return false;
        }
        // Saturating: the interval comes from the link (SET_MESSAGE_INTERVAL) and may be huge.
        self.next_us = self.next_us.saturating_add(self.interval_us);
        if self.next_us <= now_us {
            // Fell behind (e.g. a coarse caller); do not burst to catch up.
            self.next_us = now_us.saturating_add(self.interval_us);
        }
        true
    }
}

/// How fast sim time runs relative to wall time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// Sim time paced at this many times wall time (> 0, finite).
    Factor(f64),
    /// Unpaced: as fast as the exchange goes.
    Max,
}

impl std::fmt::Display for Speed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Speed::Factor(x) => write!(f, "{x}"),
            Speed::Max => write!(f, "max"),
        }
    }
}

/// Holds sim time at `factor` × wall time by giving each sim time a wall deadline.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    factor: Option<f64>,
    anchor: Option<(Instant, u64)>,
}

/// Behind schedule by more than this, the pacer re-anchors instead of bursting to catch up
/// (e.g. after the autopilot stalled).
const MAX_LAG: Duration = Duration::from_millis(100);

impl Pacer {
    /// A pacer for `speed`.
    pub fn new(speed: Speed) -> Self {
        let factor = match speed {
            Speed::Factor(x) if x.is_finite() && x > 0.0 => Some(x),
            _ => None,
        };
        Self {
            factor,
            anchor: None,
        }
    }

    /// Forget the anchor; the next call anchors at its sim time (after a pause or a switch).
    pub fn reset(&mut self) {
        self.anchor = None;
    }

    /// Wall deadline for sim time `sim_us`, or `None` when unpaced.
    pub fn deadline(&mut self, sim_us: u64) -> Option<Instant> {
        let factor = self.factor?;
        let now = Instant::now();
        let (wall0, sim0) = *self.anchor.get_or_insert((now, sim_us));
        let ahead_s = sim_us.saturating_sub(sim0) as f64 * 1e-6 / factor;
        let target = wall0 + Duration::from_secs_f64(ahead_s);
        if now.saturating_duration_since(target) > MAX_LAG {
            self.anchor = Some((now, sim_us));
            return Some(now);
        }
        Some(target)
    }

    /// Sleep until the deadline of `sim_us`.
    pub fn pace(&mut self, sim_us: u64) {
        if let Some(target) = self.deadline(sim_us) {
            let now = Instant::now();
            if target > now {
                std::thread::sleep(target - now);
            }
        }
    }
}

/// Buckets per octave of [`LatencyHistogram`] (resolution 2^(1/4) ≈ 19 %).
const BUCKETS_PER_OCTAVE: f64 = 4.0;
/// Buckets: 1 µs up to 2^24 µs (≈ 17 s); longer waits land in the last one.
const BUCKETS: usize = 96;

/// Wall-time latencies [µs] in logarithmic buckets: bounded memory however long the run, and
/// quantiles within one bucket (19 %), which is what a profile of the exchange needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencyHistogram {
    counts: [u64; BUCKETS],
    n: u64,
    sum_us: f64,
    max_us: f64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            counts: [0; BUCKETS],
            n: 0,
            sum_us: 0.0,
            max_us: 0.0,
        }
    }
}

impl LatencyHistogram {
    /// Add one sample.
    pub fn record(&mut self, d: Duration) {
        let us = d.as_secs_f64() * 1e6;
        let k = if us <= 1.0 {
            0
        } else {
            ((us.log2() * BUCKETS_PER_OCTAVE).ceil() as usize).min(BUCKETS - 1)
        };
        self.counts[k] += 1;
        self.n += 1;
        self.sum_us += us;
        self.max_us = self.max_us.max(us);
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Mean [µs] (0 when empty).
    pub fn mean_us(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum_us / self.n as f64
        }
    }

    /// Largest sample [µs].
    pub fn max_us(&self) -> f64 {
        self.max_us
    }

    /// The `q` quantile (0..=1) [µs]: the upper edge of the bucket it falls in (0 when empty).
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.n as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (k, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return 2f64.powf(k as f64 / BUCKETS_PER_OCTAVE).min(self.max_us);
            }
        }
        self.max_us
    }

    /// Merge another histogram into this one.
    pub fn merge(&mut self, other: &LatencyHistogram) {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a += b;
        }
        self.n += other.n;
        self.sum_us += other.sum_us;
        self.max_us = self.max_us.max(other.max_us);
    }
}

impl std::fmt::Display for LatencyHistogram {
    /// `p50/p90/p99/max` [µs], e.g. `12/30/85/2100 µs`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.0}/{:.0}/{:.0}/{:.0} µs (mean {:.1})",
            self.quantile_us(0.5),
            self.quantile_us(0.9),
            self.quantile_us(0.99),
            self.max_us,
            self.mean_us()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_reply_to_latest_frame_steps() {
        let mut l = LockstepState::new(4000);
        l.on_frame_sent(4000);
        l.on_frame_sent(8000);
        assert_eq!(l.on_controls(8000), Reply::Step);
        assert!(l.is_active());
        assert_eq!(l.on_controls(8000), Reply::Step);
    }

    #[test]
    fn replies_to_frames_in_flight_are_drained() {
        let mut l = LockstepState::new(4000);
        for t in [4000, 8000, 12_000, 16_000] {
            l.on_frame_sent(t);
        }
        // Replies to 4000, 8000, 12000 drain; the reply to 16000 steps.
        assert_eq!(l.on_controls(4000), Reply::Drain);
        assert_eq!(l.on_controls(8000), Reply::Drain);
        assert_eq!(l.on_controls(12_000), Reply::Drain);
        assert_eq!(l.on_controls(16_000), Reply::Step);
        l.on_frame_sent(20_000);
        assert_eq!(l.on_controls(20_000), Reply::Step);
    }

    #[test]
    fn clients_that_do_not_echo_time_always_step() {
        let mut l = LockstepState::new(4000);
        l.on_frame_sent(4000);
        l.on_frame_sent(8000);
        assert_eq!(l.on_controls(0), Reply::Step);
        let mut l = LockstepState::new(4000);
        l.on_frame_sent(4000);
        l.on_frame_sent(8000);
        assert_eq!(l.on_controls(999_999_999), Reply::Step);
    }

    #[test]
    fn watchdog_expires_after_timeout() {
        let mut w = CommandWatchdog::new(200_000);
        assert!(w.expired(0));
        w.on_command(1_000_000);
        assert!(!w.expired(1_199_999));
        assert!(w.expired(1_200_000));
    }

    #[test]
    fn every_is_drift_free() {
        let mut e = Every::new(20_000, 0);
        let fired: Vec<u64> = (0..50u64).map(|i| i * 4000).filter(|&t| e.due(t)).collect();
        assert_eq!(
            fired,
            vec![
                0, 20_000, 40_000, 60_000, 80_000, 100_000, 120_000, 140_000, 160_000, 180_000
            ]
        );
        let mut all = Every::new(0, 0);
        assert!(all.due(5) && all.due(5) && all.due(6));
    }

    #[test]
    fn pacer_deadlines_follow_the_speed_factor() {
        let mut p = Pacer::new(Speed::Factor(2.0));
        let d0 = p.deadline(4000).unwrap();
        // 1 s of sim time later at 2× = 0.5 s of wall time later, exactly (no drift).
        let d1 = p.deadline(1_004_000).unwrap();
        assert_eq!(d1 - d0, Duration::from_millis(500));
        assert!(Pacer::new(Speed::Max).deadline(1_000_000).is_none());
    }

    #[test]
    fn pacer_sleeps_to_hold_the_pace() {
        let mut p = Pacer::new(Speed::Factor(2.0));
        let t0 = Instant::now();
        for k in 0..=25u64 {
            p.pace(k * 4000); // 100 ms of sim time at 2× = 50 ms of wall time
        }
        let wall = t0.elapsed();
        // It slept (a lower bound holds under any load). That overshoots do not accumulate is
        // the deadline arithmetic above, exact; the wall time's excess depends on the load.
        assert!(wall >= Duration::from_millis(49), "{wall:?}");
        println!("26 paced frames at 2×: {wall:?} (ideal 50 ms)");
    }

    #[test]
    fn histogram_quantiles_are_within_a_bucket() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile_us(0.5), 0.0);
        for us in 1..=1000u64 {
            h.record(Duration::from_micros(us));
        }
        assert_eq!(h.count(), 1000);
        assert!((h.mean_us() - 500.5).abs() < 1e-9);
        for (q, exact) in [(0.5, 500.0), (0.9, 900.0), (0.99, 990.0)] {
            let got = h.quantile_us(q);
            assert!(got >= exact && got <= exact * 1.19 + 1.0, "q{q}: {got}");
        }
        assert_eq!(h.quantile_us(1.0), 1000.0);
        let mut m = LatencyHistogram::default();
        m.record(Duration::from_secs(100));
        m.merge(&h);
        assert_eq!(m.count(), 1001);
        assert_eq!(m.max_us(), 100e6);
    }
}

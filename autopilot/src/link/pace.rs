//! The vehicle clock's pace against the wall clock, for the links' send policy.

use std::time::{Duration, Instant};

/// Watches the vehicle clock against the wall clock. At real-time pace each frame goes out in
/// its own datagram, as PX4 sends them; when the simulator runs unpaced (`--speed-factor max`,
/// hundreds of sim seconds per wall second) the frames of one poll share one datagram per
/// destination, which saves ~2 `sendto` per control period and ground-station wake-ups.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct PaceWatch {
    /// Start of the current window: wall instant and vehicle time [µs].
    window: Option<(Instant, u64)>,
    pub(super) unpaced: bool,
}

impl PaceWatch {
    /// Wall time over which the pace is judged.
    pub(super) const WINDOW: Duration = Duration::from_millis(50);
    /// Sim seconds per wall second above which the clock counts as unpaced.
    const UNPACED_RATIO: f64 = 2.0;

    /// Note vehicle time `now_us`; returns whether the clock runs unpaced.
    pub(super) fn observe(&mut self, now_us: u64) -> bool {
        match self.window {
            Some((t0, sim0_us)) if now_us >= sim0_us => {
                let wall = t0.elapsed();
                if wall >= Self::WINDOW {
                    let sim_s = (now_us - sim0_us) as f64 * 1e-6;
                    self.unpaced = sim_s > Self::UNPACED_RATIO * wall.as_secs_f64();
                    self.window = Some((Instant::now(), now_us));
                }
            }
            // First call, or the clock went back (a new plant session): a new window.
            _ => {
                self.window = Some((Instant::now(), now_us));
                self.unpaced = false;
            }
        }
        self.unpaced
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pace_watch_tells_an_unpaced_clock_from_real_time() {
        let mut w = PaceWatch::default();
        assert!(!w.observe(0), "no verdict before a window has passed");
        std::thread::sleep(PaceWatch::WINDOW + Duration::from_millis(10));
        // 10 s of vehicle time in ~60 ms of wall time.
        assert!(w.observe(10_000_000));
        // Real time: vehicle time advances by the wall time slept (a late wake-up only
        // lowers the ratio).
        let t = Instant::now();
        std::thread::sleep(PaceWatch::WINDOW + Duration::from_millis(10));
        let us = t.elapsed().as_micros() as u64;
        assert!(!w.observe(10_000_000 + us));
        // The clock going back (a new plant session) starts over, paced until shown otherwise.
        std::thread::sleep(PaceWatch::WINDOW + Duration::from_millis(10));
        assert!(w.observe(100_000_000));
        assert!(!w.observe(5));
    }
}

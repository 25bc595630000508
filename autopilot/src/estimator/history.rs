//! A fixed ring of past state snapshots for delayed measurements.
//!
//! A delayed measurement is compared with the state *at its measurement time* (interpolated
//! between the two bracketing ticks) instead of the current state; the resulting correction is
//! applied to the current state with the measurement model mapped through the state transition
//! over the delay (the "measurement extrapolation" form of delayed-measurement fusion: Larsen,
//! Andersen, Ravn, Poulsen, *Incorporation of time delayed measurements in a discrete-time
//! Kalman filter*, IEEE CDC 1998). Snapshots newer than the measurement are corrected too, so
//! the next delayed measurement compares against a history that already contains this one.

use nalgebra::{UnitQuaternion, Vector3};

/// Snapshots kept: 64 ticks (256 ms at 250 Hz, 64 ms at 1 kHz).
pub const HISTORY_LEN: usize = 64;

/// The state at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Vehicle time [µs].
    pub time_us: u64,
    /// Attitude, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Position [m], NED.
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
}

/// The ring (no heap).
#[derive(Debug, Clone)]
pub struct History {
    ring: [Snapshot; HISTORY_LEN],
    /// Index of the newest snapshot.
    head: usize,
    len: usize,
}

impl History {
    /// An empty history.
    pub fn new() -> Self {
        let blank = Snapshot {
            time_us: 0,
            q_ned_frd: UnitQuaternion::identity(),
            p_ned: Vector3::zeros(),
            v_ned: Vector3::zeros(),
        };
        Self {
            ring: [blank; HISTORY_LEN],
            head: 0,
            len: 0,
        }
    }

    /// Forget everything.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Append the newest snapshot (the oldest falls out when full).
    pub fn push(&mut self, s: Snapshot) {
        self.head = (self.head + 1) % HISTORY_LEN;
        self.ring[self.head] = s;
        self.len = (self.len + 1).min(HISTORY_LEN);
    }

    /// Snapshot `k` ticks back (0 = newest).
    fn back(&self, k: usize) -> &Snapshot {
        &self.ring[(self.head + HISTORY_LEN - k) % HISTORY_LEN]
    }

    fn back_mut(&mut self, k: usize) -> &mut Snapshot {
        &mut self.ring[(self.head + HISTORY_LEN - k) % HISTORY_LEN]
    }

    /// The state at `time_us`, interpolated between the bracketing snapshots (the newest one
    /// for times at or after it). `None` when empty or older than the oldest snapshot.
    pub fn at(&self, time_us: u64) -> Option<Snapshot> {
        if self.len == 0 {
            return None;
        }
        let newest = self.back(0);
        if time_us >= newest.time_us {
            return Some(*newest);
        }
        for k in 1..self.len {
            let older = self.back(k);
            if older.time_us <= time_us {
                let newer = self.back(k - 1);
                let span = (newer.time_us - older.time_us) as f64;
                let a = if span > 0.0 {
                    (time_us - older.time_us) as f64 / span
                } else {
                    1.0
                };
                let q = older
                    .q_ned_frd
                    .try_slerp(&newer.q_ned_frd, a, 1e-12)
                    .unwrap_or(newer.q_ned_frd);
                return Some(Snapshot {
                    time_us,
                    q_ned_frd: q,
                    p_ned: older.p_ned.lerp(&newer.p_ned, a),
                    v_ned: older.v_ned.lerp(&newer.v_ned, a),
                });
            }
        }
        None
    }

    /// Apply `f` to every snapshot at or after `time_us` and to the one just before it (which
    /// brackets later measurements at `time_us`), newest first.
    pub fn correct_since(&mut self, time_us: u64, mut f: impl FnMut(&mut Snapshot)) {
        for k in 0..self.len {
            let s = self.back_mut(k);
            let older = s.time_us < time_us;
            f(s);
            if older {
                break;
            }
        }
    }

    /// Time of the oldest snapshot.
    pub fn oldest_time_us(&self) -> Option<u64> {
        (self.len > 0).then(|| self.back(self.len - 1).time_us)
    }
}

impl Default for History {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snap(t: u64) -> Snapshot {
        Snapshot {
            time_us: t,
            q_ned_frd: UnitQuaternion::from_euler_angles(0.0, 0.0, t as f64 * 1e-6),
            p_ned: Vector3::new(t as f64 * 1e-3, 0.0, 0.0),
            v_ned: Vector3::new(1.0, 0.0, 0.0),
        }
    }

    #[test]
    fn interpolates_and_bounds() {
        let mut h = History::new();
        assert!(h.at(0).is_none());
        for t in (0..100u64).map(|k| k * 4000) {
            h.push(snap(t));
        }
        let oldest = h.oldest_time_us().expect("oldest");
        assert_eq!(oldest, (100 - HISTORY_LEN as u64) * 4000);
        assert!(h.at(oldest - 1).is_none());
        let s = h.at(390_000).expect("inside");
        assert!((s.p_ned.x - 390.0).abs() < 1e-9);
        assert!((s.q_ned_frd.euler_angles().2 - 0.39).abs() < 1e-9);
        assert_eq!(h.at(1_000_000).expect("future").time_us, 396_000);
    }

    #[test]
    fn corrects_only_the_needed_tail() {
        let mut h = History::new();
        for t in (0..10u64).map(|k| k * 4000) {
            h.push(snap(t));
        }
        let mut n = 0;
        h.correct_since(30_000, |s| {
            s.p_ned.y = 1.0;
            n += 1;
        });
        assert_eq!(n, 3, "36 ms, 32 ms and the bracketing 28 ms");
        assert_eq!(h.at(28_000).expect("s").p_ned.y, 1.0);
        assert_eq!(h.at(24_000).expect("s").p_ned.y, 0.0);
    }
}

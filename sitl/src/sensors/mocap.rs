//! Motion capture: poses measured at a fixed rate with mm-level noise, delivered after a
//! latency. Measurements wait in a fixed ring buffer (no allocation), so the physics step only
//! copies a pose when one is due.

use nalgebra::UnitQuaternion;
use rand::rngs::SmallRng;

use super::gauss3;
use crate::airframe::MocapConfig;
use crate::rigid_body::VehicleState;
use crate::sim::MocapReading;

/// Ring capacity: latency is validated to at most 30 measurement periods.
const RING: usize = 32;

/// Mocap model with its pending measurements.
#[derive(Debug, Clone)]
pub struct Mocap {
    cfg: MocapConfig,
    period_us: u64,
    latency_us: u64,
    next_measure_us: u64,
    ring: [Option<MocapReading>; RING],
    head: usize,
    len: usize,
}

impl Mocap {
    /// Model from the configuration.
    pub fn new(cfg: &MocapConfig) -> Self {
        Self {
            cfg: *cfg,
            period_us: super::period_us(cfg.rate_hz),
            latency_us: (cfg.latency_s * 1e6).round() as u64,
            next_measure_us: 0,
            ring: [None; RING],
            head: 0,
            len: 0,
        }
    }

    /// Whether a measurement is due at `time_us` (cheap check for the physics step).
    #[inline]
    pub fn due(&self, time_us: u64) -> bool {
        self.cfg.enabled && time_us >= self.next_measure_us
    }

    /// Measure the pose at `time_us` (call when [`Self::due`]).
    pub fn measure(&mut self, time_us: u64, kin: &VehicleState, rng: &mut SmallRng) {
        let dp = gauss3(rng, self.cfg.position_noise_m);
        let dth = gauss3(rng, self.cfg.attitude_noise_rad);
        let reading = MocapReading {
            measured_time_us: time_us,
            p_ned: kin.p_ned + dp,
            q_ned_frd: kin.q_ned_frd * UnitQuaternion::from_scaled_axis(dth),
        };
        if self.len == RING {
            // Oldest is overwritten (cannot happen with validated latency).
            self.head = (self.head + 1) % RING;
            self.len -= 1;
        }
        self.ring[(self.head + self.len) % RING] = Some(reading);
        self.len += 1;
        self.next_measure_us = super::next_due(self.next_measure_us, self.period_us, time_us);
    }

    /// The newest measurement whose latency has elapsed at `time_us` (older ones are dropped).
    pub fn deliver(&mut self, time_us: u64) -> Option<MocapReading> {
        let mut out = None;
        while self.len > 0 {
            let Some(r) = self.ring[self.head] else { break };
            if r.measured_time_us + self.latency_us > time_us {
                break;
            }
            out = Some(r);
            self.ring[self.head] = None;
            self.head = (self.head + 1) % RING;
            self.len -= 1;
        }
        out
    }

    /// Latency [µs].
    pub fn latency_us(&self) -> u64 {
        self.latency_us
    }

    /// Measurements waiting for delivery.
    #[cfg(test)]
    fn pending(&self) -> usize {
        self.len
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rand::SeedableRng;

    #[test]
    fn delivers_after_latency_with_measurement_time() {
        let cfg = MocapConfig {
            position_noise_m: 0.0,
            attitude_noise_rad: 0.0,
            ..Default::default()
        };
        let mut m = Mocap::new(&cfg);
        let mut rng = SmallRng::seed_from_u64(1);
        let mut kin = VehicleState::at_rest(Vector3::zeros());
        let mut got = Vec::new();
        for t in (0..=50_000u64).step_by(1000) {
            kin.p_ned.x = t as f64 * 1e-6;
            if m.due(t) {
                m.measure(t, &kin, &mut rng);
            }
            if t.is_multiple_of(4000)
                && let Some(r) = m.deliver(t)
            {
                assert!(r.measured_time_us + 10_000 <= t);
                assert!((r.p_ned.x - r.measured_time_us as f64 * 1e-6).abs() < 1e-12);
                got.push((t, r.measured_time_us));
            }
        }
        // Measured at 0, 10, 20, 30, 40 ms; each delivered at the first 4 ms tick ≥ +10 ms.
        assert_eq!(
            got,
            vec![
                (12_000, 0),
                (20_000, 10_000),
                (32_000, 20_000),
                (40_000, 30_000)
            ]
        );
        assert_eq!(m.pending(), 2);
    }
}

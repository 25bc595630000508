//! Feed-forward from plain setpoint streams: derivatives a stream does not carry, estimated
//! from its stamped samples.
//!
//! A ground station that streams SET_POSITION_TARGET_LOCAL_NED with position only, or
//! SET_ATTITUDE_TARGET with the quaternion only (QGC, MAVSDK's `set_position_ned` /
//! `set_attitude`), leaves the vehicle a sequence of poses without velocity or body rate. Held
//! as steps, the reference lags every motion by the smoother's time constant (0.5 s in attitude,
//! about 1 s × speed in position). Here the last few samples are fitted by least squares on
//! their stamps (the sender's `time_boot_ms`, else the receive time):
//!
//! ```text
//! position:  p(τ) ≈ c₀ + c₁ τ + ½ c₂ τ²             τ = t − t_newest ≤ 0
//! attitude:  log(q_newest⁻¹ q(τ)) ≈ c₀ + c₁ τ + ½ c₂ τ²  (rotation vector in the newest
//!            sample's body frame, so c₁ is the FRD body rate Ω and c₂ its derivative)
//! ```
//!
//! (a Savitzky–Golay-style fixed-lag fit, Savitzky & Golay 1964, on irregular samples). The fit
//! is evaluated at the newest sample and then carried to the vehicle's present along its own
//! derivatives, the latency bridge `runtime::bridge_latency` applies to pose setpoints: the
//! newest sample's vehicle time is its stamp plus the smallest receive-minus-stamp offset
//! seen on the stream (the least-delayed sample bounds the sender clock's offset, so
//! delivery jitter does not move it; the bound may drift by 1000 ppm), the bridge is capped
//! at 0.2 s as there. Fitting on
//! stamps makes the estimate independent of delivery jitter, and a dropped sample only
//! shortens the window. With one sample the derivatives are zero, with two or three the fit
//! is linear, from four on quadratic.
//!
//! A sample that the current fit does not predict within `reset_m` / `reset_rad` is a step:
//! the window restarts at it (derivatives zero), so the step reaches the
//! [`super::step_shaping`] shaper as a held step, as before, instead of as a burst of
//! velocity. `OFB_FF_EST` = 0 turns the estimate off (streams without derivatives are then
//! held as steps and shaped by the smoother, the behaviour before it).
//!
//! Pure: no clock reads; the caller passes receive times and stamps.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// A stamp this far behind the newest is a restarted sender, not a late sample [µs].
const RESTART_US: i64 = 1_000_000;

/// How fast the least-delay offset may grow [s/s]: 1000 ppm covers any crystal's drift
/// and lets a sender whose delay grew for good be followed within seconds.
const DRIFT_PER_S: f64 = 1e-3;

/// Largest window [samples].
pub const MAX_SAMPLES: usize = 16;

/// Estimator settings (Copy; SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FfConfig {
    /// Estimate derivatives of plain streams (`OFB_FF_EST`, default on).
    pub enabled: bool,
    /// Samples in the window (≤ [`MAX_SAMPLES`]). Default 10: 0.2 s at 50 Hz, 0.5 s at 20 Hz.
    pub samples: usize,
    /// Oldest sample used, behind the newest [s]. Default 0.5 s.
    pub window_s: f64,
    /// A sample this far from the fit's prediction restarts the window [m]. Default 5 cm.
    pub reset_m: f64,
    /// ... in attitude [rad]. Default 2°.
    pub reset_rad: f64,
    /// Longest bridge from the newest sample to now [s] (as the pose latency bridge). 0.2 s.
    pub max_bridge_s: f64,
}

impl Default for FfConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            samples: 10,
            window_s: 0.5,
            reset_m: 0.05,
            reset_rad: 2f64.to_radians(),
            max_bridge_s: 0.2,
        }
    }
}

/// Least-squares coefficients (c₀, c₁, c₂) of y(τ) ≈ c₀ + c₁ τ + ½ c₂ τ² per component;
/// with fewer than four samples the fit is linear (c₂ = 0), with one constant.
pub fn fit_quadratic(
    taus: &[f64],
    ys: &[Vector3<f64>],
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let n = taus.len().min(ys.len());
    if n == 0 {
        return (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
    }
    if n == 1 {
        return (ys[0], Vector3::zeros(), Vector3::zeros());
    }
    let order = if n >= 4 { 3 } else { 2 };
    // Normal equations Φᵀ Φ c = Φᵀ y with the basis [1, τ, τ²/2].
    let mut ata = Matrix3::<f64>::zeros();
    let mut aty = Matrix3::<f64>::zeros(); // column j: component j
    for k in 0..n {
        let t = taus[k];
        let phi = [1.0, t, 0.5 * t * t];
        for i in 0..order {
            for j in 0..order {
                ata[(i, j)] += phi[i] * phi[j];
            }
            for c in 0..3 {
                aty[(i, c)] += phi[i] * ys[k][c];
            }
        }
    }
    if order == 2 {
        ata[(2, 2)] = 1.0;
    }
    let Some(inv) = ata.try_inverse() else {
        return (ys[n - 1], Vector3::zeros(), Vector3::zeros());
    };
    let c = inv * aty; // row i: coefficient i of each component
    let row = |i: usize| Vector3::new(c[(i, 0)], c[(i, 1)], c[(i, 2)]);
    let c2 = if order == 3 { row(2) } else { Vector3::zeros() };
    (row(0), row(1), c2)
}

/// One stored sample.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample<T> {
    /// Stream time [µs] (stamp, or receive time without one).
    t_us: i64,
    /// Receive time [µs], vehicle clock.
    recv_us: u64,
    value: T,
}

/// A fixed-capacity window of samples, newest last (heap-free).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Window<T: Copy> {
    buf: [Option<Sample<T>>; MAX_SAMPLES],
    len: usize,
    stamped: bool,
    /// Receive minus stream time of the least-delayed sample so far [µs], allowed to grow by
    /// [`DRIFT_PER_S`] per second of stream time (sender clock drift), with the stream time
    /// it was last updated at.
    offset_us: Option<(i64, i64)>,
}

impl<T: Copy> Window<T> {
    fn new() -> Self {
        Self {
            buf: [None; MAX_SAMPLES],
            len: 0,
            stamped: false,
            offset_us: None,
        }
    }

    fn samples(&self) -> impl Iterator<Item = &Sample<T>> {
        self.buf[..self.len].iter().flatten()
    }

    fn newest(&self) -> Option<&Sample<T>> {
        self.len.checked_sub(1).and_then(|i| self.buf[i].as_ref())
    }

    fn clear(&mut self) {
        self.len = 0;
    }

    /// The stream time of a sample, and whether it extends this window: `None` for a repeat
    /// of the newest stamp or a sample overtaken by a newer one (nothing new), false when the
    /// stream restarted (its stamp went back by more than [`RESTART_US`]) or changed between
    /// stamped and unstamped.
    fn time_of(&mut self, recv_us: u64, stamp_ms: Option<u32>) -> Option<(i64, bool)> {
        let stamped = stamp_ms.is_some();
        let t_us = stamp_ms.map_or(recv_us as i64, |ms| i64::from(ms) * 1000);
        let same_kind = stamped == self.stamped;
        if same_kind
            && self
                .newest()
                .is_some_and(|s| t_us <= s.t_us && s.t_us - t_us < RESTART_US)
        {
            return None;
        }
        let fits = self.newest().is_none_or(|s| t_us > s.t_us) && same_kind;
        if !fits {
            // A new clock: the old offset means nothing for it.
            self.offset_us = None;
        }
        self.stamped = stamped;
        Some((t_us, fits))
    }

    fn push(&mut self, cfg: &FfConfig, s: Sample<T>) {
        let delay = s.recv_us as i64 - s.t_us;
        self.offset_us = Some(match self.offset_us {
            Some((off, at)) => {
                let drift = ((s.t_us - at).max(0) as f64 * DRIFT_PER_S) as i64;
                ((off + drift).min(delay), s.t_us)
            }
            None => (delay, s.t_us),
        });
        let cap = cfg.samples.clamp(1, MAX_SAMPLES);
        if self.len >= cap {
            let drop = self.len + 1 - cap;
            self.buf.copy_within(drop..self.len, 0);
            self.len -= drop;
        }
        self.buf[self.len] = Some(s);
        self.len += 1;
        // Samples older than the window behind the newest are dropped.
        let oldest_us = s.t_us - (cfg.window_s * 1e6) as i64;
        let keep_from = self
            .samples()
            .position(|x| x.t_us >= oldest_us)
            .unwrap_or(self.len - 1);
        if keep_from > 0 {
            self.buf.copy_within(keep_from..self.len, 0);
            self.len -= keep_from;
        }
    }

    /// Age of the newest sample at `now_us` [s], clamped to [0, max]: its vehicle time is its
    /// stream time plus the least receive-minus-stream offset seen.
    fn age_s(&self, cfg: &FfConfig, now_us: u64) -> f64 {
        let (Some(newest), Some((offset, _))) = (self.newest(), self.offset_us) else {
            return 0.0;
        };
        let t_vehicle = newest.t_us + offset;
        ((now_us as i64 - t_vehicle) as f64 * 1e-6).clamp(0.0, cfg.max_bridge_s)
    }
}

/// Position, velocity and acceleration [m, m/s, m/s²], NED.
pub type Translation = (Vector3<f64>, Vector3<f64>, Vector3<f64>);
/// Attitude, body rate and its derivative [—, rad/s, rad/s²], FRD.
pub type Rotation = (UnitQuaternion<f64>, Vector3<f64>, Vector3<f64>);

/// Derivatives of a position-only stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionEstimator {
    window: Window<Vector3<f64>>,
}

impl Default for PositionEstimator {
    fn default() -> Self {
        Self {
            window: Window::new(),
        }
    }
}

impl PositionEstimator {
    /// Forget the stream.
    pub fn reset(&mut self) {
        self.window.clear();
    }

    fn fit(&self) -> Option<(i64, Translation)> {
        let newest = self.window.newest()?;
        let mut taus = [0.0; MAX_SAMPLES];
        let mut ys = [Vector3::zeros(); MAX_SAMPLES];
        let mut n = 0;
        for s in self.window.samples() {
            taus[n] = (s.t_us - newest.t_us) as f64 * 1e-6;
            ys[n] = s.value;
            n += 1;
        }
        Some((newest.t_us, fit_quadratic(&taus[..n], &ys[..n])))
    }

    /// Add a sample received at `recv_us` with the sender's stamp (if any).
    pub fn push(
        &mut self,
        cfg: &FfConfig,
        recv_us: u64,
        stamp_ms: Option<u32>,
        p_ned: Vector3<f64>,
    ) {
        let Some((t_us, fits)) = self.window.time_of(recv_us, stamp_ms) else {
            return;
        };
        let predicted = self.fit().map(|(t0, (p, v, a))| {
            let dt = (t_us - t0) as f64 * 1e-6;
            p + v * dt + a * (0.5 * dt * dt)
        });
        if !fits || predicted.is_some_and(|p| (p - p_ned).norm() > cfg.reset_m) {
            self.window.clear();
        }
        self.window.push(
            cfg,
            Sample {
                t_us,
                recv_us,
                value: p_ned,
            },
        );
    }

    /// The stream's position, velocity and acceleration carried to `now_us`.
    pub fn estimate(&self, cfg: &FfConfig, now_us: u64) -> Option<Translation> {
        let (_, (p, v, a)) = self.fit()?;
        let dt = self.window.age_s(cfg, now_us);
        Some((p + v * dt + a * (0.5 * dt * dt), v + a * dt, a))
    }
}

/// Body rates of a quaternion-only stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeEstimator {
    window: Window<UnitQuaternion<f64>>,
}

impl Default for AttitudeEstimator {
    fn default() -> Self {
        Self {
            window: Window::new(),
        }
    }
}

impl AttitudeEstimator {
    /// Forget the stream.
    pub fn reset(&mut self) {
        self.window.clear();
    }

    fn fit(&self) -> Option<(i64, Rotation)> {
        let newest = *self.window.newest()?;
        let q_n_inv = newest.value.inverse();
        let mut taus = [0.0; MAX_SAMPLES];
        let mut ys = [Vector3::zeros(); MAX_SAMPLES];
        let mut n = 0;
        for s in self.window.samples() {
            taus[n] = (s.t_us - newest.t_us) as f64 * 1e-6;
            // The shorter rotation (q and −q alike), in the newest sample's body frame.
            ys[n] = (q_n_inv * s.value).scaled_axis();
            n += 1;
        }
        let (c0, c1, c2) = fit_quadratic(&taus[..n], &ys[..n]);
        let q = newest.value * UnitQuaternion::from_scaled_axis(c0);
        Some((newest.t_us, (q, c1, c2)))
    }

    /// Add a sample received at `recv_us` with the sender's stamp (if any).
    pub fn push(
        &mut self,
        cfg: &FfConfig,
        recv_us: u64,
        stamp_ms: Option<u32>,
        q_ned_frd: UnitQuaternion<f64>,
    ) {
        let Some((t_us, fits)) = self.window.time_of(recv_us, stamp_ms) else {
            return;
        };
        let predicted = self.fit().map(|(t0, (q, w, w_dot))| {
            let dt = (t_us - t0) as f64 * 1e-6;
            q * UnitQuaternion::from_scaled_axis(w * dt + w_dot * (0.5 * dt * dt))
        });
        if !fits || predicted.is_some_and(|q| q.angle_to(&q_ned_frd) > cfg.reset_rad) {
            self.window.clear();
        }
        self.window.push(
            cfg,
            Sample {
                t_us,
                recv_us,
                value: q_ned_frd,
            },
        );
    }

    /// The stream's attitude, body rate and its derivative carried to `now_us`.
    pub fn estimate(&self, cfg: &FfConfig, now_us: u64) -> Option<Rotation> {
        let (_, (q, w, w_dot)) = self.fit()?;
        let dt = self.window.age_s(cfg, now_us);
        let q_now = q * UnitQuaternion::from_scaled_axis(w * dt + w_dot * (0.5 * dt * dt));
        Some((q_now, w + w_dot * dt, w_dot))
    }
}

#[cfg(test)]
#[path = "ff_estimate_tests.rs"]
mod tests;

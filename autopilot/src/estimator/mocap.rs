//! Motion-capture fusion and its supervision: innovation gating, re-initialisation from the
//! recent mocap track when refusals persist, and the declaration of a contradictory source.
//!
//! PX4 EKF2 resets its position and velocity states to an aiding source whose fusion has been
//! failing for longer than a timeout, and declares the local position invalid when no source
//! can be fused (`ekf2` `isTimedOut(time_last_fuse, reset_timeout_max)`, then the control
//! status). Here the same, per NED axis:
//!
//! 1. every pose passes the innovation gate of the filters or is refused;
//! 2. refusals without a break for `EKF_MOCAP_RST_T` re-initialise the refused axes from the
//!    recent mocap track. A position-only reset is not enough: with the velocity wrong by
//!    10 m/s every later pose is 0.1 m off after 10 ms and fails the gate again (issue 12's
//!    fly-away). The innovations `rₖ = p_mocap(tₖ) − p̂(tₖ)` of the refused run (each against
//!    the state at its measurement time) are fitted with `r(τ) = a + bτ + cτ²` about the last
//!    pose (least squares, a Savitzky–Golay-style local polynomial: *Savitzky & Golay 1964,
//!    Anal. Chem. 36(8)*), giving the position error `a` and the velocity error `b` at that
//!    time; the quadratic term absorbs an acceleration error (a wrong tilt or accelerometer
//!    bias) over the window. The fit must explain the track to within its noise: a track
//!    that contradicts itself (jumps, garbage) re-initialises nothing;
//! 3. refusals that do not clear within `EKF_MOCAP_FAIL_T` (no unbroken run of
//!    `EKF_MOCAP_RST_T` fused) declare mocap failed: it stops being a position fix, so the
//!    position estimate goes invalid at once (the commander's position-loss failsafe), GPS
//!    and the barometer take over as after a mocap dropout. A failed source is only tested
//!    against the estimate, not fused (garbage may pass a gate widened by dead reckoning or
//!    GPS); it is re-initialised from its track only while GPS is not the fix, and the failure
//!    clears after its poses pass the gate without a break for `EKF_MOCAP_FAIL_T` *and* fit
//!    one smooth track, which then re-aligns the estimate.

use nalgebra::{Matrix3, Vector3};

use super::Estimator;
use super::attitude::rotation_vector;
use super::fusion::secs;
use crate::types::MocapSample;

/// Poses kept in the track (0.32 s at 100 Hz; the state history bounds it further).
const TRACK_LEN: usize = 32;
/// Fewest poses a re-initialisation fits (three coefficients and one degree of freedom).
const MIN_TRACK_POSES: usize = 4;
/// Shortest track a re-initialisation fits [s].
const MIN_TRACK_SPAN_S: f64 = 0.02;
/// The fit explains the track when its RMS residual is within this many σ of the expected
/// noise (mocap plus accelerometer noise integrated over the window).
const TRACK_CONSISTENT_SIGMAS: f64 = 3.0;
/// Smallest velocity 1σ after a re-initialisation [m/s]: later poses refine it quickly.
const MIN_RESET_VEL_SIGMA_M_S: f64 = 0.05;

/// STATUSTEXT (critical) when mocap is declared contradictory (one 50-byte chunk).
pub const MOCAP_FAILED_TEXT: &str = "Position invalid: mocap innovations rejected";

/// The supervision state of the mocap source.
#[derive(Debug, Clone)]
pub(super) struct MocapMonitor {
    /// Measurement time [µs] and position [m] of the latest poses (ring).
    track: [(u64, Vector3<f64>); TRACK_LEN],
    head: usize,
    len: usize,
    /// First pose of the current unbroken run of refusals.
    reject_since_us: Option<u64>,
    /// First pose of the current unbroken run of fused poses.
    clean_since_us: Option<u64>,
    /// First refusal not yet cleared by a run of EKF_MOCAP_RST_T fused.
    episode_since_us: Option<u64>,
    /// In the current run of refusals: the attitude / the position was refused.
    att_refused: bool,
    pos_refused: bool,
    /// Declared contradictory (not a position fix).
    pub failed: bool,
}

impl MocapMonitor {
    pub fn new() -> Self {
        Self {
            track: [(0, Vector3::zeros()); TRACK_LEN],
            head: 0,
            len: 0,
            reject_since_us: None,
            clean_since_us: None,
            episode_since_us: None,
            att_refused: false,
            pos_refused: false,
            failed: false,
        }
    }

    fn push(&mut self, t_us: u64, p_ned: Vector3<f64>) {
        self.head = (self.head + 1) % TRACK_LEN;
        self.track[self.head] = (t_us, p_ned);
        self.len = (self.len + 1).min(TRACK_LEN);
    }

    /// Poses at or after `since_us`, newest first.
    fn since(&self, since_us: u64) -> impl Iterator<Item = (u64, Vector3<f64>)> + '_ {
        (0..self.len)
            .map(|k| self.track[(self.head + TRACK_LEN - k) % TRACK_LEN])
            .take_while(move |(t, _)| *t >= since_us)
    }

    /// How long the current run of refusals has lasted at `t_us` [s] (0 when fusing).
    pub fn rejecting_s(&self, t_us: u64) -> f64 {
        self.reject_since_us
            .map_or(0.0, |s| secs(t_us.saturating_sub(s)))
    }
}

/// Why a track was not fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TrackRefusal {
    /// Too few poses, or too short a window.
    TooShort,
    /// The fit does not explain the poses: they contradict each other or the IMU.
    Inconsistent,
}

/// A fit of the innovations of a mocap track about its last pose.
struct TrackFit {
    /// Position error at the last pose [m] and its 1σ.
    dp: Vector3<f64>,
    dp_sigma: Vector3<f64>,
    /// Velocity error [m/s] and its 1σ.
    dv: Vector3<f64>,
    dv_sigma: Vector3<f64>,
}

impl Estimator {
    pub(super) fn fuse_mocap(&mut self, m: &MocapSample, now: u64) {
        let cfg = self.cfg;
        let t = if cfg.mocap_stamped {
            m.time_us.min(now)
        } else {
            now.saturating_sub((cfg.mocap_delay_s * 1e6) as u64)
        };
        let Some(snap) = self.history.at(t) else {
            self.counters.mocap_late += 1;
            return;
        };
        self.mocap_mon.push(t, m.p_ned);
        let delay = secs(now - t);
        if !self.mocap_aligned {
            // First pose: take it, carried over to now.
            self.align_mocap_attitude(m, t);
            let dp = m.p_ned - snap.p_ned;
            for i in 0..3 {
                self.pos
                    .reset_axis(i, self.pos.p_ned[i] + dp[i], cfg.mocap_pos_noise_m, None);
            }
            self.history.correct_since(t, |s| s.p_ned += dp);
            self.mocap_aligned = true;
            self.counters.mocap_aligns += 1;
            self.rebase_baro();
            self.mark_mocap(t);
            return;
        }
        // Attitude, world-frame residual at the measurement time.
        let z = rotation_vector(&(m.q_ned_frd * snap.q_ned_frd.inverse()));
        let h_bias = snap.q_ned_frd.to_rotation_matrix().into_inner() * delay;
        let r = Vector3::repeat(cfg.mocap_att_noise_rad.powi(2));
        let att = self
            .att
            .update3(&z, &Matrix3::identity(), &h_bias, &r, cfg.mocap_gate_sigma);
        if let Some(c) = &att {
            self.correct_attitude(c, t, now);
        }
        // Position against the (now corrected) history.
        let snap = self.history.at(t).unwrap_or(snap);
        let z = m.p_ned - snap.p_ned;
        let h = Vector3::new(1.0, -delay, -0.5 * delay * delay);
        let r = Vector3::repeat(cfg.mocap_pos_noise_m.powi(2));
        let pos_ok = if self.mocap_mon.failed {
            // A failed source is only tested: it must agree for EKF_MOCAP_FAIL_T before it
            // moves the estimate again (garbage may pass a gate widened by dead reckoning or
            // GPS, and must not be fused when it does).
            self.pos
                .innovation_test(&z, &h, &r, [true; 3], cfg.mocap_gate_sigma)
                .is_some_and(|x| x.passed)
        } else {
            let pos = self
                .pos
                .update(&z, &h, &r, [true; 3], [true; 3], cfg.mocap_gate_sigma);
            if let Some(c) = &pos {
                self.correct_position(c, t, now);
            }
            pos.is_some()
        };
        if att.is_some() && pos_ok {
            self.mocap_fused(m, t, now);
        } else {
            self.mocap_refused(m, t, now, att.is_none(), !pos_ok);
        }
    }

    fn mocap_fused(&mut self, m: &MocapSample, t: u64, now: u64) {
        let cfg = self.cfg;
        let mon = &mut self.mocap_mon;
        if !mon.failed {
            self.counters.mocap_fused += 1;
        }
        mon.reject_since_us = None;
        mon.att_refused = false;
        mon.pos_refused = false;
        let since = *mon.clean_since_us.get_or_insert(t);
        let clean_s = secs(t.saturating_sub(since));
        if clean_s >= cfg.mocap_reset_s {
            mon.episode_since_us = None;
        }
        if self.mocap_mon.failed {
            // Passing the gate is not enough (dead reckoning widens it until garbage passes):
            // the poses of the run must fit one smooth track (checked over the state history
            // at every pose), which then re-aligns the estimate. Otherwise the run starts over.
            let consistent = !matches!(
                self.fit_mocap_track(since, t),
                Err(TrackRefusal::Inconsistent)
            );
            if !consistent {
                self.mocap_mon.clean_since_us = Some(t);
            } else if clean_s >= cfg.mocap_fail_s
                && self
                    .reset_to_mocap_track(m, since, t, now, false, false)
                    .is_ok()
            {
                self.mocap_mon.failed = false;
                self.counters.mocap_recoveries += 1;
            }
        }
        if self.mocap_mon.failed {
            // Its attitude fused; its position agrees but is not a fix until the failure clears.
            self.last_att_fix_us = Some(t);
        } else {
            self.mark_mocap(t);
        }
    }

    fn mocap_refused(&mut self, m: &MocapSample, t: u64, now: u64, att: bool, pos: bool) {
        let cfg = self.cfg;
        self.counters.mocap_rejected += 1;
        let mon = &mut self.mocap_mon;
        mon.clean_since_us = None;
        mon.att_refused |= att;
        mon.pos_refused |= pos;
        let run_start = *mon.reject_since_us.get_or_insert(t);
        let episode_start = *mon.episode_since_us.get_or_insert(t);
        if secs(t.saturating_sub(run_start)) >= cfg.mocap_reset_s {
            let (att_refused, pos_refused) = (mon.att_refused, mon.pos_refused);
            // Once GPS has taken over from a failed mocap, mocap has to agree with it; it does
            // not pull the estimate away by a reset.
            let gps_fix =
                self.mocap_mon.failed && super::within(self.last_gps_us, now, cfg.pos_timeout_s);
            let outcome = if gps_fix {
                Err(TrackRefusal::Inconsistent)
            } else {
                self.reset_to_mocap_track(m, run_start, t, now, att_refused, pos_refused)
            };
            match outcome {
                Ok(()) => self.counters.mocap_resets += 1,
                Err(TrackRefusal::Inconsistent) => self.counters.mocap_reset_refused += 1,
                // A slow mocap (or a short EKF_MOCAP_RST_T): wait for more poses in this run.
                Err(TrackRefusal::TooShort) => return self.check_mocap_failure(t, episode_start),
            }
            // A new run: the next reset needs another EKF_MOCAP_RST_T of refusals.
            let mon = &mut self.mocap_mon;
            mon.reject_since_us = None;
            mon.att_refused = false;
            mon.pos_refused = false;
        }
        self.check_mocap_failure(t, episode_start);
    }

    /// Declare mocap failed when the refusals since `episode_start` have not cleared in
    /// EKF_MOCAP_FAIL_T.
    fn check_mocap_failure(&mut self, t: u64, episode_start: u64) {
        let cfg = self.cfg;
        if !self.mocap_mon.failed && secs(t.saturating_sub(episode_start)) >= cfg.mocap_fail_s {
            self.mocap_mon.failed = true;
            self.counters.mocap_failures += 1;
            // Never fly on an estimate every measurement contradicts: the position is invalid
            // from now on, until GPS fixes it or mocap is fused again for EKF_MOCAP_FAIL_T.
            self.last_pos_fix_us = None;
            self.last_mocap_us = None;
        }
    }

    /// Take the mocap attitude at `t` (carried over to now through the history).
    fn align_mocap_attitude(&mut self, m: &MocapSample, t: u64) {
        let Some(snap) = self.history.at(t) else {
            return;
        };
        let dq = m.q_ned_frd * snap.q_ned_frd.inverse();
        self.att
            .reset_attitude(dq * self.att.q_ned_frd, self.cfg.mocap_att_noise_rad);
        self.history
            .correct_since(t, |s| s.q_ned_frd = dq * s.q_ned_frd);
    }

    /// Re-initialise from the poses since `since_us` (the refused run; `m` at `t_last` is the
    /// latest): the attitude if it was refused, and the position and velocity of the axes the
    /// fit finds wrong. Refused (nothing changed) when the track is too short or contradicts
    /// itself.
    fn reset_to_mocap_track(
        &mut self,
        m: &MocapSample,
        since_us: u64,
        t_last: u64,
        now: u64,
        att_refused: bool,
        pos_refused: bool,
    ) -> Result<(), TrackRefusal> {
        let fit = self.fit_mocap_track(since_us, t_last)?;
        if att_refused {
            self.align_mocap_attitude(m, t_last);
        }
        let gate2 = self.cfg.mocap_gate_sigma.powi(2);
        let p_sigma = self.pos.pos_sigma_m();
        let v_sigma = self.pos.vel_sigma_m_s();
        let wrong = |i: usize| {
            fit.dp[i].powi(2) / (p_sigma[i].powi(2) + fit.dp_sigma[i].powi(2)) > gate2
                || fit.dv[i].powi(2) / (v_sigma[i].powi(2) + fit.dv_sigma[i].powi(2)) > gate2
        };
        let mut axes = [wrong(0), wrong(1), wrong(2)];
        if pos_refused && !axes.iter().any(|&a| a) {
            // Refused on the summed test although no axis alone is off: reset them all.
            axes = [true; 3];
        }
        let ahead_s = secs(now.saturating_sub(t_last));
        for i in (0..3).filter(|&i| axes[i]) {
            let p = self.pos.p_ned[i] + fit.dp[i] + fit.dv[i] * ahead_s;
            let v = self.pos.v_ned[i] + fit.dv[i];
            let p_sig = fit.dp_sigma[i].max(self.cfg.mocap_pos_noise_m);
            let v_sig = fit.dv_sigma[i].max(MIN_RESET_VEL_SIGMA_M_S);
            self.pos.reset_axis(i, p, p_sig, Some((v, v_sig)));
        }
        self.history.correct_since(since_us, |s| {
            let tau = (s.time_us as f64 - t_last as f64) * 1e-6;
            for i in (0..3).filter(|&i| axes[i]) {
                s.p_ned[i] += fit.dp[i] + fit.dv[i] * tau;
                s.v_ned[i] += fit.dv[i];
            }
        });
        if axes[2] {
            self.rebase_baro();
        }
        Ok(())
    }

    /// Least-squares fit `r(τ) = a + bτ + cτ²` of the innovations of the poses since
    /// `since_us` against the state history, τ about `t_last`; refused when there are too few
    /// poses, the window is too short, or the fit does not explain the track.
    fn fit_mocap_track(&self, since_us: u64, t_last: u64) -> Result<TrackFit, TrackRefusal> {
        let mut ata = Matrix3::zeros();
        let mut atr = [Vector3::zeros(); 3];
        let mut n = 0usize;
        let mut oldest = t_last;
        let mut rows = [(0.0, Vector3::zeros()); TRACK_LEN];
        for (t, p) in self.mocap_mon.since(since_us) {
            let Some(s) = self.history.at(t) else { break };
            let tau = (t as f64 - t_last as f64) * 1e-6;
            let phi = Vector3::new(1.0, tau, tau * tau);
            let r = p - s.p_ned;
            ata += phi * phi.transpose();
            for (i, v) in atr.iter_mut().enumerate() {
                *v += phi * r[i];
            }
            rows[n] = (tau, r);
            n += 1;
            oldest = oldest.min(t);
        }
        let span_s = secs(t_last.saturating_sub(oldest));
        if n < MIN_TRACK_POSES || span_s < MIN_TRACK_SPAN_S {
            return Err(TrackRefusal::TooShort);
        }
        let inv = ata.try_inverse().ok_or(TrackRefusal::TooShort)?;
        let coef: [Vector3<f64>; 3] = [inv * atr[0], inv * atr[1], inv * atr[2]];
        // Expected residual: mocap noise plus the accelerometer noise (at full vibration)
        // integrated twice over the window.
        let c = &self.cfg;
        let accel_n2 = c.accel_noise_m_s2_rthz.powi(2) + c.accel_vib_noise_m_s2_rthz.powi(2);
        let expected = (c.mocap_pos_noise_m.powi(2) + accel_n2 * span_s.powi(3) / 3.0).sqrt();
        let mut fit = TrackFit {
            dp: Vector3::zeros(),
            dp_sigma: Vector3::zeros(),
            dv: Vector3::zeros(),
            dv_sigma: Vector3::zeros(),
        };
        for i in 0..3 {
            let sq: f64 = rows[..n]
                .iter()
                .map(|(tau, r)| {
                    (r[i] - (coef[i].x + coef[i].y * tau + coef[i].z * tau * tau)).powi(2)
                })
                .sum();
            let rms = (sq / n as f64).sqrt();
            if !rms.is_finite() || rms > TRACK_CONSISTENT_SIGMAS * expected {
                return Err(TrackRefusal::Inconsistent);
            }
            let sigma = rms.max(c.mocap_pos_noise_m);
            fit.dp[i] = coef[i].x;
            fit.dv[i] = coef[i].y;
            fit.dp_sigma[i] = sigma * inv[(0, 0)].max(0.0).sqrt();
            fit.dv_sigma[i] = sigma * inv[(1, 1)].max(0.0).sqrt();
        }
        Ok(fit)
    }

    fn mark_mocap(&mut self, t: u64) {
        self.last_mocap_us = Some(t);
        self.last_pos_fix_us = Some(t);
        self.last_att_fix_us = Some(t);
    }
}

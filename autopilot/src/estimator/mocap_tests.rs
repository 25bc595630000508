//! Mocap supervision on a synthetic flight: level, at constant velocity, a 250 Hz IMU with
//! white noise, 100 Hz mocap with 1 mm noise delivered 10 ms after it was measured (the
//! simulator's figures). The internals are reachable here, so a wrong velocity is planted
//! directly, as the fly-away of issue 12 left it.

use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use super::{Estimator, EstimatorConfig};
use crate::types::{Estimate, ImuSample, MocapSample, SensorInputs};

const TICK_US: u64 = 4_000;
const MOCAP_LATENCY_US: u64 = 10_000;
const G: f64 = 9.80665;

/// Truth, sensors and the estimator under test.
struct Synth {
    est: Estimator,
    rng: SmallRng,
    now_us: u64,
    next_mocap_us: u64,
    v_true: Vector3<f64>,
    p0: Vector3<f64>,
    /// Mocap poses delivered so far.
    poses: u64,
    /// Mocap period [µs] (100 Hz by default).
    mocap_period_us: u64,
}

impl Synth {
    fn new(seed: u64) -> Self {
        Self {
            est: Estimator::new(EstimatorConfig::default()),
            rng: SmallRng::seed_from_u64(seed),
            now_us: 0,
            next_mocap_us: 0,
            v_true: Vector3::new(0.5, -0.2, 0.0),
            p0: Vector3::new(1.0, 2.0, -3.0),
            poses: 0,
            mocap_period_us: 10_000,
        }
    }

    fn p_true(&self, t_us: u64) -> Vector3<f64> {
        self.p0 + self.v_true * (t_us as f64 * 1e-6)
    }

    fn gauss(&mut self, sigma: f64) -> f64 {
        // Sum of 12 uniforms: close enough to normal for a test.
        let s: f64 = (0..12).map(|_| self.rng.r#gen::<f64>()).sum();
        (s - 6.0) * sigma
    }

    /// One tick; `corrupt(measured_us, p)` may move the delivered mocap position.
    fn tick(&mut self, corrupt: &mut dyn FnMut(u64, Vector3<f64>) -> Vector3<f64>) -> Estimate {
        self.now_us += TICK_US;
        let mocap = if self.now_us >= self.next_mocap_us + MOCAP_LATENCY_US {
            let t = self.next_mocap_us;
            self.next_mocap_us += self.mocap_period_us;
            let noise = Vector3::new(self.gauss(1e-3), self.gauss(1e-3), self.gauss(1e-3));
            self.poses += 1;
            Some(MocapSample {
                time_us: t,
                p_ned: corrupt(t, self.p_true(t) + noise),
                q_ned_frd: UnitQuaternion::identity(),
            })
        } else {
            None
        };
        // Accelerometer and gyro white noise at 250 Hz, with some vibration.
        let a_sigma = 0.02 * (250.0f64).sqrt() * 0.5;
        let g_sigma = 1e-3 * (250.0f64).sqrt() * 0.5;
        let accel = Vector3::new(
            self.gauss(a_sigma),
            self.gauss(a_sigma),
            -G + self.gauss(a_sigma),
        );
        let gyro = Vector3::new(
            self.gauss(g_sigma),
            self.gauss(g_sigma),
            self.gauss(g_sigma),
        );
        let inputs = SensorInputs {
            imu: ImuSample {
                time_us: self.now_us,
                accel_frd: accel,
                gyro_frd: gyro,
            },
            mocap,
            gps: None,
            mag: None,
            baro: None,
            actuators: None,
        };
        self.est.update(&inputs)
    }

    fn run(&mut self, seconds: f64) -> Estimate {
        let end = self.now_us + (seconds * 1e6) as u64;
        let mut e = self.est.estimate();
        while self.now_us < end {
            e = self.tick(&mut |_, p| p);
        }
        e
    }

    fn errors(&self, e: &Estimate) -> (f64, f64) {
        (
            (e.p_ned - self.p_true(e.time_us)).norm(),
            (e.v_ned - self.v_true).norm(),
        )
    }
}

/// Mocap poses until the estimate is back within 5 mm / 0.05 m/s and stays there for 1 s
/// (None: never within `limit_s`).
fn poses_to_recover(s: &mut Synth, limit_s: f64) -> Option<u64> {
    let start_poses = s.poses;
    let end = s.now_us + (limit_s * 1e6) as u64;
    let mut back_at: Option<(u64, u64)> = None;
    while s.now_us < end {
        let e = s.tick(&mut |_, p| p);
        let (ep, ev) = s.errors(&e);
        let ok = ep < 5e-3 && ev < 0.05 && e.position_valid;
        match (ok, back_at) {
            (true, None) => back_at = Some((s.now_us, s.poses - start_poses)),
            (false, Some(_)) => back_at = None,
            (true, Some((t, n))) if s.now_us - t >= 1_000_000 => return Some(n),
            _ => {}
        }
    }
    None
}

#[test]
fn nominal_flight_fuses_every_pose() {
    let mut s = Synth::new(1);
    let e = s.run(5.0);
    let (ep, ev) = s.errors(&e);
    let c = s.est.counters();
    println!("nominal: {ep:.4} m, {ev:.4} m/s, {c:?}");
    assert!(e.position_valid && ep < 3e-3 && ev < 0.03, "{ep} {ev}");
    assert_eq!(c.mocap_resets + c.mocap_failures + c.mocap_reset_refused, 0);
}

#[test]
fn a_velocity_wrong_by_ten_m_s_recovers_within_a_bounded_number_of_poses() {
    for seed in 1..=4 {
        let mut s = Synth::new(seed);
        s.run(3.0);
        // The fly-away's state: the estimate says 2 m/s down while the vehicle climbs at 7.8.
        s.est.pos.v_ned.z += 9.8;
        let rejected0 = s.est.counters().mocap_rejected;
        let n = poses_to_recover(&mut s, 5.0);
        let c = s.est.counters();
        println!(
            "seed {seed}: recovered after {n:?} poses, {} refused, {} reset(s)",
            c.mocap_rejected - rejected0,
            c.mocap_resets
        );
        // 0.1 s of refusals (EKF_MOCAP_RST_T = 10 poses at 100 Hz), one re-initialisation
        // of position and velocity, then a few poses to settle.
        let n = n.expect("the estimate never recovered");
        assert!(n <= 20, "{n} poses");
        assert_eq!(c.mocap_resets, 1);
        assert_eq!(c.mocap_failures, 0);
        assert!(!s.est.status().mocap_failed);
    }
}

#[test]
fn a_slow_mocap_waits_for_enough_poses_and_still_recovers() {
    // 30 Hz: EKF_MOCAP_RST_T (0.1 s) holds 3–4 poses, fewer than a fit takes; the run goes
    // on until it has enough (the state history spans 256 ms), then re-initialises.
    let mut s = Synth::new(11);
    s.mocap_period_us = 33_333;
    s.run(3.0);
    s.est.pos.v_ned.x -= 10.0;
    let n = poses_to_recover(&mut s, 5.0);
    let c = s.est.counters();
    println!("30 Hz mocap: recovered after {n:?} poses; {c:?}");
    let n = n.expect("the estimate never recovered");
    assert!(n <= 12, "{n} poses");
    assert_eq!((c.mocap_resets, c.mocap_failures), (1, 0));
}

#[test]
fn persistent_refusals_reset_only_the_refused_axes() {
    let mut s = Synth::new(7);
    s.run(3.0);
    // The mocap frame moves by 0.3 m east (a re-calibrated origin): every later pose is off.
    let jump_us = s.now_us;
    let mut shifted = |t: u64, p: Vector3<f64>| {
        if t >= jump_us {
            p + Vector3::new(0.0, 0.3, 0.0)
        } else {
            p
        }
    };
    let sigma_before = s.est.status().vel_sigma_m_s;
    let mut reset_at = None;
    let mut e = s.est.estimate();
    while s.now_us < jump_us + 1_000_000 {
        e = s.tick(&mut shifted);
        if reset_at.is_none() && s.est.counters().mocap_resets > 0 {
            reset_at = Some(s.now_us);
            let sigma = s.est.status().vel_sigma_m_s;
            // East re-initialised (σ from the track fit, floored), north and down untouched.
            assert!(sigma.y >= 0.05 && sigma.y > 3.0 * sigma_before.y, "{sigma}");
            assert!(
                (sigma.x - sigma_before.x).abs() < 0.5 * sigma_before.x,
                "{sigma}"
            );
            assert!(
                (sigma.z - sigma_before.z).abs() < 0.5 * sigma_before.z,
                "{sigma}"
            );
        }
    }
    let reset_at = reset_at.expect("no reset");
    let after_s = (reset_at - jump_us) as f64 * 1e-6;
    let east = e.p_ned.y - (s.p_true(e.time_us).y + 0.3);
    let c = s.est.counters();
    println!("reset {after_s:.3} s after the jump; east error then {east:.4} m; {c:?}");
    assert!((0.1..0.13).contains(&after_s), "{after_s}");
    assert!(east.abs() < 5e-3 && (e.v_ned - s.v_true).norm() < 0.05);
    assert_eq!((c.mocap_resets, c.mocap_failures), (1, 0));
    assert!(e.position_valid);
}

#[test]
fn a_mocap_that_stays_contradictory_invalidates_the_position() {
    let mut s = Synth::new(3);
    s.run(3.0);
    let start_us = s.now_us;
    // Garbage: every pose displaced by up to ±0.5 m at random (a swapped rigid body, marker
    // confusion): nothing fits it, so nothing may be re-initialised from it.
    let mut rng = SmallRng::seed_from_u64(99);
    let mut garbage = |_: u64, p: Vector3<f64>| {
        p + Vector3::new(
            rng.gen_range(-0.5..0.5),
            rng.gen_range(-0.5..0.5),
            rng.gen_range(-0.5..0.5),
        )
    };
    let mut invalid_at = None;
    while s.now_us < start_us + 3_000_000 {
        let e = s.tick(&mut garbage);
        match invalid_at {
            None if !e.position_valid => invalid_at = Some(s.now_us),
            Some(_) => assert!(!e.position_valid, "valid again on garbage"),
            None => {}
        }
    }
    let c = s.est.counters();
    let invalid_s = invalid_at.map(|t| (t - start_us) as f64 * 1e-6);
    println!("garbage mocap: position invalid after {invalid_s:?} s; {c:?}");
    let invalid_s = invalid_s.expect("position stayed valid");
    // EKF_MOCAP_FAIL_T (0.4 s) after the first refused pose, which arrives 10 ms late.
    assert!((0.4..0.45).contains(&invalid_s), "{invalid_s}");
    assert_eq!(c.mocap_failures, 1);
    assert_eq!(c.mocap_resets, 0, "re-initialised from garbage");
    assert!(c.mocap_reset_refused > 0);
    assert!(s.est.status().mocap_failed && !s.est.status().mocap_active);
    assert!(super::MOCAP_FAILED_TEXT.len() <= 50, "one STATUSTEXT chunk");

    // Good poses again: fused for EKF_MOCAP_FAIL_T without a break, the failure clears.
    let good_us = s.now_us;
    let mut valid_at = None;
    while s.now_us < good_us + 3_000_000 {
        let e = s.tick(&mut |_, p| p);
        if valid_at.is_none() && e.position_valid {
            valid_at = Some(s.now_us);
        }
    }
    let valid_s = valid_at.map(|t| (t - good_us) as f64 * 1e-6);
    let c = s.est.counters();
    println!("good mocap again: valid after {valid_s:?} s; {c:?}");
    let valid_s = valid_s.expect("never valid again");
    assert!((0.4..0.7).contains(&valid_s), "{valid_s}");
    assert_eq!(c.mocap_recoveries, 1);
    let (ep, ev) = s.errors(&s.est.estimate());
    assert!(ep < 5e-3 && ev < 0.05, "{ep} {ev}");
}

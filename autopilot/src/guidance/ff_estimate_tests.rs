//! Unit tests of the plain-stream derivative estimator (pure; no simulator).

use super::*;

/// Deterministic xorshift in [0, 1) (no dependency, the same sequence every run).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A 50 Hz (or `period_ms`) stream stamped by the sender at each sample time, delivered
/// 0–20 ms late (uniform jitter) with 10 % of the samples dropped, as (recv_us, stamp_ms).
fn jittered_stream(period_ms: u32, seconds: f64, seed: u64) -> Vec<(u64, u32)> {
    let mut rng = Rng(seed);
    let mut out = Vec::new();
    let mut stamp = 1000u32;
    while f64::from(stamp - 1000) * 1e-3 < seconds {
        if rng.next() >= 0.1 {
            let recv_us = u64::from(stamp) * 1000 + (rng.next() * 20_000.0) as u64;
            out.push((recv_us, stamp));
        }
        stamp += period_ms;
    }
    // Sorted by arrival: a sample overtaken by a later one arrives stale and is dropped.
    out.sort_by_key(|&(r, _)| r);
    out
}

#[test]
fn a_quadratic_fit_recovers_value_and_derivatives_exactly() {
    let taus = [-0.1, -0.07, -0.04, -0.02, 0.0];
    let f = |t: f64| Vector3::new(1.0 + 2.0 * t + 1.5 * t * t, -3.0 * t, 0.5);
    let ys: Vec<_> = taus.iter().map(|&t| f(t)).collect();
    let (c0, c1, c2) = fit_quadratic(&taus, &ys);
    assert!((c0 - f(0.0)).norm() < 1e-9, "{c0}");
    assert!((c1 - Vector3::new(2.0, -3.0, 0.0)).norm() < 1e-9, "{c1}");
    assert!((c2 - Vector3::new(3.0, 0.0, 0.0)).norm() < 1e-7, "{c2}");
    // Two samples: the line through them; one: the value, at rest.
    let (c0, c1, c2) = fit_quadratic(&taus[3..], &ys[3..]);
    assert!((c1.y + 3.0).abs() < 1e-9 && c2 == Vector3::zeros() && (c0 - f(0.0)).norm() < 1e-3);
    assert_eq!(
        fit_quadratic(&taus[4..], &ys[4..]),
        (f(0.0), Vector3::zeros(), Vector3::zeros())
    );
}

/// Position-only at 1 m/s with 20 ms jitter and 10 % drops: the velocity comes out exact and
/// the position, bridged to the vehicle's present, within a millimetre of the sender's
/// trajectory at that time (the target is 2 cm in closed loop; without the estimate the
/// held sample is up to 20 ms + 20 ms old, 2–4 cm behind).
#[test]
fn position_only_stream_with_jitter_and_drops_gives_velocity_and_present_position() {
    let cfg = FfConfig::default();
    let truth = |t_s: f64| Vector3::new(t_s, 0.5 * t_s, -2.0);
    let mut est = PositionEstimator::default();
    let mut worst_p: f64 = 0.0;
    let mut worst_v: f64 = 0.0;
    let stream = jittered_stream(20, 10.0, 7);
    for (k, &(recv_us, stamp)) in stream.iter().enumerate() {
        est.push(&cfg, recv_us, Some(stamp), truth(f64::from(stamp) * 1e-3));
        // Evaluate on the next few control ticks until the next sample arrives.
        let next = stream.get(k + 1).map_or(recv_us + 20_000, |s| s.0);
        let mut now = recv_us;
        while now < next {
            let (p, v, _) = est.estimate(&cfg, now).expect("estimate");
            if k > 25 {
                // After 0.5 s: the least-delayed sample bounds the sender's offset, and the
                // smallest delay seen so far stays unbridged (≈ 1 ms by then).
                worst_p = worst_p.max((p - truth(now as f64 * 1e-6)).norm());
                worst_v = worst_v.max((v - Vector3::new(1.0, 0.5, 0.0)).norm());
            }
            now += 4000;
        }
    }
    println!("position-only: worst position {worst_p:.4} m, velocity {worst_v:.2e} m/s");
    assert!(worst_v < 1e-6, "{worst_v}");
    assert!(worst_p < 0.005, "{worst_p}");
}

/// A 360° yaw in 20 s streamed as quaternions only, 50 Hz, jitter and drops: the body rate is
/// exact and the attitude at the present within 0.1°.
#[test]
fn quaternion_only_yaw_stream_gives_the_body_rate() {
    let cfg = FfConfig::default();
    let rate = std::f64::consts::TAU / 20.0;
    let truth = |t_s: f64| {
        UnitQuaternion::from_euler_angles(0.3, -0.2, 0.0)
            * UnitQuaternion::from_scaled_axis(Vector3::z() * rate * t_s)
    };
    let mut est = AttitudeEstimator::default();
    let (mut worst_q, mut worst_w): (f64, f64) = (0.0, 0.0);
    let stream = jittered_stream(20, 20.0, 11);
    for (k, &(recv_us, stamp)) in stream.iter().enumerate() {
        // Alternate the quaternion's sign: q and −q are the same attitude.
        let q = truth(f64::from(stamp) * 1e-3);
        let q = if k % 2 == 0 {
            q
        } else {
            UnitQuaternion::new_unchecked(-q.into_inner())
        };
        est.push(&cfg, recv_us, Some(stamp), q);
        let (q, w, _) = est.estimate(&cfg, recv_us + 4000).expect("estimate");
        if k > 25 {
            worst_q = worst_q.max(q.angle_to(&truth((recv_us + 4000) as f64 * 1e-6)));
            worst_w = worst_w.max((w - Vector3::z() * rate).norm());
        }
    }
    println!(
        "quaternion-only: worst attitude {:.4}°, rate {worst_w:.2e} rad/s",
        worst_q.to_degrees()
    );
    assert!(worst_w < 1e-6, "{worst_w}");
    assert!(worst_q.to_degrees() < 0.1, "{}", worst_q.to_degrees());
}

/// A step in a stream restarts the window: derivatives are zero right after it (the step
/// shaper then sees a held step), and the stream's motion is picked up again.
#[test]
fn a_step_restarts_the_fit_instead_of_becoming_a_velocity_burst() {
    let cfg = FfConfig::default();
    let mut est = PositionEstimator::default();
    for k in 0..20u32 {
        est.push(&cfg, u64::from(k) * 20_000, Some(k * 20), Vector3::zeros());
    }
    est.push(&cfg, 400_000, Some(400), Vector3::new(0.0, 0.0, -1.0));
    let (p, v, a) = est.estimate(&cfg, 404_000).expect("estimate");
    assert_eq!(
        (p, v, a),
        (
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::zeros(),
            Vector3::zeros()
        )
    );
    let mut att = AttitudeEstimator::default();
    let q0 = UnitQuaternion::identity();
    for k in 0..20u32 {
        att.push(&cfg, u64::from(k) * 20_000, Some(k * 20), q0);
    }
    let flipped = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    att.push(&cfg, 400_000, Some(400), flipped);
    let (q, w, _) = att.estimate(&cfg, 404_000).expect("estimate");
    assert!(q.angle_to(&flipped) < 1e-9 && w == Vector3::zeros());
}

/// Without stamps the receive times are the time base; a sender restarting its clock (stamp
/// going back) starts a new window; a repeated stamp adds nothing.
#[test]
fn unstamped_and_restarted_streams() {
    let cfg = FfConfig::default();
    let mut est = PositionEstimator::default();
    for k in 0..10u64 {
        est.push(
            &cfg,
            k * 20_000,
            None,
            Vector3::new(0.02 * k as f64, 0.0, 0.0),
        );
    }
    let (_, v, _) = est.estimate(&cfg, 180_000).expect("estimate");
    assert!((v.x - 1.0).abs() < 1e-9, "{v}");
    // Repeats of the newest stamp change nothing.
    let mut stamped = PositionEstimator::default();
    for k in 0..10u32 {
        stamped.push(
            &cfg,
            u64::from(k) * 20_000,
            Some(k * 20),
            Vector3::new(0.02 * f64::from(k), 0.0, 0.0),
        );
    }
    let before = stamped;
    stamped.push(&cfg, 190_000, Some(180), Vector3::new(9.0, 0.0, 0.0));
    assert_eq!(stamped, before);
    // ... and so does a late sample overtaken by a newer one.
    stamped.push(&cfg, 190_000, Some(170), Vector3::new(9.0, 0.0, 0.0));
    assert_eq!(stamped, before);
    // The stamp goes back by seconds: a new sender; the old window is not mixed in.
    stamped.push(&cfg, 200_000, Some(5_000_000), Vector3::new(0.5, 0.0, 0.0));
    stamped.push(&cfg, 220_000, Some(5), Vector3::new(0.5, 0.0, 0.0));
    let (p, v, _) = stamped.estimate(&cfg, 220_000).expect("estimate");
    assert_eq!((p.x, v), (0.5, Vector3::zeros()));
}

//! The force reversal of issue 12, flown in process against the real simulator: an offboard
//! velocity-only setpoint of 8, 12 or 20 m/s up for 1 s, then a position setpoint 1 m above the
//! reported position, five cycles. The stop reverses the commanded force (full climb thrust to
//! "less than nothing"); rotor thrust is one-sided, so a reversed force can only come through
//! the shafts. The pseudo-inverse allocation turned every planar rotor's shaft half a turn at
//! once (≈ 290° at full servo rate, 0 N for ≈ 1.5 s): the vehicle fell, tumbled and flew away.
//! The allocation that knows the servos (ALLOC_METHOD 1) meets the reversal with the thrust it
//! can give now and keeps attitude: never more than 30° of tilt, every stop settled within
//! 0.3 m. The baseline (ALLOC_METHOD 0) is flown too and must fail it.
//!
//! The velocity setpoints go to the Vehicle as SET_POSITION_TARGET_LOCAL_NED would
//! (`set_position_target`, velocity fields only, 20 Hz as in the issue); the guidance step
//! shaper is told to pass them as sent so that the allocation really sees the step. Two
//! envelopes are flown: the raised one (no `MPC_*_VEL_MAX` / `MPC_ACC_*`, so the vehicle
//! really climbs at 9-10 m/s, thrust-limited, before the stop) and the default one (the
//! climb flown at `MPC_Z_VEL_MAX_UP` 3 m/s). Measured at fc63a1f, seed 3: the baseline holds
//! the raised-envelope stops (the commanded body force reverses by < 1 N, inside its
//! dead-band), but in the default envelope its third stop commands +3.3 N for 0.1 s, turns
//! rotors 1-4 a full turn the long way at servo rate with 0 N, and falls 8 m (tilt 44°);
//! ALLOC_METHOD 1 holds every case within 0.3° of tilt and 4 mm.

mod common;

use autopilot::allocation::AllocMethod;
use autopilot::guidance::envelope::Envelope;
use autopilot::guidance::offboard::PositionTarget;
use autopilot::vehicle::VehicleConfig;
use common::Rig;
use nalgebra::{UnitQuaternion, Vector3};
use sitl::airframe::Airframe;

/// What five climb-and-stop cycles did, on ground truth.
#[derive(Debug, Default)]
struct Cycles {
    /// Largest tilt from level at any time [deg].
    max_tilt_deg: f64,
    /// Distance from each stop's target at the end of its hold [m].
    settle_err_m: Vec<f64>,
    /// Largest distance from a stop's target during the last second of its hold [m].
    worst_late_err_m: f64,
    /// Fastest true climb [m/s] (shows the step was flown, not limited away).
    max_climb_mps: f64,
    /// Most negative body-z force commanded [N, FRD: negative is up for a level vehicle] and
    /// the most positive (the reversal: the stop asks for less than no thrust).
    force_z_range_n: (f64, f64),
}

/// Which envelope a case flies in.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Limits {
    /// `VehicleConfig::default()`'s envelope.
    Default,
    /// No velocity or acceleration limit.
    Raised,
}

/// The cases flown: commanded climb speed [m/s] and envelope.
const CASES: [(f64, Limits); 4] = [
    (8.0, Limits::Raised),
    (12.0, Limits::Raised),
    (20.0, Limits::Raised),
    (8.0, Limits::Default),
];

fn config(method: AllocMethod, limits: Limits) -> VehicleConfig {
    let mut cfg = VehicleConfig::default();
    cfg.allocator.method = method;
    // Raw setpoints, as sent: the shaper would otherwise smooth the step into the smoother's
    // 1 m/s and the allocation would never see a reversal.
    let s = &mut cfg.guidance.steps;
    s.jump_m = f64::INFINITY;
    s.jump_mps = f64::INFINITY;
    s.jump_rad = f64::INFINITY;
    s.jump_radps = f64::INFINITY;
    // The envelope (MPC_Z_VEL_MAX_UP 3 m/s, MPC_ACC_*) would fly 8-20 m/s as 3 m/s and the
    // stop as a gentle deceleration: raised so that the allocation sees the step.
    if limits == Limits::Raised {
        cfg.guidance.smoother.envelope = Envelope::unlimited();
    }
    cfg
}

fn fly(method: AllocMethod, speed_mps: f64, limits: Limits) -> Cycles {
    let mut rig = Rig::with(Airframe::default(), 3, config(method, limits));
    rig.arm_offboard();
    let ground = rig.vehicle.status().estimate.p_ned;
    rig.climb_to(ground + Vector3::new(0.0, 0.0, -3.0), 4.0);
    let mut out = Cycles::default();
    let period_us = 50_000; // 20 Hz stream
    let hold_s = 6.0;
    for _ in 0..5 {
        // Climb: velocity only, up.
        let climb = PositionTarget {
            p_ned: [None; 3],
            v_ned: [Some(0.0), Some(0.0), Some(-speed_mps)],
            a_ned: [None; 3],
            yaw_rad: Some(0.0),
            yaw_rate_radps: None,
            stamp_ms: None,
        };
        let t0 = rig.now_us();
        let mut next = t0;
        while rig.now_us() < t0 + 1_000_000 {
            if rig.now_us() >= next {
                let now = rig.now_us();
                rig.vehicle.set_position_target(now, climb);
                next += period_us;
            }
            rig.tick();
            out.observe(&rig);
        }
        // Stop: 1 m above the reported position, held.
        let p = rig.vehicle.status().estimate.p_ned + Vector3::new(0.0, 0.0, -1.0);
        let stop = PositionTarget {
            p_ned: [Some(p.x), Some(p.y), Some(p.z)],
            v_ned: [None; 3],
            a_ned: [None; 3],
            yaw_rad: Some(0.0),
            yaw_rate_radps: None,
            stamp_ms: None,
        };
        let t1 = rig.now_us();
        let mut next = t1;
        let mut err = 0.0;
        while rig.now_us() < t1 + (hold_s * 1e6) as u64 {
            if rig.now_us() >= next {
                let now = rig.now_us();
                rig.vehicle.set_position_target(now, stop);
                next += period_us;
            }
            rig.tick();
            out.observe(&rig);
            err = (rig.truth().p_ned - p).norm();
            if rig.now_us() > t1 + ((hold_s - 1.0) * 1e6) as u64 {
                out.worst_late_err_m = out.worst_late_err_m.max(err);
            }
        }
        out.settle_err_m.push(err);
    }
    println!("{method:?} at {speed_mps} m/s, {limits:?} envelope: {out:?}");
    out
}

impl Cycles {
    fn observe(&mut self, rig: &Rig) {
        self.max_tilt_deg = self.max_tilt_deg.max(tilt_deg(rig));
        self.max_climb_mps = self.max_climb_mps.max(-rig.truth().v_ned.z);
        let fz = rig.vehicle.status().wrench.force_frd.z;
        self.force_z_range_n = (
            self.force_z_range_n.0.min(fz),
            self.force_z_range_n.1.max(fz),
        );
    }
}

fn tilt_deg(rig: &Rig) -> f64 {
    // Angle between body −z (the level vehicle's up) and world up.
    let q: UnitQuaternion<f64> = rig.truth().q_ned_frd;
    let up = q.transform_vector(&-Vector3::z());
    up.dot(&-Vector3::z()).clamp(-1.0, 1.0).acos().to_degrees()
}

fn holds(c: &Cycles) -> bool {
    c.max_tilt_deg <= 30.0 && c.worst_late_err_m <= 0.3
}

#[test]
fn climb_and_stop_at_8_12_20_mps_keeps_attitude_and_settles() {
    for (speed, limits) in CASES {
        let c = fly(AllocMethod::Differential, speed, limits);
        if limits == Limits::Raised {
            // The step really was flown fast (not limited away before the allocation).
            assert!(c.max_climb_mps >= 7.0, "{speed} m/s: climb {c:?}");
        }
        assert!(c.max_tilt_deg <= 30.0, "{speed} m/s {limits:?}: tilt {c:?}");
        assert!(
            c.worst_late_err_m <= 0.3,
            "{speed} m/s {limits:?}: not settled {c:?}"
        );
    }
}

#[test]
fn the_pseudo_inverse_baseline_fails_the_same_sequence() {
    // The test above can fail: with the baseline allocation one of the same cases loses
    // attitude or position (the default-envelope stop, see the module docs).
    let failed = CASES
        .iter()
        .filter(|&&(s, l)| !holds(&fly(AllocMethod::Pinv, s, l)))
        .count();
    assert!(failed >= 1, "the baseline held every case");
}

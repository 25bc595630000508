//! One stuck shaft servo: its rotor keeps flying with the thrust direction fixed at the
//! measured shaft angle.
//!
//! A free rotor i contributes two effectiveness columns (its force in the e1/e2 plane); with
//! its shaft stuck at δ_s it contributes one, b = [n; d a_i × n − s_i κ n] with n = n_i(δ_s),
//! and a thrust f ≥ 0 along it. The other rotors keep their two columns (A_o, the 6×10 matrix
//! of rotor i failed). The minimum-effort split of the wrench w,
//!
//! ```text
//! min ‖u_o‖² + f²   subject to   A_o u_o + b f = w
//! ```
//!
//! has u_o = A_o⁺ (w − b f) and, with P = A_o⁺ (so PᵀP = (A_o A_oᵀ)⁻¹),
//! f = (P b)ᵀ(P w) / (1 + ‖P b‖²): the Sherman–Morrison form of the 6×11 pseudo-inverse, two
//! products with the precomputed 6×10 pseudo-inverse. f is clamped to [0, f_max] (a rotor
//! cannot pull), and the rest w − b f goes through the normal pipeline with rotor i out, so
//! attitude priority, shaft logic and the residual passes all apply to the free rotors.
//!
//! Why not simply stop the rotor: a stuck rotor near its hover direction still carries a
//! sixth of the weight, and the five others then need less tilt and thrust margin. The
//! simple choice is the limit of this one: if the stuck direction is useless (f would be
//! negative), f = 0 and the result is exactly the failed-rotor allocation. The thrust is
//! computed along the *measured* direction every tick, so the wrench it adds is what the rotor
//! really gives.
//!
//! The same machinery holds the direction of a healthy rotor for a while
//! ([`Allocator::hold_direction`]): right after a rotor fails, its opposite-arm partner is the
//! one rotor left that balances that axis, and the free decomposition asks it for *negative*
//! thrust whenever the controller wants the torque the failed rotor gave; it then swings its
//! shaft through 180° (0.6 s at 300°/s) while the rotors that must take over (5 and 6 for a
//! failed 2 or 4) swing 90° into place. Measured in the closed loop, that flip-and-chase is a
//! ±25° limit cycle or worse. Held, the partner can only lift (f ≥ 0) until the others are in
//! place, for a fixed time: in the closed loop (tests/health_faults.rs, rotor 2 failing at
//! 1.25 m/s) any hold from 0.7 s to 1.5 s gives the same recovery (8.6° worst), while releasing
//! at 0.5 s lets it go in the middle of the deceleration and it flips after all (79°); holding
//! it for good would take away the x force it gives when tilted. 1 s it is.

use super::allocator::{Allocator, wrench6};
use super::{Allocation, saturation};
use crate::types::{ROTORS, Wrench};

/// A shaft servo known to be stuck.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StuckServo {
    /// Rotor index, 0-based.
    pub rotor: usize,
    /// Shaft angle it is stuck at [rad] (used when no measurement is given).
    pub shaft_rad: f64,
}

impl Allocator {
    /// Fly rotor `stuck.rotor` with its direction fixed (or, with `None`, free again). Returns
    /// false and changes nothing for an index ≥ 6, a non-finite angle, or while another rotor
    /// is marked failed (two actuator faults at once are beyond this allocation). A stuck
    /// servo on the failed rotor itself is accepted and ignored: the rotor is out anyway.
    pub fn set_stuck_servo(&mut self, stuck: Option<StuckServo>) -> bool {
        if let Some(s) = stuck {
            if s.rotor >= ROTORS || !s.shaft_rad.is_finite() {
                return false;
            }
            match self.failed {
                Some(f) if f == s.rotor => return true,
                Some(_) => return false,
                None => {}
            }
        }
        self.stuck = stuck;
        true
    }

    /// The stuck servo flown with a fixed direction, if any.
    pub fn stuck_servo(&self) -> Option<StuckServo> {
        self.stuck
    }

    /// Hold rotor `rotor`'s shaft where it is for `seconds` (its thrust along it, f ≥ 0), e.g.
    /// the partner of a rotor that just failed; `seconds` ≤ 0 releases it. Ignored (false) for
    /// an index ≥ 6, the failed rotor, or while a servo is stuck (that rotor is the fixed one).
    pub fn hold_direction(&mut self, rotor: usize, seconds: f64) -> bool {
        if rotor >= ROTORS || self.failed == Some(rotor) || self.stuck.is_some() {
            return false;
        }
        self.direction_hold = (seconds > 0.0).then_some((rotor, seconds));
        true
    }

    /// The rotor whose direction is held, with the time left [s].
    pub fn direction_hold(&self) -> Option<(usize, f64)> {
        self.direction_hold
    }

    /// Allocate `wrench` (FRD about the nominal CoG). `measured_shaft_rad` are the measured
    /// shaft angles when the I/O provides them (else the internal servo model predicts them);
    /// `dt_s` is the time since the previous call (drives the servo model and the fades).
    pub fn allocate(
        &mut self,
        wrench: &Wrench,
        measured_shaft_rad: Option<&[f64; ROTORS]>,
        dt_s: f64,
    ) -> Allocation {
        let dt = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s
        } else {
            0.0
        };
        // The fixed-direction rotor: a stuck servo (with no failed rotor), else a held one.
        let stuck = self
            .stuck
            .filter(|s| self.failed.is_none() && s.rotor < ROTORS)
            .map(|s| (s.rotor, s.shaft_rad));
        let held = self.direction_hold.and_then(|(i, left)| {
            let i = (self.failed != Some(i) && i < ROTORS).then_some(i)?;
            self.direction_hold = (left > dt).then_some((i, left - dt));
            Some((i, self.shafts[i].cmd_rad))
        });
        let Some((i, fallback_rad)) = stuck.or(held) else {
            if self.cfg.method == super::AllocMethod::Differential && self.failed.is_none() {
                return self.allocate_differential(wrench, measured_shaft_rad, dt_s);
            }
            return self.allocate_free(wrench, measured_shaft_rad, dt_s);
        };
        let delta = measured_shaft_rad
            .map(|m| m[i])
            .filter(|d| d.is_finite())
            .unwrap_or(fallback_rad);
        let n = self.model.thrust_dir_frd(i, delta);
        let m = self.model.unit_torque_frd(i, &n);
        let b = nalgebra::Vector6::new(n.x, n.y, n.z, m.x, m.y, m.z);
        let w_ok = wrench
            .force_frd
            .iter()
            .chain(wrench.torque_frd.iter())
            .all(|v| v.is_finite());
        let f_max = self.model.motor.max_thrust_n;
        let others_out = self.failed.map_or(0, |f| 1u8 << f) | (1 << i);
        let f = match self.table.get(others_out) {
            Some(p) if w_ok => {
                let pb = p * b;
                let pw = p * wrench6(wrench);
                (pb.dot(&pw) / (1.0 + pb.norm_squared())).clamp(0.0, f_max)
            }
            _ => 0.0,
        };
        let rest = Wrench {
            force_frd: wrench.force_frd - n * f,
            torque_frd: wrench.torque_frd - m * f,
        };
        // The rest with rotor i out of the free allocation, as if it had failed.
        self.held = Some(i);
        let mut out = self.allocate_free(&rest, measured_shaft_rad, dt_s);
        self.held = None;
        // Rotor i: its thrust along where the shaft is, and its servo told to stay there (so
        // nothing jumps if it comes free, and the shaft state is ready to take over).
        let s = &mut self.shafts[i];
        s.target_rad = delta;
        s.cmd_rad = delta;
        s.predicted_rad = delta;
        s.target_rate_rad_s = 0.0;
        out.thrust_n[i] = f;
        out.throttle[i] = self.model.thrust_to_throttle(f);
        out.demand_n[i] = f;
        out.shaft_rad[i] = delta;
        out.weight[i] = 1.0;
        if w_ok {
            out.commanded = *wrench;
        }
        out.achieved.force_frd += n * f;
        out.achieved.torque_frd += m * f;
        if f >= f_max * (1.0 - 1e-9) {
            out.saturation |= saturation::THRUST_MAX;
        }
        if stuck.is_some() {
            // The allocation runs reconfigured for an actuator fault.
            out.saturation |= saturation::ROTOR_FAILED;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::allocation::AllocatorConfig;
    use crate::model::VehicleModel;
    use nalgebra::Vector3;

    fn hover(m: &VehicleModel) -> Wrench {
        Wrench {
            force_frd: Vector3::new(0.0, 0.0, -m.weight_n()),
            torque_frd: Vector3::zeros(),
        }
    }

    /// Run the allocator with the shafts where it commands them (ideal servos) until settled.
    fn settle(a: &mut Allocator, w: &Wrench, stuck: Option<(usize, f64)>) -> Allocation {
        let mut shafts = [0.0; ROTORS];
        let mut out = a.allocate(w, Some(&shafts), 0.004);
        for _ in 0..500 {
            shafts = out.shaft_rad;
            if let Some((i, d)) = stuck {
                shafts[i] = d;
            }
            out = a.allocate(w, Some(&shafts), 0.004);
        }
        out
    }

    #[test]
    fn a_stuck_rotor_keeps_lifting_along_its_shaft_and_the_wrench_is_met() {
        let m = VehicleModel::default();
        let w = hover(&m);
        for (rotor, delta) in [(1usize, 0.0), (0, 0.3), (4, 0.2)] {
            let mut a = Allocator::new(m, AllocatorConfig::default());
            assert!(a.set_stuck_servo(Some(StuckServo {
                rotor,
                shaft_rad: delta
            })));
            let out = settle(&mut a, &w, Some((rotor, delta)));
            let err =
                (out.achieved.force_frd - w.force_frd).norm() + out.achieved.torque_frd.norm();
            assert!(err < 1e-3, "rotor {rotor} at {delta}: wrench error {err}");
            assert_eq!(
                out.shaft_rad[rotor], delta,
                "the stuck shaft is told to stay"
            );
            // Along its shaft the rotor still does its part when that helps (up, for 1-4).
            if rotor < 4 {
                assert!(out.thrust_n[rotor] > 8.0, "{:?}", out.thrust_n);
            }
            assert!(out.saturation & saturation::ROTOR_FAILED != 0);
        }
    }

    #[test]
    fn a_useless_direction_gives_the_failed_rotor_allocation() {
        let m = VehicleModel::default();
        let w = hover(&m);
        // Rotor 1's shaft stuck upside down: thrust there only pushes the vehicle down.
        let mut a = Allocator::new(m, AllocatorConfig::default());
        assert!(a.set_stuck_servo(Some(StuckServo {
            rotor: 0,
            shaft_rad: std::f64::consts::PI
        })));
        let stuck = settle(&mut a, &w, Some((0, std::f64::consts::PI)));
        let mut f = Allocator::new(m, AllocatorConfig::default());
        f.set_failed_rotor(Some(0));
        let failed = settle(&mut f, &w, None);
        assert_eq!(stuck.thrust_n[0], 0.0);
        for i in 1..ROTORS {
            assert!(
                (stuck.thrust_n[i] - failed.thrust_n[i]).abs() < 1e-6,
                "rotor {i}"
            );
        }
    }

    #[test]
    fn refusals_and_the_timed_direction_hold() {
        let m = VehicleModel::default();
        let mut a = Allocator::new(m, AllocatorConfig::default());
        let s = |rotor, shaft_rad| Some(StuckServo { rotor, shaft_rad });
        assert!(!a.set_stuck_servo(s(6, 0.0)));
        assert!(!a.set_stuck_servo(s(1, f64::NAN)));
        assert!(a.set_failed_rotor(Some(2)));
        assert!(!a.set_stuck_servo(s(1, 0.0)), "two faults");
        assert!(
            a.set_stuck_servo(s(2, 0.0)),
            "on the failed rotor: nothing to do"
        );
        assert_eq!(a.stuck_servo(), None);
        // The failed rotor's partner held for 0.1 s: its shaft stays, then it is free again.
        assert!(a.hold_direction(0, 0.1));
        let w = hover(&m);
        let shafts = [0.2, 0.0, 0.0, 0.0, 0.0, 0.0];
        for _ in 0..24 {
            let out = a.allocate(&w, Some(&shafts), 0.004);
            assert_eq!(out.shaft_rad[0], 0.2);
            assert_eq!(out.thrust_n[2], 0.0);
        }
        a.allocate(&w, Some(&shafts), 0.004);
        assert_eq!(a.direction_hold(), None);
        assert!(!a.hold_direction(2, 1.0), "the failed rotor cannot be held");
    }
}

//! Position paths of one segment, with analytic velocity and acceleration (NED, m).
//!
//! Straight moves are `p0 + s(t)·(p1 − p0)` with a [`Timing`]; the parametric paths are driven by
//! a phase θ(t) from a [`RampedRate`] so they start and end at rest:
//!
//! - circle: `c + R (cos θ e1 + sin θ e2)`;
//! - figure-eight (lemniscate of Gerono): `c + A sin θ e1 + B sin 2θ e2`, crossing at `c`.
//!
//! With `p = f(θ)`: `v = f′ θ̇`, `a = f″ θ̇² + f′ θ̈`.

use nalgebra::Vector3;

use crate::profile::{Progress, RampedRate, min_jerk};

/// Time scaling of a straight move or of an attitude change in a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Timing {
    /// Quintic minimum jerk over the segment duration [s].
    MinJerk {
        /// Segment duration [s].
        duration_s: f64,
    },
    /// Constant rate with smooth blends (linear profile).
    Ramped(RampedRate),
}

impl Timing {
    /// Progress 0 → 1 at `tau_s` from the segment start.
    pub fn progress(&self, tau_s: f64) -> Progress {
        match self {
            Timing::MinJerk { duration_s } => min_jerk(tau_s, *duration_s),
            Timing::Ramped(r) => r.progress(tau_s),
        }
    }
}

/// Position, velocity and acceleration, NED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Position [m], NED.
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Acceleration [m/s²], NED.
    pub a_ned: Vector3<f64>,
}

/// One segment's position path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PositionPath {
    /// Stay at a point [m], NED.
    Hold(Vector3<f64>),
    /// Straight line from `p0` to `p1` [m], NED.
    Line {
        /// Start [m], NED.
        p0: Vector3<f64>,
        /// End [m], NED.
        p1: Vector3<f64>,
        /// Time scaling.
        timing: Timing,
    },
    /// Circle in the plane spanned by the orthonormal `e1`, `e2`.
    Circle {
        /// Centre [m], NED.
        centre: Vector3<f64>,
        /// First in-plane axis (θ = 0 direction), unit, NED.
        e1: Vector3<f64>,
        /// Second in-plane axis (θ = 90° direction), unit, NED.
        e2: Vector3<f64>,
        /// Radius [m].
        radius_m: f64,
        /// Phase at the segment start [rad] (where the start position lies).
        theta0: f64,
        /// Phase advance.
        phase: RampedRate,
    },
    /// Figure-eight (lemniscate of Gerono) crossing at `centre`.
    Figure8 {
        /// Crossing point [m], NED (the start position).
        centre: Vector3<f64>,
        /// Long axis, unit, NED.
        e1: Vector3<f64>,
        /// Short axis, unit, NED.
        e2: Vector3<f64>,
        /// Half length A along `e1` [m].
        half_length_m: f64,
        /// Half width B along `e2` [m].
        half_width_m: f64,
        /// Phase advance (2π per figure-eight).
        phase: RampedRate,
    },
}

impl PositionPath {
    /// Kinematics at `tau_s` from the segment start (clamped to the segment).
    pub fn eval(&self, tau_s: f64) -> Kinematics {
        match self {
            PositionPath::Hold(p) => Kinematics {
                p_ned: *p,
                v_ned: Vector3::zeros(),
                a_ned: Vector3::zeros(),
            },
            PositionPath::Line { p0, p1, timing } => {
                let d = p1 - p0;
                let s = timing.progress(tau_s);
                Kinematics {
                    p_ned: p0 + d * s.s,
                    v_ned: d * s.ds,
                    a_ned: d * s.dds,
                }
            }
            PositionPath::Circle {
                centre,
                e1,
                e2,
                radius_m,
                theta0,
                phase,
            } => {
                let ph = phase.phase(tau_s);
                let th = theta0 + ph.s;
                let (sn, cs) = th.sin_cos();
                let f = (e1 * cs + e2 * sn) * *radius_m;
                let f1 = (e2 * cs - e1 * sn) * *radius_m;
                Kinematics {
                    p_ned: centre + f,
                    v_ned: f1 * ph.ds,
                    a_ned: -f * (ph.ds * ph.ds) + f1 * ph.dds,
                }
            }
            PositionPath::Figure8 {
                centre,
                e1,
                e2,
                half_length_m: a,
                half_width_m: b,
                phase,
            } => {
                let ph = phase.phase(tau_s);
                let (s1, c1) = ph.s.sin_cos();
                let (s2, c2) = (2.0 * ph.s).sin_cos();
                let f = e1 * (a * s1) + e2 * (b * s2);
                let f1 = e1 * (a * c1) + e2 * (2.0 * b * c2);
                let f2 = -(e1 * (a * s1) + e2 * (4.0 * b * s2));
                Kinematics {
                    p_ned: centre + f,
                    v_ned: f1 * ph.ds,
                    a_ned: f2 * (ph.ds * ph.ds) + f1 * ph.dds,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(path: &PositionPath, t_end: f64) {
        let h = 1e-6;
        let mut t = 0.011;
        while t < t_end - 0.011 {
            let k = path.eval(t);
            let fd_v = (path.eval(t + h).p_ned - path.eval(t - h).p_ned) / (2.0 * h);
            let fd_a = (path.eval(t + h).v_ned - path.eval(t - h).v_ned) / (2.0 * h);
            assert!((fd_v - k.v_ned).norm() < 1e-6, "v at {t}");
            assert!((fd_a - k.a_ned).norm() < 1e-5, "a at {t}");
            t += 0.0537;
        }
    }

    #[test]
    fn circle_and_figure8_derivatives() {
        let phase = RampedRate::for_total(4.0 * std::f64::consts::PI, 1.5, 12.0);
        let circle = PositionPath::Circle {
            centre: Vector3::new(0.0, 1.0, -0.5),
            e1: Vector3::x(),
            e2: Vector3::y(),
            radius_m: 1.0,
            theta0: -std::f64::consts::FRAC_PI_2,
            phase,
        };
        check(&circle, 12.0);
        // Two full turns: back at the start, at rest.
        let (a, b) = (circle.eval(0.0), circle.eval(12.0));
        assert!((a.p_ned - b.p_ned).norm() < 1e-12 && b.v_ned.norm() < 1e-12);
        assert!((a.p_ned - Vector3::new(0.0, 0.0, -0.5)).norm() < 1e-12);
        let fig = PositionPath::Figure8 {
            centre: Vector3::zeros(),
            e1: Vector3::x(),
            e2: Vector3::y(),
            half_length_m: 1.0,
            half_width_m: 0.5,
            phase: RampedRate::for_total(2.0 * std::f64::consts::PI, 1.0, 10.0),
        };
        check(&fig, 10.0);
        assert!(fig.eval(10.0).p_ned.norm() < 1e-12);
        let line = PositionPath::Line {
            p0: Vector3::zeros(),
            p1: Vector3::new(1.0, 0.0, -1.0),
            timing: Timing::MinJerk { duration_s: 4.0 },
        };
        check(&line, 4.0);
    }
}

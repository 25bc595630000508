//! Validation: [`crate::file::MissionFile`] → [`Mission`], with errors naming file and field.
//!
//! Segments are built in order, each starting from the pose where the previous one ended, so
//! relative rotations (flips) and parametric paths (which must start on their curve) are checked
//! against the real start pose.

use std::path::Path;

use nalgebra::{Unit, UnitQuaternion, Vector3};

use crate::error::MissionError;
use crate::file::{AttitudeFile, AxisFile, MissionFile, SegmentFile, SpinFile, ToleranceFile};
use crate::mission::{AttitudePath, AxisFrame, Mission, ProfileKind, Segment, Spin, Tolerance};
use crate::path::{PositionPath, Timing};
use crate::profile::RampedRate;

pub mod limits;

/// Default blend time of circle, figure-eight and spin rates [s].
const DEFAULT_RAMP_S: f64 = 1.0;
/// How far the start may lie from a circle or figure-eight crossing [m]; tight because the
/// reference would jump by that much.
const ON_PATH_EPS_M: f64 = 1e-6;

struct Ctx<'a> {
    file: &'a Path,
}

type R<T> = Result<T, MissionError>;

impl Ctx<'_> {
    fn err(&self, field: &str, message: impl Into<String>) -> MissionError {
        MissionError::Invalid {
            file: self.file.to_path_buf(),
            field: field.to_string(),
            message: message.into(),
        }
    }

    fn finite(&self, field: &str, v: f64) -> R<f64> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(field, format!("must be a finite number (got {v})")))
        }
    }

    /// `v` within `range`, else an error naming `field` and the range.
    fn within(&self, field: &str, v: f64, range: bounds::Range) -> R<f64> {
        range
            .check(field, v)
            .map_err(|e| self.err(field, e.reason()))
    }

    fn vec3(&self, field: &str, v: [f64; 3]) -> R<Vector3<f64>> {
        for (i, c) in v.iter().enumerate() {
            self.finite(&format!("{field}[{i}]"), *c)?;
        }
        Ok(Vector3::from(v))
    }

    /// A position [m]: each coordinate within [`limits::COORDINATE_M`].
    fn position(&self, field: &str, v: [f64; 3]) -> R<Vector3<f64>> {
        for (i, c) in v.iter().enumerate() {
            self.within(&format!("{field}[{i}]"), *c, limits::COORDINATE_M)?;
        }
        Ok(Vector3::from(v))
    }

    fn axis(&self, field: &str, a: &AxisFile) -> R<Vector3<f64>> {
        let v = match a {
            AxisFile::Vector(v) => self.vec3(field, *v)?,
            AxisFile::Name(n) => {
                let (sign, name) = match n.trim().strip_prefix('-') {
                    Some(rest) => (-1.0, rest),
                    None => (1.0, n.trim().trim_start_matches('+')),
                };
                let v = match name.to_ascii_lowercase().as_str() {
                    "x" => Vector3::x(),
                    "y" => Vector3::y(),
                    "z" => Vector3::z(),
                    _ => {
                        return Err(self.err(
                            field,
                            format!("unknown axis {n:?} (use x, y, z, -x, … or [x, y, z])"),
                        ));
                    }
                };
                v * sign
            }
        };
        Unit::try_new(v, 1e-9)
            .map(Unit::into_inner)
            .ok_or_else(|| self.err(field, "axis must be non-zero"))
    }

    fn frame(&self, field: &str, f: Option<&str>, default: AxisFrame) -> R<AxisFrame> {
        match f.map(str::to_ascii_lowercase).as_deref() {
            None => Ok(default),
            Some("ned") => Ok(AxisFrame::Ned),
            Some("frd") => Ok(AxisFrame::Frd),
            Some(other) => Err(self.err(
                field,
                format!("unknown frame {other:?} (use \"ned\" or \"frd\")"),
            )),
        }
    }

    fn plane(&self, field: &str, p: Option<&str>) -> R<(Vector3<f64>, Vector3<f64>)> {
        match p.map(str::to_ascii_lowercase).as_deref() {
            None | Some("ne") | Some("horizontal") => Ok((Vector3::x(), Vector3::y())),
            Some("nd") => Ok((Vector3::x(), Vector3::z())),
            Some("ed") => Ok((Vector3::y(), Vector3::z())),
            Some(other) => Err(self.err(
                field,
                format!("unknown plane {other:?} (use \"ne\"/\"horizontal\", \"nd\" or \"ed\")"),
            )),
        }
    }

    fn ramp(&self, field: &str, ramp: Option<f64>, default: f64, duration_s: f64) -> R<f64> {
        let r = self.within(field, ramp.unwrap_or(default), limits::SETTLE_S)?;
        if 2.0 * r > duration_s {
            return Err(self.err(
                field,
                format!("two ramps of {r} s do not fit in the {duration_s} s segment"),
            ));
        }
        Ok(r)
    }

    /// Phase of a periodic path: `turns` (2π each) or `period_s` of a turn.
    fn periodic(
        &self,
        field: &str,
        turns: Option<f64>,
        period_s: Option<f64>,
        ramp_s: f64,
        duration_s: f64,
    ) -> R<RampedRate> {
        let tau = std::f64::consts::TAU;
        match (turns, period_s) {
            (Some(n), None) => {
                let n = self.within(&format!("{field}.turns"), n, limits::TURNS)?;
                if n == 0.0 {
                    return Err(self.err(&format!("{field}.turns"), "must be non-zero"));
                }
                Ok(RampedRate::for_total(tau * n, ramp_s, duration_s))
            }
            (None, Some(p)) => {
                let f = format!("{field}.period_s");
                let p = self.finite(&f, p)?;
                if p == 0.0 {
                    return Err(self.err(&f, "must be non-zero"));
                }
                self.within(&f, p.abs(), limits::PERIOD_S).map_err(|_| {
                    self.err(&f, format!("|{p}| must be within {}", limits::PERIOD_S))
                })?;
                Ok(RampedRate {
                    rate: tau / p,
                    ramp_s,
                    duration_s,
                })
            }
            _ => Err(self.err(field, "give exactly one of `turns` and `period_s`")),
        }
    }

    fn tolerance(&self, field: &str, base: Option<&Tolerance>, t: &ToleranceFile) -> R<Tolerance> {
        let range = |key: &str| {
            if key.ends_with("_deg") {
                limits::TOLERANCE_DEG
            } else {
                limits::TOLERANCE_M
            }
        };
        let req = |v: Option<f64>, b: Option<f64>, key: &str| -> R<f64> {
            let f = format!("{field}.{key}");
            match v.or(b) {
                Some(x) => self.within(&f, x, range(key)),
                None => Err(self.err(&f, "required in the header tolerance")),
            }
        };
        let opt = |v: Option<f64>, b: Option<f64>, key: &str| -> R<Option<f64>> {
            v.map(|x| self.within(&format!("{field}.{key}"), x, range(key)))
                .transpose()
                .map(|o| o.or(b))
        };
        Ok(Tolerance {
            position_max_m: req(
                t.position_max_m,
                base.map(|b| b.position_max_m),
                "position_max_m",
            )?,
            attitude_max_deg: req(
                t.attitude_max_deg,
                base.map(|b| b.attitude_max_deg),
                "attitude_max_deg",
            )?,
            position_rms_m: opt(
                t.position_rms_m,
                base.and_then(|b| b.position_rms_m),
                "position_rms_m",
            )?,
            attitude_rms_deg: opt(
                t.attitude_rms_deg,
                base.and_then(|b| b.attitude_rms_deg),
                "attitude_rms_deg",
            )?,
            settle_s: match t.settle_s {
                Some(s) => self.within(&format!("{field}.settle_s"), s, limits::SETTLE_S)?,
                None => base.map_or(0.0, |b| b.settle_s),
            },
        })
    }

    fn absolute_attitude(&self, field: &str, a: &AttitudeFile) -> R<Option<UnitQuaternion<f64>>> {
        let forms = [
            a.rpy_deg.is_some(),
            a.axis.is_some() || a.angle_deg.is_some(),
            a.quaternion.is_some(),
            a.about.is_some() || a.rotate_deg.is_some(),
        ];
        if forms.iter().filter(|f| **f).count() != 1 {
            return Err(self.err(
                field,
                "give exactly one of: rpy_deg; axis + angle_deg; quaternion; about + rotate_deg",
            ));
        }
        if a.frame.is_some() && a.about.is_none() {
            return Err(self.err(
                &format!("{field}.frame"),
                "only applies to `about` rotations",
            ));
        }
        if let Some(rpy) = a.rpy_deg {
            for (i, c) in rpy.iter().enumerate() {
                self.within(&format!("{field}.rpy_deg[{i}]"), *c, limits::ANGLE_DEG)?;
            }
            let v = Vector3::from(rpy);
            return Ok(Some(crate::attitude::from_rpy(
                v.x.to_radians(),
                v.y.to_radians(),
                v.z.to_radians(),
            )));
        }
        if let Some(q) = a.quaternion {
            let f = format!("{field}.quaternion");
            for (i, c) in q.iter().enumerate() {
                self.finite(&format!("{f}[{i}]"), *c)?;
            }
            let quat = nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]);
            if (quat.norm() - 1.0).abs() > 1e-3 {
                return Err(self.err(
                    &f,
                    format!(
                        "must be a unit quaternion [w, x, y, z] (norm {})",
                        quat.norm()
                    ),
                ));
            }
            return Ok(Some(UnitQuaternion::from_quaternion(quat)));
        }
        if a.axis.is_some() || a.angle_deg.is_some() {
            let (Some(axis), Some(angle)) = (&a.axis, a.angle_deg) else {
                return Err(self.err(field, "axis-angle needs both `axis` and `angle_deg`"));
            };
            let u = self.axis(&format!("{field}.axis"), axis)?;
            let ang = self
                .within(&format!("{field}.angle_deg"), angle, limits::ANGLE_DEG)?
                .to_radians();
            return Ok(Some(UnitQuaternion::from_scaled_axis(u * ang)));
        }
        Ok(None)
    }

    /// Rotation vector [rad] in the start body frame taking `q0` to the segment's target.
    fn attitude_phi(
        &self,
        field: &str,
        a: &AttitudeFile,
        q0: &UnitQuaternion<f64>,
    ) -> R<Vector3<f64>> {
        if let Some(q1) = self.absolute_attitude(field, a)? {
            // Shortest rotation; use `about` + `rotate_deg` to choose the way round.
            return Ok((q0.inverse() * q1).scaled_axis());
        }
        let (Some(about), Some(deg)) = (&a.about, a.rotate_deg) else {
            return Err(self.err(
                field,
                "a relative rotation needs both `about` and `rotate_deg`",
            ));
        };
        let u = self.axis(&format!("{field}.about"), about)?;
        let ang = self
            .within(&format!("{field}.rotate_deg"), deg, limits::ANGLE_DEG)?
            .to_radians();
        let frame = self.frame(
            &format!("{field}.frame"),
            a.frame.as_deref(),
            AxisFrame::Frd,
        )?;
        // A rotation about a world axis u equals one about the body axis q0⁻¹ u (q0 fixed).
        let u_frd = match frame {
            AxisFrame::Frd => u,
            AxisFrame::Ned => q0.inverse_transform_vector(&u),
        };
        Ok(u_frd * ang)
    }

    fn spin(&self, field: &str, s: &SpinFile, duration_s: f64) -> R<Spin> {
        let axis = self.axis(&format!("{field}.axis"), &s.axis)?;
        let rate = self.within(&format!("{field}.rate_dps"), s.rate_dps, limits::RATE_DPS)?;
        if rate == 0.0 {
            return Err(self.err(
                &format!("{field}.rate_dps"),
                "must be non-zero (omit `spin` instead)",
            ));
        }
        let frame = self.frame(
            &format!("{field}.frame"),
            s.frame.as_deref(),
            AxisFrame::Ned,
        )?;
        let ramp_s = self.ramp(
            &format!("{field}.ramp_s"),
            s.ramp_s,
            DEFAULT_RAMP_S,
            duration_s,
        )?;
        Ok(Spin {
            axis,
            frame,
            phase: RampedRate {
                rate: rate.to_radians(),
                ramp_s,
                duration_s,
            },
        })
    }
}

/// Keys that a profile does not use must be absent, so that a mistake is not silently ignored.
fn forbid(ctx: &Ctx<'_>, field: &str, profile: &str, present: &[(&str, bool)]) -> R<()> {
    for (key, is) in present {
        if *is {
            return Err(ctx.err(
                &format!("{field}.{key}"),
                format!("not used by profile {profile:?}"),
            ));
        }
    }
    Ok(())
}

fn segment(
    ctx: &Ctx<'_>,
    i: usize,
    s: &SegmentFile,
    t_start_s: f64,
    p0: Vector3<f64>,
    q0: UnitQuaternion<f64>,
    base_tol: &Tolerance,
) -> R<Segment> {
    let f = format!("segment[{i}]");
    let name = s.name.clone().unwrap_or_else(|| format!("segment {i}"));
    let duration_s = ctx.within(&format!("{f}.duration_s"), s.duration_s, limits::DURATION_S)?;
    let tolerance = match &s.tolerance {
        Some(t) => ctx.tolerance(&format!("{f}.tolerance"), Some(base_tol), t)?,
        None => *base_tol,
    };
    let min_jerk = Timing::MinJerk { duration_s };
    let profile_name = s.profile.to_ascii_lowercase();
    let (profile, position, timing) = match profile_name.as_str() {
        "hold" => {
            forbid(
                ctx,
                &f,
                "hold",
                &[
                    ("position_ned_m", s.position_ned_m.is_some()),
                    ("attitude", s.attitude.is_some()),
                    ("ramp_s", s.ramp_s.is_some()),
                    ("circle", s.circle.is_some()),
                    ("figure8", s.figure8.is_some()),
                    ("spin", s.spin.is_some()),
                ],
            )?;
            (ProfileKind::Hold, PositionPath::Hold(p0), min_jerk)
        }
        "smooth" | "linear" => {
            forbid(
                ctx,
                &f,
                &profile_name,
                &[
                    ("circle", s.circle.is_some()),
                    ("figure8", s.figure8.is_some()),
                ],
            )?;
            let (kind, timing) = if profile_name == "smooth" {
                forbid(ctx, &f, "smooth", &[("ramp_s", s.ramp_s.is_some())])?;
                (ProfileKind::Smooth, min_jerk)
            } else {
                let ramp = ctx.ramp(&format!("{f}.ramp_s"), s.ramp_s, 0.0, duration_s)?;
                (
                    ProfileKind::Linear,
                    Timing::Ramped(RampedRate::for_total(1.0, ramp, duration_s)),
                )
            };
            let position = match s.position_ned_m {
                Some(p1) => PositionPath::Line {
                    p0,
                    p1: ctx.position(&format!("{f}.position_ned_m"), p1)?,
                    timing,
                },
                None => PositionPath::Hold(p0),
            };
            (kind, position, timing)
        }
        "circle" => {
            forbid(
                ctx,
                &f,
                "circle",
                &[
                    ("position_ned_m", s.position_ned_m.is_some()),
                    ("ramp_s", s.ramp_s.is_some()),
                    ("figure8", s.figure8.is_some()),
                ],
            )?;
            let Some(c) = &s.circle else {
                return Err(ctx.err(
                    &format!("{f}.circle"),
                    "profile \"circle\" needs a `circle` table",
                ));
            };
            let cf = format!("{f}.circle");
            let centre = ctx.position(&format!("{cf}.centre_ned_m"), c.centre_ned_m)?;
            let radius_m = ctx.within(&format!("{cf}.radius_m"), c.radius_m, limits::LENGTH_M)?;
            let (e1, e2) = ctx.plane(&format!("{cf}.plane"), c.plane.as_deref())?;
            let ramp = ctx.ramp(
                &format!("{cf}.ramp_s"),
                c.ramp_s,
                DEFAULT_RAMP_S,
                duration_s,
            )?;
            let phase = ctx.periodic(&cf, c.turns, c.period_s, ramp, duration_s)?;
            let d = p0 - centre;
            let (x, y, out) = (d.dot(&e1), d.dot(&e2), d.dot(&e1.cross(&e2)));
            let off = (x.hypot(y) - radius_m).hypot(out);
            if off > ON_PATH_EPS_M {
                return Err(ctx.err(&format!("{cf}.centre_ned_m"), format!("the segment starts at {:?} (where the previous one ended), {off:.4} m off this circle", p0.as_slice())));
            }
            (
                ProfileKind::Circle,
                PositionPath::Circle {
                    centre,
                    e1,
                    e2,
                    radius_m,
                    theta0: y.atan2(x),
                    phase,
                },
                min_jerk,
            )
        }
        "figure8" => {
            forbid(
                ctx,
                &f,
                "figure8",
                &[
                    ("position_ned_m", s.position_ned_m.is_some()),
                    ("ramp_s", s.ramp_s.is_some()),
                    ("circle", s.circle.is_some()),
                ],
            )?;
            let Some(g) = &s.figure8 else {
                return Err(ctx.err(
                    &format!("{f}.figure8"),
                    "profile \"figure8\" needs a `figure8` table",
                ));
            };
            let gf = format!("{f}.figure8");
            let half_length_m = ctx.within(
                &format!("{gf}.half_length_m"),
                g.half_length_m,
                limits::LENGTH_M,
            )?;
            let half_width_m = ctx.within(
                &format!("{gf}.half_width_m"),
                g.half_width_m,
                limits::LENGTH_M,
            )?;
            let (e1, e2) = ctx.plane(&format!("{gf}.plane"), g.plane.as_deref())?;
            let ramp = ctx.ramp(
                &format!("{gf}.ramp_s"),
                g.ramp_s,
                DEFAULT_RAMP_S,
                duration_s,
            )?;
            let phase = ctx.periodic(&gf, g.turns, g.period_s, ramp, duration_s)?;
            (
                ProfileKind::Figure8,
                PositionPath::Figure8 {
                    centre: p0,
                    e1,
                    e2,
                    half_length_m,
                    half_width_m,
                    phase,
                },
                min_jerk,
            )
        }
        other => {
            return Err(ctx.err(
                &format!("{f}.profile"),
                format!("unknown profile {other:?} (use smooth, linear, hold, circle, figure8)"),
            ));
        }
    };
    let phi_frd = match &s.attitude {
        Some(a) => ctx.attitude_phi(&format!("{f}.attitude"), a, &q0)?,
        None => Vector3::zeros(),
    };
    let spin = s
        .spin
        .as_ref()
        .map(|sp| ctx.spin(&format!("{f}.spin"), sp, duration_s))
        .transpose()?;
    Ok(Segment {
        name,
        profile,
        t_start_s,
        duration_s,
        tolerance,
        position,
        attitude: AttitudePath {
            q0_ned_frd: q0,
            phi_frd,
            timing,
        },
        spin,
    })
}

/// Validate a parsed file.
pub(crate) fn build(file: &Path, raw: MissionFile) -> R<Mission> {
    let ctx = Ctx { file };
    let default_tolerance = ctx.tolerance("tolerance", None, &raw.tolerance)?;
    let init = raw.initial.unwrap_or_default();
    let p0 = match init.position_ned_m {
        Some(p) => ctx.position("initial.position_ned_m", p)?,
        None => Vector3::zeros(),
    };
    let q0 = match &init.attitude {
        Some(a) => ctx
            .absolute_attitude("initial.attitude", a)?
            .ok_or_else(|| {
                ctx.err(
                    "initial.attitude",
                    "must be absolute (rpy_deg, axis + angle_deg or quaternion)",
                )
            })?,
        None => UnitQuaternion::identity(),
    };
    if raw.segments.is_empty() {
        return Err(ctx.err("segment", "a mission needs at least one [[segment]]"));
    }
    let mut segments = Vec::with_capacity(raw.segments.len());
    let (mut t, mut p, mut q) = (0.0, p0, q0);
    for (i, s) in raw.segments.iter().enumerate() {
        let seg = segment(&ctx, i, s, t, p, q, &default_tolerance)?;
        let (kin, att) = seg.eval(seg.duration_s);
        t = seg.t_end_s();
        if !limits::DURATION_S.contains(t) {
            return Err(ctx.err(
                &format!("segment[{i}].duration_s"),
                format!(
                    "brings the mission to {t} s: the whole mission must be within {}",
                    limits::DURATION_S
                ),
            ));
        }
        p = kin.p_ned;
        q = att.q_ned_frd;
        segments.push(seg);
    }
    Ok(Mission {
        name: raw.name,
        description: raw.description,
        reproduces: raw.reproduces,
        thesis_figures: raw.thesis_figures,
        source: file.to_path_buf(),
        default_tolerance,
        initial_p_ned: p0,
        initial_q_ned_frd: q0,
        segments,
    })
}

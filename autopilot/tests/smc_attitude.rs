//! Sliding mode controller on an ideal rigid body (the commanded wrench is applied exactly):
//! antipodal starts, attitudes that are singular for Euler angles, the boundary-layer error
//! bound, and rate feed-forward.

use autopilot::control::{SmcConfig, SmcController};
use autopilot::model::VehicleModel;
use autopilot::types::{Estimate, PoseReference, Wrench};
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::PI;

const CTRL_DT: f64 = 0.004;
const SUBSTEPS: usize = 4;

/// Rigid body: p, v (NED), q (FRD → NED), Ω (FRD).
#[derive(Clone, Copy)]
struct Body {
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: UnitQuaternion<f64>,
    w: Vector3<f64>,
}

impl Body {
    fn at(q: UnitQuaternion<f64>) -> Self {
        Self {
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q,
            w: Vector3::zeros(),
        }
    }

    fn estimate(&self) -> Estimate {
        Estimate {
            time_us: 0,
            p_ned: self.p,
            v_ned: self.v,
            q_ned_frd: self.q,
            omega_frd: self.w,
            attitude_valid: true,
            position_valid: true,
        }
    }

    /// One semi-implicit Euler step of `h` seconds under body wrench `w` plus the
    /// disturbance torque `dist_frd` and force `dist_ned`.
    fn step(
        &mut self,
        m: &VehicleModel,
        w: &Wrench,
        dist_frd: &Vector3<f64>,
        dist_ned: &Vector3<f64>,
        h: f64,
    ) {
        let j = m.inertia_kg_m2;
        let jinv = j.try_inverse().expect("inertia");
        let torque = w.torque_frd + dist_frd;
        self.w += jinv * (torque - self.w.cross(&(j * self.w))) * h;
        self.q *= UnitQuaternion::from_scaled_axis(self.w * h);
        let acc = self.q.transform_vector(&w.force_frd) / m.mass_kg
            + Vector3::new(0.0, 0.0, m.gravity_m_s2)
            + dist_ned / m.mass_kg;
        self.v += acc * h;
        self.p += self.v * h;
    }
}

/// Fly `seconds` holding/tracking `reference(t)`; returns the error angle history [rad] and the
/// final body.
fn fly(
    ctrl: &mut SmcController,
    body: &mut Body,
    seconds: f64,
    reference: impl Fn(f64) -> PoseReference,
    dist_frd: Vector3<f64>,
    dist_ned: Vector3<f64>,
) -> Vec<f64> {
    let m = *ctrl.model();
    let n = (seconds / CTRL_DT).round() as usize;
    let mut angles = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * CTRL_DT;
        let r = reference(t);
        let (w, status) = ctrl.update(&r, &body.estimate(), CTRL_DT);
        assert!(
            w.force_frd
                .iter()
                .chain(w.torque_frd.iter())
                .all(|x| x.is_finite())
        );
        angles.push(status.att_error_rad);
        for _ in 0..SUBSTEPS {
            body.step(&m, &w, &dist_frd, &dist_ned, CTRL_DT / SUBSTEPS as f64);
        }
    }
    angles
}

fn controller() -> SmcController {
    SmcController::new(SmcConfig::default(), VehicleModel::default())
}

fn axes() -> [Vector3<f64>; 6] {
    [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        Vector3::new(1.0, 1.0, 1.0).normalize(),
        Vector3::new(-0.3, 0.8, 0.2).normalize(),
        Vector3::new(0.6, -0.1, -0.9).normalize(),
    ]
}

#[test]
fn antipodal_start_turns_and_converges() {
    for qd in [
        UnitQuaternion::identity(),
        UnitQuaternion::from_euler_angles(0.3, -1.2, 2.0),
    ] {
        for axis in axes() {
            let start = qd * UnitQuaternion::from_scaled_axis(axis * PI);
            let mut ctrl = controller();
            let mut body = Body::at(start);
            let r = PoseReference::hold(Vector3::zeros(), qd);
            let (w0, s0) = ctrl.update(&r, &body.estimate(), CTRL_DT);
            // Exactly 180° away: the error still has full magnitude and the torque is not zero.
            assert!((s0.att_error_rad - PI).abs() < 1e-6);
            assert!(
                w0.torque_frd.norm() > 1.0,
                "{axis:?}: {}",
                w0.torque_frd.norm()
            );
            ctrl.reset();
            let angles = fly(
                &mut ctrl,
                &mut body,
                4.0,
                |_| r,
                Vector3::zeros(),
                Vector3::zeros(),
            );
            let last = *angles.last().expect("flew");
            assert!(
                last < 0.2f64.to_radians(),
                "{axis:?}: {}",
                last.to_degrees()
            );
        }
    }
}

#[test]
fn near_antipodal_start_goes_the_short_way() {
    // 179° one way round is 181° the other: the error angle must fall from the first tick
    // (the long way would first grow through 180°).
    for axis in axes() {
        let start = UnitQuaternion::from_scaled_axis(axis * 179f64.to_radians());
        let mut ctrl = controller();
        let mut body = Body::at(start);
        let r = PoseReference::hold(Vector3::zeros(), UnitQuaternion::identity());
        let angles = fly(
            &mut ctrl,
            &mut body,
            3.0,
            |_| r,
            Vector3::zeros(),
            Vector3::zeros(),
        );
        let first = angles[0];
        assert!(angles.iter().all(|&a| a <= first + 1e-9), "{axis:?} grew");
        assert!(*angles.last().expect("flew") < 0.2f64.to_radians());
        // The rotation actually happened about −axis (shortest), not +axis.
        let mut ctrl = controller();
        let mut body = Body::at(start);
        fly(
            &mut ctrl,
            &mut body,
            0.1,
            |_| r,
            Vector3::zeros(),
            Vector3::zeros(),
        );
        assert!(body.w.dot(&axis) < 0.0, "{axis:?}: {}", body.w);
    }
}

#[test]
fn no_singularity_at_ninety_degrees_pitch_or_upside_down() {
    let attitudes = [
        UnitQuaternion::from_euler_angles(0.0, PI / 2.0, 0.0),
        UnitQuaternion::from_euler_angles(0.0, -PI / 2.0, 0.0),
        UnitQuaternion::from_euler_angles(PI, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(PI / 2.0, PI / 2.0, 0.7),
    ];
    let m = VehicleModel::default();
    for q in attitudes {
        let mut ctrl = controller();
        // At rest at the reference: the force is exactly weight compensation, no torque.
        let body = Body::at(q);
        let (w, _) = ctrl.update(
            &PoseReference::hold(Vector3::zeros(), q),
            &body.estimate(),
            CTRL_DT,
        );
        let f_ned = q.transform_vector(&w.force_frd);
        assert!(
            (f_ned - Vector3::new(0.0, 0.0, -m.weight_n())).norm() < 1e-9,
            "{q:?}"
        );
        assert!(w.torque_frd.norm() < 1e-12);
        // Displaced 0.2 m north and 10° off: the force pulls back south, the torque turns back,
        // and the vehicle converges while holding that attitude.
        let mut ctrl = controller();
        let mut body = Body::at(q * UnitQuaternion::from_euler_angles(0.1, -0.1, 0.1));
        body.p = Vector3::new(0.2, 0.0, 0.0);
        let r = PoseReference::hold(Vector3::zeros(), q);
        let (w, s) = ctrl.update(&r, &body.estimate(), CTRL_DT);
        assert!(body.q.transform_vector(&w.force_frd).x < -1.0);
        assert!(w.torque_frd.dot(&s.att_error_frd) < 0.0);
        let angles = fly(
            &mut ctrl,
            &mut body,
            3.0,
            |_| r,
            Vector3::zeros(),
            Vector3::zeros(),
        );
        assert!(body.p.norm() < 0.005, "{q:?}: {}", body.p);
        assert!(*angles.last().expect("flew") < 0.1f64.to_radians());
    }
}

#[test]
fn error_stays_inside_the_boundary_layer_bound() {
    // A constant disturbance the switching term can cover, integral action off: s settles
    // inside the layer, and then the error is bounded by Φ/λ (Slotine & Li §7.2).
    let cfg = SmcConfig {
        att_ki: 0.0,
        pos_ki: 0.0,
        ..SmcConfig::default()
    };
    let m = VehicleModel::default();
    let j = m.inertia_kg_m2[(0, 0)];
    let att_cover = cfg.att_ksw + cfg.att_k * cfg.att_phi; // |J⁻¹ D| below this keeps |s| < Φ
    let pos_cover = cfg.pos_ksw + cfg.pos_k * cfg.pos_phi;
    let d_m = Vector3::new(0.9, -0.7, 0.5) * (j * att_cover);
    let d_f = Vector3::new(-0.6, 0.9, 0.4) * (m.mass_kg * pos_cover);
    let mut ctrl = SmcController::new(cfg, m);
    let q = UnitQuaternion::from_euler_angles(0.2, 0.4, -0.3);
    let mut body = Body::at(q);
    let r = PoseReference::hold(Vector3::zeros(), q);
    fly(&mut ctrl, &mut body, 5.0, |_| r, d_m, d_f);
    let (_, s) = ctrl.update(&r, &body.estimate(), CTRL_DT);
    for k in 0..3 {
        assert!(s.s_att_frd[k].abs() < cfg.att_phi, "s_R {}", s.s_att_frd);
        assert!(
            s.att_error_frd[k].abs() <= cfg.att_phi / cfg.att_lambda,
            "e_R {}",
            s.att_error_frd
        );
        assert!(s.s_pos_ned[k].abs() < cfg.pos_phi, "s_p {}", s.s_pos_ned);
        assert!(
            s.pos_error_ned[k].abs() <= cfg.pos_phi / cfg.pos_lambda,
            "e_p {}",
            s.pos_error_ned
        );
    }
    // And the bound is not vacuous: the disturbance does displace the vehicle.
    assert!(s.pos_error_ned.norm() > 0.1 * cfg.pos_phi / cfg.pos_lambda);
    // With the disturbance estimates on, a disturbance within their limits is rejected
    // completely.
    let mut ctrl = controller();
    let lim = ctrl.config();
    let scale = (0.9 * lim.pos_i_max_n / d_f.amax())
        .min(0.9 * lim.att_i_max_nm / d_m.amax())
        .min(1.0);
    let mut body = Body::at(q);
    fly(&mut ctrl, &mut body, 8.0, |_| r, d_m * scale, d_f * scale);
    let (_, s) = ctrl.update(&r, &body.estimate(), CTRL_DT);
    assert!(s.pos_error_ned.norm() < 1e-3, "{}", s.pos_error_ned);
    assert!(s.att_error_rad < 1e-3);
}

#[test]
fn constant_rate_reference_is_tracked_with_feed_forward() {
    let omega_d = Vector3::new(0.5, -1.0, 2.0);
    let q0 = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
    let reference = move |t: f64| {
        let mut r = PoseReference::hold(
            Vector3::zeros(),
            q0 * UnitQuaternion::from_scaled_axis(omega_d * t),
        );
        r.omega_frd = omega_d;
        r
    };
    let mut ctrl = controller();
    let mut body = Body::at(q0);
    body.w = omega_d;
    let angles = fly(
        &mut ctrl,
        &mut body,
        6.0,
        reference,
        Vector3::zeros(),
        Vector3::zeros(),
    );
    let worst_late = angles[angles.len() / 2..]
        .iter()
        .cloned()
        .fold(0.0, f64::max);
    assert!(
        worst_late < 0.05f64.to_radians(),
        "{}",
        worst_late.to_degrees()
    );
    // Without the rate feed-forward the same reference lags visibly.
    let no_ff = move |t: f64| {
        let mut r = reference(t);
        r.omega_frd = Vector3::zeros();
        r
    };
    let cfg = SmcConfig {
        att_ki: 0.0,
        ..SmcConfig::default()
    };
    let mut ctrl = SmcController::new(cfg, VehicleModel::default());
    let mut body = Body::at(q0);
    body.w = omega_d;
    let angles = fly(
        &mut ctrl,
        &mut body,
        6.0,
        no_ff,
        Vector3::zeros(),
        Vector3::zeros(),
    );
    let lag = angles[angles.len() / 2..]
        .iter()
        .cloned()
        .fold(0.0, f64::max);
    assert!(
        lag > 10.0 * worst_late.max(1e-4),
        "{} vs {}",
        lag.to_degrees(),
        worst_late.to_degrees()
    );
}

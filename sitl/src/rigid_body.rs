//! Quaternion rigid body with a moving centre of gravity, integrated with fixed-step RK4.
//!
//! State (DESIGN §3): position p_ned and velocity v_ned of the body origin (cage centre, arm
//! intersection), attitude q (Hamilton, body FRD → NED), body rate Ω_frd, plus the ground
//! contact's stick-spring elongations (`environment::ContactState`). The composite CoG sits at c_frd from the
//! origin (it moves with the shaft angles, see `sim`); Newton–Euler about the CoG:
//!
//! ```text
//! J Ω̇ = M_o − c × F_b − Ω × J Ω                (moments about the CoG; gravity gives none)
//! a_o = R (F_b / m − Ω̇ × c − Ω × (Ω × c)) + g e3  (origin acceleration from the CoG's)
//! q̇ = ½ q ⊗ (0, Ω),   ṗ = v
//! ```
//!
//! F_b and M_o are the non-gravitational force and the moment about the origin: rotor wrench
//! (held over the step: zero-order hold of the actuators, control_literature §4.2), −Ω × H of
//! the spinning rotors, quadratic drag ½ρCdA|v|v through the centre, angular damping −K_Ω Ω and
//! ground contact. ċ and the motors' own inertia changes are neglected (CoG moves by < 2 mm).
//! The IMU at the origin reads the specific force F_b/m − Ω̇ × c − Ω × (Ω × c); each step
//! returns its RK4-weighted mean, so IMU averages are consistent with the integrated motion.
//! Reference: Hairer, Nørsett & Wanner, *Solving ODEs I* (classical RK4); Sola, "Quaternion
//! kinematics for the error-state Kalman filter" (2017) for q̇ = ½ q ⊗ Ω.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector2, Vector3};

use crate::environment::{ContactForces, ContactState, GroundContact};

/// Kinematic state of the vehicle (what tests may set and truth reports).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Position of the body origin [m], NED from home.
    pub p_ned: Vector3<f64>,
    /// Velocity of the body origin [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Attitude, body FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Body rate [rad/s], FRD.
    pub omega_frd: Vector3<f64>,
}

impl VehicleState {
    /// At rest, level, at `p_ned`.
    pub fn at_rest(p_ned: Vector3<f64>) -> Self {
        Self {
            p_ned,
            v_ned: Vector3::zeros(),
            q_ned_frd: UnitQuaternion::identity(),
            omega_frd: Vector3::zeros(),
        }
    }
}

/// Constant body parameters used by the derivative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyParams {
    /// Mass [kg].
    pub mass_kg: f64,
    /// Inertia tensor about the CoG [kg·m²], FRD.
    pub inertia_kg_m2: Matrix3<f64>,
    /// Its inverse.
    pub inertia_inv: Matrix3<f64>,
    /// Gravity [m/s²] along +z NED.
    pub gravity_m_s2: f64,
    /// ½ ρ CdA [kg/m].
    pub drag_k_kg_m: f64,
    /// Angular damping K_Ω [N·m·s/rad].
    pub angular_damping_nm_s: f64,
    /// Ground contact.
    pub ground: GroundContact,
    /// The products of inertia are zero (the two tensors are applied element-wise).
    pub inertia_diagonal: bool,
}

/// Actuator-dependent inputs held constant over one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInputs {
    /// Rotor force [N], FRD.
    pub force_frd: Vector3<f64>,
    /// Rotor moment about the body origin [N·m], FRD (levers, drag torque, spin-up reaction
    /// and the shaft-rate gyroscopic part).
    pub torque_frd: Vector3<f64>,
    /// Angular momentum of the spinning rotors [N·m·s], FRD (gives −Ω × H).
    pub rotor_momentum_frd: Vector3<f64>,
    /// CoG offset from the body origin [m], FRD.
    pub cog_frd_m: Vector3<f64>,
}

/// Integration state (internal representation; q not necessarily unit inside RK4 stages).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Kinematic state.
    pub kin: VehicleState,
    /// Ground-contact stick springs.
    pub contact: ContactState,
}

/// Means over one step (RK4-weighted) and contact information at its end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutputs {
    /// Mean specific force at the body origin [m/s²], FRD.
    pub specific_force_frd: Vector3<f64>,
    /// Mean body rate [rad/s], FRD.
    pub omega_frd: Vector3<f64>,
    /// Mean coordinate acceleration [m/s²], NED.
    pub a_ned: Vector3<f64>,
    /// Normal ground force at the last stage [N].
    pub normal_n: f64,
}

#[derive(Clone, Copy)]
struct X {
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: Quaternion<f64>,
    w: Vector3<f64>,
    s: Vector2<f64>,
    tw: Vector3<f64>,
}

#[derive(Clone, Copy)]
struct D {
    dx: X,
    sf: Vector3<f64>,
    normal: f64,
}

impl X {
    #[inline]
    fn add(&self, d: &X, h: f64) -> X {
        X {
            p: self.p + d.p * h,
            v: self.v + d.v * h,
            q: self.q + d.q * h,
            w: self.w + d.w * h,
            s: self.s + d.s * h,
            tw: self.tw + d.tw * h,
        }
    }
}

/// Rotation matrix of the (not necessarily unit) quaternion q: R(q/|q|), computed as the
/// quadratic form of q over |q|² (one division, no square root; RK4 stages are off unit norm by
/// O(dt²)).
#[inline]
fn rotation_of(q: &Quaternion<f64>) -> Matrix3<f64> {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let (ww, xx, yy, zz) = (w * w, x * x, y * y, z * z);
    let s = 1.0 / (ww + xx + yy + zz);
    let s2 = 2.0 * s;
    let (xy, xz, yz, wx, wy, wz) = (x * y, x * z, y * z, w * x, w * y, w * z);
    Matrix3::new(
        (ww + xx - yy - zz) * s,
        (xy - wz) * s2,
        (xz + wy) * s2,
        (xy + wz) * s2,
        (ww - xx + yy - zz) * s,
        (yz - wx) * s2,
        (xz - wy) * s2,
        (yz + wx) * s2,
        (ww - xx - yy + zz) * s,
    )
}

/// `m v` for the inertia tensor or its inverse: element-wise when the products of inertia are
/// zero (the off-diagonal terms are exact zeros then, so this is the same value).
#[inline]
fn inertia_mul(m: &Matrix3<f64>, diagonal: bool, v: &Vector3<f64>) -> Vector3<f64> {
    if diagonal {
        Vector3::new(m[(0, 0)] * v.x, m[(1, 1)] * v.y, m[(2, 2)] * v.z)
    } else {
        m * v
    }
}

#[inline]
fn derivative(bp: &BodyParams, u: &StepInputs, x: &X) -> D {
    let r = rotation_of(&x.q);
    let w = x.w;
    let rt = r.transpose();
    // Drag through the cage centre, world frame (still air).
    let drag_ned = x.v * (-bp.drag_k_kg_m * x.v.norm());
    let mut f_b = u.force_frd + rt * drag_ned;
    let mut m_o = u.torque_frd - w.cross(&u.rotor_momentum_frd) - w * bp.angular_damping_nm_s;
    // Airborne (the usual case) the contact has no force, torque or spring rates.
    let contact = if bp.ground.touching(&x.p) {
        let st = ContactState {
            slip_ne_m: x.s,
            twist_ned_rad: x.tw,
        };
        let c = bp.ground.forces(&x.p, &x.v, &(r * w), &st);
        f_b += rt * c.force_ned;
        m_o += rt * c.torque_ned;
        c
    } else {
        ContactForces::NONE
    };
    let c = u.cog_frd_m;
    let m_cg = m_o - c.cross(&f_b);
    let diag = bp.inertia_diagonal;
    let jw = inertia_mul(&bp.inertia_kg_m2, diag, &w);
    let w_dot = inertia_mul(&bp.inertia_inv, diag, &(m_cg - w.cross(&jw)));
    let sf = f_b / bp.mass_kg - w_dot.cross(&c) - w.cross(&w.cross(&c));
    let mut a = r * sf;
    a.z += bp.gravity_m_s2;
    let dq = x.q * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5;
    D {
        dx: X {
            p: x.v,
            v: a,
            q: dq,
            w: w_dot,
            s: contact.slip_rate_ne,
            tw: contact.twist_rate_ned,
        },
        sf,
        normal: contact.normal_n,
    }
}

/// Advance `state` by one RK4 step of `dt_s` with inputs `u`; q is renormalised.
#[inline]
pub fn rk4_step(bp: &BodyParams, u: &StepInputs, state: &mut BodyState, dt_s: f64) -> StepOutputs {
    let x0 = X {
        p: state.kin.p_ned,
        v: state.kin.v_ned,
        q: *state.kin.q_ned_frd.quaternion(),
        w: state.kin.omega_frd,
        s: state.contact.slip_ne_m,
        tw: state.contact.twist_ned_rad,
    };
    let k1 = derivative(bp, u, &x0);
    let x1 = x0.add(&k1.dx, 0.5 * dt_s);
    let k2 = derivative(bp, u, &x1);
    let x2 = x0.add(&k2.dx, 0.5 * dt_s);
    let k3 = derivative(bp, u, &x2);
    let x3 = x0.add(&k3.dx, dt_s);
    let k4 = derivative(bp, u, &x3);
    let h6 = dt_s / 6.0;
    let sum = |f: fn(&X) -> Vector3<f64>| f(&k1.dx) + (f(&k2.dx) + f(&k3.dx)) * 2.0 + f(&k4.dx);
    let dv = sum(|d| d.v);
    let p = x0.p + sum(|d| d.p) * h6;
    let v = x0.v + dv * h6;
    let w = x0.w + sum(|d| d.w) * h6;
    let q = x0.q + (k1.dx.q + (k2.dx.q + k3.dx.q) * 2.0 + k4.dx.q) * h6;
    let s = x0.s + (k1.dx.s + (k2.dx.s + k3.dx.s) * 2.0 + k4.dx.s) * h6;
    let tw = x0.tw + sum(|d| d.tw) * h6;
    state.kin = VehicleState {
        p_ned: p,
        v_ned: v,
        q_ned_frd: UnitQuaternion::new_normalize(q),
        omega_frd: w,
    };
    state.contact = ContactState {
        slip_ne_m: s,
        twist_ned_rad: tw,
    };
    // Mean body rate: RK4 quadrature of Ω over the step (stage states x0, x1, x2, x3).
    let omega_mean = (x0.w + (x1.w + x2.w) * 2.0 + x3.w) / 6.0;
    StepOutputs {
        specific_force_frd: (k1.sf + (k2.sf + k3.sf) * 2.0 + k4.sf) / 6.0,
        omega_frd: omega_mean,
        a_ned: dv / 6.0,
        normal_n: k4.normal,
    }
}

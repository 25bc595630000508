//! The physical plant: rotors, shaft servos, moving motor masses and the rigid body, advanced
//! together by one fixed step.
//!
//! Per step: the servos and rotor speeds advance exactly over the step (first-order lags); the
//! rotor wrench is assembled once at the step's mid-point actuator values (mean thrust, mean
//! shaft angle) and held over the four RK4 stages, as is the moving-mass CoG. Rotor terms
//! (DESIGN §3, control_literature §3.1):
//!
//! ```text
//! F = Σ f_i n_i
//! M = Σ [ d a_i × f_i n_i − s_i κ f_i n_i − J_r ω̇_i s_i n_i − J_r ω_i s_i δ̇_i a_i × n_i ] − Ω × H
//! H = Σ J_r ω_i s_i n_i        (so −Ω × H is the −J_r ω_i s_i Ω × n_i gyroscopic part)
//! c = c_0 + (m_motor h / m) Σ (n_i(δ_i) − e1_i)   (motor CoG h above each shaft axis, along n_i)
//! ```

mod trig;

use nalgebra::{Matrix3, Vector3};

use crate::airframe::Airframe;
use crate::environment::{ContactState, GroundContact};
use crate::geometry::{Geometry, ROTORS};
use crate::rigid_body::{BodyParams, BodyState, StepInputs, StepOutputs, VehicleState, rk4_step};
use crate::rotor::{RPM_TO_RAD_S, RotorLag, RotorState, ThrustCurve};
use crate::servo::{ServoDynamics, ServoState};

/// Inertia tensor of an airframe (thesis eq. 6 sign convention for the products).
pub(crate) fn inertia_tensor(a: &Airframe) -> Matrix3<f64> {
    let [ixx, iyy, izz] = a.body.inertia_diag_kg_m2;
    let [ixy, ixz, iyz] = a.body.inertia_products_kg_m2;
    Matrix3::new(ixx, -ixy, -ixz, -ixy, iyy, -iyz, -ixz, -iyz, izz)
}

/// Plant state and precomputed constants.
#[derive(Debug, Clone)]
pub(crate) struct Plant {
    pub geometry: Geometry,
    pub curve: ThrustCurve,
    pub body: BodyParams,
    rotor_lag: RotorLag,
    pub servo_dyn: ServoDynamics,
    kappa_m: f64,
    rotor_inertia: f64,
    /// m_motor·h/m [m]: CoG shift per unit change of one thrust direction.
    cog_per_dir_m: f64,
    cog0_frd_m: Vector3<f64>,
    pub dt_s: f64,
    pub state: BodyState,
    pub rotors: RotorState,
    pub servos: ServoState,
    pub cog_frd_m: Vector3<f64>,
    pub last: StepOutputs,
    pub on_ground: bool,
    pub rotor_failed: [bool; ROTORS],
    /// (e1, e2) of each rotor as signed unit axes, when they are (the Air-Ball geometry).
    axes: Option<[(Axis, Axis); ROTORS]>,
}

/// A signed coordinate axis: index 0..3 (x, y, z) and sign ±1.
type Axis = (usize, f64);

/// `v` as a signed coordinate axis, if it is exactly one.
fn as_axis(v: &Vector3<f64>) -> Option<Axis> {
    let k = v.iamax();
    let sign = v[k];
    (sign.abs() == 1.0 && (0..3).all(|j| j == k || v[j] == 0.0)).then_some((k, sign))
}

/// Rotor sums of one step, as coefficients of each rotor's e1 and e2: a quantity
/// `x = α e1 + β e2` (the thrust direction n = cos δ e1 + sin δ e2 and a × n = cos δ e2 −
/// sin δ e1 both are) needs only its two coefficients per rotor.
#[derive(Clone, Copy, Default)]
struct RotorSums {
    force: [f64; 3],
    torque: [f64; 3],
    momentum: [f64; 3],
    dir: [f64; 3],
}

impl RotorSums {
    /// Add `k1 e1 + k2 e2` for the four sums ([force, torque, momentum, dir] coefficients).
    #[inline]
    fn add_axes(&mut self, (i1, s1): Axis, (i2, s2): Axis, k1: [f64; 4], k2: [f64; 4]) {
        for (sum, (a, b)) in [
            &mut self.force,
            &mut self.torque,
            &mut self.momentum,
            &mut self.dir,
        ]
        .into_iter()
        .zip(k1.into_iter().zip(k2))
        {
            sum[i1] += s1 * a;
            sum[i2] += s2 * b;
        }
    }

    /// The same for general e1, e2.
    #[inline]
    fn add_vectors(&mut self, e1: &Vector3<f64>, e2: &Vector3<f64>, k1: [f64; 4], k2: [f64; 4]) {
        for (sum, (a, b)) in [
            &mut self.force,
            &mut self.torque,
            &mut self.momentum,
            &mut self.dir,
        ]
        .into_iter()
        .zip(k1.into_iter().zip(k2))
        {
            for j in 0..3 {
                sum[j] += e1[j] * a + e2[j] * b;
            }
        }
    }
}

impl Plant {
    /// Plant of a validated airframe with step `dt_s`, at rest on the ground (or at the origin
    /// if there is no ground).
    pub fn new(a: &Airframe, dt_s: f64) -> Option<Self> {
        let j = inertia_tensor(a);
        let j_inv = j.try_inverse()?;
        let ground = GroundContact::new(a, &j);
        let body = BodyParams {
            mass_kg: a.body.mass_kg,
            inertia_kg_m2: j,
            inertia_inv: j_inv,
            gravity_m_s2: a.environment.gravity_m_s2,
            drag_k_kg_m: 0.5 * a.environment.air_density_kg_m3 * a.aero.drag_cda_m2,
            angular_damping_nm_s: a.aero.angular_damping_nm_s,
            ground,
            inertia_diagonal: a.body.inertia_products_kg_m2 == [0.0; 3],
        };
        let cog0 = Vector3::from(a.body.cog_offset_at_zero_shaft_frd_m);
        let mut plant = Self {
            geometry: Geometry::new(a.rotors.arm_length_m),
            curve: ThrustCurve::new(&a.rotors, &a.thrust_table),
            body,
            rotor_lag: RotorLag::new(&a.rotors, dt_s),
            servo_dyn: ServoDynamics::new(&a.servos, dt_s),
            kappa_m: a.rotors.drag_torque_ratio_m,
            rotor_inertia: a.rotors.rotor_inertia_kg_m2,
            cog_per_dir_m: a.rotors.motor_mass_kg * a.rotors.motor_cog_height_m / a.body.mass_kg,
            cog0_frd_m: cog0,
            dt_s,
            state: BodyState {
                kin: VehicleState::at_rest(Vector3::zeros()),
                contact: ContactState::default(),
            },
            rotors: RotorState::default(),
            servos: ServoState::default(),
            cog_frd_m: cog0,
            last: StepOutputs {
                specific_force_frd: Vector3::zeros(),
                omega_frd: Vector3::zeros(),
                a_ned: Vector3::zeros(),
                normal_n: 0.0,
            },
            on_ground: false,
            rotor_failed: [false; ROTORS],
            axes: None,
        };
        let axes: Vec<(Axis, Axis)> = plant
            .geometry
            .rotors
            .iter()
            .filter_map(|r| Some((as_axis(&r.e1_frd)?, as_axis(&r.e2_frd)?)))
            .collect();
        plant.axes = <[(Axis, Axis); ROTORS]>::try_from(axes).ok();
        plant.reset();
        Some(plant)
    }

    /// Weight [N].
    pub fn weight_n(&self) -> f64 {
        self.body.mass_kg * self.body.gravity_m_s2
    }

    /// Back to rest: level, rotors stopped, shafts at 0, on the ground at its static
    /// compression (or at the origin without ground), in equilibrium (no settling transient).
    pub fn reset(&mut self) {
        let g = &self.body.ground;
        let z = if g.enabled {
            g.rest_z_m(self.weight_n())
        } else {
            0.0
        };
        self.rotors = RotorState::default();
        self.servos = ServoState::default();
        self.rotor_failed = [false; ROTORS];
        self.set_kinematics(&VehicleState::at_rest(Vector3::new(0.0, 0.0, z)));
    }

    /// Place the vehicle; the friction spring is released and rest outputs refreshed.
    pub fn set_kinematics(&mut self, kin: &VehicleState) {
        self.state.kin = *kin;
        self.state.contact = ContactState::default();
        self.refresh_cog();
        self.on_ground = self.body.ground.touching(&kin.p_ned);
        // Outputs as if at rest in this state, so an IMU sample before any step is sensible.
        let support = if self.on_ground { self.weight_n() } else { 0.0 };
        let g_frd = kin
            .q_ned_frd
            .inverse_transform_vector(&Vector3::new(0.0, 0.0, -support));
        self.last = StepOutputs {
            specific_force_frd: g_frd / self.body.mass_kg,
            omega_frd: kin.omega_frd,
            a_ned: Vector3::zeros(),
            normal_n: support,
        };
    }

    /// Set rotor speeds [RPM] and shaft angles [rad] instantly (clamped to their limits).
    pub fn set_actuators(&mut self, rpm: &[f64; ROTORS], shaft_rad: &[f64; ROTORS]) {
        let travel = self.servo_dyn.travel_rad();
        for i in 0..ROTORS {
            let r = if rpm[i].is_finite() {
                rpm[i].clamp(0.0, self.curve.max_rpm())
            } else {
                0.0
            };
            self.rotors.rpm[i] = r;
            self.rotors.thrust_n[i] = self.curve.thrust_n(r);
            self.rotors.rpm_dot[i] = 0.0;
            let d = if shaft_rad[i].is_finite() {
                shaft_rad[i].clamp(-travel, travel)
            } else {
                0.0
            };
            self.servos.angle_rad[i] = d;
            self.servos.rate_rad_s[i] = 0.0;
        }
        self.refresh_cog();
    }

    fn refresh_cog(&mut self) {
        let mut sum = Vector3::zeros();
        for (r, d) in self.geometry.rotors.iter().zip(&self.servos.angle_rad) {
            let (s, c) = d.sin_cos();
            sum += r.thrust_dir_frd(c, s) - r.e1_frd;
        }
        self.cog_frd_m = self.cog0_frd_m + sum * self.cog_per_dir_m;
    }

    /// Mean squared rotor-speed fraction (vibration level).
    pub fn vibration_level(&self) -> f64 {
        let inv = 1.0 / self.curve.max_rpm();
        self.rotors
            .rpm
            .iter()
            .map(|r| (r * inv) * (r * inv))
            .sum::<f64>()
            / ROTORS as f64
    }

    /// One physics step towards the commanded rotor speeds [RPM] and shaft angles [rad].
    #[inline]
    pub fn step(&mut self, cmd_rpm: &[f64; ROTORS], cmd_shaft_rad: &[f64; ROTORS]) {
        let f0 = self.rotors.thrust_n;
        let rpm0 = self.rotors.rpm;
        let d0 = self.servos.angle_rad;
        let mut cmd = *cmd_rpm;
        for (c, failed) in cmd.iter_mut().zip(&self.rotor_failed) {
            if *failed {
                *c = 0.0;
            }
        }
        self.servo_dyn.step(&mut self.servos, cmd_shaft_rad);
        self.rotor_lag.step(&mut self.rotors, &cmd, &self.curve);

        let mut sums = RotorSums::default();
        let jr = self.rotor_inertia;
        for i in 0..ROTORS {
            let g = &self.geometry.rotors[i];
            let f = 0.5 * (f0[i] + self.rotors.thrust_n[i]);
            let delta = 0.5 * (d0[i] + self.servos.angle_rad[i]);
            // Six of these per step: the inlined kernel is ~3× cheaper than libm's call.
            let (s, c) = trig::sin_cos(delta);
            let w = 0.5 * (rpm0[i] + self.rotors.rpm[i]) * RPM_TO_RAD_S * g.spin;
            let w_dot = self.rotors.rpm_dot[i] * RPM_TO_RAD_S * g.spin;
            // force += f n; torque += (f d − J_r ω δ̇) a × n − (s κ f + J_r ω̇) n;
            // momentum += J_r ω n; dir += n − e1 — in e1, e2 coefficients.
            let lever = f * self.geometry.arm_length_m - jr * w * self.servos.rate_rad_s[i];
            let along = g.spin * self.kappa_m * f + jr * w_dot;
            let h = jr * w;
            let k1 = [f * c, -lever * s - along * c, h * c, c - 1.0];
            let k2 = [f * s, lever * c - along * s, h * s, s];
            match &self.axes {
                Some(axes) => sums.add_axes(axes[i].0, axes[i].1, k1, k2),
                None => sums.add_vectors(&g.e1_frd, &g.e2_frd, k1, k2),
            }
        }
        self.cog_frd_m = self.cog0_frd_m + Vector3::from(sums.dir) * self.cog_per_dir_m;
        let (force, torque, momentum) = (
            Vector3::from(sums.force),
            Vector3::from(sums.torque),
            Vector3::from(sums.momentum),
        );
        let inputs = StepInputs {
            force_frd: force,
            torque_frd: torque,
            rotor_momentum_frd: momentum,
            cog_frd_m: self.cog_frd_m,
        };
        self.last = rk4_step(&self.body, &inputs, &mut self.state, self.dt_s);
        let ground = self.body.ground;
        ground.project(
            &mut self.state.contact,
            &self.state.kin.p_ned,
            self.last.normal_n,
        );
        self.on_ground = ground.touching(&self.state.kin.p_ned);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_aligned_rotor_sums_equal_the_general_ones() {
        let a = Airframe::default();
        let mut sparse = Plant::new(&a, 1e-3).expect("plant");
        assert!(
            sparse.axes.is_some(),
            "Air-Ball's e1, e2 are coordinate axes"
        );
        sparse.set_kinematics(&VehicleState::at_rest(Vector3::new(0.0, 0.0, -5.0)));
        let mut general = sparse.clone();
        general.axes = None;
        let rpm = [4000.0, 4100.0, 3900.0, 4200.0, 1500.0, 2500.0];
        for k in 0..400 {
            // Shafts swinging both ways at the rate limit, rotors 5-6 spinning too.
            let phase = if (k / 100) % 2 == 0 { 1.0 } else { -1.0 };
            let shafts = [0.7, -0.4, 1.9, -2.5, 3.0, -1.2].map(|x: f64| x * phase);
            sparse.step(&rpm, &shafts);
            general.step(&rpm, &shafts);
        }
        let (s, g) = (sparse.state.kin, general.state.kin);
        assert!(
            (s.p_ned - g.p_ned).norm() < 1e-12,
            "{:?} {:?}",
            s.p_ned,
            g.p_ned
        );
        assert!((s.omega_frd - g.omega_frd).norm() < 1e-12);
        assert!(s.q_ned_frd.angle_to(&g.q_ned_frd) < 1e-12);
        assert!((sparse.cog_frd_m - general.cog_frd_m).norm() < 1e-15);
        assert!(s.omega_frd.norm() > 0.1, "the test moved the vehicle");
    }
}

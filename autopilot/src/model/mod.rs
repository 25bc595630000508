//! The nominal vehicle model the controller and the allocator are designed against.
//!
//! Everything here is a *nominal* figure (DESIGN §7): the plant may differ (moving motor masses,
//! drag, lags), and the controller's robustness terms cover the difference. The rotor geometry
//! follows DESIGN §2 exactly; the simulator uses the same conventions (DESIGN §3), so the
//! effectiveness matrix of [`crate::allocation`] matches the plant's wrench equation:
//!
//! ```text
//! F_b = Σ f_i n_i(δ_i)
//! M_b = Σ [ d a_i × f_i n_i − s_i κ f_i n_i ]
//! n_i(δ) = cos δ e1_i + sin δ e2_i,   e2_i = a_i × e1_i
//! ```
//!
//! Units are SI; vectors are body FRD.

pub mod geometry;
mod rotor;

pub use geometry::{
    ARM_AXES_FRD, SPIN, ZERO_DIRS_FRD, arm_axis_frd, quarter_dir_frd, spin, thrust_dir_frd,
    zero_dir_frd,
};
pub use rotor::{MotorSpec, ServoSpec, ThrustCurve};

use nalgebra::{Matrix3, Vector3};

use crate::types::ROTORS;

/// Standard gravity [m/s²] (NED: gravity points along +z).
pub const GRAVITY_M_S2: f64 = 9.80665;

/// The nominal Air-Ball model (DESIGN §7 defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleModel {
    /// Total mass [kg]. Default 4.98 kg (thesis §1.1).
    pub mass_kg: f64,
    /// Inertia about the centre of mass [kg·m²], FRD. Default diag(0.30, 0.30, 0.30) (estimate).
    pub inertia_kg_m2: Matrix3<f64>,
    /// Distance from the centre to each rotor hub, d [m]. Default 0.35 m (estimate).
    pub arm_length_m: f64,
    /// Rotor drag-torque to thrust ratio κ [m]. Default 0.02 m (PX4 SIH default).
    pub kappa_m: f64,
    /// Gravity [m/s²]. Default 9.80665.
    pub gravity_m_s2: f64,
    /// Body drag area C_d·A [m²] used for nominal drag compensation. Default 0.15 m² (estimate).
    pub drag_cda_m2: f64,
    /// Air density [kg/m³]. Default 1.225 (ISA sea level).
    pub air_density_kg_m3: f64,
    /// Linear angular damping [N·m·s/rad]. Default 0.025 (PX4 SIH default).
    pub angular_damping_nms: f64,
    /// Rotor (motor + propeller) figures.
    pub motor: MotorSpec,
    /// Shaft servo figures.
    pub servo: ServoSpec,
}

impl Default for VehicleModel {
    fn default() -> Self {
        Self {
            mass_kg: 4.98,
            inertia_kg_m2: Matrix3::from_diagonal_element(0.30),
            arm_length_m: 0.35,
            kappa_m: 0.02,
            gravity_m_s2: GRAVITY_M_S2,
            drag_cda_m2: 0.15,
            air_density_kg_m3: 1.225,
            angular_damping_nms: 0.025,
            motor: MotorSpec::default(),
            servo: ServoSpec::default(),
        }
    }
}

impl VehicleModel {
    /// Weight m·g [N].
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * self.gravity_m_s2
    }

    /// Rotor `i` (0-based) hub position [m], FRD: d·a_i.
    pub fn rotor_position_frd(&self, i: usize) -> Vector3<f64> {
        arm_axis_frd(i) * self.arm_length_m
    }

    /// Rotor `i` thrust direction n_i(δ) [unit], FRD, for shaft angle `shaft_rad`.
    pub fn thrust_dir_frd(&self, i: usize, shaft_rad: f64) -> Vector3<f64> {
        geometry::thrust_dir_frd(i, shaft_rad)
    }

    /// Torque [N·m], FRD, that a unit force along `dir_frd` from rotor `i` puts on the body:
    /// the lever term d a_i × n minus the reaction drag torque s_i κ n.
    ///
    /// The reaction torque on the body is −s_i κ f_i n_i (s_i from [`SPIN`]); the simulator uses
    /// the same formula (DESIGN §3).
    pub fn unit_torque_frd(&self, i: usize, dir_frd: &Vector3<f64>) -> Vector3<f64> {
        self.rotor_position_frd(i).cross(dir_frd) - dir_frd * (spin(i) * self.kappa_m)
    }

    /// Body wrench (force [N], torque [N·m], FRD) of rotor thrusts `thrust_n` along shaft angles
    /// `shaft_rad` (the nominal plant wrench without drag or gyroscopic terms).
    pub fn rotor_wrench_frd(
        &self,
        thrust_n: &[f64; ROTORS],
        shaft_rad: &[f64; ROTORS],
    ) -> (Vector3<f64>, Vector3<f64>) {
        let mut f = Vector3::zeros();
        let mut m = Vector3::zeros();
        for i in 0..ROTORS {
            let n = self.thrust_dir_frd(i, shaft_rad[i]);
            f += n * thrust_n[i];
            m += self.unit_torque_frd(i, &n) * thrust_n[i];
        }
        (f, m)
    }

    /// Nominal aerodynamic drag force [N] on the body for velocity `v` (any frame, same frame out):
    /// −½ ρ C_dA |v| v (still air).
    pub fn drag_force(&self, v: &Vector3<f64>) -> Vector3<f64> {
        v * (-0.5 * self.air_density_kg_m3 * self.drag_cda_m2 * v.norm())
    }

    /// Rotor thrust [N] for a throttle command (fraction of maximum RPM).
    pub fn throttle_to_thrust_n(&self, throttle: f64) -> f64 {
        self.motor.throttle_to_thrust_n(throttle)
    }

    /// Throttle command (fraction of maximum RPM, in [0, 1]) for a rotor thrust [N].
    pub fn thrust_to_throttle(&self, thrust_n: f64) -> f64 {
        self.motor.thrust_to_throttle(thrust_n)
    }

    /// All figures finite and physically meaningful (positive mass and inertia diagonal, ...).
    pub fn is_valid(&self) -> bool {
        let j = &self.inertia_kg_m2;
        self.mass_kg.is_finite()
            && self.mass_kg > 0.0
            && j.iter().all(|v| v.is_finite())
            && (0..3).all(|k| j[(k, k)] > 0.0)
            && self.arm_length_m.is_finite()
            && self.arm_length_m > 0.0
            && self.kappa_m.is_finite()
            && self.gravity_m_s2.is_finite()
            && self.drag_cda_m2.is_finite()
            && self.drag_cda_m2 >= 0.0
            && self.air_density_kg_m3.is_finite()
            && self.angular_damping_nms.is_finite()
            && self.motor.is_valid()
            && self.servo.is_valid()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_hover_thrust_is_a_quarter_weight_per_planar_rotor() {
        let m = VehicleModel::default();
        // Rotors 1–4 at δ = 0 thrust up (−z): each carrying m g / 4 balances gravity, no torque.
        let f = m.weight_n() / 4.0;
        let (force, torque) = m.rotor_wrench_frd(&[f, f, f, f, 0.0, 0.0], &[0.0; ROTORS]);
        assert!((force - Vector3::new(0.0, 0.0, -m.weight_n())).norm() < 1e-9);
        assert!(torque.norm() < 1e-12);
        assert!((f - 12.21).abs() < 0.01, "{f}");
    }

    #[test]
    fn throttle_round_trip_linear_and_quadratic() {
        for curve in [ThrustCurve::LinearRpm, ThrustCurve::QuadraticRpm] {
            let mut m = VehicleModel::default();
            m.motor.curve = curve;
            for k in 0..=20 {
                let f = 34.1 * f64::from(k) / 20.0;
                let t = m.thrust_to_throttle(f);
                assert!((0.0..=1.0).contains(&t));
                assert!(
                    (m.throttle_to_thrust_n(t) - f).abs() < 1e-9,
                    "{curve:?} {f}"
                );
            }
            assert_eq!(m.thrust_to_throttle(100.0), 1.0);
            assert_eq!(m.thrust_to_throttle(-1.0), 0.0);
            assert_eq!(m.thrust_to_throttle(f64::NAN), 0.0);
        }
        // Linear table: thrust = 34.1 N × throttle.
        let m = VehicleModel::default();
        assert!((m.throttle_to_thrust_n(0.5) - 17.05).abs() < 1e-9);
    }

    #[test]
    fn default_model_is_valid() {
        assert!(VehicleModel::default().is_valid());
        let bad = VehicleModel {
            mass_kg: f64::NAN,
            ..VehicleModel::default()
        };
        assert!(!bad.is_valid());
    }
}

//! Airframe parameters: every physical, environment, sensor and physics parameter of the plant,
//! loaded from a TOML file (`sitl/airframes/airball.toml` is the shipped default).
//!
//! The file is parsed with serde into typed, `Copy` sections (`deny_unknown_fields`, so a typo
//! is an error, not a silently ignored value) and then validated (finite, positive where it
//! must be, consistent table). Every error names the file and the field.
//! Parameter values and their sources are in the TOML file and in DESIGN §7; the in-code
//! `Default` of each section mirrors the shipped file (a test keeps them identical).

mod sensor_config;
mod validate;

pub use validate::HOVER_THRUST_MARGIN;

use std::path::Path;

use serde::{Deserialize, Serialize};

pub use sensor_config::{BaroConfig, GpsConfig, ImuConfig, MagConfig, MocapConfig, SensorsConfig};

/// Error loading an airframe file. Every variant names the file; parse and validation errors
/// also name the offending field (as a dotted TOML key path, e.g. `body.mass_kg`).
#[derive(Debug, thiserror::Error)]
pub enum AirframeError {
    /// The file could not be read.
    #[error("cannot read airframe file {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema (wrong type, unknown or
    /// missing field); the TOML parser's message names the key and the line.
    #[error("airframe file {path}: {message}")]
    Parse {
        /// File path.
        path: String,
        /// Parser message naming the field.
        message: String,
    },
    /// A field parsed but its value is physically invalid (e.g. negative mass).
    #[error("airframe file {path}: field `{field}` {message}")]
    Invalid {
        /// File path.
        path: String,
        /// Dotted key path of the field.
        field: String,
        /// What is wrong with the value.
        message: String,
    },
}

/// Rigid-body parameters of the whole vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyConfig {
    /// Total mass including the six motors and propellers [kg]. Default 4.98 (thesis §1.1).
    pub mass_kg: f64,
    /// Principal moments Ixx, Iyy, Izz about the composite CoG at δ = 0, FRD [kg·m²].
    /// Default 0.30 each (estimate: cage shell + motors).
    pub inertia_diag_kg_m2: [f64; 3],
    /// Products of inertia [Ixy, Ixz, Iyz] [kg·m²]; the tensor's off-diagonal entries are their
    /// negatives (thesis eq. 6). Default 0 (estimate: symmetric build).
    pub inertia_products_kg_m2: [f64; 3],
    /// Radius of the spherical cage [m]; its centre is the body origin, so the vehicle rests
    /// with p_ned.z ≈ −radius. Default 0.45 (estimate: arm 0.35 m + prop clearance).
    pub cage_radius_m: f64,
    /// Offset of the composite CoG from the body origin with every shaft at δ = 0, FRD [m].
    /// Default 0: the static structure is trimmed so the vehicle balances in its nominal
    /// configuration; the moving motor masses shift the CoG from there (estimate).
    pub cog_offset_at_zero_shaft_frd_m: [f64; 3],
}

impl Default for BodyConfig {
    fn default() -> Self {
        Self {
            mass_kg: 4.98,
            inertia_diag_kg_m2: [0.30, 0.30, 0.30],
            inertia_products_kg_m2: [0.0, 0.0, 0.0],
            cage_radius_m: 0.45,
            cog_offset_at_zero_shaft_frd_m: [0.0, 0.0, 0.0],
        }
    }
}

/// Which thrust law converts rotor speed to thrust.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThrustModel {
    /// Linear interpolation of the thrust-stand table (`[thrust_table]`).
    Table,
    /// T = a·RPM² + b·RPM with the `quadratic_*` coefficients.
    Quadratic,
}

/// Rotor, motor and arm parameters (identical for all six rotors).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorConfig {
    /// Distance from the body origin to each rotor hub along its arm [m]. Default 0.35
    /// (estimate: prop radius + centre box clearance).
    pub arm_length_m: f64,
    /// Propeller diameter [m]. Default 0.3302 (13", thesis §1.1).
    pub prop_diameter_m: f64,
    /// Rotor speed at full command [RPM]. Default 7372 (thesis Appendix A).
    pub max_rpm: f64,
    /// Thrust saturation [N]. Default 34.1 (thesis Appendix A).
    pub max_thrust_n: f64,
    /// Thrust law. Default `table` (thesis Appendix A).
    pub thrust_model: ThrustModel,
    /// Quadratic coefficient a [N/RPM²]. Default 6.2746e-7 = 34.1/7372² (the physical ω² law
    /// through the table's end point; control_literature §3.1).
    pub quadratic_a_n_per_rpm2: f64,
    /// Linear coefficient b [N/RPM] of the quadratic law. Default 0.
    pub quadratic_b_n_per_rpm: f64,
    /// Spin-up time constant of the rotor speed [s]. Default 0.040 (estimate for 13" props).
    pub time_constant_up_s: f64,
    /// Spin-down time constant [s]. Default 0.060 (estimate for 13" props).
    pub time_constant_down_s: f64,
    /// Drag-torque to thrust ratio κ [m]. Default 0.02 (PX4 SIH default).
    pub drag_torque_ratio_m: f64,
    /// Rotor (propeller + bell) inertia about its shaft J_r [kg·m²]. Default 1.5e-4 (estimate).
    pub rotor_inertia_kg_m2: f64,
    /// Mass of one motor with propeller [kg]. Default 0.12 (estimate).
    pub motor_mass_kg: f64,
    /// Height of the motor's CoG above its shaft axis, along the thrust direction [m].
    /// Default 0.04 (estimate; gives the thesis's motor-5 disturbance).
    pub motor_cog_height_m: f64,
}

impl Default for RotorConfig {
    fn default() -> Self {
        Self {
            arm_length_m: 0.35,
            prop_diameter_m: 0.3302,
            max_rpm: 7372.0,
            max_thrust_n: 34.1,
            thrust_model: ThrustModel::Table,
            quadratic_a_n_per_rpm2: 6.2746e-7,
            quadratic_b_n_per_rpm: 0.0,
            time_constant_up_s: 0.040,
            time_constant_down_s: 0.060,
            drag_torque_ratio_m: 0.02,
            rotor_inertia_kg_m2: 1.5e-4,
            motor_mass_kg: 0.12,
            motor_cog_height_m: 0.04,
        }
    }
}

/// Thrust-stand table (thesis Appendix A): duty cycle, rotor speed and corrected force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrustTable {
    /// ESC duty cycle [%] (informative; the plant maps command → RPM linearly).
    pub duty_pct: Vec<f64>,
    /// Rotor speed [RPM], strictly increasing.
    pub rpm: Vec<f64>,
    /// Corrected thrust [g-force], non-decreasing (converted with standard gravity 9.80665).
    pub force_g: Vec<f64>,
}

impl ThrustTable {
    /// Two-point linear table through (0, 0) and (`max_rpm`, `max_thrust_n`): the thesis's
    /// k = 0.00463 N/RPM line; the fallback if the shipped file were unusable.
    pub fn linear(max_rpm: f64, max_thrust_n: f64) -> Self {
        Self {
            duty_pct: vec![0.0, 100.0],
            rpm: vec![0.0, max_rpm],
            force_g: vec![0.0, max_thrust_n / STANDARD_GRAVITY_M_S2 * 1000.0],
        }
    }
}

/// Tilt servo parameters (identical for all six shafts).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoConfig {
    /// First-order time constant [s]. Default 0.030 (loaded hobby servo, control_literature §3.2).
    pub time_constant_s: f64,
    /// Rate limit [deg/s]. Default 300 (loaded hobby servo).
    pub max_rate_deg_s: f64,
    /// Travel limit ± [deg] (cable wrap). Default 360.
    pub travel_deg: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        Self {
            time_constant_s: 0.030,
            max_rate_deg_s: 300.0,
            travel_deg: 360.0,
        }
    }
}

/// Body aerodynamics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroConfig {
    /// Drag area C_d·A of the open cage [m²]; F = −½ρ·CdA·|v|v. Default 0.15 (estimate).
    pub drag_cda_m2: f64,
    /// Angular damping K_Ω [N·m·s/rad]; M = −K_Ω Ω. Default 0.025 (PX4 SIH default).
    pub angular_damping_nm_s: f64,
}

impl Default for AeroConfig {
    fn default() -> Self {
        Self {
            drag_cda_m2: 0.15,
            angular_damping_nm_s: 0.025,
        }
    }
}

/// Ground contact of the caged sphere with the plane z = 0 (NED).
///
/// Normal: one-sided spring-damper on the penetration, tuned by natural frequency and damping
/// ratio of the whole vehicle mass (heavily damped: landings up to ~3 m/s do not rebound;
/// 0.4 mm static compression). Tangential: a stick spring-damper at the contact point clamped
/// to Coulomb friction μN, so the resting vehicle does not slide. Rolling/spinning: an angular
/// stick spring-damper clamped to N·e (the cage rests on a strut facet of half-width e and
/// must be tipped over its edge), so moderate pushes neither slide nor roll it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundConfig {
    /// Whether the ground plane exists (false for free-fall tests).
    pub enabled: bool,
    /// Normal natural frequency with the vehicle mass [Hz]. Default 25 (estimate: stiff floor
    /// and cage, static compression g/ω² = 0.4 mm).
    pub normal_frequency_hz: f64,
    /// Normal damping ratio [-]. Default 4 (estimate: overdamped so that a one-sided contact
    /// does not rebound; the fast root ω(ζ + √(ζ² − 1)) must stay below 2/dt).
    pub normal_damping_ratio: f64,
    /// Tangential (stick) natural frequency of the contact point [Hz]. Default 30 (estimate).
    pub tangential_frequency_hz: f64,
    /// Tangential damping ratio [-]. Default 1.0.
    pub tangential_damping_ratio: f64,
    /// Coulomb friction coefficient μ [-]. Default 0.8 (estimate: cage on a lab floor).
    pub friction_coefficient: f64,
    /// Rolling-resistance arm e [m]: the largest rolling/spinning torque the contact holds is
    /// N·e. Default 0.05 (estimate: half the strut-facet width of the cage).
    pub rolling_resistance_arm_m: f64,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            normal_frequency_hz: 25.0,
            normal_damping_ratio: 4.0,
            tangential_frequency_hz: 30.0,
            tangential_damping_ratio: 1.0,
            friction_coefficient: 0.8,
            rolling_resistance_arm_m: 0.05,
        }
    }
}

/// Environment: gravity, atmosphere, Earth magnetic field and home position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentConfig {
    /// Gravity [m/s²], along +z NED. Default 9.80665 (standard gravity; 0 disables it).
    pub gravity_m_s2: f64,
    /// Air density ρ [kg/m³]. Default 1.225 (ISA sea level).
    pub air_density_kg_m3: f64,
    /// Home latitude [deg]. Default 28.0653 (Florida Tech, Melbourne FL; DESIGN §2).
    pub home_lat_deg: f64,
    /// Home longitude [deg]. Default −80.6236 (DESIGN §2).
    pub home_lon_deg: f64,
    /// Home altitude (ground level) [m AMSL]. Default 10 (DESIGN §2).
    pub home_alt_m: f64,
    /// Earth magnetic field at home, NED [gauss]. Default (0.24, −0.04, 0.40) (approx. WMM
    /// for Melbourne FL: ~0.47 G total, −6° declination, ~59° inclination).
    pub mag_field_ned_gauss: [f64; 3],
    /// Sea-level pressure [Pa]. Default 101325 (ISA).
    pub sea_level_pressure_pa: f64,
    /// Sea-level temperature [°C]. Default 15 (ISA).
    pub sea_level_temperature_c: f64,
}

impl Default for EnvironmentConfig {
    fn default() -> Self {
        Self {
            gravity_m_s2: STANDARD_GRAVITY_M_S2,
            air_density_kg_m3: 1.225,
            home_lat_deg: 28.0653,
            home_lon_deg: -80.6236,
            home_alt_m: 10.0,
            mag_field_ned_gauss: [0.24, -0.04, 0.40],
            sea_level_pressure_pa: 101_325.0,
            sea_level_temperature_c: 15.0,
        }
    }
}

/// Integration defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Default physics rate [Hz] (RK4 fixed step) when the caller has no preference.
    /// Default 1000 (DESIGN §3).
    pub rate_hz: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self { rate_hz: 1000.0 }
    }
}

/// Standard gravity [m/s²], used to convert the thrust table's gram-force.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

/// All vehicle parameters (one airframe file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Airframe {
    /// Airframe name.
    pub name: String,
    /// Rigid body.
    pub body: BodyConfig,
    /// Rotors and motors.
    pub rotors: RotorConfig,
    /// Thrust-stand table.
    pub thrust_table: ThrustTable,
    /// Tilt servos.
    pub servos: ServoConfig,
    /// Body aerodynamics.
    pub aero: AeroConfig,
    /// Ground contact.
    pub ground: GroundConfig,
    /// Environment and home.
    pub environment: EnvironmentConfig,
    /// Physics defaults.
    pub physics: PhysicsConfig,
    /// Sensor models.
    pub sensors: SensorsConfig,
}

/// The shipped airframe file, embedded so `Airframe::default()` needs no file system.
const SHIPPED_TOML: &str = include_str!("../airframes/airball.toml");

impl Airframe {
    /// Load and validate an airframe file.
    pub fn load(path: &Path) -> Result<Self, AirframeError> {
        let text = std::fs::read_to_string(path).map_err(|source| AirframeError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parse and validate TOML text; `name` labels errors (usually the file path).
    pub fn from_toml_str(text: &str, name: &str) -> Result<Self, AirframeError> {
        let airframe: Self = toml::from_str(text).map_err(|e| AirframeError::Parse {
            path: name.to_string(),
            message: e.to_string(),
        })?;
        airframe
            .validate()
            .map_err(|(field, message)| AirframeError::Invalid {
                path: name.to_string(),
                field,
                message,
            })?;
        Ok(airframe)
    }

    /// The shipped `airframes/airball.toml`, parsed and validated.
    pub fn shipped() -> Result<Self, AirframeError> {
        Self::from_toml_str(SHIPPED_TOML, "sitl/airframes/airball.toml")
    }

    /// Serialise back to TOML (e.g. to write a Monte Carlo variant).
    pub fn to_toml_string(&self) -> Result<String, toml::ser::Error> {
        toml::to_string_pretty(self)
    }

    /// Check every value; `Err((dotted field, message))` for the first bad one. Time
    /// constants are checked against the step of `physics.rate_hz`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.validate_at(self.physics.rate_hz)
    }

    /// [`Airframe::validate`] for a physics step of `1 / physics_rate_hz` (the simulator's
    /// `--rate`, which may differ from the file's default).
    pub fn validate_at(&self, physics_rate_hz: f64) -> Result<(), (String, String)> {
        validate::airframe(self, physics_rate_hz)
    }

    /// In-code defaults of every section with the two-point linear thrust table.
    fn fallback() -> Self {
        let rotors = RotorConfig::default();
        Self {
            name: "airball".to_string(),
            body: BodyConfig::default(),
            rotors,
            thrust_table: ThrustTable::linear(rotors.max_rpm, rotors.max_thrust_n),
            servos: ServoConfig::default(),
            aero: AeroConfig::default(),
            ground: GroundConfig::default(),
            environment: EnvironmentConfig::default(),
            physics: PhysicsConfig::default(),
            sensors: SensorsConfig::default(),
        }
    }
}

impl Default for Airframe {
    /// The shipped `sitl/airframes/airball.toml` (embedded). The in-code section defaults are
    /// the same values (tested), so the fallback for an unusable embedded file is equivalent
    /// apart from the thrust table being the two-point line instead of the 101 measured points.
    fn default() -> Self {
        Self::shipped().unwrap_or_else(|_| Self::fallback())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_file_parses_and_matches_in_code_defaults() {
        let a = Airframe::shipped().expect("shipped airframe");
        let f = Airframe::fallback();
        assert_eq!(a.body, f.body);
        assert_eq!(a.rotors, f.rotors);
        assert_eq!(a.servos, f.servos);
        assert_eq!(a.aero, f.aero);
        assert_eq!(a.ground, f.ground);
        assert_eq!(a.environment, f.environment);
        assert_eq!(a.physics, f.physics);
        assert_eq!(a.sensors, f.sensors);
        assert_eq!(a.thrust_table.rpm.len(), 101);
    }

    #[test]
    fn round_trips_through_toml() {
        let a = Airframe::default();
        let text = a.to_toml_string().expect("serialise");
        let b = Airframe::from_toml_str(&text, "roundtrip").expect("parse back");
        assert_eq!(a, b);
    }
}

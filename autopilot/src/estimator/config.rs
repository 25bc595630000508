//! Estimator configuration: noise figures, delays, gates and validity limits, with the
//! parameter names the params module maps (`EKF_*`).
//!
//! Defaults are the simulator's sensor figures (sitl/airframes/airball.toml; DESIGN §7;
//! control_literature.md §3.4): ICM-20602 gyro 4 mdps/√Hz and accel 100 µg/√Hz plus
//! rotor-speed vibration, mocap 1 mm / 0.05° with 10 ms latency, GPS 0.3 m.

/// Estimator settings (SI units; see [`PARAMS`] for the parameter names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    /// EKF_GYR_NOISE: gyro white-noise density [rad/s/√Hz] (ICM-20602: 6.98e-5).
    pub gyro_noise_rad_s_rthz: f64,
    /// EKF_GYR_VIB: extra gyro noise density at full rotor speed [rad/s/√Hz], scaled by the
    /// vibration level (mean squared rotor-speed fraction). Default 3.2e-3.
    pub gyro_vib_noise_rad_s_rthz: f64,
    /// EKF_GYR_B_NOISE: gyro bias random walk [rad/s²/√Hz]. Default 3.88e-5.
    pub gyro_bias_rw_rad_s2_rthz: f64,
    /// EKF_GYR_B_INIT: initial gyro bias uncertainty, 1σ [rad/s]. Default 5e-3.
    pub gyro_bias_init_rad_s: f64,
    /// EKF_ACC_NOISE: accelerometer white-noise density [m/s²/√Hz] (ICM-20602: 9.81e-4).
    pub accel_noise_m_s2_rthz: f64,
    /// EKF_ACC_VIB: extra accelerometer noise density at full rotor speed [m/s²/√Hz]. Default 0.063.
    pub accel_vib_noise_m_s2_rthz: f64,
    /// EKF_ACC_B_NOISE: accelerometer bias random walk [m/s³/√Hz]. Default 6e-3.
    pub accel_bias_rw_m_s3_rthz: f64,
    /// EKF_ACC_B_INIT: initial accelerometer bias uncertainty, 1σ [m/s²]. Default 0.1.
    pub accel_bias_init_m_s2: f64,
    /// EKF_VIB_RPM: rotor speed of full vibration [RPM] (maximum rotor speed). Default 7372.
    pub vib_ref_rpm: f64,
    /// EKF_VIB_LEVEL: vibration level assumed without actuator feedback, in [0, 1]. Default 0.25
    /// (level hover: four rotors near 60 % speed).
    pub vib_default_level: f64,
    /// EKF_GRAVITY: gravity [m/s²]. Default 9.80665.
    pub gravity_m_s2: f64,

    /// EKF_MOCAP_P_NS: mocap position noise, 1σ per axis [m]. Default 0.001.
    pub mocap_pos_noise_m: f64,
    /// EKF_MOCAP_A_NS: mocap attitude noise, 1σ per axis [rad]. Default 8.7e-4 (0.05°).
    pub mocap_att_noise_rad: f64,
    /// EKF_MOCAP_STAMP: 1 when a mocap sample's `time_us` is its measurement time (the
    /// simulator, a synchronised bridge); 0 to take arrival time minus EKF_MOCAP_DELAY.
    pub mocap_stamped: bool,
    /// EKF_MOCAP_DELAY: mocap latency [s], used when EKF_MOCAP_STAMP is 0. Default 0.010.
    pub mocap_delay_s: f64,
    /// EKF_MOCAP_TOUT: without mocap this long [s], fall back to GPS / baro / accel+mag aiding.
    /// Default 0.2.
    pub mocap_timeout_s: f64,
    /// EKF_MOCAP_GATE: innovation gate [σ]. Default 5.
    pub mocap_gate_sigma: f64,
    /// EKF_MOCAP_RST_T: mocap refused by the gate without a break this long [s] re-initialises
    /// the refused axes from the recent mocap track: position *and* velocity (a quadratic fit
    /// of the innovations), attitude if it was refused too, as PX4 EKF2 resets its states to
    /// an aiding source whose fusion times out. Default 0.1 (10 poses at 100 Hz).
    pub mocap_reset_s: f64,
    /// EKF_MOCAP_FAIL_T: refusals that do not clear this long [s] (no unbroken run of
    /// EKF_MOCAP_RST_T fused since the first refusal) declare mocap contradictory: it is no
    /// longer a position fix, the position estimate is invalid (the commander's
    /// position-loss failsafe) until mocap has been fused without a break this long again, or
    /// GPS takes over. Default 0.4: three re-initialisations, and shorter than EKF_POS_TOUT, so
    /// that a source refused outright is reported as such before its fix times out.
    pub mocap_fail_s: f64,

    /// EKF_GPS_P_NOISE: minimum GPS position noise, 1σ [m] (the reported accuracy is used
    /// when larger, as PX4 does). Default 0.3.
    pub gps_pos_noise_m: f64,
    /// EKF_GPS_V_NOISE: GPS velocity noise, 1σ per axis [m/s]. Default 0.05.
    pub gps_vel_noise_m_s: f64,
    /// EKF_GPS_DELAY: GPS latency [s] behind the frame time. Default 0.
    pub gps_delay_s: f64,
    /// EKF_GPS_GATE: innovation gate [σ]. Default 5.
    pub gps_gate_sigma: f64,
    /// EKF_GPS_CHK_T: GPS must arrive this long without a break before it may first place the
    /// estimate [s]. Default 1.0 (PX4 EKF2 waits 10 s for its GPS checks; the simulator's
    /// receiver has no start-up transient, so one second only has to outlast mocap start-up).
    pub gps_check_s: f64,

    /// EKF_BARO_NOISE: barometric altitude noise, 1σ [m]. Default 0.2.
    pub baro_noise_m: f64,
    /// EKF_MAG_NOISE: magnetometer heading noise, 1σ [rad]. Default 0.05.
    pub mag_heading_noise_rad: f64,
    /// EKF_MAG_DECL: magnetic declination [rad], east positive, used until one is learnt with
    /// mocap. Default −0.165 (the simulator's field, N 0.24 G, E −0.04 G).
    pub mag_declination_rad: f64,
    /// EKF_TILT_NOISE: accelerometer tilt noise, 1σ [rad] (low gain: the fallback). Default 0.05.
    pub tilt_noise_rad: f64,
    /// EKF_TILT_GATE: use the accelerometer for tilt only while | |f| − g | is below this
    /// [m/s²]. Default 1.0.
    pub tilt_accel_gate_m_s2: f64,

    /// EKF_ATT_TOUT: attitude is invalid after this long without an attitude fix [s]. Default 1.0.
    pub att_timeout_s: f64,
    /// EKF_POS_TOUT: position is invalid after this long without a mocap or GPS fix [s].
    /// Default 0.5.
    pub pos_timeout_s: f64,
    /// EKF_ATT_V_SIG: attitude is valid only while every axis 1σ is below this [rad]. Default 0.1.
    pub att_valid_sigma_rad: f64,
    /// EKF_POS_V_SIG: position is valid only while every axis 1σ is below this [m]. Default 2.
    pub pos_valid_sigma_m: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            gyro_noise_rad_s_rthz: 6.98e-5,
            gyro_vib_noise_rad_s_rthz: 3.2e-3,
            gyro_bias_rw_rad_s2_rthz: 3.88e-5,
            gyro_bias_init_rad_s: 5e-3,
            accel_noise_m_s2_rthz: 9.81e-4,
            accel_vib_noise_m_s2_rthz: 0.063,
            accel_bias_rw_m_s3_rthz: 6e-3,
            accel_bias_init_m_s2: 0.1,
            vib_ref_rpm: 7372.0,
            vib_default_level: 0.25,
            gravity_m_s2: 9.80665,
            mocap_pos_noise_m: 0.001,
            mocap_att_noise_rad: 8.7e-4,
            mocap_stamped: true,
            mocap_delay_s: 0.010,
            mocap_timeout_s: 0.2,
            mocap_gate_sigma: 5.0,
            mocap_reset_s: 0.1,
            mocap_fail_s: 0.4,
            gps_pos_noise_m: 0.3,
            gps_vel_noise_m_s: 0.05,
            gps_delay_s: 0.0,
            gps_gate_sigma: 5.0,
            gps_check_s: 1.0,
            baro_noise_m: 0.2,
            mag_heading_noise_rad: 0.05,
            mag_declination_rad: (-0.04f64).atan2(0.24),
            tilt_noise_rad: 0.05,
            tilt_accel_gate_m_s2: 1.0,
            att_timeout_s: 1.0,
            pos_timeout_s: 0.5,
            att_valid_sigma_rad: 0.1,
            pos_valid_sigma_m: 2.0,
        }
    }
}

/// One estimator parameter: its name, unit, accepted range and accessors.
#[derive(Clone, Copy)]
pub struct ParamSpec {
    /// Parameter name (at most 16 characters, MAVLink param_id).
    pub name: &'static str,
    /// Unit of the value.
    pub unit: &'static str,
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// Read the value from a config.
    pub get: fn(&EstimatorConfig) -> f64,
    /// Write the value into a config (the range is checked by [`EstimatorConfig::set`]).
    pub set: fn(&mut EstimatorConfig, f64),
}

impl std::fmt::Debug for ParamSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} [{}] in [{}, {}]",
            self.name, self.unit, self.min, self.max
        )
    }
}

macro_rules! param {
    ($name:literal, $unit:literal, $min:expr, $max:expr, $field:ident) => {
        ParamSpec {
            name: $name,
            unit: $unit,
            min: $min,
            max: $max,
            get: |c| c.$field,
            set: |c, v| c.$field = v,
        }
    };
}

/// Every estimator parameter, in a stable order.
pub const PARAMS: &[ParamSpec] = &[
    param!(
        "EKF_GYR_NOISE",
        "rad/s/rtHz",
        1e-7,
        1.0,
        gyro_noise_rad_s_rthz
    ),
    param!(
        "EKF_GYR_VIB",
        "rad/s/rtHz",
        0.0,
        1.0,
        gyro_vib_noise_rad_s_rthz
    ),
    param!(
        "EKF_GYR_B_NOISE",
        "rad/s2/rtHz",
        0.0,
        1.0,
        gyro_bias_rw_rad_s2_rthz
    ),
    param!("EKF_GYR_B_INIT", "rad/s", 1e-6, 1.0, gyro_bias_init_rad_s),
    param!(
        "EKF_ACC_NOISE",
        "m/s2/rtHz",
        1e-6,
        10.0,
        accel_noise_m_s2_rthz
    ),
    param!(
        "EKF_ACC_VIB",
        "m/s2/rtHz",
        0.0,
        10.0,
        accel_vib_noise_m_s2_rthz
    ),
    param!(
        "EKF_ACC_B_NOISE",
        "m/s3/rtHz",
        0.0,
        10.0,
        accel_bias_rw_m_s3_rthz
    ),
    param!("EKF_ACC_B_INIT", "m/s2", 1e-6, 10.0, accel_bias_init_m_s2),
    param!("EKF_VIB_RPM", "rpm", 1.0, 1e6, vib_ref_rpm),
    param!("EKF_VIB_LEVEL", "", 0.0, 1.0, vib_default_level),
    param!("EKF_GRAVITY", "m/s2", 0.0, 30.0, gravity_m_s2),
    param!("EKF_MOCAP_P_NS", "m", 1e-6, 10.0, mocap_pos_noise_m),
    param!("EKF_MOCAP_A_NS", "rad", 1e-6, 1.0, mocap_att_noise_rad),
    ParamSpec {
        name: "EKF_MOCAP_STAMP",
        unit: "bool",
        min: 0.0,
        max: 1.0,
        get: |c| if c.mocap_stamped { 1.0 } else { 0.0 },
        set: |c, v| c.mocap_stamped = v >= 0.5,
    },
    param!("EKF_MOCAP_DELAY", "s", 0.0, 0.2, mocap_delay_s),
    param!("EKF_MOCAP_TOUT", "s", 0.01, 10.0, mocap_timeout_s),
    param!("EKF_MOCAP_GATE", "sigma", 1.0, 1e3, mocap_gate_sigma),
    param!("EKF_MOCAP_RST_T", "s", 0.02, 10.0, mocap_reset_s),
    param!("EKF_MOCAP_FAIL_T", "s", 0.05, 60.0, mocap_fail_s),
    param!("EKF_GPS_P_NOISE", "m", 0.01, 100.0, gps_pos_noise_m),
    param!("EKF_GPS_V_NOISE", "m/s", 0.001, 10.0, gps_vel_noise_m_s),
    param!("EKF_GPS_DELAY", "s", 0.0, 0.2, gps_delay_s),
    param!("EKF_GPS_GATE", "sigma", 1.0, 1e3, gps_gate_sigma),
    param!("EKF_GPS_CHK_T", "s", 0.0, 60.0, gps_check_s),
    param!("EKF_BARO_NOISE", "m", 0.001, 100.0, baro_noise_m),
    param!("EKF_MAG_NOISE", "rad", 1e-4, 10.0, mag_heading_noise_rad),
    param!("EKF_MAG_DECL", "rad", -3.2, 3.2, mag_declination_rad),
    param!("EKF_TILT_NOISE", "rad", 1e-4, 10.0, tilt_noise_rad),
    param!("EKF_TILT_GATE", "m/s2", 0.0, 100.0, tilt_accel_gate_m_s2),
    param!("EKF_ATT_TOUT", "s", 0.01, 60.0, att_timeout_s),
    param!("EKF_POS_TOUT", "s", 0.01, 60.0, pos_timeout_s),
    param!("EKF_ATT_V_SIG", "rad", 1e-4, 4.0, att_valid_sigma_rad),
    param!("EKF_POS_V_SIG", "m", 1e-4, 1e4, pos_valid_sigma_m),
];

/// Why a parameter write was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// No such parameter.
    #[error("unknown estimator parameter `{0}`")]
    Unknown(String),
    /// Not finite or outside the accepted range.
    #[error("{name} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// Parameter name.
        name: &'static str,
        /// Refused value.
        value: f64,
        /// Smallest accepted.
        min: f64,
        /// Largest accepted.
        max: f64,
    },
}

impl EstimatorConfig {
    /// The spec of parameter `name`.
    pub fn param_spec(name: &str) -> Option<&'static ParamSpec> {
        PARAMS.iter().find(|p| p.name == name)
    }

    /// Read parameter `name`.
    pub fn get(&self, name: &str) -> Option<f64> {
        Self::param_spec(name).map(|p| (p.get)(self))
    }

    /// Write parameter `name` after a range check.
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), ConfigError> {
        let p = Self::param_spec(name).ok_or_else(|| ConfigError::Unknown(name.to_owned()))?;
        if !value.is_finite() || value < p.min || value > p.max {
            return Err(ConfigError::OutOfRange {
                name: p.name,
                value,
                min: p.min,
                max: p.max,
            });
        }
        (p.set)(self, value);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_round_trip_and_defaults_are_in_range() {
        let d = EstimatorConfig::default();
        for p in PARAMS {
            assert!(p.name.len() <= 16, "{} too long for param_id", p.name);
            let v = (p.get)(&d);
            assert!(v >= p.min && v <= p.max, "{p:?} default {v}");
            let mut c = d;
            c.set(p.name, p.max).expect("max accepted");
            assert_eq!(c.get(p.name), Some(p.max));
        }
        let mut c = d;
        assert!(c.set("EKF_GPS_P_NOISE", f64::NAN).is_err());
        assert!(c.set("EKF_GPS_P_NOISE", -1.0).is_err());
        assert!(matches!(
            c.set("EKF_NOPE", 1.0),
            Err(ConfigError::Unknown(_))
        ));
        assert_eq!(c, d, "refused writes change nothing");
        let mut names: Vec<_> = PARAMS.iter().map(|p| p.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), PARAMS.len(), "unique names");
    }
}

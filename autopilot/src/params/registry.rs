//! The parameter table: every tunable of the autopilot, with PX4 names where PX4 has one
//! (so QGroundControl and MAVSDK find what they look for, mavlink_compat.md §6.2) and Air-Ball
//! names for the controller, allocation and estimator.
//!
//! Order is the wire order: `param_index` is the position in [`params()`], stable within a build
//! (QGC re-requests missing indices by index, §6.1). Append new entries; do not reorder.

/// Parameter value type on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// MAV_PARAM_TYPE_INT32.
    Int32,
    /// MAV_PARAM_TYPE_REAL32.
    Float,
}

/// One parameter's definition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    /// Name, at most 16 ASCII characters.
    pub name: &'static str,
    /// Type.
    pub kind: ParamKind,
    /// Default value.
    pub default: f64,
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// Unit ("" when dimensionless or an enum).
    pub unit: &'static str,
    /// What it does.
    pub description: &'static str,
}

const fn f(
    name: &'static str,
    default: f64,
    min: f64,
    max: f64,
    unit: &'static str,
    description: &'static str,
) -> ParamDef {
    ParamDef {
        name,
        kind: ParamKind::Float,
        default,
        min,
        max,
        unit,
        description,
    }
}

const fn i(
    name: &'static str,
    default: f64,
    min: f64,
    max: f64,
    unit: &'static str,
    description: &'static str,
) -> ParamDef {
    ParamDef {
        name,
        kind: ParamKind::Int32,
        default,
        min,
        max,
        unit,
        description,
    }
}

/// All parameters, in wire order (one per line, kept as a table).
#[rustfmt::skip]
/// The fixed part of the table: PX4 names and Air-Ball process settings.
pub const BASE_PARAMS: &[ParamDef] = &[
    // --- System and links.
    i("MAV_SYS_ID", 1.0, 1.0, 250.0, "", "MAVLink system id (takes effect at restart; SITL uses 1 + instance)"),
    i("SYS_AUTOSTART", 52000.0, 0.0, 9_999_999.0, "", "Airframe id; non-zero tells QGC the airframe is set up (52000 = Air-Ball)"),
    i("COM_RC_IN_MODE", 1.0, 0.0, 4.0, "", "RC input mode (PX4 SITL: 1 = joystick only; Air-Ball has no RC)"),
    i("MAV_SIGN_CFG", 1.0, 0.0, 2.0, "", "MAVLink 2 signing once a key is set: 0 optional, 1 required except on the trusted setup link, 2 always required"),
    i("SYSID_ENFORCE", 0.0, 0.0, 1.0, "", "1: refuse commands, setpoints and writes from any system id but SYSID_MYGCS (ArduPilot semantics)"),
    i("SYSID_MYGCS", 255.0, 1.0, 255.0, "", "System id of the ground station allowed to command when SYSID_ENFORCE is 1"),
    i("SYS_FAILURE_EN", 0.0, 0.0, 1.0, "", "1: accept MAV_CMD_INJECT_FAILURE and pass it to the simulator (PX4 semantics)"),
    // --- Commander and failsafes (PX4 commander_params.c semantics).
    f("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "s", "Offboard setpoint loss timeout"),
    i("COM_OBL_RC_ACT", 0.0, 0.0, 7.0, "", "Offboard loss action: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm"),
    f("COM_DL_LOSS_T", 10.0, 5.0, 300.0, "s", "GCS datalink loss timeout"),
    i("NAV_DLL_ACT", 0.0, 0.0, 6.0, "", "GCS link loss action: 0 Disabled, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm"),
    f("COM_DISARM_LAND", 2.0, -1.0, 20.0, "s", "Auto-disarm delay after landing (negative disables)"),
    f("COM_DISARM_PRFLT", 10.0, -1.0, 20.0, "s", "Auto-disarm delay when armed without take-off (negative disables)"),
    i("COM_ARM_WO_GPS", 1.0, 0.0, 1.0, "", "Allow arming without GPS (1: mocap-only flight)"),
    // --- Mission and navigation.
    f("MIS_TAKEOFF_ALT", 2.5, 0.0, 80.0, "m", "Take-off height above the arming point (QGC/MAVSDK default take-off)"),
    f("NAV_ACC_RAD", 0.2, 0.01, 10.0, "m", "Mission waypoint acceptance radius"),
    f("NAV_ACC_ANG", 3.0, 0.1, 45.0, "deg", "Mission attitude acceptance (AIRBALL_NAV_POSE items)"),
    f("RTL_RETURN_ALT", 10.0, 0.0, 150.0, "m", "Return altitude above home (lab default; PX4 uses 60)"),
    f("RTL_DESCEND_ALT", 3.0, 0.0, 100.0, "m", "Altitude above home to descend to before landing"),
    // --- Multicopter position limits (PX4 mc_pos_control names).
    f("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0, "m/s", "Maximum horizontal velocity"),
    f("MPC_XY_CRUISE", 5.0, 0.0, 20.0, "m/s", "Horizontal cruise speed in missions and goto"),
    f("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "m/s", "Maximum climb rate"),
    f("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "m/s", "Maximum descent rate"),
    f("MPC_LAND_SPEED", 0.7, 0.1, 3.0, "m/s", "Landing descent rate"),
    f("MPC_TKO_SPEED", 1.5, 0.5, 5.0, "m/s", "Take-off climb rate"),
    f("MPC_ACC_HOR_MAX", 5.0, 2.0, 15.0, "m/s^2", "Maximum horizontal acceleration of generated trajectories"),
    f("MPC_ACC_UP_MAX", 4.0, 2.0, 15.0, "m/s^2", "Maximum upward acceleration of generated trajectories and offboard feed-forward"),
    f("MPC_ACC_DOWN_MAX", 3.0, 2.0, 15.0, "m/s^2", "Maximum downward acceleration of generated trajectories and offboard feed-forward"),
    // --- Body-rate limits of every reference (PX4 mc_att_control names; Air-Ball defaults
    // 360 deg/s: flips are body-rate manoeuvres of this 6-DOF vehicle, PX4 uses 220/220/200).
    f("MC_ROLLRATE_MAX", 360.0, 0.0, 1800.0, "deg/s", "Maximum roll rate of references and offboard setpoints"),
    f("MC_PITCHRATE_MAX", 360.0, 0.0, 1800.0, "deg/s", "Maximum pitch rate of references and offboard setpoints"),
    f("MC_YAWRATE_MAX", 360.0, 0.0, 1800.0, "deg/s", "Maximum yaw rate of references and offboard setpoints"),
    i("OFB_FF_EST", 1.0, 0.0, 1.0, "", "1: estimate velocity/acceleration and body rates of offboard streams that leave them out, from their time_boot_ms stamps, as feed-forward"),
    f("MPC_YAWRAUTO_MAX", 45.0, 5.0, 360.0, "deg/s", "Maximum heading rate of generated trajectories"),
    // --- Control allocation: rotor failure (the stage tunables SMC_*, CA_*, EKF_* follow
    // the fixed table, generated from the stages' own tables; see `params()`).
    i("CA_FAILED_MASK", 0.0, 0.0, 63.0, "", "Rotors marked failed (bit i = rotor i+1); allocation reconfigures"),
    // --- Actuator failure detection (PX4 FD_ACT_* names; Air-Ball compares RPM and shaft feedback).
    i("FD_ACT_EN", 1.0, 0.0, 1.0, "", "Detect failed rotors and stuck servos from actuator feedback and reconfigure the allocation"),
    i("FD_ACT_MOT_TOUT", 100.0, 10.0, 10000.0, "ms", "A rotor's RPM must miss its command for this long before it is declared failed"),
    f("FD_ACT_MOT_THR", 0.3, 0.05, 1.0, "", "Rotor failed when RPM falls below command by more than this fraction of maximum RPM"),
    f("FD_ACT_SRV_TOL", 20.0, 1.0, 180.0, "deg", "Servo stuck when its shaft misses the command by more than this after FD_ACT_MOT_TOUT"),
    // --- Home (local NED origin).
    f("HOME_LAT", 28.0653, -90.0, 90.0, "deg", "Home latitude (float32: ~0.2 m resolution)"),
    f("HOME_LON", -80.6236, -180.0, 180.0, "deg", "Home longitude"),
    f("HOME_ALT", 10.0, -500.0, 9000.0, "m", "Home altitude AMSL"),
    // --- Battery (simulated pack; QGC requires the BAT_* set, §6.2).
    i("BAT_N_CELLS", 6.0, 1.0, 16.0, "", "Cells in series"),
    f("BAT_V_CHARGED", 4.2, 3.0, 4.5, "V", "Full cell voltage"),
    f("BAT_V_EMPTY", 3.5, 2.5, 4.0, "V", "Empty cell voltage"),
    f("BAT_V_LOAD_DROP", 0.1, 0.0, 0.5, "V", "Cell voltage drop under load"),
    f("BAT_CAPACITY", 10000.0, -1.0, 100000.0, "mAh", "Pack capacity (-1 unknown)"),
    f("BAT_LOW_THR", 0.15, 0.12, 0.5, "", "Low battery threshold (fraction)"),
    f("BAT_CRIT_THR", 0.07, 0.05, 0.25, "", "Critical battery threshold (fraction)"),
    f("BAT_EMERGEN_THR", 0.05, 0.03, 0.1, "", "Emergency battery threshold (fraction)"),
    f("SIM_BAT_DRAIN", 1200.0, 1.0, 86400.0, "s", "Simulated battery: time to drain a full pack while armed"),
    f("SIM_BAT_MIN_PCT", 50.0, 0.0, 100.0, "%", "Simulated battery: charge never drops below this"),
    // --- Placeholders QGC's PX4 plugin cannot tolerate missing (PX4 force-registers them,
    // mavlink_parameters.cpp:291-317). Non-zero ids read as "calibrated".
    i("CAL_ACC0_ID", 1_310_988.0, 0.0, 2_147_483_647.0, "", "Accelerometer 0 device id (SITL)"),
    i("CAL_GYRO0_ID", 1_310_988.0, 0.0, 2_147_483_647.0, "", "Gyro 0 device id (SITL)"),
    i("CAL_MAG0_ID", 197_388.0, 0.0, 2_147_483_647.0, "", "Magnetometer 0 device id (SITL)"),
    i("CAL_MAG0_ROT", 0.0, -1.0, 40.0, "", "Magnetometer 0 rotation"),
    i("CAL_MAG1_ID", 0.0, 0.0, 2_147_483_647.0, "", "Magnetometer 1 device id (none)"),
    i("CAL_MAG1_ROT", -1.0, -1.0, 40.0, "", "Magnetometer 1 rotation"),
    i("CAL_MAG2_ID", 0.0, 0.0, 2_147_483_647.0, "", "Magnetometer 2 device id (none)"),
    i("CAL_MAG2_ROT", -1.0, -1.0, 40.0, "", "Magnetometer 2 rotation"),
    i("CAL_MAG3_ID", 0.0, 0.0, 2_147_483_647.0, "", "Magnetometer 3 device id (none)"),
    i("CAL_MAG3_ROT", -1.0, -1.0, 40.0, "", "Magnetometer 3 rotation"),
    i("SENS_BOARD_ROT", 0.0, 0.0, 40.0, "", "Board rotation"),
    f("SENS_BOARD_X_OFF", 0.0, -45.0, 45.0, "deg", "Board roll offset"),
    f("SENS_BOARD_Y_OFF", 0.0, -45.0, 45.0, "deg", "Board pitch offset"),
    f("SENS_BOARD_Z_OFF", 0.0, -45.0, 45.0, "deg", "Board yaw offset"),
    f("SENS_DPRES_OFF", 0.0, -1000.0, 1000.0, "Pa", "Differential pressure offset (no sensor)"),
    i("TRIG_MODE", 0.0, 0.0, 4.0, "", "Camera trigger mode (none)"),
    i("UAVCAN_ENABLE", 0.0, 0.0, 3.0, "", "UAVCAN (not fitted)"),
];

/// The whole table: [`BASE_PARAMS`], then every tunable of the controller
/// ([`crate::control::SMC_PARAMS`]), the allocation ([`crate::allocation::ALLOCATOR_PARAMS`]) and
/// the estimator ([`crate::estimator::PARAMS`]), with the stage's own name, range and default.
/// One source of truth: a stage that adds a gain adds a parameter.
pub fn params() -> &'static [ParamDef] {
    static TABLE: std::sync::LazyLock<Vec<ParamDef>> = std::sync::LazyLock::new(|| {
        let smc = crate::control::SmcConfig::default();
        let alloc = crate::allocation::AllocatorConfig::default();
        let ekf = crate::estimator::EstimatorConfig::default();
        let mut t = BASE_PARAMS.to_vec();
        for s in crate::control::SMC_PARAMS.iter() {
            t.push(f(
                s.name,
                smc.get(s.name).unwrap_or(s.min),
                s.min,
                s.max,
                s.unit,
                s.description,
            ));
        }
        for s in crate::allocation::ALLOCATOR_PARAMS.iter() {
            t.push(f(
                s.name,
                alloc.get(s.name).unwrap_or(s.min),
                s.min,
                s.max,
                s.unit,
                s.description,
            ));
        }
        for s in crate::estimator::PARAMS {
            t.push(f(
                s.name,
                (s.get)(&ekf),
                s.min,
                s.max,
                s.unit,
                "Estimator tunable (see estimator::config)",
            ));
        }
        t
    });
    &TABLE
}

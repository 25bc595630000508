//! The contract between the MAVLink links and the vehicle: what the links read
//! ([`VehicleSnapshot`]) and what they ask for ([`VehicleApi`]).
//!
//! The links translate MAVLink into these typed requests (PX4 semantics, mavlink_compat.md §4,
//! §5, §10) and back; the vehicle (commander, mission executor) never sees a MAVLink message.

use nalgebra::Vector3;

use super::geo::GeoPoint;
use super::setpoint::OffboardSetpoint;
use crate::mission::MissionItem;
use crate::params::ParamStore;
use crate::types::{
    ActuatorOutputs, BaroSample, Estimate, GpsSample, ImuSample, MagSample, PoseReference, ROTORS,
};

/// A PX4 flight mode as (main, sub) numbers (`px4_custom_mode.h`, mavlink_compat.md §5.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Px4Mode {
    /// Main mode (1 MANUAL … 10 TERMINATION).
    pub main: u8,
    /// Sub mode (AUTO only: 1 READY … 9 PRECLAND).
    pub sub: u8,
}

impl Px4Mode {
    /// MANUAL.
    pub const MANUAL: Self = Self { main: 1, sub: 0 };
    /// ALTCTL.
    pub const ALTCTL: Self = Self { main: 2, sub: 0 };
    /// POSCTL.
    pub const POSCTL: Self = Self { main: 3, sub: 0 };
    /// AUTO.READY.
    pub const AUTO_READY: Self = Self { main: 4, sub: 1 };
    /// AUTO.TAKEOFF.
    pub const AUTO_TAKEOFF: Self = Self { main: 4, sub: 2 };
    /// AUTO.LOITER (Hold).
    pub const AUTO_LOITER: Self = Self { main: 4, sub: 3 };
    /// AUTO.MISSION.
    pub const AUTO_MISSION: Self = Self { main: 4, sub: 4 };
    /// AUTO.RTL.
    pub const AUTO_RTL: Self = Self { main: 4, sub: 5 };
    /// AUTO.LAND.
    pub const AUTO_LAND: Self = Self { main: 4, sub: 6 };
    /// ACRO.
    pub const ACRO: Self = Self { main: 5, sub: 0 };
    /// OFFBOARD.
    pub const OFFBOARD: Self = Self { main: 6, sub: 0 };
    /// STABILIZED.
    pub const STABILIZED: Self = Self { main: 7, sub: 0 };
    /// TERMINATION.
    pub const TERMINATION: Self = Self { main: 10, sub: 0 };

    /// HEARTBEAT `custom_mode`: `main << 16 | sub << 24`.
    pub fn custom_mode(self) -> u32 {
        (u32::from(self.main) << 16) | (u32::from(self.sub) << 24)
    }

    /// Decode a HEARTBEAT / SET_MODE `custom_mode`.
    pub fn from_custom_mode(custom_mode: u32) -> Self {
        Self {
            main: ((custom_mode >> 16) & 0xFF) as u8,
            sub: (custom_mode >> 24) as u8,
        }
    }

    /// Normalise a mode request as PX4's commander does (`Commander.cpp:785-921`): AUTO with
    /// sub 0 means MISSION; sub modes of non-AUTO modes are ignored. `None` for mode numbers
    /// PX4 does not define (the request is then DENIED).
    pub fn normalized(self) -> Option<Self> {
        match (self.main, self.sub) {
            (4, 0) => Some(Self::AUTO_MISSION),
            (4, 1..=10) if self.sub != 7 => Some(self),
            (4, _) => None,
            (3, 0..=2) => Some(self),
            (1..=10, _) => Some(Self {
                main: self.main,
                sub: 0,
            }),
            _ => None,
        }
    }

    /// The HEARTBEAT `base_mode` flags PX4 reports for this mode, without CUSTOM_MODE_ENABLED
    /// and SAFETY_ARMED (the values pymavlink's `px4_map` expects, mavlink_compat.md §2).
    pub fn base_mode_flags(self) -> u8 {
        const MANUAL_INPUT: u8 = 64;
        const STABILIZE: u8 = 16;
        const GUIDED: u8 = 8;
        const AUTO: u8 = 4;
        match self.main {
            5 => MANUAL_INPUT,
            1 | 2 | 3 | 7 => MANUAL_INPUT | STABILIZE,
            4 | 6 => AUTO | GUIDED | STABILIZE,
            _ => 0,
        }
    }
}

/// HEARTBEAT `system_status` (MAV_STATE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SystemStatus {
    /// Not initialised, or pre-arm checks fail (PX4 reports UNINIT then).
    #[default]
    Uninit,
    /// Booting.
    Boot,
    /// Calibrating.
    Calibrating,
    /// Disarmed and ready to arm.
    Standby,
    /// Armed.
    Active,
    /// Armed with a failsafe active.
    Critical,
    /// Emergency.
    Emergency,
    /// Shutting down.
    Poweroff,
    /// Flight termination or lockdown.
    FlightTermination,
}

/// EXTENDED_SYS_STATE `landed_state` (MAV_LANDED_STATE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LandedState {
    /// Unknown.
    #[default]
    Undefined,
    /// On the ground.
    OnGround,
    /// Flying.
    InAir,
    /// Taking off.
    Takeoff,
    /// Landing.
    Landing,
}

/// Onboard mission execution state (MISSION_CURRENT `mission_state`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MissionRunState {
    /// Unknown.
    #[default]
    Unknown,
    /// No mission stored.
    NoMission,
    /// Stored, not started.
    NotStarted,
    /// Being flown.
    Active,
    /// Started, then left (another mode).
    Paused,
    /// Last item done.
    Complete,
}

/// Where the onboard mission is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MissionProgress {
    /// The current (active or next) item.
    pub current_seq: u16,
    /// Execution state.
    pub state: MissionRunState,
    /// The item reached most recently, if any.
    pub reached_seq: Option<u16>,
    /// Counts every "item reached" event since boot; the links send MISSION_ITEM_REACHED each
    /// time it changes (so reaching the same seq twice is still reported).
    pub reached_count: u32,
}

/// One sensor's SYS_STATUS bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorBits {
    /// Fitted.
    pub present: bool,
    /// In use.
    pub enabled: bool,
    /// Working.
    pub healthy: bool,
}

impl SensorBits {
    /// Present, enabled and healthy.
    pub const OK: Self = Self {
        present: true,
        enabled: true,
        healthy: true,
    };
    /// Not fitted.
    pub const ABSENT: Self = Self {
        present: false,
        enabled: false,
        healthy: false,
    };
}

/// Sensor and subsystem health for SYS_STATUS (MAVSDK `health()` reads these, §8.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorHealth {
    /// 3-D gyro.
    pub gyro: SensorBits,
    /// 3-D accelerometer.
    pub accel: SensorBits,
    /// Magnetometer.
    pub mag: SensorBits,
    /// Barometer (absolute pressure).
    pub baro: SensorBits,
    /// GPS (MAVSDK `is_global_position_ok` needs it present and healthy).
    pub gps: SensorBits,
    /// Motion capture (reported as VISION_POSITION).
    pub mocap: SensorBits,
    /// Attitude/position estimator (AHRS).
    pub ahrs: SensorBits,
    /// Motor and servo outputs.
    pub motors: SensorBits,
    /// Battery monitor.
    pub battery: SensorBits,
}

/// The battery as the vehicle knows it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatteryState {
    /// Pack voltage [V].
    pub voltage_v: f64,
    /// Current draw [A], if measured.
    pub current_a: Option<f64>,
    /// Remaining charge as a fraction in [0, 1], if known.
    pub remaining: Option<f64>,
    /// Charge drawn since boot [mAh], if known.
    pub consumed_mah: Option<f64>,
    /// Number of cells in series.
    pub cells: u8,
}

/// Per-rotor actuator status for AIRBALL_ACTUATOR_STATUS (NaN where unknown).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorStatus {
    /// Commanded thrust [N].
    pub thrust_cmd_n: [f64; ROTORS],
    /// Measured (from RPM) thrust [N].
    pub thrust_meas_n: [f64; ROTORS],
    /// Commanded speed [RPM].
    pub rpm_cmd: [f64; ROTORS],
    /// Measured speed [RPM].
    pub rpm_meas: [f64; ROTORS],
    /// Commanded shaft angle [rad].
    pub shaft_cmd_rad: [f64; ROTORS],
    /// Measured shaft angle [rad].
    pub shaft_meas_rad: [f64; ROTORS],
    /// Bit i set: rotor i+1 marked failed.
    pub failed_mask: u8,
}

impl ActuatorStatus {
    /// All commands zero, all measurements unknown.
    pub fn unknown() -> Self {
        let nan = [f64::NAN; ROTORS];
        Self {
            thrust_cmd_n: [0.0; ROTORS],
            thrust_meas_n: nan,
            rpm_cmd: [0.0; ROTORS],
            rpm_meas: nan,
            shaft_cmd_rad: [0.0; ROTORS],
            shaft_meas_rad: nan,
            failed_mask: 0,
        }
    }
}

/// Sliding mode controller internals for AIRBALL_CONTROLLER_STATUS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerStatus {
    /// Translational sliding surface s_p [m/s], NED.
    pub s_pos_ned: Vector3<f64>,
    /// Rotational sliding surface s_R [rad/s], FRD.
    pub s_att_frd: Vector3<f64>,
    /// Commanded body force [N], FRD.
    pub force_cmd_frd: Vector3<f64>,
    /// Commanded body torque [N·m], FRD.
    pub torque_cmd_frd: Vector3<f64>,
    /// Force the allocation achieves [N], FRD.
    pub force_alloc_frd: Vector3<f64>,
    /// Torque the allocation achieves [N·m], FRD.
    pub torque_alloc_frd: Vector3<f64>,
    /// Position error p − p_d [m], NED.
    pub pos_error_ned: Vector3<f64>,
    /// Attitude error vector [rad], FRD.
    pub att_error_frd: Vector3<f64>,
    /// AIRBALL_SATURATION_FLAGS bits.
    pub saturation: u16,
    /// Control ticks that overran their deadline since boot.
    pub deadline_misses: u32,
}

impl ControllerStatus {
    /// All zero.
    pub fn zero() -> Self {
        let z = Vector3::zeros();
        Self {
            s_pos_ned: z,
            s_att_frd: z,
            force_cmd_frd: z,
            torque_cmd_frd: z,
            force_alloc_frd: z,
            torque_alloc_frd: z,
            pos_error_ned: z,
            att_error_frd: z,
            saturation: 0,
            deadline_misses: 0,
        }
    }
}

/// A GPS fix with its quality, for GPS_RAW_INT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsState {
    /// The latest fix (NED about the local origin).
    pub sample: GpsSample,
    /// GPS_FIX_TYPE (3 = 3-D fix).
    pub fix_type: u8,
    /// Satellites used.
    pub satellites: u8,
}

/// Everything the links report, read once per poll. Built by the vehicle loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSnapshot {
    /// Vehicle time [µs] (sim time in SITL).
    pub time_us: u64,
    /// Wall-clock UNIX time [µs] for SYSTEM_TIME, if known.
    pub unix_time_us: Option<u64>,
    /// Motors armed.
    pub armed: bool,
    /// Current PX4 mode.
    pub mode: Px4Mode,
    /// HEARTBEAT system status.
    pub status: SystemStatus,
    /// Landed state.
    pub landed: LandedState,
    /// Pre-arm checks pass (SYS_STATUS PREARM_CHECK health bit; MAVSDK `is_armable`).
    pub prearm_ok: bool,
    /// The state estimate.
    pub estimate: Estimate,
    /// Geodetic origin of the local NED frame.
    pub origin: GeoPoint,
    /// Home, once set.
    pub home: Option<GeoPoint>,
    /// The active reference the controller tracks (POSITION_TARGET_LOCAL_NED, ATTITUDE_TARGET).
    pub reference: Option<PoseReference>,
    /// Normalised collective thrust setpoint |F_cmd| / F_max in [0, 1] (ATTITUDE_TARGET).
    pub thrust_sp_norm: f64,
    /// Outputs sent to the plant this tick (SERVO_OUTPUT_RAW).
    pub outputs: ActuatorOutputs,
    /// Per-rotor status (AIRBALL_ACTUATOR_STATUS).
    pub actuators: ActuatorStatus,
    /// Controller internals (AIRBALL_CONTROLLER_STATUS).
    pub controller: ControllerStatus,
    /// Sensor health (SYS_STATUS).
    pub sensors: SensorHealth,
    /// Battery.
    pub battery: BatteryState,
    /// Latest IMU sample (HIGHRES_IMU).
    pub imu: Option<ImuSample>,
    /// Latest magnetometer sample.
    pub mag: Option<MagSample>,
    /// Latest barometer sample.
    pub baro: Option<BaroSample>,
    /// Latest GPS fix.
    pub gps: Option<GpsState>,
    /// Onboard mission progress.
    pub mission: MissionProgress,
    /// Control loop load in [0, 1] (SYS_STATUS `load`).
    pub load: f64,
}

impl VehicleSnapshot {
    /// A disarmed vehicle at the origin with nothing valid yet.
    pub fn initial(origin: GeoPoint) -> Self {
        Self {
            time_us: 0,
            unix_time_us: None,
            armed: false,
            mode: Px4Mode::AUTO_LOITER,
            status: SystemStatus::Uninit,
            landed: LandedState::OnGround,
            prearm_ok: false,
            estimate: Estimate::initial(),
            origin,
            home: None,
            reference: None,
            thrust_sp_norm: 0.0,
            outputs: ActuatorOutputs::default(),
            actuators: ActuatorStatus::unknown(),
            controller: ControllerStatus::zero(),
            sensors: SensorHealth::default(),
            battery: BatteryState::default(),
            imu: None,
            mag: None,
            baro: None,
            gps: None,
            mission: MissionProgress::default(),
            load: 0.0,
        }
    }
}

/// Where DO_SET_HOME puts home.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HomeRequest {
    /// At the current position (p1 = 1).
    Current,
    /// At a given point.
    At(GeoPoint),
}

/// A typed request from a ground station, already in vehicle terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VehicleCommand {
    /// Arm (COMPONENT_ARM_DISARM p1 = 1); `force` (p2 = 21196 or 2989) skips the checks.
    Arm {
        /// Skip pre-arm checks.
        force: bool,
    },
    /// Disarm (p1 = 0); `force` disarms in flight.
    Disarm {
        /// Disarm even in flight.
        force: bool,
    },
    /// NAV_TAKEOFF. PX4 semantics: p7 is AMSL and is converted here to height above home;
    /// `None` (p7 NaN, as MAVSDK sends) means `MIS_TAKEOFF_ALT` above the current altitude.
    /// Accepted while disarmed in PX4 (switches to AUTO.TAKEOFF; arming then climbs).
    Takeoff {
        /// Target height above home [m].
        alt_above_home_m: Option<f64>,
        /// Heading [rad] (p4), `None` = keep.
        yaw_rad: Option<f64>,
    },
    /// NAV_LAND at the current position.
    Land,
    /// NAV_RETURN_TO_LAUNCH.
    ReturnToLaunch,
    /// DO_SET_MODE / SET_MODE, already normalised ([`Px4Mode::normalized`]). The vehicle
    /// answers TemporarilyRejected when the mode cannot run now (OFFBOARD without a setpoint
    /// stream) and Denied for modes it never flies.
    SetMode(Px4Mode),
    /// DO_FLIGHTTERMINATION p1 > 0.5: motors off at once.
    Terminate,
    /// MISSION_START: fly the mission from `first_item` (p1) or from the current item.
    MissionStart {
        /// First item, `None` = current.
        first_item: Option<u16>,
    },
    /// DO_SET_HOME.
    SetHome(HomeRequest),
    /// DO_REPOSITION: go to a point (NED about the origin); `None` fields keep the current value.
    Reposition {
        /// North [m].
        north_m: Option<f64>,
        /// East [m].
        east_m: Option<f64>,
        /// Down [m].
        down_m: Option<f64>,
        /// Heading [rad].
        yaw_rad: Option<f64>,
        /// p2 bit 0: switch to Hold at the target (QGC goto sets it).
        change_mode: bool,
    },
    /// DO_CHANGE_SPEED: horizontal speed [m/s] (p2; −1 = no change is filtered out here).
    ChangeSpeed {
        /// New speed [m/s].
        speed_m_s: f64,
    },
    /// PREFLIGHT_REBOOT_SHUTDOWN p1 = 1.
    Reboot,
    /// PREFLIGHT_REBOOT_SHUTDOWN p1 = 2.
    Shutdown,
}

/// The vehicle's answer to a [`VehicleCommand`], mapped to MAV_RESULT. A reason is sent to the
/// ground station as STATUSTEXT (the only explanation a user sees, §8.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandResult {
    /// Done or started.
    Accepted,
    /// Not now (e.g. OFFBOARD without a setpoint stream).
    TemporarilyRejected(&'static str),
    /// Not in this state.
    Denied(&'static str),
    /// Tried and failed.
    Failed(&'static str),
    /// The vehicle does not implement it.
    Unsupported,
}

/// STATUSTEXT severity (MAV_SEVERITY).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// System unusable.
    Emergency,
    /// Action needed now.
    Alert,
    /// Critical.
    Critical,
    /// Error.
    Error,
    /// Warning.
    Warning,
    /// Notice.
    Notice,
    /// Information.
    Info,
    /// Debug.
    Debug,
}

/// A text message from the vehicle to the operator.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatusText {
    /// Severity.
    pub severity: Severity,
    /// Text (split into 50-byte STATUSTEXT chunks when longer).
    pub text: String,
}

/// A command for the simulator behind the vehicle, passed through as PX4's SITL passes
/// MAV_CMD_INJECT_FAILURE to its simulator module ([`super::failure`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantCommand {
    /// MAV_CMD number.
    pub command: u16,
    /// param1..param7 as received.
    pub params: [f32; 7],
}

/// The simulator's COMMAND_ACK to a [`PlantCommand`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlantAck {
    /// MAV_CMD number it answers.
    pub command: u16,
    /// MAV_RESULT.
    pub result: u8,
}

/// What the links need from the vehicle. The vehicle loop implements it; [`super::FakeVehicle`]
/// implements it for tests. All calls happen inside [`super::GcsServer::poll`], on the vehicle
/// loop's thread, stamped with its clock.
pub trait VehicleApi {
    /// The state to report. Called once per poll, and again after a command so that a mode or
    /// arming change goes out in a HEARTBEAT at once.
    fn snapshot(&self) -> VehicleSnapshot;

    /// Execute a command. Identical retries within 1 s are answered from a cache and do not
    /// reach the vehicle (clients resend with the same confirmation, §4.1).
    fn command(&mut self, now_us: u64, cmd: VehicleCommand) -> CommandResult;

    /// A validated offboard setpoint, received at `now_us` (the stamp COM_OF_LOSS_T is measured
    /// against). Delivered in every mode, as PX4 counts setpoints before the switch to OFFBOARD
    /// (§10.1); only the vehicle decides whether to fly it. Refused setpoints never get here.
    fn offboard_setpoint(&mut self, now_us: u64, sp: OffboardSetpoint);

    /// A new mission (type 0) was uploaded or cleared. Return false to refuse it (the upload is
    /// then answered MAV_MISSION_DENIED and the old mission kept).
    fn mission_updated(&mut self, items: &[MissionItem]) -> bool;

    /// MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT with a valid seq. Return false to refuse.
    fn mission_set_current(&mut self, seq: u16) -> bool;

    /// A parameter changed (PARAM_SET accepted); `name` is the parameter.
    fn param_changed(&mut self, params: &ParamStore, name: &str);

    /// A HEARTBEAT from a ground station (MAV_TYPE_GCS) arrived: GCS link liveness for
    /// `COM_DL_LOSS_T`.
    fn gcs_heartbeat(&mut self, now_us: u64);

    /// Pass `cmd` to the simulator (SITL only). False when the plant is not a simulator, e.g.
    /// the onboard computer's hardware I/O link: the command is then unsupported.
    fn forward_to_plant(&mut self, _cmd: PlantCommand) -> bool {
        false
    }

    /// The simulator's next answer to a command passed with [`Self::forward_to_plant`].
    fn next_plant_ack(&mut self) -> Option<PlantAck> {
        None
    }

    /// The next queued operator message, if any (drained every poll).
    fn next_status_text(&mut self) -> Option<StatusText> {
        None
    }
}

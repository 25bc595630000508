//! The whole simulated vehicle: plant, actuators and sensors behind one stepping API.
//!
//! INTERFACE CONTRACT (shared by the physics and the server; keep signatures stable).

use nalgebra::{UnitQuaternion, Vector3};

/// Actuator commands in the HIL_ACTUATOR_CONTROLS layout of DESIGN §2.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorCommand {
    /// Rotor 1..6 command as a fraction of maximum RPM, in [0, 1] (channels 0-5).
    pub throttle: [f64; 6],
    /// Rotor 1..6 shaft angle command [rad], within ±2π (channels 6-11 × 2π).
    pub shaft_rad: [f64; 6],
}

impl ActuatorCommand {
    /// Decode HIL_ACTUATOR_CONTROLS `controls`; non-finite values become 0, values are clamped.
    pub fn from_controls(controls: &[f32; 16]) -> Self {
        let c = vehicle_contract::channels::ActuatorChannels::decode(controls);
        Self {
            throttle: c.throttle,
            shaft_rad: c.shaft_rad,
        }
    }
}

/// One IMU reading: specific force and angular rate in body FRD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// Specific force [m/s²], FRD (level at rest ≈ (0, 0, −9.81)).
    pub accel_frd: Vector3<f64>,
    /// Angular rate [rad/s], FRD.
    pub gyro_frd: Vector3<f64>,
}

/// Barometer reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroReading {
    /// Absolute pressure [hPa].
    pub abs_pressure_hpa: f64,
    /// Pressure altitude [m AMSL].
    pub pressure_alt_m: f64,
    /// Temperature [°C].
    pub temperature_c: f64,
}

/// GPS fix, as HIL_GPS carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsReading {
    /// Latitude [deg].
    pub lat_deg: f64,
    /// Longitude [deg].
    pub lon_deg: f64,
    /// Altitude [m AMSL].
    pub alt_m: f64,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Horizontal / vertical dilution (×1, e.g. 0.8).
    pub eph: f64,
    /// Vertical dilution.
    pub epv: f64,
    /// Satellites visible.
    pub satellites: u8,
}

/// Motion-capture pose (ODOMETRY), with latency already applied: `time_us` is when it was measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapReading {
    /// Sim time the pose was measured [µs] (earlier than the frame time by the latency).
    pub measured_time_us: u64,
    /// Position [m], NED.
    pub p_ned: Vector3<f64>,
    /// Attitude, body FRD to NED.
    pub q_ned_frd: UnitQuaternion<f64>,
}

/// Measured actuator state (ESC telemetry and servo encoders).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorFeedback {
    /// Rotor thrust [N].
    pub thrust_n: [f64; 6],
    /// Rotor speed [RPM].
    pub rpm: [f64; 6],
    /// Shaft angle [rad] (continuous).
    pub shaft_rad: [f64; 6],
}

/// Everything the sensors report at one lockstep exchange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    /// Sim time of this frame [µs].
    pub time_us: u64,
    /// IMU (every frame).
    pub imu: ImuReading,
    /// Magnetometer [gauss], FRD, when it updated.
    pub mag_gauss_frd: Option<Vector3<f64>>,
    /// Barometer, when it updated.
    pub baro: Option<BaroReading>,
    /// GPS, when a 10 Hz fix is due.
    pub gps: Option<GpsReading>,
    /// Motion capture, when a 100 Hz pose is due.
    pub mocap: Option<MocapReading>,
    /// Actuator feedback (every frame).
    pub actuators: ActuatorFeedback,
}

/// Ground truth of the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    /// Sim time [µs].
    pub time_us: u64,
    /// Position [m], NED from home.
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Acceleration [m/s²], NED (coordinate acceleration).
    pub a_ned: Vector3<f64>,
    /// Attitude, body FRD to NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Body rate [rad/s], FRD.
    pub omega_frd: Vector3<f64>,
    /// Geodetic position: latitude [deg], longitude [deg], altitude [m AMSL].
    pub lat_lon_alt: (f64, f64, f64),
    /// Actuator state.
    pub actuators: ActuatorFeedback,
    /// Whether the vehicle is in contact with the ground.
    pub on_ground: bool,
}

// The `Simulator` (physics owner) is defined below by the physics work. Its public API, which
// the server relies on:
//
//   Simulator::new(airframe: Airframe, seed: u64, physics_rate_hz: f64) -> Result<Simulator, SimError>
//   fn set_command(&mut self, cmd: &ActuatorCommand)   // latched until the next call
//   fn step(&mut self)                                 // one physics step of 1/physics_rate_hz
//   fn time_us(&self) -> u64
//   fn physics_dt_us(&self) -> u64
//   fn sample_sensors(&mut self) -> SensorFrame        // IMU averaged since the last sample;
//                                                      // mag/baro/gps/mocap when due
//   fn truth(&self) -> TruthState
//
// and `crate::airframe::Airframe::load(path) -> Result<Airframe, AirframeError>` plus
// `Airframe::default()` (the shipped airframes/airball.toml).

mod plant;

use crate::airframe::Airframe;
use crate::environment::GeoProjection;
use crate::faults::{FaultChange, FaultRefusal, FaultSchedule, Faults};
use crate::geometry::ROTORS;
use crate::rotor::ThrustCurve;
use crate::sensors::Sensors;

pub use crate::rigid_body::VehicleState;

/// Lowest accepted physics rate [Hz].
pub const MIN_PHYSICS_RATE_HZ: f64 = 50.0;
/// Highest accepted physics rate [Hz].
pub const MAX_PHYSICS_RATE_HZ: f64 = 100_000.0;
/// Largest (fastest contact root)·dt accepted; RK4 is stable to 2.78 on the negative real axis.
const MAX_CONTACT_OMEGA_DT: f64 = 2.0;

/// Error creating a simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The physics rate is outside [`MIN_PHYSICS_RATE_HZ`]..=[`MAX_PHYSICS_RATE_HZ`].
    #[error("invalid physics rate {0} Hz (need 50..=100000 Hz)")]
    PhysicsRate(f64),
    /// The airframe (possibly edited in code after loading) fails validation.
    #[error("invalid airframe: field `{field}` {message}")]
    Airframe {
        /// Dotted field name.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The ground-contact springs are too stiff for the step.
    #[error(
        "ground contact too stiff for {rate_hz} Hz physics (fastest contact root × dt = {omega_dt:.2} > 2): raise the \
         physics rate to at least {min_rate_hz:.0} Hz or lower ground.*_frequency_hz"
    )]
    ContactTooStiff {
        /// Requested physics rate [Hz].
        rate_hz: f64,
        /// Contact ω·dt at that rate.
        omega_dt: f64,
        /// Lowest rate that would be accepted [Hz].
        min_rate_hz: f64,
    },
}

/// The simulated vehicle: plant, actuators and sensors behind one stepping API.
///
/// Time starts at 0 with the vehicle at rest on the ground (level, rotors stopped, shafts at
/// 0), `p_ned.z = −cage_radius + m g / k_ground` (≈ −0.4496 m: 0.4 mm static compression).
/// `step()` advances the physics by exactly `physics_dt_us()` with the latched command;
/// `sample_sensors()` is called at the exchange rate (any rate ≤ the physics rate). Everything
/// random comes from `seed`; the same seed and call sequence give bit-identical results.
#[derive(Debug, Clone)]
pub struct Simulator {
    airframe: Airframe,
    seed: u64,
    dt_us: u64,
    time_us: u64,
    cmd: ActuatorCommand,
    cmd_rpm: [f64; ROTORS],
    plant: plant::Plant,
    sensors: Sensors,
    geo: GeoProjection,
    /// Injected faults ([`crate::faults`]); rotor failures are mirrored in the plant.
    faults: Faults,
    /// Fault changes waiting for their sim time ([`crate::faults::FaultSchedule`]).
    schedule: FaultSchedule,
    /// Sim time of the first step that left the body state non-finite (NaN or ±∞), latched.
    non_finite_at_us: Option<u64>,
}

impl Simulator {
    /// Create a simulator at rest on the ground. `physics_rate_hz` is rounded to a whole
    /// number of microseconds per step (the physics uses exactly that step).
    pub fn new(airframe: Airframe, seed: u64, physics_rate_hz: f64) -> Result<Self, SimError> {
        if !(MIN_PHYSICS_RATE_HZ..=MAX_PHYSICS_RATE_HZ).contains(&physics_rate_hz) {
            return Err(SimError::PhysicsRate(physics_rate_hz));
        }
        airframe
            .validate_at(physics_rate_hz)
            .map_err(|(field, message)| SimError::Airframe { field, message })?;
        let dt_us = ((1e6 / physics_rate_hz).round() as u64).max(1);
        let dt_s = dt_us as f64 * 1e-6;
        let plant = plant::Plant::new(&airframe, dt_s).ok_or_else(|| SimError::Airframe {
            field: "body.inertia_diag_kg_m2".into(),
            message: "gives a singular inertia tensor".into(),
        })?;
        let ground = &plant.body.ground;
        if ground.enabled && ground.max_rate_rad_s * dt_s > MAX_CONTACT_OMEGA_DT {
            return Err(SimError::ContactTooStiff {
                rate_hz: physics_rate_hz,
                omega_dt: ground.max_rate_rad_s * dt_s,
                min_rate_hz: ground.max_rate_rad_s / MAX_CONTACT_OMEGA_DT,
            });
        }
        Ok(Self {
            sensors: Sensors::new(&airframe, seed, dt_s),
            geo: GeoProjection::new(&airframe.environment),
            seed,
            dt_us,
            time_us: 0,
            cmd: ActuatorCommand::default(),
            cmd_rpm: [0.0; ROTORS],
            plant,
            airframe,
            faults: Faults::none(),
            schedule: FaultSchedule::default(),
            non_finite_at_us: None,
        })
    }

    /// Back to the state of [`Simulator::new`] with the same airframe, seed and rate: time 0,
    /// at rest on the ground, zero command, fresh sensor noise streams, no fault.
    pub fn reset(&mut self) {
        self.time_us = 0;
        self.non_finite_at_us = None;
        self.faults = Faults::none();
        self.schedule = FaultSchedule::default();
        self.cmd = ActuatorCommand::default();
        self.cmd_rpm = [0.0; ROTORS];
        self.plant.reset();
        self.sensors = Sensors::new(&self.airframe, self.seed, self.plant.dt_s);
    }

    /// Place the vehicle (position, velocity, attitude, body rate), e.g. in the air for a
    /// test; time, actuators and sensors are unchanged. The ground friction spring is released.
    pub fn set_state(&mut self, state: &VehicleState) {
        self.plant.set_kinematics(state);
    }

    /// Builder form of [`Simulator::set_state`].
    pub fn with_initial_state(mut self, state: &VehicleState) -> Self {
        self.set_state(state);
        self
    }

    /// Set rotor speeds [RPM] and shaft angles [rad] instantly (e.g. start a test in hover
    /// without the spin-up transient). Values are clamped to the actuator limits.
    pub fn set_actuator_state(&mut self, rpm: &[f64; 6], shaft_rad: &[f64; 6]) {
        self.plant.set_actuators(rpm, shaft_rad);
    }

    /// Fail (or restore) rotor `index` (0..5): a failed rotor ignores its command and spins down.
    pub fn set_rotor_failed(&mut self, index: usize, failed: bool) {
        self.apply_fault(FaultChange::Rotor(Some(index), failed));
    }

    /// Stick (or release) the servo of rotor `index` (0..5): its shaft holds the angle it has now.
    pub fn set_servo_stuck(&mut self, index: usize, stuck: bool) {
        self.apply_fault(FaultChange::Servo(Some(index), stuck));
    }

    /// The faults in force.
    pub fn faults(&self) -> Faults {
        self.faults
    }

    /// Replace the whole fault state (out-of-range indices cannot occur: the arrays are sized).
    pub fn set_faults(&mut self, faults: Faults) {
        self.faults = faults;
        self.plant.rotor_failed = faults.rotor_off;
    }

    /// Apply one fault change (e.g. decoded from MAV_CMD_INJECT_FAILURE).
    pub fn apply_fault(&mut self, change: FaultChange) {
        let mut f = self.faults;
        change.apply_to(&mut f);
        self.set_faults(f);
    }

    /// Handle MAV_CMD_INJECT_FAILURE parameters 1-3 (unit, type, instance; [`crate::faults`]):
    /// apply the change and return the COMMAND_ACK result.
    pub fn inject_failure(
        &mut self,
        param1: f32,
        param2: f32,
        param3: f32,
    ) -> mavlink_ext::airball::MavResult {
        match crate::faults::decode_inject_failure(param1, param2, param3) {
            Ok(change) => {
                self.apply_fault(change);
                mavlink_ext::airball::MavResult::MAV_RESULT_ACCEPTED
            }
            Err(refusal) => refusal.result(),
        }
    }

    /// Apply `change` before the first physics step that starts at or after sim time `at_us`
    /// (now, if that is the current time). Refused `Late` for a time already past or a full
    /// schedule ([`crate::faults::FaultSchedule`]).
    pub fn schedule_fault(&mut self, at_us: u64, change: FaultChange) -> Result<(), FaultRefusal> {
        self.schedule.schedule(self.time_us, at_us, change)
    }

    /// Fault changes scheduled and not yet applied.
    pub fn scheduled_faults(&self) -> usize {
        self.schedule.len()
    }

    /// Handle MAV_CMD_INJECT_FAILURE with the truth socket's application time (param4, sim
    /// time [s]; 0 or NaN = now; [`crate::faults`]): apply or schedule the change and return
    /// the COMMAND_ACK result (ACCEPTED for a scheduled change means *scheduled*).
    pub fn inject_failure_at(
        &mut self,
        param1: f32,
        param2: f32,
        param3: f32,
        param4: f32,
    ) -> mavlink_ext::airball::MavResult {
        let decoded = crate::faults::decode_inject_failure(param1, param2, param3)
            .and_then(|change| Ok((change, crate::faults::decode_apply_time(param4)?)));
        let outcome = match decoded {
            Ok((change, None)) => {
                self.apply_fault(change);
                Ok(())
            }
            Ok((change, Some(at_us))) => self.schedule_fault(at_us, change),
            Err(refusal) => Err(refusal),
        };
        match outcome {
            Ok(()) => mavlink_ext::airball::MavResult::MAV_RESULT_ACCEPTED,
            Err(refusal) => refusal.result(),
        }
    }

    /// Latch an actuator command until the next call. Non-finite values become 0; throttles
    /// are clamped to [0, 1], shaft angles to the travel limit.
    pub fn set_command(&mut self, cmd: &ActuatorCommand) {
        let travel = self.plant.servo_dyn.travel_rad();
        let max_rpm = self.plant.curve.max_rpm();
        for i in 0..ROTORS {
            let t = cmd.throttle[i];
            let t = if t.is_finite() {
                t.clamp(0.0, 1.0)
            } else {
                0.0
            };
            let s = cmd.shaft_rad[i];
            let s = if s.is_finite() {
                s.clamp(-travel, travel)
            } else {
                0.0
            };
            self.cmd.throttle[i] = t;
            self.cmd.shaft_rad[i] = s;
            self.cmd_rpm[i] = t * max_rpm;
        }
    }

    /// The latched (sanitised) command.
    pub fn command(&self) -> &ActuatorCommand {
        &self.cmd
    }

    /// One physics step of [`Simulator::physics_dt_us`]: actuators, rigid body (RK4), IMU
    /// accumulation and mocap measurement. Allocation-free.
    #[inline]
    pub fn step(&mut self) {
        // Scheduled faults land exactly at their step (one compare when none is due).
        let mut faults = self.faults;
        if self.schedule.apply_due(self.time_us, &mut faults) {
            self.set_faults(faults);
        }
        if self.faults.any_servo_stuck() {
            // A stuck shaft is commanded to where it is: the servo model then holds it exactly
            // (zero error, zero rate), whatever the autopilot asks.
            let mut shaft = self.cmd.shaft_rad;
            for ((s, &stuck), &now) in shaft
                .iter_mut()
                .zip(&self.faults.servo_stuck)
                .zip(&self.plant.servos.angle_rad)
            {
                if stuck {
                    *s = now;
                }
            }
            self.plant.step(&self.cmd_rpm, &shaft);
        } else {
            self.plant.step(&self.cmd_rpm, &self.cmd.shaft_rad);
        }
        self.time_us += self.dt_us;
        // One finiteness test per step: NaN or ±∞ in any component survives the sum (an
        // overflow of finite parts to ∞ is flagged too, and is just as meaningless). A state
        // that diverged (e.g. inertia 1e-9 kg·m²) must stop the session, not stream NaN.
        let k = &self.plant.state.kin;
        let q = k.q_ned_frd.coords;
        if self.non_finite_at_us.is_none()
            && !(k.p_ned.sum() + k.v_ned.sum() + k.omega_frd.sum() + q.sum()).is_finite()
        {
            self.non_finite_at_us = Some(self.time_us);
        }
        let out = &self.plant.last;
        self.sensors
            .accumulate(&out.specific_force_frd, &out.omega_frd);
        self.sensors
            .measure_mocap(self.time_us, &self.plant.state.kin);
    }

    /// Sim time [µs] of the first step after which the body state (position, velocity,
    /// attitude, rate) was not finite; `None` while it is. Latched until [`Simulator::reset`].
    pub fn non_finite_at_us(&self) -> Option<u64> {
        self.non_finite_at_us
    }

    /// Run `n` physics steps.
    pub fn step_n(&mut self, n: u32) {
        for _ in 0..n {
            self.step();
        }
    }

    /// Sim time [µs].
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// Physics step [µs].
    pub fn physics_dt_us(&self) -> u64 {
        self.dt_us
    }

    /// Effective physics rate [Hz] (1e6 / physics_dt_us).
    pub fn physics_rate_hz(&self) -> f64 {
        1e6 / self.dt_us as f64
    }

    /// Seed of every random stream.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The airframe in use.
    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    /// The thrust curve in use (e.g. to convert a thrust to a throttle command).
    pub fn thrust_curve(&self) -> &ThrustCurve {
        &self.plant.curve
    }

    /// Current composite CoG offset from the body origin [m], FRD (moves with the shafts).
    pub fn cog_offset_frd_m(&self) -> Vector3<f64> {
        self.plant.cog_frd_m
    }

    /// Body-origin z [m, NED] at rest on the ground (−cage radius + static compression).
    pub fn rest_z_m(&self) -> f64 {
        self.plant.body.ground.rest_z_m(self.plant.weight_n())
    }

    /// True IMU biases (gyro [rad/s], accel [m/s²]), FRD.
    pub fn imu_biases(&self) -> (Vector3<f64>, Vector3<f64>) {
        self.sensors.biases()
    }

    fn feedback(&self) -> ActuatorFeedback {
        ActuatorFeedback {
            thrust_n: self.plant.rotors.thrust_n,
            rpm: self.plant.rotors.rpm,
            shaft_rad: self.plant.servos.angle_rad,
        }
    }

    /// Sensor frame at the current time: IMU averaged over the steps since the last sample;
    /// magnetometer, barometer, GNSS and mocap as `Some` only when due. Actuator feedback is the
    /// true rotor and servo state.
    ///
    /// Dropped sensors ([`Simulator::faults`]) are filtered out here: `None` for mag, baro, GPS
    /// and mocap, NaN for a missing gyro or accelerometer (the frame still carries the clock).
    /// The sensors are sampled anyway, so the noise streams, and the flight after the fault
    /// clears, stay what they would have been.
    pub fn sample_sensors(&mut self) -> SensorFrame {
        let vibration = self.plant.vibration_level();
        let kin = self.plant.state.kin;
        let s = self.sensors.sample(self.time_us, &kin, vibration);
        let mut frame = SensorFrame {
            time_us: self.time_us,
            imu: s.imu,
            mag_gauss_frd: s.mag_gauss_frd,
            baro: s.baro,
            gps: s.gps,
            mocap: self.sensors.mocap.deliver(self.time_us),
            actuators: self.feedback(),
        };
        if self.faults.any() {
            let f = &self.faults;
            let nan = Vector3::repeat(f64::NAN);
            if f.gyro_off {
                frame.imu.gyro_frd = nan;
            }
            if f.accel_off {
                frame.imu.accel_frd = nan;
            }
            frame.mag_gauss_frd = frame.mag_gauss_frd.filter(|_| !f.mag_off);
            frame.baro = frame.baro.filter(|_| !f.baro_off);
            frame.gps = frame.gps.filter(|_| !f.gps_off);
            frame.mocap = frame.mocap.filter(|_| !f.mocap_off);
        }
        frame
    }

    /// Ground truth at the current time (`a_ned` is the mean over the last step).
    pub fn truth(&self) -> TruthState {
        let kin = &self.plant.state.kin;
        TruthState {
            time_us: self.time_us,
            p_ned: kin.p_ned,
            v_ned: kin.v_ned,
            a_ned: self.plant.last.a_ned,
            q_ned_frd: kin.q_ned_frd,
            omega_frd: kin.omega_frd,
            lat_lon_alt: self.geo.to_geodetic(&kin.p_ned),
            actuators: self.feedback(),
            on_ground: self.plant.on_ground,
        }
    }

    /// Kinematic state (the part of the truth [`Simulator::set_state`] sets).
    pub fn state(&self) -> VehicleState {
        self.plant.state.kin
    }

    /// True mean specific force over the last step at the IMU [m/s²], FRD (noise-free).
    pub fn specific_force_frd(&self) -> Vector3<f64> {
        self.plant.last.specific_force_frd
    }

    /// Normal ground force at the end of the last step [N] (0 when airborne).
    pub fn ground_normal_force_n(&self) -> f64 {
        self.plant.last.normal_n
    }
}

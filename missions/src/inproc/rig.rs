//! The simulator and the autopilot's vehicle loop in one process, in lockstep, no sockets.
//!
//! One control tick is what one PX4-simulator-API exchange does across the two processes
//! (DESIGN §1): the plant integrates `substeps` physics steps, samples its sensors, the vehicle
//! steps on that frame at the frame's time, and its actuator command is latched for the next
//! steps. Sensor frames are handed over as the autopilot's plant link would decode them
//! (`autopilot::plant::convert`), without the MAVLink f32 rounding.

use autopilot::plant::geo::Home;
use autopilot::types::{
    ActuatorFeedback, BaroSample, GpsSample, ImuSample, MagSample, MocapSample, SensorInputs,
};
use autopilot::vehicle::{Vehicle, VehicleConfig};
use sitl::airframe::Airframe;
use sitl::sim::{ActuatorCommand, SensorFrame, SimError, Simulator};

/// Physics steps per second [Hz] (DESIGN §3 default, as `airball-sitl --rate`).
pub const PHYSICS_RATE_HZ: f64 = 1000.0;
/// Control ticks (lockstep exchanges) per second [Hz] (PX4 SITL default, as
/// `airball-sitl --lockstep-rate`).
pub const CONTROL_RATE_HZ: f64 = 250.0;

/// Smallest horizontal GPS accuracy reported to the estimator [m] (the plant link's floor for
/// HIL_GPS `eph`, so a receiver claiming centimetres is not over-trusted).
const GPS_H_ACC_FLOOR_M: f64 = 0.3;
/// Smallest vertical GPS accuracy reported to the estimator [m].
const GPS_V_ACC_FLOOR_M: f64 = 0.5;

/// The simulator's sensor frame as the vehicle's inputs (GPS mapped to NED about `home`).
pub fn to_inputs(home: &Home, f: &SensorFrame) -> SensorInputs {
    SensorInputs {
        imu: ImuSample {
            time_us: f.time_us,
            accel_frd: f.imu.accel_frd,
            gyro_frd: f.imu.gyro_frd,
        },
        mocap: f.mocap.map(|m| MocapSample {
            time_us: m.measured_time_us,
            p_ned: m.p_ned,
            q_ned_frd: m.q_ned_frd,
        }),
        gps: f.gps.map(|g| GpsSample {
            time_us: f.time_us,
            p_ned: home.to_ned(g.lat_deg, g.lon_deg, g.alt_m),
            v_ned: g.v_ned,
            h_acc_m: g.eph.max(GPS_H_ACC_FLOOR_M),
            v_acc_m: g.epv.max(GPS_V_ACC_FLOOR_M),
        }),
        mag: f.mag_gauss_frd.map(|m| MagSample {
            time_us: f.time_us,
            field_frd: m,
        }),
        baro: f.baro.map(|b| BaroSample {
            time_us: f.time_us,
            alt_m: b.pressure_alt_m,
        }),
        actuators: Some(ActuatorFeedback {
            rpm: f.actuators.rpm,
            shaft_rad: f.actuators.shaft_rad,
        }),
    }
}

/// Simulator and vehicle stepped together.
#[derive(Debug, Clone)]
pub struct Rig {
    /// The plant (ground truth via [`Simulator::truth`]).
    pub sim: Simulator,
    /// The flight stack.
    pub vehicle: Vehicle,
    home: Home,
    substeps: u32,
}

impl Rig {
    /// A rig at rest on the ground: `airframe` physics with sensor noise `seed` at
    /// [`PHYSICS_RATE_HZ`], the vehicle configured by `cfg`, one tick per
    /// 1/[`CONTROL_RATE_HZ`]. Home is the airframe's (the autopilot's default home is the
    /// same place, DESIGN §2).
    pub fn new(airframe: Airframe, seed: u64, cfg: VehicleConfig) -> Result<Self, SimError> {
        let env = airframe.environment;
        let sim = Simulator::new(airframe, seed, PHYSICS_RATE_HZ)?;
        let substeps = (PHYSICS_RATE_HZ / CONTROL_RATE_HZ).round().max(1.0) as u32;
        Ok(Self {
            sim,
            vehicle: Vehicle::new(cfg),
            home: Home {
                lat_deg: env.home_lat_deg,
                lon_deg: env.home_lon_deg,
                alt_m: env.home_alt_m,
            },
            substeps,
        })
    }

    /// Sim time [µs].
    pub fn now_us(&self) -> u64 {
        self.sim.time_us()
    }

    /// Length of one tick [µs].
    pub fn tick_us(&self) -> u64 {
        self.sim.physics_dt_us() * u64::from(self.substeps)
    }

    /// Advance the physics to the next exchange and sample the sensors; returns the frame the
    /// vehicle will step on (setpoints for this tick go in before [`Rig::control`]).
    pub fn advance(&mut self) -> SensorFrame {
        self.step_physics();
        self.sim.sample_sensors()
    }

    /// The physics part of [`Rig::advance`] (one tick of substeps).
    pub fn step_physics(&mut self) {
        self.sim.step_n(self.substeps);
    }

    /// The vehicle's step on `frame`; its command is latched in the simulator.
    pub fn control(&mut self, frame: &SensorFrame) {
        let inputs = to_inputs(&self.home, frame);
        let out = self.vehicle.step(frame.time_us, &inputs);
        self.sim
            .set_command(&ActuatorCommand::from_controls(&out.to_controls()));
    }

    /// One whole tick ([`Rig::advance`] then [`Rig::control`]).
    pub fn tick(&mut self) {
        let frame = self.advance();
        self.control(&frame);
    }
}

//! In-process closed loop: the real `sitl` physics (a dev-dependency only) in lockstep with the
//! real `Vehicle`, no sockets. One control tick = 4 physics steps at 1 kHz, as over the PX4
//! simulator API at its default 250 Hz exchange.
#![allow(dead_code, missing_docs)]

use autopilot::commander::Request;
use autopilot::plant::geo::Home;
use autopilot::types::{
    ActuatorFeedback, BaroSample, GpsSample, ImuSample, MagSample, MocapSample, PoseReference,
    SensorInputs,
};
use autopilot::vehicle::{Vehicle, VehicleConfig};
use nalgebra::{UnitQuaternion, Vector3};
use sitl::airframe::Airframe;
use sitl::sim::{ActuatorCommand, SensorFrame, Simulator, TruthState};

/// Physics steps per control tick (1 kHz / 250 Hz).
pub const SUBSTEPS: u32 = 4;

/// The simulator and the vehicle, stepped together.
pub struct Rig {
    pub sim: Simulator,
    pub vehicle: Vehicle,
    home: Home,
    pub last_frame: Option<SensorFrame>,
}

/// Convert the simulator's sensor frame to what the plant link would deliver.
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
            h_acc_m: g.eph.max(0.3),
            v_acc_m: g.epv.max(0.5),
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

impl Rig {
    pub fn new(seed: u64) -> Self {
        Self::with(Airframe::default(), seed, VehicleConfig::default())
    }

    pub fn with(airframe: Airframe, seed: u64, cfg: VehicleConfig) -> Self {
        let sim = Simulator::new(airframe, seed, 1000.0).expect("simulator");
        Self {
            sim,
            vehicle: Vehicle::new(cfg),
            home: Home::default(),
            last_frame: None,
        }
    }

    pub fn now_us(&self) -> u64 {
        self.sim.time_us()
    }

    pub fn truth(&self) -> TruthState {
        self.sim.truth()
    }

    /// One control tick: physics substeps, sensors, vehicle step, command latched.
    pub fn tick(&mut self) {
        self.sim.step_n(SUBSTEPS);
        let frame = self.sim.sample_sensors();
        let inputs = to_inputs(&self.home, &frame);
        let out = self.vehicle.step(frame.time_us, &inputs);
        self.sim
            .set_command(&ActuatorCommand::from_controls(&out.to_controls()));
        self.last_frame = Some(frame);
    }

    pub fn run_for(&mut self, seconds: f64) {
        let end = self.now_us() + (seconds * 1e6) as u64;
        while self.now_us() < end {
            self.tick();
        }
    }

    /// Wait for a valid estimate, arm, and switch to offboard holding the current pose.
    pub fn arm_offboard(&mut self) {
        for _ in 0..2500 {
            self.tick();
            let e = self.vehicle.status().estimate;
            if e.attitude_valid && e.position_valid {
                break;
            }
        }
        let est = self.vehicle.status().estimate;
        assert!(
            est.attitude_valid && est.position_valid,
            "estimate never became valid"
        );
        let now = self.now_us();
        let hold = PoseReference::hold(est.p_ned, UnitQuaternion::identity());
        self.vehicle.set_pose_target(now, hold);
        self.vehicle
            .request(
                now,
                Request::SetMode(autopilot::commander::FlightMode::Offboard),
            )
            .expect("offboard");
        self.vehicle
            .request(now, Request::Arm { force: false })
            .expect("arm");
    }

    /// Fly a smooth climb in offboard from the ground to `p_ned` (level), then settle.
    pub fn climb_to(&mut self, p_ned: Vector3<f64>, seconds: f64) {
        let start = self.vehicle.status().estimate.p_ned;
        let t0 = self.now_us();
        let dur = seconds;
        loop {
            let t = (self.now_us() - t0) as f64 * 1e-6;
            if t > dur + 2.0 {
                break;
            }
            let (s, ds, dds) = quintic((t / dur).min(1.0));
            let d = p_ned - start;
            let r = PoseReference {
                p_ned: start + d * s,
                v_ned: d * (ds / dur),
                a_ned: d * (dds / (dur * dur)),
                ..PoseReference::hold(start, UnitQuaternion::identity())
            };
            let now = self.now_us();
            self.vehicle.set_pose_target(now, r);
            self.tick();
        }
    }
}

/// Minimum-jerk blend s(τ), s', s'' on τ ∈ [0, 1].
pub fn quintic(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let s = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
    let ds = 30.0 * t * t * (1.0 - t) * (1.0 - t);
    let dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t);
    (s, ds, dds)
}

/// Attitude error between two attitudes, shortest path [rad].
pub fn att_err_rad(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

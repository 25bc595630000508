//! Drives the real simulator (sitl crate) in open loop and scores the estimator against ground
//! truth.

#![allow(dead_code)]

use autopilot::estimator::{Estimator, EstimatorConfig};
use autopilot::plant::Home;
use autopilot::types::{
    ActuatorFeedback, BaroSample, Estimate, GpsSample, ImuSample, MagSample, MocapSample,
    SensorInputs,
};
use nalgebra::{UnitQuaternion, Vector3};
use sitl::airframe::Airframe;
use sitl::sim::{ActuatorCommand, SensorFrame, Simulator, TruthState, VehicleState};

/// Physics steps per control exchange (1 kHz physics, 250 Hz exchanges, as in SITL).
pub const STEPS_PER_TICK: u32 = 4;

/// What the plant link would deliver for this sensor frame (same conversions as
/// `autopilot::plant::convert`: GPS mapped about home, HIL_GPS eph read as metres).
pub fn to_inputs(f: &SensorFrame, home: &Home) -> SensorInputs {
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
            h_acc_m: g.eph,
            v_acc_m: g.epv,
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

/// RMS and maximum of one error signal.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stat {
    sum_sq: f64,
    /// Largest sample.
    pub max: f64,
    n: u64,
}

impl Stat {
    /// Add a sample.
    pub fn add(&mut self, x: f64) {
        self.sum_sq += x * x;
        self.max = self.max.max(x.abs());
        self.n += 1;
    }

    /// Root mean square.
    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }

    /// Samples.
    pub fn count(&self) -> u64 {
        self.n
    }
}

/// Attitude, rate, position and velocity error statistics.
#[derive(Debug, Clone, Copy, Default)]
pub struct Errors {
    /// Attitude error angle [deg].
    pub att_deg: Stat,
    /// Body-rate error norm [deg/s].
    pub rate_deg_s: Stat,
    /// Position error norm [mm].
    pub pos_mm: Stat,
    /// Velocity error norm [mm/s].
    pub vel_mm_s: Stat,
}

impl Errors {
    /// Score one estimate against truth at the same time.
    pub fn add(&mut self, e: &Estimate, t: &TruthState) {
        assert_eq!(e.time_us, t.time_us, "estimate and truth at the same time");
        self.att_deg.add(att_error_deg(&e.q_ned_frd, &t.q_ned_frd));
        self.rate_deg_s
            .add((e.omega_frd - t.omega_frd).norm().to_degrees());
        self.pos_mm.add((e.p_ned - t.p_ned).norm() * 1e3);
        self.vel_mm_s.add((e.v_ned - t.v_ned).norm() * 1e3);
    }

    /// Print a one-line summary.
    pub fn print(&self, label: &str) {
        println!(
            "{label}: attitude RMS {:.4}° max {:.4}° | rate RMS {:.3}°/s max {:.3}°/s | position \
             RMS {:.2} mm max {:.2} mm | velocity RMS {:.1} mm/s max {:.1} mm/s ({} ticks)",
            self.att_deg.rms(),
            self.att_deg.max,
            self.rate_deg_s.rms(),
            self.rate_deg_s.max,
            self.pos_mm.rms(),
            self.pos_mm.max,
            self.vel_mm_s.rms(),
            self.vel_mm_s.max,
            self.att_deg.count()
        );
    }
}

/// Angle between two attitudes [deg].
pub fn att_error_deg(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b).to_degrees()
}

/// Which sensors reach the estimator.
#[derive(Debug, Clone, Copy)]
pub struct Feed {
    /// Pass mocap samples.
    pub mocap: bool,
    /// Pass GPS fixes.
    pub gps: bool,
    /// Pass magnetometer and barometer.
    pub mag_baro: bool,
}

impl Feed {
    /// Everything.
    pub const ALL: Self = Self {
        mocap: true,
        gps: true,
        mag_baro: true,
    };
    /// No motion capture (the GPS-only fallback).
    pub const NO_MOCAP: Self = Self {
        mocap: false,
        gps: true,
        mag_baro: true,
    };
    /// Nothing but the IMU.
    pub const IMU_ONLY: Self = Self {
        mocap: false,
        gps: false,
        mag_baro: false,
    };
}

/// The simulator with an estimator attached.
pub struct Rig {
    /// The plant.
    pub sim: Simulator,
    /// The estimator under test.
    pub est: Estimator,
    /// Home (the simulator's).
    pub home: Home,
    /// The last estimate.
    pub last: Estimate,
}

impl Rig {
    /// A simulator (default airframe, `seed`, 1 kHz) with an estimator of `cfg`.
    pub fn new(seed: u64, cfg: EstimatorConfig) -> Self {
        Self::with_airframe(Airframe::default(), seed, cfg)
    }

    /// As [`Rig::new`] with a given airframe.
    pub fn with_airframe(airframe: Airframe, seed: u64, cfg: EstimatorConfig) -> Self {
        let env = airframe.environment;
        let home = Home {
            lat_deg: env.home_lat_deg,
            lon_deg: env.home_lon_deg,
            alt_m: env.home_alt_m,
        };
        let sim = Simulator::new(airframe, seed, 1000.0).expect("simulator");
        Self {
            sim,
            est: Estimator::new(cfg),
            home,
            last: Estimate::initial(),
        }
    }

    /// Place the vehicle in the air with hover rotor speeds and the hover command latched
    /// (rotors 1–4 carrying the weight, shafts at 0).
    pub fn start_in_air(&mut self, state: &VehicleState) {
        self.sim.set_state(state);
        let m = self.sim.airframe().body.mass_kg;
        let thrust = m * 9.80665 / 4.0;
        let rpm = self.sim.thrust_curve().rpm_for_thrust(thrust);
        let max_rpm = self.sim.thrust_curve().max_rpm();
        let rpms = [rpm, rpm, rpm, rpm, 0.0, 0.0];
        self.sim.set_actuator_state(&rpms, &[0.0; 6]);
        let throttle = rpm / max_rpm;
        self.sim.set_command(&ActuatorCommand {
            throttle: [throttle, throttle, throttle, throttle, 0.0, 0.0],
            shaft_rad: [0.0; 6],
        });
    }

    /// One exchange: step the physics, sample, feed the estimator (filtered by `feed`).
    pub fn tick(&mut self, feed: Feed) -> (Estimate, TruthState) {
        self.sim.step_n(STEPS_PER_TICK);
        let frame = self.sim.sample_sensors();
        let mut inputs = to_inputs(&frame, &self.home);
        if !feed.mocap {
            inputs.mocap = None;
        }
        if !feed.gps {
            inputs.gps = None;
        }
        if !feed.mag_baro {
            inputs.mag = None;
            inputs.baro = None;
        }
        self.last = self.est.update(&inputs);
        (self.last, self.sim.truth())
    }

    /// Run for `seconds`, scoring ticks after `settle_s`; `before_tick(time_s, sim)` may change
    /// the command. Returns the error statistics.
    pub fn run(
        &mut self,
        seconds: f64,
        settle_s: f64,
        feed: Feed,
        mut before_tick: impl FnMut(f64, &mut Simulator),
    ) -> Errors {
        let mut errors = Errors::default();
        let t0 = self.sim.time_us();
        let end = t0 + (seconds * 1e6) as u64;
        let settle = t0 + (settle_s * 1e6) as u64;
        while self.sim.time_us() < end {
            let t = (self.sim.time_us() - t0) as f64 * 1e-6;
            before_tick(t, &mut self.sim);
            let (e, truth) = self.tick(feed);
            if truth.time_us >= settle {
                errors.add(&e, &truth);
            }
        }
        errors
    }
}

/// A tumbling, translating open-loop flight: hover thrust, shafts swinging on a slow sine so
/// the thrust directions and torques keep changing.
pub fn tumble_command(hover_throttle: f64) -> impl FnMut(f64, &mut Simulator) {
    move |t: f64, sim: &mut Simulator| {
        let mut cmd = ActuatorCommand {
            throttle: [0.0; 6],
            shaft_rad: [0.0; 6],
        };
        for i in 0..6 {
            let phase = i as f64 * 1.1;
            cmd.throttle[i] = if i < 4 {
                hover_throttle
            } else {
                0.3 * hover_throttle
            };
            cmd.shaft_rad[i] = 0.35 * (std::f64::consts::TAU * 0.4 * t + phase).sin();
        }
        sim.set_command(&cmd);
    }
}

/// The initial state for the flight tests: 100 m up, moving and rotating.
pub fn airborne_state() -> VehicleState {
    VehicleState {
        p_ned: Vector3::new(0.0, 0.0, -100.0),
        v_ned: Vector3::new(1.0, -0.5, 0.2),
        q_ned_frd: UnitQuaternion::from_euler_angles(0.2, -0.1, 0.5),
        omega_frd: Vector3::new(0.6, -0.4, 0.9),
    }
}

/// Hover throttle of the default airframe.
pub fn hover_throttle(sim: &Simulator) -> f64 {
    let m = sim.airframe().body.mass_kg;
    sim.thrust_curve().rpm_for_thrust(m * 9.80665 / 4.0) / sim.thrust_curve().max_rpm()
}

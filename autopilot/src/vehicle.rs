//! The vehicle loop: one synchronous, allocation-free step per control tick, in stage order
//! (links → commander → setpoints → estimator → health → controller → allocation → outputs).
//!
//! The health stage ([`crate::health`]) compares the outputs of the last tick with the actuator
//! feedback of this one before anything is allocated, so a failed rotor or a stuck servo is
//! out of (or fixed in) this tick's allocation. Frames the plant link refuses (no IMU) go
//! through [`Vehicle::sensor_dropout`] instead of a tick.
//!
//! Everything the step reads comes in through its arguments or `self`: the clock is the
//! plant's (`now_us` from HIL_SENSOR, sim time in SITL), so the same code runs in lockstep
//! with `airball-sitl`, in the in-process closed-loop tests and on hardware I/O. The links
//! stage happens before [`Vehicle::step`]: the MAVLink server calls the request methods
//! ([`Vehicle::request`], [`Vehicle::set_position_target`], ...) as messages arrive.

use crate::allocation::{Allocation, Allocator, AllocatorConfig, OPPOSITE, StuckServo};
use crate::commander::{
    Commander, CommanderConfig, Context, Event, FailsafeAction, FlightMode, Refusal, Request,
    descend,
};
use crate::control::{SmcConfig, SmcController, SmcStatus};
use crate::estimator::{
    Estimator, EstimatorConfig, EstimatorCounters, EstimatorStatus, MOCAP_FAILED_TEXT,
};
use crate::guidance::land_detector::{LandDetector, LandDetectorConfig};
use crate::guidance::mission_exec::NavItem;
use crate::guidance::offboard::{AttitudeTarget, OffboardInputs, PositionTarget, Stamped};
use crate::guidance::{Guidance, GuidanceConfig, GuidanceStatus};
use crate::health::{
    ActuatorFailureDetector, ActuatorFault, AuthorityMonitor, HealthConfig, HealthStatus, ImuLoss,
    ImuLossAction,
};
use crate::model::VehicleModel;
use crate::types::{ActuatorOutputs, Estimate, PoseReference, SensorInputs, Wrench};

/// Every configuration of the loop (Copy; built from parameters).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleConfig {
    /// Nominal vehicle model.
    pub model: VehicleModel,
    /// Estimator noise and timing.
    pub estimator: EstimatorConfig,
    /// Commander timeouts and failsafe actions.
    pub commander: CommanderConfig,
    /// Setpoint shaping and mission acceptance.
    pub guidance: GuidanceConfig,
    /// Land detection.
    pub land: LandDetectorConfig,
    /// Sliding mode controller gains.
    pub smc: SmcConfig,
    /// Allocation tuning.
    pub allocator: AllocatorConfig,
    /// Fault detection and reactions.
    pub health: HealthConfig,
}

/// What the last tick did, for telemetry and logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickStatus {
    /// Vehicle time of the tick [µs].
    pub time_us: u64,
    /// The estimate used.
    pub estimate: Estimate,
    /// The reference flown.
    pub reference: PoseReference,
    /// The controller's internals.
    pub smc: SmcStatus,
    /// The wrench commanded.
    pub wrench: Wrench,
    /// The allocation (None while disarmed).
    pub allocation: Option<Allocation>,
    /// The outputs sent.
    pub outputs: ActuatorOutputs,
    /// Guidance events (take-off done, mission item reached).
    pub guidance: GuidanceStatus,
    /// Land detector decision.
    pub landed: bool,
}

/// Counters of refused or degraded input, for SYS_STATUS and STATUSTEXT.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleCounters {
    /// Ticks whose sensor frame was refused (dropout).
    pub sensor_dropouts: u64,
    /// Ticks with a non-monotonic clock (ignored).
    pub clock_faults: u64,
    /// New plant sessions: the plant link was lost, or its clock restarted.
    pub plant_sessions: u64,
}

/// A plant clock that falls back by more than this [µs] is a restarted plant (a simulator
/// restarted, an I/O board reset), not a late or repeated frame.
const PLANT_RESTART_US: u64 = 100_000;

/// The whole flight stack between the links and the plant.
#[derive(Debug, Clone)]
pub struct Vehicle {
    cfg: VehicleConfig,
    estimator: Estimator,
    commander: Commander,
    guidance: Guidance,
    land: LandDetector,
    controller: SmcController,
    allocator: Allocator,
    offboard: OffboardInputs,
    last_gcs_heartbeat_us: Option<u64>,
    last_tick_us: Option<u64>,
    status: TickStatus,
    counters: VehicleCounters,
    was_armed: bool,
    detector: ActuatorFailureDetector,
    authority: AuthorityMonitor,
    imu_loss: ImuLoss,
    blind_touchdown: descend::BlindTouchdown,
    health: HealthStatus,
    /// The rotor the operator marked failed (CA_FAILED_MASK), restored at each arming.
    configured_failed_rotor: Option<usize>,
    /// Length of the last tick [s] (refused frames come at the same period).
    last_dt_s: f64,
}

impl Vehicle {
    /// A disarmed vehicle.
    pub fn new(cfg: VehicleConfig) -> Self {
        let estimate = Estimate::initial();
        Self {
            cfg,
            estimator: Estimator::new(cfg.estimator),
            commander: Commander::new(cfg.commander),
            guidance: Guidance::new(),
            land: LandDetector::new(),
            controller: SmcController::new(cfg.smc, cfg.model),
            allocator: Allocator::new(cfg.model, cfg.allocator),
            offboard: OffboardInputs {
                timeout_us: cfg.commander.offboard_loss_timeout_us,
                ..OffboardInputs::default()
            },
            last_gcs_heartbeat_us: None,
            last_tick_us: None,
            status: TickStatus {
                time_us: 0,
                estimate,
                reference: PoseReference::hold(estimate.p_ned, estimate.q_ned_frd),
                smc: SmcStatus::off(),
                wrench: Wrench::zero(),
                allocation: None,
                outputs: ActuatorOutputs::default(),
                guidance: GuidanceStatus::default(),
                landed: true,
            },
            counters: VehicleCounters::default(),
            was_armed: false,
            detector: ActuatorFailureDetector::new(),
            authority: AuthorityMonitor::new(),
            imu_loss: ImuLoss::new(),
            blind_touchdown: descend::BlindTouchdown::new(),
            health: HealthStatus::default(),
            configured_failed_rotor: None,
            last_dt_s: 0.004,
        }
    }

    /// Apply new tunables (parameters changed); estimator state is kept.
    pub fn set_config(&mut self, cfg: VehicleConfig) {
        self.cfg = cfg;
        self.commander.set_config(cfg.commander);
        self.controller.set_config(cfg.smc);
        self.allocator.set_config(cfg.allocator);
        self.estimator.set_config(cfg.estimator);
        self.offboard.timeout_us = cfg.commander.offboard_loss_timeout_us;
    }

    /// The configuration in use.
    pub fn config(&self) -> &VehicleConfig {
        &self.cfg
    }

    // --- links stage: requests from ground stations, APIs and tests -------------------------

    /// A commander request (arm, mode, take-off, land, terminate).
    pub fn request(&mut self, now_us: u64, req: Request) -> Result<(), Refusal> {
        let ctx = self.context();
        self.commander.request(now_us, req, &ctx)
    }

    /// A validated SET_POSITION_TARGET_LOCAL_NED.
    pub fn set_position_target(&mut self, now_us: u64, t: PositionTarget) {
        self.offboard.position = Some(Stamped {
            time_us: now_us,
            value: t,
        });
    }

    /// A validated SET_ATTITUDE_TARGET.
    pub fn set_attitude_target(&mut self, now_us: u64, t: AttitudeTarget) {
        self.offboard.attitude = Some(Stamped {
            time_us: now_us,
            value: t,
        });
    }

    /// A validated full pose (AIRBALL_POSE_SETPOINT), already extrapolated to `now_us`.
    pub fn set_pose_target(&mut self, now_us: u64, r: PoseReference) {
        self.offboard.pose = Some(Stamped {
            time_us: now_us,
            value: r,
        });
    }

    /// A GCS heartbeat arrived (link-loss failsafe).
    pub fn gcs_heartbeat(&mut self, now_us: u64) {
        self.last_gcs_heartbeat_us = Some(now_us);
    }

    /// Replace the onboard mission (already converted to local NED).
    pub fn load_mission(&mut self, items: Vec<NavItem>) {
        self.guidance.mission().load(items);
    }

    /// Jump to mission item `seq`; false when out of range.
    pub fn set_mission_current(&mut self, seq: usize) -> bool {
        self.guidance.mission().set_current(seq)
    }

    /// Mark a rotor failed (allocation reconfigures) or clear it; false if infeasible. This is
    /// the operator's setting (CA_FAILED_MASK); it is kept across flights, while faults the
    /// health stage finds are cleared at the next arming.
    pub fn set_failed_rotor(&mut self, rotor: Option<usize>) -> bool {
        if !self.allocator.set_failed_rotor(rotor) {
            return false;
        }
        self.configured_failed_rotor = rotor;
        true
    }

    /// The plant link is lost: nothing can be controlled. Whatever comes back is a new plant:
    /// see [`Vehicle::new_plant_session`].
    pub fn plant_lost(&mut self) {
        self.new_plant_session();
    }

    /// Start over with a plant that may have nothing in common with the last one (a restarted
    /// simulator starts its clock at zero with the vehicle at rest elsewhere): disarm, forget
    /// the estimate and the last outputs, and take the next frame's time as the clock. Without
    /// this, the last armed outputs were replayed to the new plant until its clock passed the
    /// old one, and the estimate carried the old flight's velocity.
    pub fn new_plant_session(&mut self) {
        self.commander.plant_lost();
        self.estimator.reset();
        self.last_tick_us = None;
        self.status.outputs = ActuatorOutputs::default();
        self.status.estimate = Estimate::initial();
        self.counters.plant_sessions += 1;
    }

    // --- state for telemetry -----------------------------------------------------------------

    /// Armed.
    pub fn armed(&self) -> bool {
        self.commander.armed()
    }

    /// Current mode.
    pub fn mode(&self) -> FlightMode {
        self.commander.mode()
    }

    /// Changes whenever the arm state or mode changes (HEARTBEAT on change).
    pub fn generation(&self) -> u32 {
        self.commander.generation()
    }

    /// The last tick's status.
    pub fn status(&self) -> &TickStatus {
        &self.status
    }

    /// Input counters.
    pub fn counters(&self) -> VehicleCounters {
        self.counters
    }

    /// The estimator's event counters (fusions, refusals, resets, failures).
    pub fn estimator_counters(&self) -> EstimatorCounters {
        self.estimator.counters()
    }

    /// The estimator's internals (uncertainties, biases, aiding sources).
    pub fn estimator_status(&self) -> EstimatorStatus {
        self.estimator.status()
    }

    /// Faults found this flight and the health stage's state.
    pub fn health(&self) -> &HealthStatus {
        &self.health
    }

    /// Rotors out of the allocation (bit i = rotor i+1): configured or found failed.
    pub fn failed_rotor_mask(&self) -> u8 {
        self.allocator.failed_rotor().map_or(0, |i| 1 << i)
    }

    /// The stuck servo the allocation flies around, if any.
    pub fn stuck_servo(&self) -> Option<StuckServo> {
        self.allocator.stuck_servo()
    }

    /// Number of mission items loaded.
    pub fn mission_len(&self) -> usize {
        self.guidance.mission_ref().len()
    }

    /// Commander events since the last call (STATUSTEXT).
    pub fn take_events(&mut self) -> impl Iterator<Item = Event> + '_ {
        self.commander.take_events()
    }

    fn context(&self) -> Context {
        let est = &self.status.estimate;
        Context {
            attitude_valid: est.attitude_valid,
            position_valid: est.position_valid,
            last_offboard_us: self.offboard.last_us(),
            last_gcs_heartbeat_us: self.last_gcs_heartbeat_us,
            landed: self.status.landed,
            takeoff_done: self.status.guidance.takeoff_done,
            mission_done: self.status.guidance.mission_done,
            mission_available: !self.guidance.mission_ref().is_empty(),
        }
    }

    // --- the loop ------------------------------------------------------------------------------

    /// A sensor frame was refused by the plant link (no usable IMU): count it and decide the
    /// outputs to answer with ([`Vehicle::status`]`.outputs`): the last ones for a short
    /// bridge, then a blind descent, then disarm ([`crate::health::imu_loss`]). Refused
    /// frames come at the control period, so their time is counted in last-tick periods.
    pub fn sensor_dropout(&mut self) {
        self.counters.sensor_dropouts += 1;
        // The vehicle clock goes on (telemetry stamps, timeouts seen by the ground).
        self.status.time_us = self
            .status
            .time_us
            .saturating_add((self.last_dt_s * 1e6).round() as u64);
        let est = self.status.estimate;
        let height_m = self.guidance.ground_z_ned() - est.p_ned.z;
        let action = self.imu_loss.on_dropout(
            &self.cfg.health.imu_loss,
            &self.cfg.model,
            self.last_dt_s,
            &self.status.outputs,
            height_m,
            est.v_ned.z,
        );
        self.health.imu_lost_s = self.imu_loss.lost_s();
        if !self.commander.armed() {
            // Disarmed meanwhile (a ground station's command, or the disarm below).
            self.status.outputs = ActuatorOutputs::default();
            return;
        }
        match action {
            ImuLossAction::Hold => {}
            ImuLossAction::Descend { outputs, starting } => {
                if starting {
                    // Land, so that if the IMU comes back the landing goes on under control.
                    self.commander
                        .failsafe(FailsafeAction::Land, "IMU lost: blind descent");
                }
                self.status.outputs = outputs;
            }
            ImuLossAction::Disarm => {
                self.commander
                    .failsafe(FailsafeAction::Disarm, "IMU lost: disarmed");
                self.status.outputs = ActuatorOutputs::default();
            }
        }
    }

    /// React to a fault the detector found: reconfigure the allocation if one fault is all
    /// there is, tell the commander (critical text, then Hold, or Land when the allocation
    /// cannot take this fault on top of another).
    fn on_actuator_fault(&mut self, now_us: u64, fault: ActuatorFault) {
        self.health.first_fault.get_or_insert((fault, now_us));
        let failed = self.allocator.failed_rotor();
        let stuck = self.allocator.stuck_servo().map(|s| s.rotor);
        let handled = match fault {
            ActuatorFault::RotorFailed(i) => {
                self.health.failed_rotor_mask |= 1 << i;
                let alone = failed.is_none_or(|f| f == i) && stuck.is_none_or(|s| s == i);
                // Out of the allocation in any case: a dead rotor's columns only mislead it.
                if failed.is_none() {
                    self.allocator.set_failed_rotor(Some(i));
                    // Its partner lifts (no 180° flips) while the others move into place.
                    self.allocator
                        .hold_direction(OPPOSITE[i], self.cfg.health.partner_hold_s);
                }
                alone
            }
            ActuatorFault::ServoStuck(i, shaft_rad) => {
                self.health.stuck_servo_mask |= 1 << i;
                match (failed, stuck) {
                    (Some(f), _) if f == i => true,
                    (None, None) => self.allocator.set_stuck_servo(Some(StuckServo {
                        rotor: i,
                        shaft_rad,
                    })),
                    _ => false,
                }
            }
        };
        self.authority.reset();
        self.commander.actuator_failure(fault.text(), !handled);
    }

    /// One control tick at vehicle time `now_us` with this tick's sensor inputs.
    pub fn step(&mut self, now_us: u64, inputs: &SensorInputs) -> ActuatorOutputs {
        let dt_s = match self.last_tick_us {
            Some(t) if now_us > t => (now_us - t) as f64 * 1e-6,
            Some(t) if now_us + PLANT_RESTART_US < t => {
                self.new_plant_session();
                0.004
            }
            Some(_) => {
                self.counters.clock_faults += 1;
                return self.status.outputs;
            }
            None => 0.004,
        };
        self.last_tick_us = Some(now_us);

        // commander
        let ctx = self.context();
        self.commander.update(now_us, &ctx);
        let armed = self.commander.armed();
        if armed && !self.was_armed {
            self.guidance.set_ground(&self.status.estimate);
            self.controller.reset();
            // A new flight: faults found in the last one are looked for again.
            self.detector.reset(inputs.actuators.as_ref());
            self.authority.reset();
            self.health = HealthStatus::default();
            self.allocator
                .set_failed_rotor(self.configured_failed_rotor);
            self.allocator.set_stuck_servo(None);
        }
        self.was_armed = armed;
        self.imu_loss.on_frame();
        self.health.imu_lost_s = 0.0;
        self.last_dt_s = dt_s;

        // setpoints
        let (reference, guidance) = self.guidance.update(
            &self.cfg.guidance,
            now_us,
            self.commander.mode(),
            self.commander.takeoff_target_m(),
            &self.status.estimate,
            &self.offboard,
            dt_s,
        );

        // estimator
        let mocap_failures = self.estimator.counters().mocap_failures;
        let estimate = self.estimator.update(inputs);
        if self.estimator.counters().mocap_failures > mocap_failures {
            // Every pose contradicts the estimate: the position is invalid from this tick on
            // (the commander's position-loss failsafe follows); say why.
            self.commander.estimator_failure(MOCAP_FAILED_TEXT);
        }
        // Without a position the landing is flown on height alone (PX4's Descend).
        let flown = if armed && !estimate.position_valid {
            descend::altitude_only(&estimate, &reference)
        } else {
            estimate
        };
        let ground_z = self.guidance.ground_z_ned();
        let mut landed = self
            .land
            .update(&self.cfg.land, now_us, &flown, armed, ground_z);
        if armed && !estimate.position_valid {
            landed |= self
                .blind_touchdown
                .update(now_us, &reference, ground_z, &estimate);
        } else {
            self.blind_touchdown.reset();
        }

        // health: last tick's outputs against this tick's actuator feedback
        if armed
            && let Some(fb) = &inputs.actuators
            && let Some(fault) = self.detector.update(
                &self.cfg.health.detector,
                &self.cfg.model.motor,
                &self.cfg.model.servo,
                &self.status.outputs,
                fb,
                dt_s,
            )
        {
            self.on_actuator_fault(now_us, fault);
        }

        // controller, allocation, outputs
        let (wrench, smc, allocation, outputs) = if armed {
            let (wrench, smc) = self.controller.update(&reference, &flown, dt_s);
            let measured = inputs.actuators.map(|a| a.shaft_rad);
            let allocation = self.allocator.allocate(&wrench, measured.as_ref(), dt_s);
            self.controller.note_allocation(&allocation.feedback());
            if self.health.actuator_fault() && !self.health.authority_insufficient {
                let cfg = &self.cfg.health.authority;
                self.health.authority_level =
                    self.authority.update(cfg, allocation.saturation, dt_s);
                if self.authority.insufficient(cfg) {
                    self.health.authority_insufficient = true;
                    self.commander.failsafe(
                        FailsafeAction::Land,
                        "actuator failure: not enough control authority, landing",
                    );
                }
            }
            (wrench, smc, Some(allocation), allocation.to_outputs(true))
        } else {
            // Disarmed: the reference follows the vehicle so arming starts from where it is.
            self.guidance.track_estimate(&estimate);
            self.controller.reset();
            let shafts = inputs.actuators.map(|a| a.shaft_rad).unwrap_or([0.0; 6]);
            self.allocator.reset(&shafts);
            (
                Wrench::zero(),
                SmcStatus::off(),
                None,
                ActuatorOutputs::default(),
            )
        };
        self.status = TickStatus {
            time_us: now_us,
            estimate,
            reference,
            smc,
            wrench,
            allocation,
            outputs,
            guidance,
            landed,
        };
        outputs
    }
}

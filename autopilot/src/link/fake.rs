//! A scriptable [`VehicleApi`] for tests: records every call and answers like a simple PX4
//! commander (arming, mode changes, OFFBOARD gated on a fresh setpoint).

use std::collections::VecDeque;

use nalgebra::Vector3;

use super::geo::GeoPoint;
use super::setpoint::OffboardSetpoint;
use super::vehicle::{
    CommandResult, LandedState, PlantAck, PlantCommand, Px4Mode, SensorBits, StatusText,
    SystemStatus, VehicleApi, VehicleCommand, VehicleSnapshot,
};
use crate::mission::MissionItem;
use crate::params::ParamStore;

/// A fake vehicle. Every field is public so tests can set state and inspect calls.
#[derive(Debug, Clone)]
pub struct FakeVehicle {
    /// What `snapshot()` returns (commands below modify it as a commander would).
    pub snap: VehicleSnapshot,
    /// Commands received, with their time.
    pub commands: Vec<(u64, VehicleCommand)>,
    /// Setpoints received, with their receive time.
    pub setpoints: Vec<(u64, OffboardSetpoint)>,
    /// Last mission delivered.
    pub mission: Vec<MissionItem>,
    /// Number of `mission_updated` calls.
    pub mission_updates: usize,
    /// Accept new missions.
    pub accept_missions: bool,
    /// Parameter change notifications (names).
    pub param_changes: Vec<String>,
    /// Last value of COM_OF_LOSS_T seen through `param_changed` [s].
    pub offboard_loss_s: f32,
    /// GCS heartbeat times.
    pub gcs_heartbeats: Vec<u64>,
    /// Refuse arming with this reason.
    pub arm_denied: Option<&'static str>,
    /// Texts to hand out through `next_status_text`.
    pub texts: VecDeque<StatusText>,
    /// Behind the vehicle is a simulator taking `forward_to_plant` commands.
    pub simulator: bool,
    /// Commands passed to the simulator.
    pub plant_commands: Vec<PlantCommand>,
    /// The simulator's answers to hand out through `next_plant_ack`.
    pub plant_acks: VecDeque<PlantAck>,
}

impl Default for FakeVehicle {
    fn default() -> Self {
        Self::new()
    }
}

impl FakeVehicle {
    /// Disarmed in AUTO.LOITER at the origin, home set, estimate valid, sensors healthy.
    pub fn new() -> Self {
        let origin = GeoPoint::FLORIDA_TECH;
        let mut snap = VehicleSnapshot::initial(origin);
        snap.home = Some(origin);
        snap.status = SystemStatus::Standby;
        snap.prearm_ok = true;
        snap.landed = LandedState::OnGround;
        snap.estimate.attitude_valid = true;
        snap.estimate.position_valid = true;
        snap.sensors.gyro = SensorBits::OK;
        snap.sensors.accel = SensorBits::OK;
        snap.sensors.mocap = SensorBits::OK;
        snap.sensors.ahrs = SensorBits::OK;
        snap.battery.voltage_v = 25.2;
        snap.battery.remaining = Some(1.0);
        snap.battery.cells = 6;
        Self {
            snap,
            commands: Vec::new(),
            setpoints: Vec::new(),
            mission: Vec::new(),
            mission_updates: 0,
            accept_missions: true,
            param_changes: Vec::new(),
            offboard_loss_s: 1.0,
            gcs_heartbeats: Vec::new(),
            arm_denied: None,
            texts: VecDeque::new(),
            simulator: false,
            plant_commands: Vec::new(),
            plant_acks: VecDeque::new(),
        }
    }

    /// Put the vehicle at `p_ned` [m].
    pub fn at(mut self, p_ned: Vector3<f64>) -> Self {
        self.snap.estimate.p_ned = p_ned;
        self
    }

    fn fresh_setpoint(&self, now_us: u64) -> bool {
        let window = (f64::from(self.offboard_loss_s) * 1e6) as u64;
        self.setpoints
            .last()
            .is_some_and(|(t, _)| now_us.saturating_sub(*t) <= window)
    }
}

impl VehicleApi for FakeVehicle {
    fn snapshot(&self) -> VehicleSnapshot {
        self.snap
    }

    fn command(&mut self, now_us: u64, cmd: VehicleCommand) -> CommandResult {
        self.commands.push((now_us, cmd));
        match cmd {
            VehicleCommand::Arm { force } => {
                if let (Some(reason), false) = (self.arm_denied, force) {
                    return CommandResult::TemporarilyRejected(reason);
                }
                self.snap.armed = true;
                self.snap.status = SystemStatus::Active;
            }
            VehicleCommand::Disarm { force } => {
                if self.snap.landed == LandedState::InAir && !force {
                    return CommandResult::Denied("Disarming denied: not landed");
                }
                self.snap.armed = false;
                self.snap.status = SystemStatus::Standby;
            }
            VehicleCommand::SetMode(m) => {
                if m == Px4Mode::OFFBOARD && !self.fresh_setpoint(now_us) {
                    return CommandResult::TemporarilyRejected(
                        "Switching to Offboard is currently not available",
                    );
                }
                if !matches!(m.main, 4 | 6 | 3 | 10) {
                    return CommandResult::Denied("Mode not supported");
                }
                self.snap.mode = m;
            }
            VehicleCommand::Takeoff { .. } => self.snap.mode = Px4Mode::AUTO_TAKEOFF,
            VehicleCommand::Land => self.snap.mode = Px4Mode::AUTO_LAND,
            VehicleCommand::ReturnToLaunch => self.snap.mode = Px4Mode::AUTO_RTL,
            VehicleCommand::Terminate => {
                self.snap.mode = Px4Mode::TERMINATION;
                self.snap.armed = false;
                self.snap.status = SystemStatus::FlightTermination;
            }
            VehicleCommand::MissionStart { first_item } => {
                if let Some(s) = first_item {
                    self.snap.mission.current_seq = s;
                }
                self.snap.mode = Px4Mode::AUTO_MISSION;
            }
            VehicleCommand::Reboot | VehicleCommand::Shutdown if self.snap.armed => {
                return CommandResult::Denied("Armed");
            }
            _ => {}
        }
        CommandResult::Accepted
    }

    fn offboard_setpoint(&mut self, now_us: u64, sp: OffboardSetpoint) {
        self.setpoints.push((now_us, sp));
    }

    fn mission_updated(&mut self, items: &[MissionItem]) -> bool {
        self.mission_updates += 1;
        if self.accept_missions {
            self.mission = items.to_vec();
            self.snap.mission.current_seq = 0;
        }
        self.accept_missions
    }

    fn mission_set_current(&mut self, seq: u16) -> bool {
        if usize::from(seq) < self.mission.len() {
            self.snap.mission.current_seq = seq;
            true
        } else {
            false
        }
    }

    fn param_changed(&mut self, params: &ParamStore, name: &str) {
        self.param_changes.push(name.to_owned());
        if let Some(v) = params.get_f32("COM_OF_LOSS_T") {
            self.offboard_loss_s = v;
        }
    }

    fn gcs_heartbeat(&mut self, now_us: u64) {
        self.gcs_heartbeats.push(now_us);
    }

    fn forward_to_plant(&mut self, cmd: PlantCommand) -> bool {
        if self.simulator {
            self.plant_commands.push(cmd);
        }
        self.simulator
    }

    fn next_plant_ack(&mut self) -> Option<PlantAck> {
        self.plant_acks.pop_front()
    }

    fn next_status_text(&mut self) -> Option<StatusText> {
        self.texts.pop_front()
    }
}

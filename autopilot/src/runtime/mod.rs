//! The autopilot process: the vehicle loop bound to its links and its plant.
//!
//! [`Runtime`] owns the [`Vehicle`] and implements the links' [`VehicleApi`]: it translates
//! typed link requests into commander requests and setpoints, and the loop's status into the
//! snapshot telemetry is built from. [`run`] is the lockstep loop: wait for the plant's frame
//! (its `time_usec` is the clock), poll the links at that time, step the vehicle, answer the
//! plant.

pub mod params_map;
mod snapshot;

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use nalgebra::{UnitQuaternion, Vector3};

use crate::commander::{Event, FlightMode, Refusal, Request};
use crate::guidance::mission_exec::NavItem;
use crate::guidance::offboard::{AttitudeTarget, PositionTarget};
use crate::link::{
    CommandResult, GcsServer, GeoPoint, HomeRequest, OffboardSetpoint, PlantAck, PlantCommand,
    Severity, StatusText, VehicleApi, VehicleCommand, VehicleSnapshot,
};
use crate::mission::{MissionItem, cmd};
use crate::params::ParamStore;
use crate::plant::{PlantError, PlantLink};
use crate::types::{PoseReference, SensorInputs};
use crate::vehicle::Vehicle;

/// The vehicle as the links see it.
#[derive(Debug)]
pub struct Runtime {
    /// The flight stack.
    pub vehicle: Vehicle,
    origin: GeoPoint,
    home: GeoPoint,
    texts: VecDeque<StatusText>,
    last_inputs: Option<SensorInputs>,
    /// Ticks whose compute time exceeded the control period.
    pub deadline_misses: u32,
    mission_items: Vec<MissionItem>,
    reached_count: u32,
    last_reached: Option<u16>,
    battery_consumed_mah: f64,
    was_armed: bool,
    home_set: bool,
    /// Commands for the simulator and its answers (`link::failure`).
    plant_io: PlantIo,
}

/// Commands the links pass to the simulator, and the simulator's answers.
#[derive(Debug, Default)]
struct PlantIo {
    /// The plant is a simulator (SITL), which takes fault-injection commands.
    simulator: bool,
    commands: Vec<PlantCommand>,
    acks: VecDeque<PlantAck>,
}

impl Runtime {
    /// A runtime around `vehicle` with the local origin (and home) at `origin`.
    pub fn new(vehicle: Vehicle, origin: GeoPoint) -> Self {
        Self {
            vehicle,
            origin,
            home: origin,
            texts: VecDeque::new(),
            last_inputs: None,
            deadline_misses: 0,
            mission_items: Vec::new(),
            reached_count: 0,
            last_reached: None,
            battery_consumed_mah: 0.0,
            plant_io: PlantIo::default(),
            was_armed: false,
            home_set: false,
        }
    }

    /// Queue an operator message.
    pub fn say(&mut self, severity: Severity, text: impl Into<String>) {
        if self.texts.len() < 32 {
            self.texts.push_back(StatusText {
                severity,
                text: text.into(),
            });
        }
    }

    /// One control tick with this frame's inputs (links already polled).
    pub fn step(&mut self, now_us: u64, inputs: &SensorInputs) -> crate::types::ActuatorOutputs {
        let dt_h = self
            .last_inputs
            .map_or(0.0, |i| now_us.saturating_sub(i.imu.time_us) as f64 / 3.6e9);
        let out = self.vehicle.step(now_us, inputs);
        self.last_inputs = Some(*inputs);
        // PX4 sets home where the vehicle arms: take-off altitudes (AMSL) and RTL refer to it.
        // It is first set at the first valid position (PX4 does so at the first fix), so a
        // take-off commanded before arming (QGC's order) already refers to the ground.
        let armed = self.vehicle.armed();
        let est = self.vehicle.status().estimate;
        if (armed && !self.was_armed) || (!self.home_set && est.position_valid) {
            self.home_set = true;
            let p = self.vehicle.status().estimate.p_ned;
            self.home = self.origin.from_ned(&p);
        }
        self.was_armed = armed;
        let thrust_n: f64 = out.thrust_n.iter().sum();
        self.battery_consumed_mah += snapshot::battery_current_a(thrust_n) * dt_h * 1000.0;
        // A setpoint beyond the envelope, flown at the limit: said once per mode episode.
        if let Some((limit, source)) = self.vehicle.status().guidance.limited {
            let env = self.vehicle.config().guidance.smoother.envelope;
            self.say(Severity::Warning, limit.text(source, &env));
        }
        if let Some(seq) = self.vehicle.status().guidance.item_reached {
            self.reached_count += 1;
            self.last_reached = Some(seq);
        }
        // The commander records at most 8 events per tick; copy them out without allocating
        // (the control tick stays heap-free).
        let mut events = [None; 8];
        for (slot, e) in events.iter_mut().zip(self.vehicle.take_events()) {
            *slot = Some(e);
        }
        for e in events.into_iter().flatten() {
            match e {
                Event::Armed => self.say(Severity::Info, "Armed"),
                Event::Disarmed(why) => self.say(Severity::Info, format!("Disarmed: {why}")),
                Event::ModeChanged(m) => self.say(Severity::Info, format!("Mode: {m:?}")),
                Event::Failsafe(why) => self.say(Severity::Warning, format!("Failsafe: {why}")),
                Event::Critical(text) => self.say(Severity::Critical, text),
            }
        }
        out
    }

    fn refusal(r: Refusal) -> CommandResult {
        match r {
            Refusal::TemporarilyRejected(why) => CommandResult::TemporarilyRejected(why),
            Refusal::Denied(why) => CommandResult::Denied(why),
        }
    }

    fn req(&mut self, now_us: u64, r: Request) -> CommandResult {
        match self.vehicle.request(now_us, r) {
            Ok(()) => CommandResult::Accepted,
            Err(e) => {
                self.say(Severity::Warning, e.reason());
                Self::refusal(e)
            }
        }
    }

    /// Convert stored MISSION_ITEM_INTs to local items (None: an item we cannot fly).
    fn nav_items(&self, items: &[MissionItem]) -> Option<Vec<NavItem>> {
        let mut out = Vec::with_capacity(items.len());
        let current = self.vehicle.status().reference;
        for it in items {
            let p = it.position_ned(&self.origin, self.home.alt_m);
            let p_ned = |p: Option<[Option<f64>; 3]>| {
                let p = p.unwrap_or([None; 3]);
                Vector3::new(
                    p[0].unwrap_or(current.p_ned.x),
                    p[1].unwrap_or(current.p_ned.y),
                    p[2].unwrap_or(current.p_ned.z),
                )
            };
            let item = match it.command {
                cmd::NAV_WAYPOINT => NavItem::Waypoint {
                    p_ned: p_ned(p),
                    yaw_rad: it.params[3]
                        .is_finite()
                        .then(|| f64::from(it.params[3]).to_radians()),
                    hold_s: f64::from(it.params[0]).max(0.0),
                },
                cmd::AIRBALL_NAV_POSE => {
                    let [w, x, y, z] = it.params.map(f64::from);
                    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
                    NavItem::Pose {
                        p_ned: p_ned(p),
                        q_ned_frd: q,
                        hold_s: 1.0,
                    }
                }
                cmd::NAV_TAKEOFF => {
                    let down = p.and_then(|p| p[2]).unwrap_or(-2.5);
                    let ground = self.vehicle.status().estimate.p_ned.z;
                    NavItem::Takeoff {
                        alt_above_ground_m: (ground - down).max(0.5),
                    }
                }
                cmd::NAV_LOITER_TIME => NavItem::LoiterTime {
                    time_s: f64::from(it.params[0]),
                },
                cmd::DO_CHANGE_SPEED => NavItem::ChangeSpeed {
                    speed_mps: f64::from(it.params[1]),
                },
                cmd::NAV_LAND => NavItem::Land,
                cmd::NAV_RETURN_TO_LAUNCH => NavItem::ReturnToLaunch,
                _ => return None,
            };
            out.push(item);
        }
        Some(out)
    }
}

impl Runtime {
    /// Say whether the plant is a simulator (SITL over TCP), which alone takes the commands
    /// the links pass on (MAV_CMD_INJECT_FAILURE); hardware I/O does not.
    pub fn set_plant_is_simulator(&mut self, simulator: bool) {
        self.plant_io.simulator = simulator;
    }

    /// Hand the queued simulator commands to `plant` (they leave with the next outputs) and
    /// take its answers for the links.
    fn exchange_plant_commands(&mut self, plant: &mut PlantLink) {
        self.plant_io.acks.extend(plant.take_acks());
        for cmd in self.plant_io.commands.drain(..) {
            if let Err(e) = plant.queue_command(&cmd) {
                self.texts.push_back(StatusText {
                    severity: Severity::Error,
                    text: format!("plant link: {e}"),
                });
            }
        }
    }
}

impl VehicleApi for Runtime {
    fn snapshot(&self) -> VehicleSnapshot {
        snapshot::build(self)
    }

    fn command(&mut self, now_us: u64, c: VehicleCommand) -> CommandResult {
        match c {
            VehicleCommand::Arm { force } => self.req(now_us, Request::Arm { force }),
            VehicleCommand::Disarm { force } => self.req(now_us, Request::Disarm { force }),
            VehicleCommand::Takeoff {
                alt_above_home_m, ..
            } => self.req(now_us, Request::Takeoff { alt_above_home_m }),
            VehicleCommand::Land => self.req(now_us, Request::Land),
            VehicleCommand::ReturnToLaunch => self.req(now_us, Request::SetMode(FlightMode::Rtl)),
            VehicleCommand::SetMode(m) => {
                let mode = FlightMode::from_px4(m.main, m.sub);
                if mode == FlightMode::Termination {
                    return self.req(now_us, Request::Terminate);
                }
                self.req(now_us, Request::SetMode(mode))
            }
            VehicleCommand::Terminate => self.req(now_us, Request::Terminate),
            VehicleCommand::MissionStart { first_item } => {
                if let Some(i) = first_item
                    && !self.vehicle.set_mission_current(usize::from(i))
                {
                    return CommandResult::Denied("mission item out of range");
                }
                self.req(now_us, Request::SetMode(FlightMode::Mission))
            }
            VehicleCommand::SetHome(HomeRequest::Current) => {
                let p = self.vehicle.status().estimate.p_ned;
                self.home = self.origin.from_ned(&p);
                CommandResult::Accepted
            }
            VehicleCommand::SetHome(HomeRequest::At(g)) => {
                self.home = g;
                CommandResult::Accepted
            }
            VehicleCommand::Reposition { .. } | VehicleCommand::ChangeSpeed { .. } => {
                CommandResult::Unsupported
            }
            VehicleCommand::Reboot | VehicleCommand::Shutdown => {
                CommandResult::Denied("reboot and shutdown are not available in flight software")
            }
        }
    }

    fn offboard_setpoint(&mut self, now_us: u64, sp: OffboardSetpoint) {
        match sp {
            OffboardSetpoint::Trajectory(t) => self.vehicle.set_position_target(
                now_us,
                PositionTarget {
                    p_ned: t.position_ned,
                    v_ned: t.velocity_ned,
                    a_ned: t.accel_ned,
                    yaw_rad: t.yaw_rad,
                    yaw_rate_radps: t.yaw_rate_rad_s,
                    stamp_ms: t.time_boot_ms,
                },
            ),
            OffboardSetpoint::Attitude(a) => {
                let omega = a.has_body_rates().then(|| {
                    Vector3::new(
                        a.body_rate_frd[0].unwrap_or(0.0),
                        a.body_rate_frd[1].unwrap_or(0.0),
                        a.body_rate_frd[2].unwrap_or(0.0),
                    )
                });
                self.vehicle.set_attitude_target(
                    now_us,
                    AttitudeTarget {
                        q_ned_frd: a.q_ned_frd,
                        omega_frd: omega,
                        thrust_body: a.thrust_frd,
                        stamp_ms: a.time_boot_ms,
                    },
                );
            }
            OffboardSetpoint::Pose(p) => {
                let cur = self.vehicle.status().reference;
                let mut r = PoseReference {
                    p_ned: p.position_ned.unwrap_or(cur.p_ned),
                    v_ned: p.velocity_ned.unwrap_or_else(Vector3::zeros),
                    a_ned: p.accel_ned.unwrap_or_else(Vector3::zeros),
                    q_ned_frd: p.q_ned_frd.unwrap_or(cur.q_ned_frd),
                    omega_frd: p.omega_frd.unwrap_or_else(Vector3::zeros),
                    omega_dot_frd: Vector3::zeros(),
                };
                if let Some(t_ms) = p.time_boot_ms {
                    r = bridge_latency(&r, now_us, t_ms);
                }
                self.vehicle.set_pose_target(now_us, r);
            }
        }
    }

    fn mission_updated(&mut self, items: &[MissionItem]) -> bool {
        match self.nav_items(items) {
            Some(nav) => {
                self.vehicle.load_mission(nav);
                self.mission_items = items.to_vec();
                self.reached_count = 0;
                self.last_reached = None;
                true
            }
            None => false,
        }
    }

    fn mission_set_current(&mut self, seq: u16) -> bool {
        self.vehicle.set_mission_current(usize::from(seq))
    }

    fn param_changed(&mut self, params: &ParamStore, name: &str) {
        let (cfg, refused) = params_map::vehicle_config(params);
        self.vehicle.set_config(cfg);
        if name == "CA_FAILED_MASK" {
            self.apply_failed_mask(params);
        }
        for r in refused {
            self.say(
                Severity::Warning,
                format!("{r}: value refused, default kept"),
            );
        }
    }

    fn gcs_heartbeat(&mut self, now_us: u64) {
        self.vehicle.gcs_heartbeat(now_us);
    }

    fn forward_to_plant(&mut self, cmd: PlantCommand) -> bool {
        // At most a handful per poll; the cap keeps a flood from growing the queue.
        if !self.plant_io.simulator || self.plant_io.commands.len() >= 8 {
            return false;
        }
        self.plant_io.commands.push(cmd);
        true
    }

    fn next_plant_ack(&mut self) -> Option<PlantAck> {
        self.plant_io.acks.pop_front()
    }

    fn next_status_text(&mut self) -> Option<StatusText> {
        self.texts.pop_front()
    }
}

impl Runtime {
    /// Apply `CA_FAILED_MASK` (bit i = rotor i+1 failed) to the allocation.
    pub fn apply_failed_mask(&mut self, params: &ParamStore) {
        let mask = params.get_i32("CA_FAILED_MASK").unwrap_or(0);
        let rotor = (0..6).find(|i| mask & (1 << i) != 0);
        if !self.vehicle.set_failed_rotor(rotor) {
            self.say(Severity::Error, "rotor failure configuration infeasible");
        }
    }
}

/// The sender stamps a pose reference with the vehicle time it is for (`t_ms`); bridge the link
/// latency (or the sender's lookahead) by extrapolating along the reference's own derivatives
/// to `now_us`. Beyond 0.2 s either way the stamp is not trusted and the pose flies as sent.
pub fn bridge_latency(r: &PoseReference, now_us: u64, t_ms: u32) -> PoseReference {
    let dt = (now_us as f64 * 1e-3 - f64::from(t_ms)) * 1e-3;
    if dt.abs() > MAX_EXTRAPOLATION_S {
        return *r;
    }
    let mut out = *r;
    out.p_ned += r.v_ned * dt + r.a_ned * (0.5 * dt * dt);
    out.v_ned += r.a_ned * dt;
    out.q_ned_frd *= UnitQuaternion::from_scaled_axis(r.omega_frd * dt);
    out
}

/// Largest stamp offset [s] a pose setpoint is extrapolated over.
pub const MAX_EXTRAPOLATION_S: f64 = 0.2;

/// Loop statistics printed on exit.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunStats {
    /// Control ticks run.
    pub ticks: u64,
    /// Sim time at the end [µs].
    pub sim_time_us: u64,
    /// Wall time [s].
    pub wall_s: f64,
}

/// Between reconnection attempts while the plant is down.
const PLANT_RETRY: Duration = Duration::from_millis(200);
/// Link poll period while the plant is down (PX4's mavlink module runs at about this rate).
const PLANT_DOWN_POLL: Duration = Duration::from_millis(10);

/// The lockstep loop until `stop()` says so. Plant loss disarms, keeps the links served on the
/// wall clock and reconnects.
pub fn run(
    runtime: &mut Runtime,
    links: &mut GcsServer,
    plant: &mut PlantLink,
    control_period: Duration,
    stop: &dyn Fn() -> bool,
) -> RunStats {
    let wall0 = Instant::now();
    let mut stats = RunStats::default();
    while !stop() {
        match plant.recv_frame() {
            Ok(inputs) => {
                let now_us = inputs.imu.time_us;
                let t0 = Instant::now();
                links.receive(now_us, runtime);
                let out = runtime.step(now_us, &inputs);
                runtime.exchange_plant_commands(plant);
                if let Err(e) = plant.send_actuators(now_us, &out) {
                    runtime.say(Severity::Error, format!("plant link: {e}"));
                }
                // The simulator has its answer: the telemetry goes out while it steps.
                links.transmit(now_us, runtime);
                if t0.elapsed() > control_period {
                    runtime.deadline_misses += 1;
                }
                stats.ticks += 1;
                stats.sim_time_us = now_us;
            }
            Err(PlantError::InvalidFrame { time_us }) => {
                // Refused sensors (no IMU): the links stay served (heartbeat, commands), the
                // vehicle decides the outputs (health::imu_loss: bridge, blind descent,
                // disarm), and the lockstep goes on.
                links.poll(time_us, runtime);
                runtime.exchange_plant_commands(plant);
                runtime.vehicle.sensor_dropout();
                let out = runtime.vehicle.status().outputs;
                let _ = plant.send_actuators(time_us, &out);
            }
            Err(PlantError::Timeout) => {}
            Err(e) => {
                eprintln!("airball-autopilot: plant link lost ({e}); disarming and reconnecting");
                runtime.vehicle.plant_lost();
                runtime.say(Severity::Critical, "Plant link lost");
                // No plant, no plant clock: the vehicle clock runs on the wall clock from the
                // last frame's time, so the ground station is still served (heartbeats showing
                // the vehicle disarmed, parameters, the text above) while it reconnects.
                let lost_at = Instant::now();
                let mut next_try = lost_at;
                while !stop() {
                    let now_us = stats.sim_time_us + lost_at.elapsed().as_micros() as u64;
                    links.poll(now_us, runtime);
                    if Instant::now() >= next_try {
                        match plant.try_reconnect() {
                            Ok(()) => break,
                            Err(e) => {
                                eprintln!("airball-autopilot: reconnect failed: {e}");
                                next_try = Instant::now() + PLANT_RETRY;
                            }
                        }
                    }
                    std::thread::sleep(PLANT_DOWN_POLL);
                }
            }
        }
    }
    stats.wall_s = wall0.elapsed().as_secs_f64();
    stats
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_setpoints_are_extrapolated_along_their_derivatives_within_the_cap() {
        let mut r = PoseReference::hold(Vector3::new(1.0, 0.0, -3.0), UnitQuaternion::identity());
        r.v_ned = Vector3::new(1.0, 0.0, 0.0);
        r.a_ned = Vector3::new(0.0, 2.0, 0.0);
        r.omega_frd = Vector3::new(0.0, 0.5, 0.0);
        // Stamped for 10.000 s, flown at 10.100 s: 0.1 s of latency to bridge.
        let e = bridge_latency(&r, 10_100_000, 10_000);
        assert!(
            (e.p_ned - Vector3::new(1.1, 0.01, -3.0)).norm() < 1e-12,
            "{:?}",
            e.p_ned
        );
        assert!((e.v_ned - Vector3::new(1.0, 0.2, 0.0)).norm() < 1e-12);
        assert!((e.q_ned_frd.angle() - 0.05).abs() < 1e-12);
        // A lookahead (stamp in the future) runs backwards.
        let b = bridge_latency(&r, 9_990_000, 10_000);
        assert!((b.p_ned.x - 0.99).abs() < 1e-12);
        // Beyond 0.2 s the stamp is not trusted.
        assert_eq!(bridge_latency(&r, 10_300_000, 10_000), r);
    }
}

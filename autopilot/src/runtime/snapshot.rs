//! The loop's state as the links report it (VehicleSnapshot), including the simulated
//! battery: a 4S pack draining with the electrical power the rotors draw.

use std::time::{SystemTime, UNIX_EPOCH};

use super::Runtime;
use crate::commander::FlightMode;
use crate::link::{
    ActuatorStatus, BatteryState, ControllerStatus, GpsState, LandedState, MissionProgress,
    MissionRunState, Px4Mode, SensorBits, SensorHealth, SystemStatus, VehicleSnapshot,
};

fn bits(present: bool) -> SensorBits {
    if present {
        SensorBits::OK
    } else {
        SensorBits::ABSENT
    }
}

/// Build the snapshot for one poll.
pub fn build(rt: &Runtime) -> VehicleSnapshot {
    let v = &rt.vehicle;
    let st = v.status();
    let model = v.config().model;
    let armed = v.armed();
    let mode = v.mode();
    let (main, sub) = mode.px4_main_sub();
    let mut snap = VehicleSnapshot::initial(rt.origin);
    snap.time_us = st.time_us;
    snap.unix_time_us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .ok()
        .map(|d| d.as_micros() as u64);
    snap.armed = armed;
    snap.mode = Px4Mode { main, sub };
    snap.status = if v.status().time_us == 0 {
        SystemStatus::Boot
    } else if mode == FlightMode::Termination {
        SystemStatus::FlightTermination
    } else if armed {
        SystemStatus::Active
    } else {
        SystemStatus::Standby
    };
    snap.landed = match (armed, st.landed, mode) {
        (false, _, _) | (true, true, FlightMode::Hold) => LandedState::OnGround,
        (true, true, FlightMode::Takeoff) => LandedState::Takeoff,
        (true, true, _) => LandedState::OnGround,
        (true, false, FlightMode::Land) => LandedState::Landing,
        (true, false, FlightMode::Takeoff) => LandedState::Takeoff,
        (true, false, _) => LandedState::InAir,
    };
    snap.prearm_ok = st.estimate.attitude_valid && st.estimate.position_valid;
    snap.estimate = st.estimate;
    snap.home = Some(rt.home);
    snap.reference = armed.then_some(st.reference);
    let max_total = model.motor.max_thrust_n * 6.0;
    snap.thrust_sp_norm = st.outputs.thrust_n.iter().sum::<f64>() / max_total;
    snap.outputs = st.outputs;
    let fb = rt.last_inputs.and_then(|i| i.actuators);
    let mut act = ActuatorStatus::unknown();
    act.thrust_cmd_n = st.outputs.thrust_n;
    act.shaft_cmd_rad = st.outputs.shaft_rad;
    for i in 0..6 {
        act.rpm_cmd[i] = st.outputs.throttle[i] * model.motor.max_rpm;
    }
    if let Some(fb) = fb {
        act.rpm_meas = fb.rpm;
        act.shaft_meas_rad = fb.shaft_rad;
        for i in 0..6 {
            act.thrust_meas_n[i] = model.motor.rpm_to_thrust_n(fb.rpm[i]);
        }
    }
    // A rotor out of the allocation (configured or found failed) is reported here; a stuck
    // servo shows in the motor-outputs health bit below (and in STATUSTEXT).
    act.failed_mask = v.failed_rotor_mask();
    snap.actuators = act;
    let mut c = ControllerStatus::zero();
    c.s_pos_ned = st.smc.s_pos_ned;
    c.s_att_frd = st.smc.s_att_frd;
    c.force_cmd_frd = st.wrench.force_frd;
    c.torque_cmd_frd = st.wrench.torque_frd;
    if let Some(a) = st.allocation {
        c.force_alloc_frd = a.achieved.force_frd;
        c.torque_alloc_frd = a.achieved.torque_frd;
        c.saturation = a.saturation;
    }
    c.pos_error_ned = st.smc.pos_error_ned;
    c.att_error_frd = st.smc.att_error_frd;
    c.deadline_misses = rt.deadline_misses;
    snap.controller = c;
    let inputs = rt.last_inputs;
    snap.imu = inputs.map(|i| i.imu);
    snap.mag = inputs.and_then(|i| i.mag);
    snap.baro = inputs.and_then(|i| i.baro);
    snap.gps = inputs.and_then(|i| i.gps).map(|g| GpsState {
        sample: g,
        fix_type: 3,
        satellites: 12,
    });
    snap.sensors = SensorHealth {
        gyro: bits(inputs.is_some()),
        accel: bits(inputs.is_some()),
        mag: bits(inputs.is_some()),
        baro: bits(inputs.is_some()),
        gps: bits(inputs.is_some()),
        mocap: bits(st.estimate.position_valid),
        ahrs: bits(st.estimate.attitude_valid),
        motors: SensorBits {
            healthy: v.failed_rotor_mask() == 0 && !v.health().actuator_fault(),
            ..SensorBits::OK
        },
        battery: bits(true),
    };
    snap.battery = battery(rt.battery_consumed_mah, st.outputs.thrust_n.iter().sum());
    let len = v.mission_len();
    snap.mission = MissionProgress {
        current_seq: st.guidance.current_item,
        state: if len == 0 {
            MissionRunState::NoMission
        } else if mode == FlightMode::Mission {
            MissionRunState::Active
        } else if usize::from(st.guidance.current_item) >= len {
            MissionRunState::Complete
        } else {
            MissionRunState::NotStarted
        },
        reached_seq: rt.last_reached,
        reached_count: rt.reached_count,
    };
    snap
}

/// A simulated 4S 5 Ah pack: current from the rotors' thrust at ~10 g/W (about 550 W in
/// hover), voltage linear in the remaining charge between 3.5 and 4.2 V per cell.
pub fn battery_current_a(thrust_total_n: f64) -> f64 {
    thrust_total_n * 10.0 / 14.8
}

/// Pack capacity [mAh].
pub const BATTERY_CAPACITY_MAH: f64 = 5000.0;

fn battery(consumed_mah: f64, thrust_total_n: f64) -> BatteryState {
    let cells = 4u8;
    let consumed_mah = consumed_mah.min(BATTERY_CAPACITY_MAH);
    let remaining = 1.0 - consumed_mah / BATTERY_CAPACITY_MAH;
    BatteryState {
        voltage_v: f64::from(cells) * (3.5 + 0.7 * remaining),
        current_a: Some(battery_current_a(thrust_total_n)),
        remaining: Some(remaining),
        consumed_mah: Some(consumed_mah),
        cells,
    }
}

//! Where the wall time of an in-process flight goes: a lap timer over the stages of each tick
//! (physics, sensors, setpoint stream, vehicle), switched on by `InprocConfig::profile` (the
//! clock reads cost about 5 % of a tick, so flights are not timed by default).

use std::time::Instant;

/// Wall time spent in each stage of the loop [s].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageTimes {
    /// Physics steps (rigid body, rotors, servos, IMU accumulation, mocap).
    pub physics_s: f64,
    /// Sensor sampling (IMU noise, magnetometer, barometer, GPS, mocap delivery).
    pub sensors_s: f64,
    /// Setpoint stream: reference evaluation, latency bridge, heartbeat.
    pub setpoint_s: f64,
    /// The vehicle's tick: input conversion, estimator, commander, guidance, controller,
    /// allocation, output conversion.
    pub vehicle_s: f64,
    /// Everything else: log rows, phase checks, scoring.
    pub other_s: f64,
}

impl StageTimes {
    /// Sum of two profiles.
    pub fn add(&self, o: &StageTimes) -> StageTimes {
        StageTimes {
            physics_s: self.physics_s + o.physics_s,
            sensors_s: self.sensors_s + o.sensors_s,
            setpoint_s: self.setpoint_s + o.setpoint_s,
            vehicle_s: self.vehicle_s + o.vehicle_s,
            other_s: self.other_s + o.other_s,
        }
    }

    /// The stages as (name, seconds), in loop order.
    pub fn named(&self) -> [(&'static str, f64); 5] {
        [
            ("physics", self.physics_s),
            ("sensors", self.sensors_s),
            ("setpoint", self.setpoint_s),
            ("vehicle", self.vehicle_s),
            ("other", self.other_s),
        ]
    }
}

/// Lap timer over the stages of one tick.
pub(super) struct Laps {
    last: Instant,
}

impl Laps {
    pub(super) fn start(on: bool) -> Option<Self> {
        on.then(|| Self {
            last: Instant::now(),
        })
    }

    pub(super) fn lap(laps: &mut Option<Self>, slot: &mut f64) {
        if let Some(l) = laps {
            let now = Instant::now();
            *slot += now.duration_since(l.last).as_secs_f64();
            l.last = now;
        }
    }
}

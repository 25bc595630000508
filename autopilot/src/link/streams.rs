//! Telemetry stream scheduling per link, at PX4's default rates (mavlink_compat.md §8.2,
//! `PX4:src/modules/mavlink/mavlink_main.cpp:1379-1530` and the SITL overrides in
//! `px4-rc.mavlink`), changed by SET_MESSAGE_INTERVAL. Times are vehicle (sim) time.

/// Message ids the links can produce as streams.
pub mod id {
    use mavlink_ext::MessageData;

    /// HEARTBEAT.
    pub const HEARTBEAT: u32 = 0;
    /// SYS_STATUS.
    pub const SYS_STATUS: u32 = 1;
    /// SYSTEM_TIME.
    pub const SYSTEM_TIME: u32 = 2;
    /// GPS_RAW_INT.
    pub const GPS_RAW_INT: u32 = 24;
    /// ATTITUDE.
    pub const ATTITUDE: u32 = 30;
    /// ATTITUDE_QUATERNION.
    pub const ATTITUDE_QUATERNION: u32 = 31;
    /// LOCAL_POSITION_NED.
    pub const LOCAL_POSITION_NED: u32 = 32;
    /// GLOBAL_POSITION_INT.
    pub const GLOBAL_POSITION_INT: u32 = 33;
    /// SERVO_OUTPUT_RAW.
    pub const SERVO_OUTPUT_RAW: u32 = 36;
    /// MISSION_CURRENT.
    pub const MISSION_CURRENT: u32 = 42;
    /// VFR_HUD.
    pub const VFR_HUD: u32 = 74;
    /// ATTITUDE_TARGET.
    pub const ATTITUDE_TARGET: u32 = 83;
    /// POSITION_TARGET_LOCAL_NED.
    pub const POSITION_TARGET_LOCAL_NED: u32 = 85;
    /// HIGHRES_IMU.
    pub const HIGHRES_IMU: u32 = 105;
    /// BATTERY_STATUS.
    pub const BATTERY_STATUS: u32 = 147;
    /// AUTOPILOT_VERSION (on request only).
    pub const AUTOPILOT_VERSION: u32 = 148;
    /// HOME_POSITION.
    pub const HOME_POSITION: u32 = 242;
    /// EXTENDED_SYS_STATE.
    pub const EXTENDED_SYS_STATE: u32 = 245;
    /// PROTOCOL_VERSION (on request only).
    pub const PROTOCOL_VERSION: u32 = 300;
    /// AIRBALL_ACTUATOR_STATUS.
    pub const AIRBALL_ACTUATOR_STATUS: u32 = mavlink_ext::airball::AIRBALL_ACTUATOR_STATUS_DATA::ID;
    /// AIRBALL_CONTROLLER_STATUS.
    pub const AIRBALL_CONTROLLER_STATUS: u32 =
        mavlink_ext::airball::AIRBALL_CONTROLLER_STATUS_DATA::ID;
    /// AIRBALL_POSE_SETPOINT (received, not streamed).
    pub const AIRBALL_POSE_SETPOINT: u32 = mavlink_ext::airball::AIRBALL_POSE_SETPOINT_DATA::ID;
}

/// The rate profile of a link (PX4 mavlink mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    /// Ground station link: PX4 "normal" mode with the SITL overrides (50 Hz attitude/position).
    Gcs,
    /// API/offboard link: PX4 "onboard" mode.
    Onboard,
}

/// Default rate [Hz] of each stream for each profile (0 = off unless requested).
const DEFAULTS: &[(u32, f64, f64)] = &[
    // (id, GCS SITL Hz, onboard Hz)
    (id::HEARTBEAT, 1.0, 1.0),
    (id::SYS_STATUS, 1.0, 5.0),
    (id::EXTENDED_SYS_STATE, 1.0, 5.0),
    (id::ATTITUDE, 50.0, 100.0),
    (id::ATTITUDE_QUATERNION, 50.0, 50.0),
    (id::ATTITUDE_TARGET, 50.0, 10.0),
    (id::GLOBAL_POSITION_INT, 50.0, 50.0),
    (id::LOCAL_POSITION_NED, 50.0, 30.0),
    (id::POSITION_TARGET_LOCAL_NED, 50.0, 10.0),
    // PX4 onboard: "unlimited", i.e. every GPS fix; the simulated GPS runs at 10 Hz.
    (id::GPS_RAW_INT, 5.0, 10.0),
    (id::HOME_POSITION, 0.5, 0.5),
    (id::BATTERY_STATUS, 0.5, 0.5),
    (id::VFR_HUD, 4.0, 10.0),
    (id::SERVO_OUTPUT_RAW, 50.0, 10.0),
    (id::HIGHRES_IMU, 0.0, 50.0),
    (id::SYSTEM_TIME, 1.0, 1.0),
    (id::MISSION_CURRENT, 1.0, 1.0),
    (id::AIRBALL_ACTUATOR_STATUS, 10.0, 50.0),
    (id::AIRBALL_CONTROLLER_STATUS, 10.0, 50.0),
];

/// Is `msg_id` one of the streams (any profile)?
pub fn is_stream(msg_id: u32) -> bool {
    DEFAULTS.iter().any(|&(id, _, _)| id == msg_id)
}

fn hz_to_us(hz: f64) -> Option<u64> {
    (hz > 0.0).then(|| (1e6 / hz).round() as u64)
}

#[derive(Debug, Clone, Copy)]
struct Stream {
    id: u32,
    default_us: Option<u64>,
    interval_us: Option<u64>,
    next_due_us: u64,
}

/// Why SET_MESSAGE_INTERVAL was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntervalError {
    /// Not a stream this vehicle produces (ACK FAILED, as PX4).
    UnknownMessage,
    /// Interval below −1 or not finite (ACK DENIED).
    BadInterval,
}

/// The streams of one link.
#[derive(Debug, Clone)]
pub struct StreamTable {
    streams: Vec<Stream>,
}

impl StreamTable {
    /// PX4's defaults for `kind`. Every stream is due at once, so a client sees a HEARTBEAT
    /// (and the rest) on the first poll.
    pub fn new(kind: LinkKind) -> Self {
        let streams = DEFAULTS
            .iter()
            .map(|&(id, gcs, onboard)| {
                let us = hz_to_us(if kind == LinkKind::Gcs { gcs } else { onboard });
                Stream {
                    id,
                    default_us: us,
                    interval_us: us,
                    next_due_us: 0,
                }
            })
            .collect();
        Self { streams }
    }

    /// Can `id` be streamed?
    pub fn knows(&self, id: u32) -> bool {
        self.streams.iter().any(|s| s.id == id)
    }

    /// Current interval of `id` [µs]: `Some(None)` when off, `None` if unknown.
    pub fn interval_us(&self, id: u32) -> Option<Option<u64>> {
        self.streams
            .iter()
            .find(|s| s.id == id)
            .map(|s| s.interval_us)
    }

    /// SET_MESSAGE_INTERVAL semantics: −1 off, 0 default, > 0 interval [µs].
    pub fn set_interval(
        &mut self,
        now_us: u64,
        id: u32,
        interval_us: f64,
    ) -> Result<(), IntervalError> {
        let s = self
            .streams
            .iter_mut()
            .find(|s| s.id == id)
            .ok_or(IntervalError::UnknownMessage)?;
        if !interval_us.is_finite() || interval_us < -1.0 {
            return Err(IntervalError::BadInterval);
        }
        s.interval_us = if interval_us == -1.0 {
            None
        } else if interval_us == 0.0 {
            s.default_us
        } else if interval_us < 0.0 {
            return Err(IntervalError::BadInterval);
        } else {
            Some((interval_us as u64).max(1))
        };
        // The new rate takes effect now (the first message goes out on the next poll).
        s.next_due_us = now_us;
        Ok(())
    }

    /// Ids due at `now_us`, in table order; each is rescheduled one interval later (or one
    /// interval after `now_us` when the loop fell behind, so no bursts of catch-up).
    pub fn take_due(&mut self, now_us: u64, due: &mut Vec<u32>) {
        due.clear();
        for s in &mut self.streams {
            let Some(iv) = s.interval_us else { continue };
            if s.next_due_us > now_us.saturating_add(iv) {
                // Due more than one interval ahead: the clock went back (a restarted plant
                // restarts the vehicle clock); send now rather than fall silent until it
                // passes the old time.
                s.next_due_us = now_us;
            }
            if now_us >= s.next_due_us {
                due.push(s.id);
                let next = s.next_due_us.saturating_add(iv);
                s.next_due_us = if next > now_us {
                    next
                } else {
                    now_us.saturating_add(iv)
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(t: &mut StreamTable, id: u32, from: u64, to: u64, step: u64) -> usize {
        let mut due = Vec::new();
        let mut n = 0;
        let mut now = from;
        while now < to {
            t.take_due(now, &mut due);
            n += due.iter().filter(|&&d| d == id).count();
            now += step;
        }
        n
    }

    #[test]
    fn streams_go_on_when_the_clock_goes_back() {
        let mut t = StreamTable::new(LinkKind::Gcs);
        assert_eq!(count(&mut t, id::HEARTBEAT, 0, 100_000_000, 4_000), 100);
        // A restarted plant: the clock starts again from 0; 1 Hz at once, not after 100 s.
        assert_eq!(count(&mut t, id::HEARTBEAT, 0, 5_000_000, 4_000), 5);
    }

    #[test]
    fn default_rates_and_interval_changes() {
        let mut t = StreamTable::new(LinkKind::Gcs);
        // 10 s at a 250 Hz poll.
        assert_eq!(count(&mut t, id::HEARTBEAT, 0, 10_000_000, 4_000), 10);
        let mut t = StreamTable::new(LinkKind::Gcs);
        assert_eq!(count(&mut t, id::ATTITUDE, 0, 1_000_000, 4_000), 50);
        t.set_interval(1_000_000, id::ATTITUDE, 100_000.0).unwrap();
        assert_eq!(count(&mut t, id::ATTITUDE, 1_000_000, 2_000_000, 4_000), 10);
        t.set_interval(2_000_000, id::ATTITUDE, -1.0).unwrap();
        assert_eq!(count(&mut t, id::ATTITUDE, 2_000_000, 3_000_000, 4_000), 0);
        t.set_interval(3_000_000, id::ATTITUDE, 0.0).unwrap();
        assert_eq!(count(&mut t, id::ATTITUDE, 3_000_000, 4_000_000, 4_000), 50);
        assert_eq!(
            t.set_interval(0, 9999, 1.0),
            Err(IntervalError::UnknownMessage)
        );
        assert_eq!(
            t.set_interval(0, id::ATTITUDE, -2.0),
            Err(IntervalError::BadInterval)
        );
        assert_eq!(t.interval_us(id::HIGHRES_IMU), Some(None));
    }
}

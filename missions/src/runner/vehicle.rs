//! What the ground station knows about the vehicle from its telemetry, and the PX4 custom mode
//! encoding (reference/mavlink_compat.md: `custom_mode = main << 16 | sub << 24`).

use mavlink_ext::airball::{MavMessage, MavModeFlag};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::report::ROTORS;

/// PX4 main and sub modes used by the runner.
pub mod px4 {
    /// Main mode AUTO.
    pub const MAIN_AUTO: u8 = 4;
    /// Main mode OFFBOARD.
    pub const MAIN_OFFBOARD: u8 = 6;
    /// AUTO sub mode TAKEOFF.
    pub const SUB_TAKEOFF: u8 = 2;
    /// AUTO sub mode LOITER (Hold).
    pub const SUB_LOITER: u8 = 3;
    /// AUTO sub mode LAND.
    pub const SUB_LAND: u8 = 6;

    /// HEARTBEAT `custom_mode` of a (main, sub) mode.
    pub fn custom_mode(main: u8, sub: u8) -> u32 {
        u32::from(main) << 16 | u32::from(sub) << 24
    }

    /// (main, sub) of a HEARTBEAT `custom_mode`.
    pub fn decode(custom_mode: u32) -> (u8, u8) {
        (
            ((custom_mode >> 16) & 0xFF) as u8,
            ((custom_mode >> 24) & 0xFF) as u8,
        )
    }

    /// A readable name of a `custom_mode` (as QGroundControl shows PX4 modes).
    pub fn name(custom_mode: u32) -> String {
        let (main, sub) = decode(custom_mode);
        let s = match (main, sub) {
            (1, _) => "MANUAL",
            (2, _) => "ALTCTL",
            (3, _) => "POSCTL",
            (4, 1) => "AUTO.READY",
            (4, 2) => "AUTO.TAKEOFF",
            (4, 3) => "AUTO.LOITER",
            (4, 4) => "AUTO.MISSION",
            (4, 5) => "AUTO.RTL",
            (4, 6) => "AUTO.LAND",
            (5, _) => "ACRO",
            (6, _) => "OFFBOARD",
            (7, _) => "STABILIZED",
            _ => return format!("mode {main}.{sub}"),
        };
        s.to_string()
    }
}

/// Rotor state from AIRBALL_ACTUATOR_STATUS (measured values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuators {
    /// Vehicle time [µs].
    pub time_us: u64,
    /// Rotor thrust [N].
    pub thrust_n: [f64; ROTORS],
    /// Rotor speed [RPM].
    pub rpm: [f64; ROTORS],
    /// Shaft angle [rad].
    pub shaft_rad: [f64; ROTORS],
}

impl Actuators {
    /// From an AIRBALL_ACTUATOR_STATUS message (`None` for other messages).
    pub fn from_message(msg: &MavMessage) -> Option<Self> {
        let MavMessage::AIRBALL_ACTUATOR_STATUS(m) = msg else {
            return None;
        };
        let f = |a: [f32; 6]| a.map(f64::from);
        Some(Self {
            time_us: m.time_usec,
            thrust_n: f(m.thrust_meas),
            rpm: f(m.rpm_meas),
            shaft_rad: f(m.shaft_meas),
        })
    }
}

/// The last heartbeat of the autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Heartbeat {
    /// PX4 custom mode.
    pub custom_mode: u32,
    /// Armed flag of `base_mode`.
    pub armed: bool,
    /// Vehicle time when it arrived [µs] (`None` if the clock was unknown).
    pub at_us: Option<u64>,
}

/// Telemetry state of the autopilot (one system, component 1).
#[derive(Debug, Clone, Default)]
pub struct VehicleState {
    /// Last heartbeat.
    pub heartbeat: Option<Heartbeat>,
    /// Last local position: (vehicle time [µs], position [m], velocity [m/s]), local NED.
    pub local_position: Option<(u64, Vector3<f64>, Vector3<f64>)>,
    /// Last attitude estimate: (vehicle time [µs], FRD → NED).
    pub attitude: Option<(u64, UnitQuaternion<f64>)>,
    /// Last actuator status.
    pub actuators: Option<Actuators>,
    /// Status texts received, oldest first (the last few).
    pub status_texts: Vec<String>,
}

/// How many status texts are kept for error messages.
const STATUS_TEXTS_KEPT: usize = 20;

impl VehicleState {
    /// Update from one message of the autopilot; `now_us` = vehicle clock after it.
    pub fn update(&mut self, msg: &MavMessage, now_us: Option<u64>) {
        match msg {
            MavMessage::HEARTBEAT(m) => {
                self.heartbeat = Some(Heartbeat {
                    custom_mode: m.custom_mode,
                    armed: m
                        .base_mode
                        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                    at_us: now_us,
                });
            }
            MavMessage::LOCAL_POSITION_NED(m) => {
                let v = |a: f32, b: f32, c: f32| Vector3::new(a.into(), b.into(), c.into());
                self.local_position = Some((
                    u64::from(m.time_boot_ms) * 1000,
                    v(m.x, m.y, m.z),
                    v(m.vx, m.vy, m.vz),
                ));
            }
            MavMessage::ATTITUDE_QUATERNION(m) => {
                let q: Quaternion<f64> =
                    Quaternion::new(m.q1.into(), m.q2.into(), m.q3.into(), m.q4.into());
                if q.norm().is_finite() && q.norm() > 0.5 {
                    self.attitude = Some((
                        u64::from(m.time_boot_ms) * 1000,
                        UnitQuaternion::from_quaternion(q),
                    ));
                }
            }
            MavMessage::AIRBALL_ACTUATOR_STATUS(_) => {
                self.actuators = Actuators::from_message(msg);
            }
            MavMessage::STATUSTEXT(m) => {
                let text = m
                    .text
                    .to_str()
                    .unwrap_or("<not UTF-8>")
                    .trim_end_matches('\0');
                if self.status_texts.len() == STATUS_TEXTS_KEPT {
                    self.status_texts.remove(0);
                }
                self.status_texts.push(text.to_string());
            }
            _ => {}
        }
    }

    /// Armed, as the last heartbeat says.
    pub fn armed(&self) -> bool {
        self.heartbeat.is_some_and(|h| h.armed)
    }

    /// The last status texts joined for an error message (empty if none).
    pub fn recent_texts(&self) -> String {
        if self.status_texts.is_empty() {
            String::new()
        } else {
            format!(" (autopilot said: {})", self.status_texts.join(" | "))
        }
    }
}

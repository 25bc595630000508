//! Flight parameters, errors and counters.

use crate::runner::takeoff::TakeoffConfig;

/// Flight parameters (times in vehicle sim time unless they say wall).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightConfig {
    /// Autopilot system id (1 + instance).
    pub target_system: u8,
    /// Autopilot component id (1).
    pub target_component: u8,
    /// Take-off geometry and timing.
    pub takeoff: TakeoffConfig,
    /// Setpoints per second of sim time (default 50).
    pub setpoint_rate_hz: f64,
    /// Setpoint stamp ahead of the vehicle clock [s] (default 0.01).
    pub lookahead_s: f64,
    /// Rate asked for LOCAL_POSITION_NED, ATTITUDE_QUATERNION, AIRBALL_ACTUATOR_STATUS [Hz]
    /// (default 50).
    pub telemetry_rate_hz: f64,
    /// Largest CSV row rate [Hz of sim time] (default 50 = every truth sample).
    pub log_rate_hz: f64,
    /// Setpoint stream before OFFBOARD is asked for [s] (default 1).
    pub prestream_s: f64,
    /// Logging goes on this long past the mission end [s] (default 0.5).
    pub tail_s: f64,
    /// Farthest the captured hover point may lie from the commanded one [m] (default 0.5).
    pub hover_reach_m: f64,
    /// Time to get OFFBOARD and armed [s] (default 30).
    pub engage_timeout_s: f64,
    /// Time from the land command to the disarm before disarming by command [s] (default 60).
    pub land_timeout_s: f64,
    /// Wall time for the first heartbeat, telemetry and truth [s] (default 30).
    pub connect_timeout_wall_s: f64,
    /// Wall time without the vehicle clock advancing that ends the flight [s] (default 10).
    pub stall_timeout_wall_s: f64,
    /// Wall time to wait for a COMMAND_ACK before resending [s] (default 1).
    pub ack_timeout_wall_s: f64,
    /// With a lockstep gate: how far the vehicle may run past the clock at our last setpoint
    /// [s of sim time] (default 0.1: five setpoint intervals, inside the autopilot's 0.2 s
    /// extrapolation window).
    pub gate_lead_s: f64,
}

impl FlightConfig {
    /// Defaults for the autopilot of system `target_system`.
    pub fn new(target_system: u8) -> Self {
        Self {
            target_system,
            target_component: 1,
            takeoff: TakeoffConfig::default(),
            setpoint_rate_hz: 50.0,
            lookahead_s: 0.01,
            telemetry_rate_hz: 50.0,
            log_rate_hz: 50.0,
            prestream_s: 1.0,
            tail_s: 0.5,
            hover_reach_m: 0.5,
            engage_timeout_s: 30.0,
            land_timeout_s: 60.0,
            connect_timeout_wall_s: 30.0,
            stall_timeout_wall_s: 10.0,
            ack_timeout_wall_s: 1.0,
            gate_lead_s: 0.03,
        }
    }
}

/// Why a flight ended early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlightError {
    /// Ctrl-C (or SIGTERM).
    #[error("interrupted")]
    Interrupted,
    /// A child process died, or another check of the caller failed.
    #[error("{0}")]
    External(String),
    /// Something did not arrive in time (heartbeat, telemetry, truth, clock).
    #[error("{0}")]
    Timeout(String),
    /// The vehicle refused, misbehaved or failed in flight; it was landed.
    #[error("{0}")]
    Aborted(String),
    /// A log file could not be written.
    #[error("log: {0}")]
    Log(String),
}

/// Counters and measurements of a flight (for `run.json` and the pacing report).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FlightStats {
    /// API frames received (all, decoded or not).
    pub api_frames_rx: u64,
    /// API frames that did not decode (unknown id, bad enum value).
    pub api_frames_undecoded: u64,
    /// API frames sent.
    pub api_frames_tx: u64,
    /// API sends that failed (the autopilot's port not yet bound).
    pub api_send_errors: u64,
    /// Ground-truth frames received.
    pub truth_frames_rx: u64,
    /// Pose setpoints sent.
    pub setpoints_sent: u64,
    /// CSV rows written.
    pub rows_logged: u64,
    /// Largest gap between setpoints sent during the mission [s of sim time]: the autopilot's
    /// offboard-loss timeout (1 s) must never see one near it.
    pub max_setpoint_gap_s: f64,
    /// Largest wall time between two turns of the flight loop [ms] (it waits at most 2 ms for
    /// a datagram; more means the process was not scheduled while the simulator ran on).
    pub max_tick_gap_ms: f64,
    /// Mission sim time flown [s].
    pub mission_sim_s: f64,
    /// Wall time of the mission [s].
    pub mission_wall_s: f64,
    /// Achieved speed during the mission (sim / wall).
    pub mission_speed: f64,
    /// Wall time of the whole flight, connect to disarm [s].
    pub flight_wall_s: f64,
    /// Vehicle clock at the end of the flight [s].
    pub flight_sim_s: f64,
    /// Vehicle time at the mission start [µs].
    pub t0_us: Option<u64>,
    /// Mission origin (the captured hover point less the mission's initial position) [m],
    /// local NED.
    pub origin_local_ned_m: Option<[f64; 3]>,
    /// Local frame minus simulator frame at the hover point [m] (added to the truth in the log).
    pub frame_offset_ned_m: Option<[f64; 3]>,
    /// Warnings (refused message intervals, missing data).
    pub warnings: Vec<String>,
}

//! [`PlantLink`]: one lockstep connection to the simulator or I/O board.

use std::cell::Cell;
use std::convert::Infallible;
use std::io::{BufWriter, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use mavlink_ext::airball::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, HIL_GPS_DATA, HIL_SENSOR_DATA, HIL_STATE_QUATERNION_DATA,
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType,
};
use mavlink_ext::{
    Dialect, MavHeader, MavlinkReader, MavlinkVersion, Message,
    error::{MessageReadError, ParserError},
    write_v2_msg,
};
use serialport::TTYPort;

use super::PlantError;
use super::convert;
use super::geo::Home;
use super::spec::PlantSpec;
use super::transport::{self, LinkReader, LinkWriter, OpenOptions};
use crate::link::{PlantAck, PlantCommand};
use crate::types::{ActuatorFeedback, ActuatorOutputs, GpsSample, MocapSample, SensorInputs};

/// HIL_STATE_QUATERNION message id, for SET_MESSAGE_INTERVAL.
const HIL_STATE_QUATERNION_ID: f32 = 115.0;
/// Ground-truth interval requested when asked for [µs] (as PX4 asks).
const GROUND_TRUTH_INTERVAL_US: f32 = 5000.0;
/// Read-ahead buffer [bytes]: several frames of the largest lockstep burst.
const READ_BUFFER: usize = 4096;
/// Most simulator COMMAND_ACKs kept between two [`PlantLink::take_acks`].
const MAX_ACKS: usize = 16;
/// Write buffer [bytes]: one actuator message plus a heartbeat with room to spare.
const WRITE_BUFFER: usize = 512;

/// Plant link settings. All durations are wall time (the link waits on the OS); sim-time
/// intervals carry `_us`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantLinkConfig {
    /// Our MAVLink system id (1 + instance).
    pub system_id: u8,
    /// Our component id (1, the autopilot).
    pub component_id: u8,
    /// Home, the origin of local NED for HIL_GPS.
    pub home: Home,
    /// Give up connecting after this long; `None` retries forever. Default 60 s.
    pub connect_timeout: Option<Duration>,
    /// Pause between connection attempts. Default 50 ms.
    pub connect_retry: Duration,
    /// `recv_frame` returns [`PlantError::Timeout`] after this long without data; `None`
    /// blocks forever. Default 1 s.
    pub recv_timeout: Option<Duration>,
    /// Spin on non-blocking TCP reads this long before blocking (0 disables), adaptively: only
    /// while the last wait ended within it (`transport`). Default 0: with the simulator, the
    /// autopilot and a ground station on two cores, spinning sides take the core the others
    /// need (measured with `missions/benches/e2e_mavlink.rs`: 136× real time blocking, 45×
    /// with 50 µs spins on both sides); a lone pair on idle cores may gain.
    pub spin: Duration,
    /// Ask the simulator for HIL_STATE_QUATERNION ground truth (not needed to fly). Default off.
    pub request_ground_truth: bool,
    /// HEARTBEAT interval in sim time [µs], sent along with actuator outputs. Default 1 s.
    pub heartbeat_interval_us: u64,
    /// GPS accuracy assumed when HIL_GPS reports it unknown [m]. Default 1 m.
    pub gps_unknown_acc_m: f64,
}

impl Default for PlantLinkConfig {
    fn default() -> Self {
        Self::for_instance(0)
    }
}

impl PlantLinkConfig {
    /// Defaults for SITL instance `instance` (system id 1 + instance).
    pub fn for_instance(instance: u8) -> Self {
        Self {
            system_id: instance.saturating_add(1),
            component_id: 1,
            home: Home::default(),
            connect_timeout: Some(Duration::from_secs(60)),
            connect_retry: Duration::from_millis(50),
            recv_timeout: Some(Duration::from_secs(1)),
            spin: Duration::ZERO,
            request_ground_truth: false,
            heartbeat_interval_us: 1_000_000,
            gps_unknown_acc_m: 1.0,
        }
    }

    fn open_options(&self) -> OpenOptions {
        OpenOptions {
            connect_timeout: self.connect_timeout,
            connect_retry: self.connect_retry,
            recv_timeout: self.recv_timeout,
            spin: self.spin,
        }
    }
}

/// Link statistics since the link was created (not reset by `reconnect`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlantCounters {
    /// Frames delivered by `recv_frame`.
    pub frames: u64,
    /// MAVLink messages decoded.
    pub messages: u64,
    /// Byte sequences rejected as frames (bad CRC, unknown message id, unsupported flags).
    /// One corrupted frame can count more than once while the decoder resynchronises.
    pub malformed: u64,
    /// CRC-valid frames whose payload did not decode (e.g. an unknown enum value).
    pub parse_errors: u64,
    /// Valid messages the link does not use (HEARTBEAT, other sensors, HIL_SENSOR id ≠ 0...).
    pub ignored: u64,
    /// HIL_SENSOR frames refused for non-finite values ([`PlantError::InvalidFrame`]).
    pub refused_frames: u64,
    /// GPS / mocap / actuator samples dropped (no fix, wrong frame, non-finite values).
    pub refused_samples: u64,
    /// HIL_SENSOR times that went backwards (a simulator reset).
    pub time_regressions: u64,
    /// Receive timeouts.
    pub timeouts: u64,
    /// HIL_ACTUATOR_CONTROLS sent.
    pub sent: u64,
    /// Successful reconnects.
    pub reconnects: u64,
}

/// Counts frame candidates and decodes, so that rejected candidates can be counted although
/// the decoder skips them silently: every complete candidate asks for its CRC extra byte once,
/// and only CRC-valid ones are decoded.
#[derive(Default)]
struct CountingDialect {
    candidates: Cell<u64>,
    decoded: Cell<u64>,
}

impl Dialect for CountingDialect {
    type Message = MavMessage;
    type EncodeError = Infallible;

    fn message_id(&self, message: &MavMessage) -> u32 {
        message.message_id()
    }

    fn extra_crc(&self, message_id: u32) -> Option<u8> {
        self.candidates.set(self.candidates.get() + 1);
        Some(MavMessage::extra_crc(message_id))
    }

    fn decode(
        &self,
        version: MavlinkVersion,
        message_id: u32,
        payload: &[u8],
    ) -> Result<MavMessage, ParserError> {
        self.decoded.set(self.decoded.get() + 1);
        MavMessage::parse(version, message_id, payload)
    }

    fn encode(
        &self,
        version: MavlinkVersion,
        message: &MavMessage,
        payload: &mut [u8],
    ) -> Result<usize, Infallible> {
        Ok(message.ser(version, payload))
    }
}

/// The samples gathered since the last HIL_SENSOR.
#[derive(Default)]
struct Pending {
    gps: Option<HIL_GPS_DATA>,
    mocap: Option<MocapSample>,
    actuators: Option<ActuatorFeedback>,
}

/// A lockstep link to the plant.
pub struct PlantLink {
    cfg: PlantLinkConfig,
    spec: Option<PlantSpec>,
    reader: MavlinkReader<LinkReader>,
    writer: BufWriter<LinkWriter>,
    dialect: CountingDialect,
    pending: Pending,
    counters: PlantCounters,
    sequence: u8,
    last_frame_wall: Option<Instant>,
    last_frame_time_us: Option<u64>,
    next_heartbeat_us: u64,
    truth: Option<HIL_STATE_QUATERNION_DATA>,
    /// The simulator's COMMAND_ACKs to forwarded commands, oldest first.
    acks: Vec<PlantAck>,
}

impl PlantLink {
    /// Open the plant a spec names (TCP: retry until the simulator listens) and say hello.
    pub fn connect(spec: PlantSpec, cfg: PlantLinkConfig) -> Result<Self, PlantError> {
        let (r, w) = transport::open(&spec, &cfg.open_options())?;
        Self::start(Some(spec), r, w, cfg)
    }

    /// Use an already connected TCP stream (tests, embedding). Cannot reconnect by itself.
    pub fn from_tcp_stream(stream: TcpStream, cfg: PlantLinkConfig) -> Result<Self, PlantError> {
        let (r, w) = transport::tcp_halves(stream, &cfg.open_options()).map_err(|e| {
            PlantError::Connect {
                spec: "tcp stream".into(),
                reason: e.to_string(),
            }
        })?;
        Self::start(None, r, w, cfg)
    }

    /// Use an already open serial port (e.g. one end of a pty pair). Cannot reconnect by itself.
    pub fn from_serial_port(port: TTYPort, cfg: PlantLinkConfig) -> Result<Self, PlantError> {
        let (r, w) = transport::serial_halves(port, &cfg.open_options()).map_err(|e| {
            PlantError::Connect {
                spec: "serial port".into(),
                reason: e.to_string(),
            }
        })?;
        Self::start(None, r, w, cfg)
    }

    fn start(
        spec: Option<PlantSpec>,
        r: LinkReader,
        w: LinkWriter,
        cfg: PlantLinkConfig,
    ) -> Result<Self, PlantError> {
        let mut link = Self {
            cfg,
            spec,
            reader: MavlinkReader::with_capacity(READ_BUFFER, r),
            writer: BufWriter::with_capacity(WRITE_BUFFER, w),
            dialect: CountingDialect::default(),
            pending: Pending::default(),
            counters: PlantCounters::default(),
            sequence: 0,
            last_frame_wall: None,
            last_frame_time_us: None,
            next_heartbeat_us: 0,
            truth: None,
            acks: Vec::new(),
        };
        link.hello()?;
        Ok(link)
    }

    /// HEARTBEAT first (it starts the simulator's sensor stream), then the optional
    /// ground-truth request.
    fn hello(&mut self) -> Result<(), PlantError> {
        self.queue(&heartbeat())?;
        if self.cfg.request_ground_truth {
            self.queue(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                param1: HIL_STATE_QUATERNION_ID,
                param2: GROUND_TRUTH_INTERVAL_US,
                ..Default::default()
            }))?;
        }
        self.flush()
    }

    /// Read until HIL_SENSOR closes a frame and return the frame's samples.
    ///
    /// Non-finite IMU values (or magnetometer / barometer values flagged as updated) refuse the
    /// whole frame with [`PlantError::InvalidFrame`]; a bad GPS, mocap or actuator sample is
    /// dropped alone. Unknown and malformed messages are skipped and counted.
    pub fn recv_frame(&mut self) -> Result<SensorInputs, PlantError> {
        loop {
            let msg = match self.reader.read_any_message_with_dialect(&self.dialect) {
                Ok((_, msg)) => msg,
                Err(MessageReadError::Parse(_)) => {
                    self.counters.parse_errors += 1;
                    continue;
                }
                Err(MessageReadError::Io(e)) => {
                    return Err(match e.kind() {
                        std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock => {
                            self.counters.timeouts += 1;
                            PlantError::Timeout
                        }
                        _ => PlantError::Disconnected(e.to_string()),
                    });
                }
            };
            self.counters.messages += 1;
            match msg {
                MavMessage::HIL_SENSOR(m) if m.id == 0 => return self.close_frame(&m),
                MavMessage::HIL_GPS(m) => self.pending.gps = Some(m),
                MavMessage::ODOMETRY(m) => match convert::from_odometry(&m) {
                    Some(s) => self.pending.mocap = Some(s),
                    None => self.counters.refused_samples += 1,
                },
                MavMessage::AIRBALL_ACTUATOR_STATUS(m) => match convert::from_actuator_status(&m) {
                    Some(fb) => self.pending.actuators = Some(fb),
                    None => self.counters.refused_samples += 1,
                },
                MavMessage::HIL_STATE_QUATERNION(m) => self.truth = Some(m),
                MavMessage::COMMAND_ACK(m) if self.acks.len() < MAX_ACKS => {
                    self.acks.push(PlantAck {
                        command: m.command as u16,
                        result: m.result as u8,
                    });
                }
                _ => self.counters.ignored += 1,
            }
        }
    }

    fn close_frame(&mut self, m: &HIL_SENSOR_DATA) -> Result<SensorInputs, PlantError> {
        let pending = std::mem::take(&mut self.pending);
        let time_us = m.time_usec;
        if self.last_frame_time_us.is_some_and(|t| time_us < t) {
            self.counters.time_regressions += 1;
        }
        let Some(s) = convert::from_hil_sensor(m) else {
            self.counters.refused_frames += 1;
            return Err(PlantError::InvalidFrame { time_us });
        };
        let gps: Option<GpsSample> = pending.gps.and_then(|g| {
            let s = convert::from_hil_gps(&g, &self.cfg.home, time_us, self.cfg.gps_unknown_acc_m);
            if s.is_none() {
                self.counters.refused_samples += 1;
            }
            s
        });
        self.counters.frames += 1;
        self.last_frame_wall = Some(Instant::now());
        self.last_frame_time_us = Some(time_us);
        Ok(SensorInputs {
            imu: s.imu,
            mocap: pending.mocap,
            gps,
            mag: s.mag,
            baro: s.baro,
            actuators: pending.actuators,
        })
    }

    /// Answer a frame: one HIL_ACTUATOR_CONTROLS (plus a HEARTBEAT when due), one flush.
    pub fn send_actuators(
        &mut self,
        time_us: u64,
        out: &ActuatorOutputs,
    ) -> Result<(), PlantError> {
        let controls = convert::actuator_controls(time_us, out);
        self.queue(&MavMessage::HIL_ACTUATOR_CONTROLS(controls))?;
        if time_us >= self.next_heartbeat_us
            || time_us + self.cfg.heartbeat_interval_us < self.next_heartbeat_us
        {
            self.queue(&heartbeat())?;
            self.next_heartbeat_us = time_us.saturating_add(self.cfg.heartbeat_interval_us);
        }
        self.flush()?;
        self.counters.sent += 1;
        Ok(())
    }

    /// Queue a command for the simulator (MAV_CMD_INJECT_FAILURE, the only one passed on); it
    /// goes out with the next actuator outputs and its COMMAND_ACK comes back in
    /// [`Self::take_acks`]. False for any other command.
    pub fn queue_command(&mut self, cmd: &PlantCommand) -> Result<bool, PlantError> {
        if cmd.command != MavCmd::MAV_CMD_INJECT_FAILURE as u16 {
            return Ok(false);
        }
        let [param1, param2, param3, param4, param5, param6, param7] = cmd.params;
        self.queue(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_INJECT_FAILURE,
            param1,
            param2,
            param3,
            param4,
            param5,
            param6,
            param7,
            ..Default::default()
        }))?;
        Ok(true)
    }

    /// The simulator's COMMAND_ACKs received since the last call.
    pub fn take_acks(&mut self) -> Vec<PlantAck> {
        std::mem::take(&mut self.acks)
    }

    /// Reopen the transport from the spec (TCP: retry until the connect timeout) and say hello
    /// again. Buffered partial frames are discarded.
    pub fn reconnect(&mut self) -> Result<(), PlantError> {
        self.reopen(self.cfg.open_options())
    }

    /// One reconnection attempt that does not wait for the simulator to listen, for a caller
    /// that keeps serving its ground stations between attempts.
    pub fn try_reconnect(&mut self) -> Result<(), PlantError> {
        let mut opts = self.cfg.open_options();
        opts.connect_timeout = Some(std::time::Duration::ZERO);
        self.reopen(opts)
    }

    fn reopen(&mut self, opts: transport::OpenOptions) -> Result<(), PlantError> {
        let spec = self.spec.clone().ok_or(PlantError::NotReconnectable)?;
        let (r, w) = transport::open(&spec, &opts)?;
        self.reader = MavlinkReader::with_capacity(READ_BUFFER, r);
        self.writer = BufWriter::with_capacity(WRITE_BUFFER, w);
        self.pending = Pending::default();
        self.last_frame_time_us = None;
        self.next_heartbeat_us = 0;
        self.hello()?;
        self.counters.reconnects += 1;
        Ok(())
    }

    /// Link statistics (malformed counts folded in from the decoder).
    pub fn counters(&self) -> PlantCounters {
        let mut c = self.counters;
        c.malformed = self
            .dialect
            .candidates
            .get()
            .saturating_sub(self.dialect.decoded.get());
        c
    }

    /// Wall-clock instant of the last frame delivered: the commander's link-loss input.
    pub fn last_frame_wall(&self) -> Option<Instant> {
        self.last_frame_wall
    }

    /// Sim time of the last frame delivered [µs].
    pub fn last_frame_time_us(&self) -> Option<u64> {
        self.last_frame_time_us
    }

    /// The last HIL_STATE_QUATERNION ground truth, if the simulator sends it.
    pub fn ground_truth(&self) -> Option<&HIL_STATE_QUATERNION_DATA> {
        self.truth.as_ref()
    }

    /// The settings in force.
    pub fn config(&self) -> &PlantLinkConfig {
        &self.cfg
    }

    /// The spec the link was opened from (None when built from a stream).
    pub fn spec(&self) -> Option<&PlantSpec> {
        self.spec.as_ref()
    }

    fn queue(&mut self, msg: &MavMessage) -> Result<(), PlantError> {
        let header = MavHeader {
            system_id: u32::from(self.cfg.system_id),
            component_id: self.cfg.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        write_v2_msg(&mut self.writer, header, msg)
            .map(|_| ())
            .map_err(|e| PlantError::Disconnected(e.to_string()))
    }

    fn flush(&mut self) -> Result<(), PlantError> {
        self.writer
            .flush()
            .map_err(|e| PlantError::Disconnected(e.to_string()))
    }
}

/// HEARTBEAT as PX4 sends it to its simulator: autopilot PX4 (12), type hexarotor (13). Every
/// bitflag field is set explicitly (the generated default of `base_mode` is a set flag).
fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_HEXAROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

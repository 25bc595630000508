//! The PX4 simulator MAVLink API server: one autopilot at a time over TCP, in lockstep.
//!
//! Protocol (PX4 user guide "Simulation", Gazebo Classic "Lockstep Sequence"; details in
//! reference/mavlink_compat.md §14.1): the simulator listens on TCP 4560+instance and speaks
//! MAVLink 2 as sysid 1 / compid 200 (MAVLink 1 and 2 accepted in). It *freewheels* (one frame
//! per control period, paced, without waiting) until the first HIL_ACTUATOR_CONTROLS with the
//! lockstep flag; from then on each exchange is: wait for HIL_ACTUATOR_CONTROLS, latch it (all
//! zero unless `mode` has SAFETY_ARMED), step the physics `physics_rate / lockstep_rate`
//! substeps, send the frame. A frame is, in this order:
//!
//! 1. HEARTBEAT (1 Hz of sim time),
//! 2. HIL_GPS (when a fix is due, 10 Hz),
//! 3. ODOMETRY (motion capture, when due, 100 Hz),
//! 4. HIL_STATE_QUATERNION (ground truth, only after SET_MESSAGE_INTERVAL(115), at that interval),
//! 5. AIRBALL_ACTUATOR_STATUS (every frame),
//! 6. HIL_SENSOR, last, because the autopilot takes it as the end of the frame.
//!
//! COMMAND_ACKs go out as soon as the command is read. When commands stop for 0.2 s of sim time
//! while freewheeling, the motors are zeroed (Gazebo's motor timeout). A lockstep wait longer
//! than 1 s of wall time is logged and the simulator keeps waiting, like Gazebo.
//!
//! Connections: before the first autopilot connects the physics holds at t = 0, so every run
//! starts the same. When the autopilot disconnects, the physics *continues* (as PX4 Gazebo
//! does): it freewheels without commands, so the motors stop after 0.2 s and the vehicle falls
//! or rests, paced at the speed factor (real time when `max`: nothing to serve), and the next
//! autopilot to connect is served from where the physics is, starting in freewheel again.
//!
//! Speed (DESIGN §8: the exchange bounds the speed across processes): once lockstep runs, the
//! socket blocks, so a wait for the autopilot is one `read` (plus a busy spin of `spin_us`
//! first when configured, default 0: on two cores shared by three busy processes a spin takes
//! the core the autopilot needs); each frame is encoded into one reused buffer and written with
//! one `write`, and TCP_NODELAY is set. With `gate` (`airball fly`), HIL_SENSOR also waits for
//! the ground station's sim-time allowance ([`gate`]). The summary splits each exchange's wall
//! time into the autopilot's turn and the simulator's turn.

pub mod codec;
pub mod gate;
pub mod ingress;
pub mod limits;
pub mod lockstep;
pub mod messages;
mod session;

use std::fmt;
use std::io;
use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crate::sim::{ActuatorCommand, SensorFrame, Simulator};
use crate::truth::{TruthConfig, TruthStream};
use codec::{FrameParser, FrameWriter, LinkStats};
use gate::{GateStats, SimGate};
use lockstep::{CommandWatchdog, Every, LatencyHistogram, Pacer, Speed};
use messages::HeldSensors;

/// First simulator TCP port; instance `i` listens on this + `i`.
pub const SIM_BASE_PORT: u16 = 4560;
/// The simulator's MAVLink system id (mavlink_compat §14.1).
pub const SIM_SYSTEM_ID: u8 = 1;
/// The simulator's MAVLink component id (mavlink_compat §14.1).
pub const SIM_COMPONENT_ID: u8 = 200;
/// HIL_STATE_QUATERNION message id (the one stream SET_MESSAGE_INTERVAL can switch on).
pub const HIL_STATE_QUATERNION_ID: f32 = 115.0;

/// Server settings. All times are sim time unless named `wall`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServerConfig {
    /// TCP listen address (default 127.0.0.1:4560+instance).
    pub bind: SocketAddr,
    /// Exchange (control) rate [Hz] (default 250, as PX4 SITL); the physics rate must be an
    /// integer multiple.
    pub lockstep_rate_hz: f64,
    /// Sim time pace (default 1× wall time).
    pub speed: Speed,
    /// How long a lockstep wait spins before it blocks [µs of wall time] (default 0: never
    /// spins; measured faster on two shared cores, see `missions/benches/e2e_mavlink.rs`).
    pub spin_us: u64,
    /// Ground-truth UDP stream (default 127.0.0.1:19410+instance at 50 Hz); `None` disables it.
    pub truth: Option<TruthConfig>,
    /// Motors are zeroed after this long without an actuator command [µs] (default 200 000).
    pub command_timeout_us: u64,
    /// A lockstep wait longer than this is logged [ms of wall time] (default 1000).
    pub stall_log_ms: u64,
    /// UTC time of sim time 0 for HIL_GPS [µs since the Unix epoch]; `None` = the wall clock
    /// when the server is created.
    pub utc_at_zero_us: Option<u64>,
    /// Suppress log lines on stderr.
    pub quiet: bool,
    /// A ground station in the lockstep ([`gate`]): HIL_SENSOR waits for its sim-time
    /// allowance; `None` (default) runs without one, as any PX4 simulator. Its socket binds
    /// `bind`'s address.
    pub gate: Option<SocketAddr>,
}

impl ServerConfig {
    /// Defaults for `instance` (ports 4560+i and 19410+i on loopback).
    pub fn for_instance(instance: u16) -> Self {
        let lo = std::net::Ipv4Addr::LOCALHOST;
        Self {
            bind: (lo, SIM_BASE_PORT + instance).into(),
            lockstep_rate_hz: 250.0,
            speed: Speed::Factor(1.0),
            spin_us: 0,
            truth: Some(TruthConfig::loopback(
                (lo, crate::truth::TRUTH_BASE_PORT + instance).into(),
            )),
            command_timeout_us: 200_000,
            stall_log_ms: 1000,
            utc_at_zero_us: None,
            quiet: false,
            gate: None,
        }
    }
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// A setting outside its range ([`limits`]).
    #[error("{0}")]
    Range(bounds::OutOfRange),
    /// The lockstep rate does not divide the physics rate into whole substeps.
    #[error(
        "lockstep rate {lockstep_hz} Hz must be within 10..=10000 Hz and divide the physics \
         rate ({physics_dt_us} µs per step) into a whole number of steps"
    )]
    Rates {
        /// Requested exchange rate [Hz].
        lockstep_hz: f64,
        /// Physics step [µs].
        physics_dt_us: u64,
    },
    /// Binding the TCP listener or the truth socket failed.
    #[error("cannot open {what} {addr}: {source}")]
    Socket {
        /// Which socket.
        what: &'static str,
        /// Address.
        addr: SocketAddr,
        /// Cause.
        source: io::Error,
    },
}

/// What a run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Sim time advanced during the run [s].
    pub sim_time_s: f64,
    /// Wall time of the run [s].
    pub wall_s: f64,
    /// Lockstep exchanges (actuator message in, frame out).
    pub exchanges: u64,
    /// Frames sent while freewheeling.
    pub freewheel_frames: u64,
    /// Freewheel frames dropped because the client did not read.
    pub dropped_frames: u64,
    /// Lockstep replies to frames in flight at the freewheel → lockstep switch (not stepped).
    pub drained_replies: u64,
    /// Lockstep waits longer than the stall threshold.
    pub stalls: u64,
    /// Lockstep replies that answered an older frame than the last one sent (a frame was in
    /// flight: the lockstep ran one period behind); 0 on a healthy link.
    pub stale_replies: u64,
    /// Autopilot connections served.
    pub clients: u64,
    /// What arrived on the TCP link (all connections).
    pub link: LinkStats,
    /// Ground-truth datagrams sent.
    pub truth_sent: u64,
    /// MAV_CMD_INJECT_FAILUREs on the truth socket answered DENIED (no
    /// `--allow-failure-injection`, or a sender off loopback).
    pub injections_denied: u64,
    /// Sim time [s] at which the physics state stopped being finite; the run ended there.
    pub diverged_at_s: Option<f64>,
    /// Lockstep round trips, wall time from a frame written to the autopilot's reply read (the
    /// autopilot's turn: wake-up, control tick, telemetry, reply).
    pub reply_wait: LatencyHistogram,
    /// Wall time from the reply read to the next frame written (the simulator's turn: physics,
    /// sensors, ground truth, gate, encoding, write). When both processes share one CPU, the
    /// autopilot woken by our write may run before the write returns, and part of its turn
    /// shows up here; the sum of the two turns is the exchange either way.
    pub sim_turn: LatencyHistogram,
    /// The ground-station gate, when there is one.
    pub gate: Option<GateStats>,
}

impl Summary {
    /// Sim time per wall time.
    pub fn real_time_factor(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.sim_time_s / self.wall_s
        } else {
            0.0
        }
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "sim time {:.3} s, {} exchanges, wall {:.3} s, real-time factor {:.2}, \
             {} exchanges/s, bad frames {} (crc {}, unknown {}, undecodable {}, truncated {}), \
             junk bytes {}, freewheel frames {}, dropped {}, stalls {}, stale replies {}, \
             clients {}",
            self.sim_time_s,
            self.exchanges,
            self.wall_s,
            self.real_time_factor(),
            if self.wall_s > 0.0 {
                (self.exchanges as f64 / self.wall_s).round()
            } else {
                0.0
            },
            self.link.bad_frames(),
            self.link.crc_errors,
            self.link.unknown_ids,
            self.link.undecodable,
            self.link.truncated,
            self.link.junk_bytes,
            self.freewheel_frames,
            self.dropped_frames,
            self.stalls,
            self.stale_replies,
            self.clients,
        )?;
        if self.reply_wait.count() > 0 {
            write!(
                f,
                ", autopilot turn p50/p90/p99/max {}, simulator turn {}",
                self.reply_wait, self.sim_turn
            )?;
        }
        if self.injections_denied > 0 {
            write!(f, ", failure injections denied {}", self.injections_denied)?;
        }
        if let Some(t) = self.diverged_at_s {
            write!(f, ", physics diverged at sim time {t:.3} s")?;
        }
        if let Some(g) = &self.gate {
            write!(
                f,
                ", gate holds {} ({:.3} s wall), escapes {}{}",
                g.holds,
                g.held_us as f64 * 1e-6,
                g.escapes,
                if g.station_gone {
                    " (station gone: gate released)"
                } else {
                    ""
                }
            )?;
        }
        Ok(())
    }
}

/// The simulator process core: owns the physics and serves one autopilot at a time.
pub struct Server {
    cfg: ServerConfig,
    listener: TcpListener,
    sim: Simulator,
    substeps: u64,
    period_us: u64,
    truth: Option<TruthStream>,
    writer: FrameWriter,
    parser: FrameParser,
    /// The command in force (after arming and timeout rules).
    cmd: ActuatorCommand,
    watchdog: CommandWatchdog,
    held: HeldSensors,
    utc_at_zero_us: u64,
    heartbeat: Every,
    /// HIL_STATE_QUATERNION on the TCP link, when requested.
    hil_state: Option<Every>,
    /// Lockstep pace (the speed factor).
    pacer: Pacer,
    /// Freewheel pace (the speed factor, or real time when `max`).
    freewheel_pacer: Pacer,
    /// The ground station's sim-time gate, when configured.
    gate: Option<SimGate>,
    counters: Counters,
    /// Exchange timing (wall time), for the summary.
    timing: Timing,
}

/// Wall-time split of the lockstep exchanges.
#[derive(Debug, Default, Clone, Copy)]
struct Timing {
    reply_wait: LatencyHistogram,
    sim_turn: LatencyHistogram,
}

#[derive(Debug, Default, Clone, Copy)]
struct Counters {
    exchanges: u64,
    freewheel_frames: u64,
    dropped_frames: u64,
    drained_replies: u64,
    stalls: u64,
    stale_replies: u64,
    clients: u64,
}

/// What the simulator says when its state stops being finite (a STATUSTEXT chunk is 50 bytes:
/// the essentials first).
fn divergence_text(t_us: u64) -> String {
    format!(
        "physics state non-finite at {:.3} s: check the airframe",
        t_us as f64 * 1e-6
    )
}

/// Freewheel frames are dropped while this much output is still unsent (the client does not
/// read); lockstep frames never are.
const MAX_PENDING_OUT: usize = 64 * 1024;

impl Server {
    /// Bind the listener (and the truth socket) for `sim`.
    pub fn bind(cfg: ServerConfig, sim: Simulator) -> Result<Self, ServerError> {
        let dt_us = sim.physics_dt_us();
        let rates_err = ServerError::Rates {
            lockstep_hz: cfg.lockstep_rate_hz,
            physics_dt_us: dt_us,
        };
        if !limits::LOCKSTEP_RATE_HZ.contains(cfg.lockstep_rate_hz) || dt_us == 0 {
            return Err(rates_err);
        }
        if let Speed::Factor(x) = cfg.speed {
            limits::SPEED_FACTOR
                .check("speed factor", x)
                .map_err(ServerError::Range)?;
        }
        if cfg.spin_us > limits::SPIN_US_MAX {
            return Err(ServerError::Range(bounds::OutOfRange {
                name: "spin [µs]".into(),
                value: cfg.spin_us.to_string(),
                range: bounds::Range::closed(0.0, limits::SPIN_US_MAX as f64),
            }));
        }
        let period = 1e6 / cfg.lockstep_rate_hz;
        let substeps = (period / dt_us as f64).round();
        if substeps < 1.0 || (substeps * dt_us as f64 - period).abs() > 1e-6 * period {
            return Err(rates_err);
        }
        let substeps = substeps as u64;
        let listener = TcpListener::bind(cfg.bind)
            .and_then(|l| l.set_nonblocking(true).map(|()| l))
            .map_err(|source| ServerError::Socket {
                what: "TCP listener",
                addr: cfg.bind,
                source,
            })?;
        let truth = match &cfg.truth {
            Some(t) => Some(TruthStream::new(t).map_err(|source| ServerError::Socket {
                what: "truth UDP socket for",
                addr: t.addr,
                source,
            })?),
            None => None,
        };
        let utc_at_zero_us = cfg.utc_at_zero_us.unwrap_or_else(|| {
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_micros() as u64)
        });
        let gate =
            match cfg.gate {
                Some(addr) => Some(SimGate::connect_from(cfg.bind.ip(), addr).map_err(
                    |source| ServerError::Socket {
                        what: "gate UDP socket for",
                        addr,
                        source,
                    },
                )?),
                None => None,
            };
        let freewheel_speed = match cfg.speed {
            Speed::Max => Speed::Factor(1.0),
            s => s,
        };
        Ok(Self {
            cfg,
            listener,
            sim,
            substeps,
            period_us: substeps * dt_us,
            truth,
            writer: FrameWriter::new(SIM_SYSTEM_ID, SIM_COMPONENT_ID),
            parser: FrameParser::new(),
            cmd: ActuatorCommand::default(),
            watchdog: CommandWatchdog::new(cfg.command_timeout_us),
            held: HeldSensors::default(),
            utc_at_zero_us,
            heartbeat: Every::new(1_000_000, 0),
            hil_state: None,
            pacer: Pacer::new(cfg.speed),
            freewheel_pacer: Pacer::new(freewheel_speed),
            gate,
            counters: Counters::default(),
            timing: Timing::default(),
        })
    }

    /// The bound TCP address.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// The ground-truth socket's own address (bind address, ephemeral port), when enabled.
    pub fn truth_local_addr(&self) -> Option<SocketAddr> {
        self.truth.as_ref().and_then(|t| t.local_addr().ok())
    }

    /// Exchange period [µs of sim time].
    pub fn period_us(&self) -> u64 {
        self.period_us
    }

    /// The simulator.
    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// Serve autopilots until `shutdown` is set; never fails on bad input or lost clients.
    pub fn run(&mut self, shutdown: &AtomicBool) -> Summary {
        let wall0 = Instant::now();
        let sim0 = self.sim.time_us();
        while !shutdown.load(Ordering::Relaxed) {
            if let Some(t_us) = self.sim.non_finite_at_us() {
                self.report_divergence(t_us);
                break;
            }
            match self.listener.accept() {
                Ok((stream, peer)) => {
                    self.counters.clients += 1;
                    self.log(format_args!(
                        "autopilot connected from {peer} at sim time {:.3} s",
                        self.sim_s()
                    ));
                    let why = self.serve(stream, shutdown);
                    self.log(format_args!(
                        "autopilot link closed ({why}) at sim time {:.3} s",
                        self.sim_s()
                    ));
                    self.freewheel_pacer.reset();
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    if self.counters.clients > 0 {
                        self.idle_period();
                    } else {
                        std::thread::sleep(Duration::from_millis(2));
                    }
                }
                Err(e) => {
                    self.log(format_args!("accept failed: {e}"));
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        }
        let c = self.counters;
        Summary {
            sim_time_s: (self.sim.time_us() - sim0) as f64 * 1e-6,
            wall_s: wall0.elapsed().as_secs_f64(),
            exchanges: c.exchanges,
            freewheel_frames: c.freewheel_frames,
            dropped_frames: c.dropped_frames,
            drained_replies: c.drained_replies,
            stalls: c.stalls,
            stale_replies: c.stale_replies,
            clients: c.clients,
            link: self.parser.stats(),
            truth_sent: self.truth.as_ref().map_or(0, TruthStream::sent),
            injections_denied: self
                .truth
                .as_ref()
                .map_or(0, TruthStream::denied_injections),
            diverged_at_s: self.sim.non_finite_at_us().map(|t| t as f64 * 1e-6),
            reply_wait: self.timing.reply_wait,
            sim_turn: self.timing.sim_turn,
            gate: self.gate.as_ref().map(SimGate::stats),
        }
    }

    /// Say that the physics diverged: on stderr (even when quiet: the run ends on it) and as a
    /// STATUSTEXT to the ground-truth listener. The TCP link got its STATUSTEXT in
    /// [`Self::advance`]'s caller.
    fn report_divergence(&mut self, t_us: u64) {
        let text = divergence_text(t_us);
        eprintln!("airball-sitl: error: {text}; stopping");
        if let Some(truth) = &mut self.truth {
            truth.send_message(&messages::statustext_critical(&text));
        }
    }

    /// One freewheel period with nobody connected: physics and ground truth only.
    fn idle_period(&mut self) {
        self.freewheel_pacer
            .pace(self.sim.time_us() + self.period_us);
        self.advance();
        self.publish_truth();
    }

    /// Apply the command watchdog, integrate one control period and sample the sensors.
    fn advance(&mut self) -> SensorFrame {
        let now = self.sim.time_us();
        if self.watchdog.expired(now) && self.cmd != ActuatorCommand::default() {
            self.cmd = ActuatorCommand::default();
            self.sim.set_command(&self.cmd);
        }
        for _ in 0..self.substeps {
            self.sim.step();
        }
        self.sim.sample_sensors()
    }

    /// Send ground truth when due (the state [`Self::advance`] left, until the next advance)
    /// and read the truth socket's fault-injection commands. In the lockstep this runs after
    /// the frame is on its way, while the autopilot computes.
    fn publish_truth(&mut self) {
        let now_us = self.sim.time_us();
        if let Some(truth) = &mut self.truth
            && truth.due(now_us)
        {
            truth.send(&self.sim.truth());
            // Fault injection from tests on the truth socket (crate::faults).
            truth.poll_commands(&mut self.sim);
            if let Some((from, why)) = truth.take_denial() {
                self.log(format_args!(
                    "MAV_CMD_INJECT_FAILURE from {from} denied: {why}"
                ));
            }
        }
    }

    /// The command in force as the simulator latched it (sanitised), with its rotor speed
    /// [RPM] and steady-state thrust [N] from the airframe's thrust curve.
    fn commanded_rotors(&self) -> (ActuatorCommand, [f64; 6], [f64; 6]) {
        let cmd = *self.sim.command();
        let curve = self.sim.thrust_curve();
        let rpm = cmd.throttle.map(|t| t * curve.max_rpm());
        (cmd, rpm, rpm.map(|r| curve.thrust_n(r)))
    }

    fn sim_s(&self) -> f64 {
        self.sim.time_us() as f64 * 1e-6
    }

    fn log(&self, args: fmt::Arguments<'_>) {
        if !self.cfg.quiet {
            eprintln!("airball-sitl: {args}");
        }
    }
}

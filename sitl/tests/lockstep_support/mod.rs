//! Shared helpers of the lockstep tests: a minimal autopilot-side client, an in-process server
//! and the real binary. The in-process server binds an ephemeral port and sends its ground
//! truth to a socket of ours (nothing else on the machine can hold either); the binary, whose
//! port is 4560+instance, runs on an instance of 50..=59 whose TCP and truth ports are free
//! right before it starts, and starts again on another one if it loses the port anyway.
// Test-only helpers: a failed socket call should fail the test loudly.
#![allow(dead_code, clippy::unwrap_used)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mavlink_ext::airball::{
    HIL_ACTUATOR_CONTROLS_DATA, HIL_SENSOR_DATA, HilActuatorControlsFlags, MavMessage, MavModeFlag,
};
use sitl::airframe::Airframe;
use sitl::server::codec::{FrameParser, FrameWriter};
use sitl::server::lockstep::Speed;
use sitl::server::{Server, ServerConfig, Summary};
use sitl::sim::Simulator;

/// TCP port of `instance`.
pub fn sim_port(instance: u16) -> u16 {
    4560 + instance
}

/// The autopilot side of the link.
pub struct Client {
    pub stream: TcpStream,
    parser: FrameParser,
    writer: FrameWriter,
    /// Busy-poll the socket (yielding the CPU between polls) for up to this long before
    /// blocking, as a spinning autopilot would. Zero: always block.
    pub spin: Duration,
}

/// One frame: every message up to and including HIL_SENSOR.
pub struct SimFrame {
    pub msgs: Vec<MavMessage>,
    pub sensor: HIL_SENSOR_DATA,
}

impl SimFrame {
    pub fn time_us(&self) -> u64 {
        self.sensor.time_usec
    }
}

impl Client {
    /// Connect, retrying for up to 10 s while the server starts.
    pub fn connect(port: u16) -> Client {
        let t0 = Instant::now();
        loop {
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(stream) => {
                    stream.set_nodelay(true).unwrap();
                    return Client {
                        stream,
                        parser: FrameParser::new(),
                        writer: FrameWriter::new(1, 1),
                        spin: Duration::ZERO,
                    };
                }
                Err(e) if t0.elapsed() < Duration::from_secs(10) => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => panic!("cannot connect to port {port}: {e}"),
            }
        }
    }

    /// Next message, or `None` after `timeout` without one.
    pub fn recv(&mut self, timeout: Duration) -> Option<MavMessage> {
        let start = Instant::now();
        let deadline = start + timeout;
        loop {
            if let Some(f) = self.parser.next_frame() {
                return Some(f.msg);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return None;
            }
            let spinning = start.elapsed() < self.spin;
            if spinning {
                self.stream.set_nonblocking(true).unwrap();
            } else {
                self.stream.set_nonblocking(false).unwrap();
                self.stream.set_read_timeout(Some(left)).unwrap();
            }
            match self.parser.fill_from(&mut self.stream) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(e) if spinning && e.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::yield_now();
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return None;
                }
                Err(e) => panic!("read: {e}"),
            }
        }
    }

    /// Next complete frame (messages up to HIL_SENSOR), or `None` after `timeout`.
    pub fn recv_frame(&mut self, timeout: Duration) -> Option<SimFrame> {
        let deadline = Instant::now() + timeout;
        let mut msgs = Vec::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.recv(left)? {
                MavMessage::HIL_SENSOR(s) => {
                    msgs.push(MavMessage::HIL_SENSOR(s.clone()));
                    return Some(SimFrame { msgs, sensor: s });
                }
                m => msgs.push(m),
            }
        }
    }

    pub fn send(&mut self, msg: &MavMessage) {
        self.writer.out.clear();
        self.writer.push(msg);
        self.stream.write_all(&self.writer.out).unwrap();
    }

    pub fn send_raw(&mut self, bytes: &[u8]) {
        self.stream.write_all(bytes).unwrap();
    }

    /// HIL_ACTUATOR_CONTROLS stamped `time_usec`, all channels from `controls`.
    pub fn send_controls(
        &mut self,
        time_usec: u64,
        controls: [f32; 16],
        armed: bool,
        lockstep: bool,
    ) {
        self.send(&controls_msg(time_usec, controls, armed, lockstep));
    }

    /// A lockstep reply of zeros (disarmed) for the frame at `time_usec`.
    pub fn reply(&mut self, time_usec: u64) {
        self.send_controls(time_usec, [0.0; 16], false, true);
    }
}

pub fn controls_msg(
    time_usec: u64,
    controls: [f32; 16],
    armed: bool,
    lockstep: bool,
) -> MavMessage {
    let mut mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    let flags = if lockstep {
        HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
    } else {
        HilActuatorControlsFlags::empty()
    };
    MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec,
        controls,
        mode,
        flags,
    })
}

/// Run into lockstep the way PX4 does: answer each of the first `replies` frames with its own
/// time. Returns the next frame, not answered yet. Frames still in flight from freewheeling are
/// drained by the simulator, so afterwards exactly one frame comes per reply.
pub fn enter_lockstep(c: &mut Client, replies: usize) -> SimFrame {
    for _ in 0..replies {
        let f = c.recv_frame(Duration::from_secs(5)).expect("frame");
        c.reply(f.time_us());
    }
    c.recv_frame(Duration::from_secs(5)).expect("frame")
}

/// An in-process server on its own thread.
pub struct InProcess {
    pub port: u16,
    shutdown: Arc<AtomicBool>,
    handle: Option<JoinHandle<Summary>>,
    /// Where the ground truth goes unless the test says otherwise: a socket of ours, never
    /// read (a full buffer only drops datagrams).
    _truth_sink: UdpSocket,
}

impl InProcess {
    /// `instance`'s configuration on an ephemeral port, ground truth to a socket of ours;
    /// `tweak` may change both (e.g. the truth to the test's own receiver).
    pub fn start(instance: u16, tweak: impl FnOnce(&mut ServerConfig)) -> InProcess {
        let mut cfg = ServerConfig::for_instance(instance);
        cfg.quiet = true;
        cfg.bind = ([127, 0, 0, 1], 0).into();
        let truth_sink = UdpSocket::bind("127.0.0.1:0").unwrap();
        if let Some(t) = cfg.truth.as_mut() {
            t.addr = truth_sink.local_addr().unwrap();
        }
        tweak(&mut cfg);
        let sim = Simulator::new(Airframe::default(), 0, 1000.0).unwrap();
        let mut server = Server::bind(cfg, sim).unwrap();
        let port = server.local_addr().unwrap().port();
        let shutdown = Arc::new(AtomicBool::new(false));
        let flag = shutdown.clone();
        let handle = std::thread::spawn(move || server.run(&flag));
        InProcess {
            port,
            shutdown,
            handle: Some(handle),
            _truth_sink: truth_sink,
        }
    }

    pub fn max_speed(instance: u16) -> InProcess {
        Self::start(instance, |c| c.speed = Speed::Max)
    }

    /// Stop and return the run summary.
    pub fn stop(mut self) -> Summary {
        self.shutdown.store(true, Ordering::SeqCst);
        self.handle.take().unwrap().join().unwrap()
    }
}

impl Drop for InProcess {
    fn drop(&mut self) {
        self.shutdown.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The real `airball-sitl` binary, killed on drop.
pub struct SitlProcess {
    pub child: Child,
    /// The instance it runs as.
    pub instance: u16,
    pub port: u16,
    pub startup_line: String,
    lines: Receiver<String>,
    errors: Receiver<String>,
}

pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_airball-sitl")
}

/// Instances the binary's tests run on.
pub const BINARY_INSTANCES: std::ops::RangeInclusive<u16> = 50..=59;

/// Whether `instance`'s simulator TCP port and ground-truth UDP port can be bound now.
pub fn instance_free(instance: u16) -> bool {
    TcpListener::bind(("127.0.0.1", sim_port(instance))).is_ok()
        && UdpSocket::bind(truth_addr(instance)).is_ok()
}

impl SitlProcess {
    /// Start with `--instance` on a free instance of [`BINARY_INSTANCES`] (tried from one that
    /// differs per process) and `args`; wait for the startup line. A start that loses its port
    /// to another process after the check ("Address already in use") is retried on the next.
    pub fn spawn(args: &[&str]) -> SitlProcess {
        let pool: Vec<u16> = BINARY_INSTANCES.collect();
        let start = std::process::id() as usize % pool.len();
        let mut last = String::new();
        for k in 0..pool.len() {
            let instance = pool[(start + k) % pool.len()];
            if !instance_free(instance) {
                continue;
            }
            match Self::try_spawn(instance, args) {
                Ok(p) => return p,
                Err(e) => last = e,
            }
        }
        panic!("no instance of {BINARY_INSTANCES:?} could start airball-sitl: {last}");
    }

    fn try_spawn(instance: u16, args: &[&str]) -> Result<SitlProcess, String> {
        let mut child = Command::new(bin())
            .arg("--instance")
            .arg(instance.to_string())
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn airball-sitl");
        // stderr is passed through (as inherited before) and kept for the bind check.
        let stderr = child.stderr.take().unwrap();
        let (etx, errors) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                eprintln!("{line}");
                // Keep draining after the bind check is over: a closed pipe would make the
                // simulator's next eprintln! panic.
                let _ = etx.send(line);
            }
        });
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        // A hang guard only: the line comes at once unless the machine is stuck.
        let Ok(startup_line) = lines.recv_timeout(Duration::from_secs(120)) else {
            let _ = child.kill();
            let _ = child.wait();
            let err: Vec<String> = errors.iter().collect();
            let err = err.join("\n");
            if err.contains("Address already in use") || err.contains("os error 98") {
                return Err(err);
            }
            panic!("airball-sitl printed no startup line: {err}");
        };
        assert!(
            startup_line.contains("listening on tcp://"),
            "{startup_line}"
        );
        Ok(SitlProcess {
            child,
            instance,
            port: sim_port(instance),
            startup_line,
            lines,
            errors,
        })
    }

    pub fn signal(&self, sig: &str) {
        let st = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(self.child.id().to_string())
            .status()
            .unwrap();
        assert!(st.success());
    }

    /// Wait for the process to exit (up to `timeout`).
    pub fn wait(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Some(st) = self.child.try_wait().unwrap() {
                return Some(st);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }

    /// Every stderr line (call after exit: it reads until the reader thread sees the end of
    /// the pipe, so nothing depends on how soon that thread runs).
    pub fn stderr_lines(&self) -> Vec<String> {
        self.errors.iter().collect()
    }

    /// The rest of stdout (call after exit; read to the end of the pipe, as above).
    pub fn remaining_stdout(&self) -> Vec<String> {
        self.lines.iter().collect()
    }
}

impl Drop for SitlProcess {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Run the binary to completion with `args`; returns (exit code, stderr).
pub fn run_to_exit(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(bin())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Read all of `r` (used for piped output in tests that need it).
pub fn read_all(mut r: impl Read) -> String {
    let mut s = String::new();
    let _ = r.read_to_string(&mut s);
    s
}

pub fn truth_addr(instance: u16) -> SocketAddr {
    ([127, 0, 0, 1], 19410 + instance).into()
}

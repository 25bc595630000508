//! `airball-sitl`: the Air-Ball physics process, serving the PX4 simulator MAVLink API in
//! lockstep on TCP 4560+instance and streaming ground truth on UDP 19410+instance.
//!
//! Exit codes: 0 after SIGINT/SIGTERM (a second signal exits at once), 2 for bad arguments
//! (every number outside its range, `sitl::server::limits`, named with the range) and bad
//! airframe files (a field out of range or physically impossible, named), 1 for runtime
//! errors (unreadable airframe file, sockets), 3 when the physics state stopped being finite.
//!
//! Every socket binds `--bind` (127.0.0.1 by default): the TCP listener, the ground-truth UDP
//! socket and the gate socket. MAV_CMD_INJECT_FAILURE on the ground-truth socket is obeyed
//! only with `--allow-failure-injection` and only from loopback (`sitl::truth`).

use std::net::{IpAddr, SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context as _;
use clap::Parser;
use sitl::airframe::{Airframe, AirframeError};
use sitl::server::limits;
use sitl::server::lockstep::Speed;
use sitl::server::{SIM_BASE_PORT, Server, ServerConfig};
use sitl::sim::Simulator;
use sitl::truth::{TRUTH_BASE_PORT, TruthConfig, local_for};

/// Command line as typed.
#[derive(Debug, Parser)]
#[command(
    name = "airball-sitl",
    version,
    allow_negative_numbers = true,
    about = "Air-Ball physics simulator: PX4 simulator MAVLink API (lockstep) on TCP 4560+instance"
)]
struct Args {
    /// Instance i: listen on TCP 4560+i, send ground truth to UDP 19410+i (0..=99).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=99))]
    instance: u16,
    /// Airframe TOML file [default: the shipped airframes/airball.toml].
    #[arg(long, value_name = "FILE")]
    airframe: Option<PathBuf>,
    /// Seed of the sensor noise (same seed, same flight).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Physics rate [Hz], 50..=100000: an integer multiple of --lockstep-rate, a whole
    /// number of µs per step.
    #[arg(long, value_name = "HZ", default_value_t = 1000.0,
          value_parser = limits::PHYSICS_RATE_HZ.parser())]
    rate: f64,
    /// Exchange (control) rate [Hz], 10..=10000: one HIL_SENSOR per HIL_ACTUATOR_CONTROLS.
    #[arg(long, value_name = "HZ", default_value_t = 250.0,
          value_parser = limits::LOCKSTEP_RATE_HZ.parser())]
    lockstep_rate: f64,
    /// Sim time pace: X × wall time (0.001..=10000), or `max` for unpaced.
    #[arg(long, value_name = "X|max", default_value = "1", value_parser = parse_speed)]
    speed_factor: Speed,
    /// Address every socket binds: the TCP listener (port 4560+instance), the ground-truth
    /// and gate UDP sockets (ephemeral ports). Anything but loopback exposes the simulator.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1")]
    bind: IpAddr,
    /// Ground-truth destination, or `off` [default: 127.0.0.1:19410+instance]; must be
    /// reachable from --bind.
    #[arg(long, value_name = "HOST:PORT|off")]
    truth_addr: Option<String>,
    /// Ground-truth rate [Hz of sim time], 0.1..=10000.
    #[arg(long, value_name = "HZ", default_value_t = 50.0,
          value_parser = limits::TRUTH_RATE_HZ.parser())]
    truth_rate: f64,
    /// Obey MAV_CMD_INJECT_FAILURE (COMMAND_LONG 420) arriving on the ground-truth socket from
    /// loopback (for tests). Without it each is answered COMMAND_ACK DENIED and counted; the
    /// autopilot's own path (relayed on the simulator link after its SYS_FAILURE_EN gate) is
    /// unaffected.
    #[arg(long)]
    allow_failure_injection: bool,
    /// Spin this long [µs], 0..=1000000, waiting for the autopilot before blocking (0: always
    /// block).
    #[arg(long, value_name = "US", default_value_t = 0,
          value_parser = clap::value_parser!(u64).range(0..=limits::SPIN_US_MAX))]
    spin_us: u64,
    /// A ground station in the lockstep: HIL_SENSOR waits until the station at this UDP
    /// address allows its sim time (`sitl::server::gate`; `airball fly` uses it).
    #[arg(long, value_name = "HOST:PORT")]
    gate: Option<String>,
    /// No log lines on stderr (the startup line and summary still go to stdout).
    #[arg(long, short)]
    quiet: bool,
    /// Shut down (as on SIGINT) when process PID, our parent, dies: a runner killed with
    /// SIGKILL then leaves no simulator behind holding its ports.
    #[arg(long, value_name = "PID", value_parser = clap::value_parser!(i32).range(1..))]
    parent_pid: Option<i32>,
}

/// Validated configuration.
#[derive(Debug, Clone)]
struct Config {
    instance: u16,
    airframe: Option<PathBuf>,
    seed: u64,
    physics_rate_hz: f64,
    server: ServerConfig,
}

fn parse_speed(s: &str) -> Result<Speed, String> {
    if s.eq_ignore_ascii_case("max") {
        return Ok(Speed::Max);
    }
    match s.parse::<f64>() {
        Ok(x) if limits::SPEED_FACTOR.contains(x) => Ok(Speed::Factor(x)),
        _ => Err(format!(
            "`{s}` is neither a number within {} nor `max`",
            limits::SPEED_FACTOR
        )),
    }
}

/// `HOST:PORT` (an IP or a resolvable name) of option `flag` to one socket address.
fn resolve(flag: &str, a: &str, expected: &str) -> Result<SocketAddr, UsageError> {
    let bad = || UsageError(format!("{flag} `{a}`: expected {expected}"));
    let addr = match a.parse() {
        Ok(addr) => addr,
        Err(_) => a
            .to_socket_addrs()
            .map_err(|_| bad())?
            .next()
            .ok_or_else(bad)?,
    };
    Ok(addr)
}

/// `dest` of option `flag` must be reachable from a socket bound to `bind`.
fn reachable(flag: &str, bind: IpAddr, dest: SocketAddr) -> Result<SocketAddr, UsageError> {
    local_for(bind, dest)
        .map(|_| dest)
        .map_err(|m| UsageError(format!("{flag} {m}")))
}

/// Usage error: reported like clap's, exit code 2.
#[derive(Debug)]
struct UsageError(String);

impl Args {
    fn validate(self) -> Result<Config, UsageError> {
        // Ranges were checked by clap (limits); what is left are the relations.
        let (rate, lockstep, truth_rate) = (self.rate, self.lockstep_rate, self.truth_rate);
        let dt_us = 1e6 / rate;
        if (dt_us - dt_us.round()).abs() > 1e-9 * dt_us.max(1.0) || dt_us.round() < 1.0 {
            return Err(UsageError(format!(
                "--rate {rate}: the physics step must be a whole number of µs (e.g. 1000, 2000, 4000 Hz)"
            )));
        }
        let ratio = rate / lockstep;
        if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-9 * ratio {
            return Err(UsageError(format!(
                "--rate {rate} must be an integer multiple of --lockstep-rate {lockstep}"
            )));
        }
        let mut server = ServerConfig::for_instance(self.instance);
        server.bind = SocketAddr::new(self.bind, SIM_BASE_PORT + self.instance);
        server.lockstep_rate_hz = lockstep;
        server.speed = self.speed_factor;
        server.spin_us = self.spin_us;
        server.quiet = self.quiet;
        server.gate = match self.gate.as_deref() {
            Some(a) => Some(reachable(
                "--gate",
                self.bind,
                resolve("--gate", a, "HOST:PORT")?,
            )?),
            None => None,
        };
        let truth_dest = match self.truth_addr.as_deref() {
            Some("off") => None,
            Some(a) => Some(resolve("--truth-addr", a, "HOST:PORT or `off`")?),
            None => Some(SocketAddr::from((
                [127, 0, 0, 1],
                TRUTH_BASE_PORT + self.instance,
            ))),
        };
        server.truth = match truth_dest {
            Some(addr) => Some(TruthConfig {
                addr: reachable("--truth-addr", self.bind, addr)?,
                rate_hz: truth_rate,
                bind_ip: self.bind,
                allow_failure_injection: self.allow_failure_injection,
            }),
            None => None,
        };
        Ok(Config {
            instance: self.instance,
            airframe: self.airframe,
            seed: self.seed,
            physics_rate_hz: rate,
            server,
        })
    }
}

/// Ask the kernel for SIGINT (our clean shutdown) when the parent dies (PR_SET_PDEATHSIG);
/// fails if parent `pid` is already gone (we were re-parented before the request).
fn exit_with_parent(pid: i32) -> anyhow::Result<()> {
    nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGINT)?;
    anyhow::ensure!(
        nix::unistd::getppid().as_raw() == pid,
        "--parent-pid {pid}: that process is not our parent (any more)"
    );
    Ok(())
}

/// Set `flag` on SIGINT or SIGTERM; a second signal exits at once. Returns once the handlers
/// are installed, so a signal sent after the startup line is never lost.
fn install_signal_handlers(flag: Arc<AtomicBool>) -> anyhow::Result<()> {
    let (tx, rx) = std::sync::mpsc::channel::<std::io::Result<()>>();
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            let rt = match tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
            {
                Ok(rt) => rt,
                Err(e) => {
                    let _ = tx.send(Err(e));
                    return;
                }
            };
            rt.block_on(async move {
                use tokio::signal::unix::{SignalKind, signal};
                let (mut int, mut term) = match (
                    signal(SignalKind::interrupt()),
                    signal(SignalKind::terminate()),
                ) {
                    (Ok(i), Ok(t)) => (i, t),
                    (Err(e), _) | (_, Err(e)) => {
                        let _ = tx.send(Err(e));
                        return;
                    }
                };
                let _ = tx.send(Ok(()));
                tokio::select! { _ = int.recv() => {}, _ = term.recv() => {} }
                flag.store(true, Ordering::SeqCst);
                tokio::select! { _ = int.recv() => {}, _ = term.recv() => {} }
                std::process::exit(130);
            });
        })?;
    rx.recv()
        .context("signal thread ended early")?
        .context("installing signal handlers")?;
    Ok(())
}

fn run() -> anyhow::Result<ExitCode> {
    let args = match Args::try_parse() {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return Ok(if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            });
        }
    };
    let args_parent_pid = args.parent_pid;
    let cfg = match args.validate() {
        Ok(c) => c,
        Err(UsageError(msg)) => {
            eprintln!("error: {msg}\n\nFor more information, try '--help'.");
            return Ok(ExitCode::from(2));
        }
    };
    let airframe = match &cfg.airframe {
        Some(path) => match Airframe::load(path) {
            Ok(a) => a,
            // A field out of range or nonsense is a usage error, like a bad flag; an
            // unreadable file is a runtime one.
            Err(e @ (AirframeError::Parse { .. } | AirframeError::Invalid { .. })) => {
                eprintln!("airball-sitl: error: {e}");
                return Ok(ExitCode::from(2));
            }
            Err(e) => return Err(e.into()),
        },
        None => Airframe::default(),
    };
    let sim = match Simulator::new(airframe, cfg.seed, cfg.physics_rate_hz) {
        Ok(s) => s,
        // The airframe does not suit this --rate (time constants, contact stiffness).
        Err(e) => {
            eprintln!("airball-sitl: error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let mut server = Server::bind(cfg.server, sim)?;
    let shutdown = Arc::new(AtomicBool::new(false));
    install_signal_handlers(shutdown.clone())?;
    if let Some(pid) = args_parent_pid {
        exit_with_parent(pid)?;
    }
    let truth = match (cfg.server.truth, server.truth_local_addr()) {
        (Some(t), Some(local)) => format!(
            "udp://{} from udp://{local}{}",
            t.addr,
            if t.allow_failure_injection {
                ", failure injection allowed from loopback"
            } else {
                ""
            }
        ),
        _ => "off".to_string(),
    };
    println!(
        "airball-sitl: instance {} listening on tcp://{}, truth {truth} \
         (physics {} Hz, lockstep {} Hz, speed factor {}, seed {})",
        cfg.instance,
        server.local_addr()?,
        cfg.physics_rate_hz,
        cfg.server.lockstep_rate_hz,
        cfg.server.speed,
        cfg.seed,
    );
    use std::io::Write as _;
    std::io::stdout().flush()?;
    let summary = server.run(&shutdown);
    println!("airball-sitl: summary: {summary}");
    std::io::stdout().flush()?;
    Ok(if summary.diverged_at_s.is_some() {
        ExitCode::from(3)
    } else {
        ExitCode::SUCCESS
    })
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("airball-sitl: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

//! `airball-autopilot`: the Air-Ball flight stack as a process.
//!
//! Connects to the plant (`--sim tcp:HOST:PORT`, default 127.0.0.1:4560+instance, retried
//! until the simulator is up; or `--io serial:DEVICE:BAUD` on the vehicle), serves MAVLink on
//! the GCS link (UDP 18570+i → 14550) and the API link (UDP 14580+i → 14540+i), and runs the
//! vehicle loop in lockstep with the plant's clock.
//!
//! Exposure: both links bind 127.0.0.1 unless `--bind` says otherwise (`--bind 0.0.0.0` on the
//! onboard computer). MAVLink 2 signing: the key and timestamp live in `<params>.signing`
//! (mode 0600); SETUP_SIGNING is obeyed only on `--signing-setup-link` (default `api` while
//! bound to loopback, the companion's wire on a real vehicle; `none` otherwise, so a vehicle on
//! a network cannot be provisioned from it unless the operator says so).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Parser;

use autopilot::link::signing_store::path_for_params;
use autopilot::link::{
    GcsServer, GeoPoint, LinkConfig, SetupLink, SigningLoad, SigningStore, UdpEndpoint,
};
use autopilot::mission::{MissionFile, MissionLoad, mission_path_for_params};
use autopilot::params::{LoadOutcome, ParamPersistence, ParamStore};
use autopilot::plant::geo::Home;
use autopilot::plant::{PlantLink, PlantLinkConfig, PlantSpec};
use autopilot::runtime::{self, Runtime, params_map};
use autopilot::vehicle::Vehicle;

/// Command-line arguments, as typed (validated into [`Config`]).
#[derive(Debug, Parser)]
#[command(
    name = "airball-autopilot",
    version,
    allow_negative_numbers = true,
    about = "Air-Ball autopilot (PX4-compatible MAVLink)"
)]
struct Args {
    /// SITL instance 0..=99: system id 1+N, ports 4560+N, 18570+N, 14580+N → 14540+N.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u16).range(0..=99))]
    instance: u16,
    /// Simulator link, `tcp:HOST:PORT` (default tcp:127.0.0.1:4560+instance).
    #[arg(long, conflicts_with = "io")]
    sim: Option<String>,
    /// Hardware I/O link on the vehicle, `serial:DEVICE:BAUD`.
    #[arg(long)]
    io: Option<String>,
    /// Parameter file (loaded at start, saved atomically on every change).
    #[arg(long)]
    params: Option<PathBuf>,
    /// GCS link remote address (default 127.0.0.1:14550).
    #[arg(long)]
    gcs_remote: Option<SocketAddr>,
    /// API link remote address (default 127.0.0.1:14540+instance).
    #[arg(long)]
    api_remote: Option<SocketAddr>,
    /// Bind address of both MAVLink links, the only sockets that listen (default 127.0.0.1;
    /// anything else, e.g. 0.0.0.0 on the onboard computer, exposes the vehicle to the
    /// network); --gcs-remote and --api-remote must be reachable from it. The plant link is a
    /// TCP client of --sim and listens on nothing.
    #[arg(long, default_value = "127.0.0.1")]
    bind: std::net::IpAddr,
    /// Link trusted with SETUP_SIGNING (and unsigned frames under MAV_SIGN_CFG 1): gcs, api,
    /// any or none (default: api when bound to loopback, none otherwise).
    #[arg(long)]
    signing_setup_link: Option<String>,
    /// Give up if the plant is not reachable within this many seconds, 0..=86400 (0 = retry
    /// forever).
    #[arg(long, default_value_t = 60.0, value_parser = CONNECT_TIMEOUT_S.parser())]
    connect_timeout_s: f64,
    /// Spin this long [µs], 0..=1000000, on the simulator link waiting for the next frame
    /// before blocking, while frames come faster than that (0: always block; spinning pays
    /// only with a core to spare for each process).
    #[arg(long, default_value_t = 0,
          value_parser = clap::value_parser!(u64).range(0..=PLANT_SPIN_US_MAX))]
    plant_spin_us: u64,
    /// Shut down (as on SIGINT) when process PID, our parent, dies: a runner killed with
    /// SIGKILL then leaves no autopilot behind holding its ports.
    #[arg(long, value_name = "PID", value_parser = clap::value_parser!(i32).range(1..))]
    parent_pid: Option<i32>,
}

/// `--connect-timeout-s` [s]: a day at most (the `Duration` must exist; 0 means forever).
const CONNECT_TIMEOUT_S: bounds::Range = bounds::Range::closed(0.0, 86_400.0);
/// `--plant-spin-us` [µs]: a spin never holds a core for more than a second.
const PLANT_SPIN_US_MAX: u64 = 1_000_000;

/// Validated configuration.
struct Config {
    instance: u16,
    plant: PlantSpec,
    params: Option<PathBuf>,
    links: LinkConfig,
    connect_timeout: Option<Duration>,
    plant_spin: Duration,
    parent_pid: Option<i32>,
}

impl Args {
    fn validate(self) -> Result<Config> {
        let plant = match (&self.sim, &self.io) {
            (Some(s), None) => PlantSpec::parse(s).with_context(|| format!("--sim {s}"))?,
            (None, Some(s)) => PlantSpec::parse(s).with_context(|| format!("--io {s}"))?,
            _ => PlantSpec::default_sim(self.instance),
        };
        let mut links = LinkConfig::px4_sitl(self.instance);
        for (ep, remote) in [
            (&mut links.gcs, self.gcs_remote),
            (&mut links.api, self.api_remote),
        ] {
            if let Some(ep) = ep.as_mut() {
                if let Some(r) = remote {
                    ep.remote = r;
                }
                ep.bind.set_ip(self.bind);
                check_remote(self.bind, ep.remote)?;
            }
        }
        links.core.signing_setup_link = match self.signing_setup_link.as_deref() {
            None if self.bind.is_loopback() => SetupLink::Api,
            None => SetupLink::None,
            Some(s) => SetupLink::parse(s).with_context(|| {
                format!("--signing-setup-link {s}: expected gcs, api, any or none")
            })?,
        };
        // In range (clap, CONNECT_TIMEOUT_S), so the Duration exists.
        let t = self.connect_timeout_s;
        Ok(Config {
            instance: self.instance,
            plant,
            params: self.params,
            links,
            connect_timeout: (t > 0.0).then(|| Duration::from_secs_f64(t)),
            plant_spin: Duration::from_micros(self.plant_spin_us),
            parent_pid: self.parent_pid,
        })
    }
}

/// A link's `remote` must be reachable from a socket bound to `bind`: same address family,
/// a real port, and not off loopback while bound to loopback (every send would fail).
fn check_remote(bind: std::net::IpAddr, remote: SocketAddr) -> Result<()> {
    if remote.port() == 0 {
        bail!("remote {remote}: port 0 is no destination");
    }
    if bind.is_ipv4() != remote.is_ipv4() {
        bail!("remote {remote} is not the address family of --bind {bind}");
    }
    if bind.is_loopback() && !remote.ip().is_loopback() {
        bail!(
            "remote {remote} is not reachable from --bind {bind} (loopback): pass --bind with \
             an address of the interface that reaches it"
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("airball-autopilot: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<ExitCode> {
    let cfg = match Args::parse().validate() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("airball-autopilot: error: {e:#}\n\nFor more information, try '--help'.");
            return Ok(ExitCode::from(2));
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    install_signal_handlers(stop.clone())?;
    if let Some(pid) = cfg.parent_pid {
        // SIGINT (our clean shutdown) when the parent dies; the check closes the race with
        // a parent that died before the request.
        nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGINT)?;
        anyhow::ensure!(
            nix::unistd::getppid().as_raw() == pid,
            "--parent-pid {pid}: that process is not our parent (any more)"
        );
    }

    let mut store = ParamStore::new();
    let persistence = match &cfg.params {
        Some(path) => {
            let (p, outcome) = ParamPersistence::open(path.clone(), &mut store);
            if let LoadOutcome::Failed(e) = &outcome {
                eprintln!(
                    "airball-autopilot: parameter file {} unusable ({e}); defaults in effect, file left untouched",
                    path.display()
                );
            }
            p
        }
        None => ParamPersistence::disabled(),
    };
    let home = home_from_params(&store);
    let (vcfg, refused) = params_map::vehicle_config(&store);
    for r in refused {
        eprintln!("airball-autopilot: parameter {r} refused by its stage; default kept");
    }
    let mut rt = Runtime::new(Vehicle::new(vcfg), home);
    rt.set_plant_is_simulator(matches!(cfg.plant, PlantSpec::Tcp { .. }));
    rt.apply_failed_mask(&store);
    let links = cfg.links;
    let (signing_store, signing_load) = match &cfg.params {
        Some(p) => SigningStore::open(path_for_params(p)),
        None => (SigningStore::disabled(), SigningLoad::Disabled),
    };
    match &signing_load {
        SigningLoad::Failed(e) => eprintln!("airball-autopilot: {e}"),
        SigningLoad::Loaded(s) if s.loose_permissions => eprintln!(
            "airball-autopilot: warning: signing file is readable by others; it should be mode 0600"
        ),
        _ => {}
    }
    let stored = signing_load.stored();
    // One save writer thread for the parameter and the mission file.
    let save_writer = persistence
        .writer()
        .ok_or_else(|| "the save writer did not start".to_owned());
    let mut server = GcsServer::new(links, store, persistence).context("MAVLink links")?;
    server.core_mut().install_signing(signing_store, stored);
    let (mission_file, mission_load) = match &cfg.params {
        Some(p) => MissionFile::open_with(
            mission_path_for_params(p),
            &home,
            links.core.mission.max_range_m,
            save_writer,
        ),
        None => (MissionFile::disabled(), MissionLoad::Disabled),
    };
    let plans = match mission_load {
        MissionLoad::Loaded(plans) => Some(*plans),
        MissionLoad::Failed(e) => {
            eprintln!("airball-autopilot: mission file unusable ({e}); plans start empty");
            None
        }
        MissionLoad::Disabled | MissionLoad::NoFile => None,
    };
    server
        .core_mut()
        .install_mission_file(mission_file, plans, &mut rt);

    let mut plant_cfg = PlantLinkConfig::for_instance(u8::try_from(cfg.instance).unwrap_or(0));
    plant_cfg.home = Home {
        lat_deg: home.lat_deg,
        lon_deg: home.lon_deg,
        alt_m: home.alt_m,
    };
    plant_cfg.connect_timeout = cfg.connect_timeout;
    plant_cfg.spin = cfg.plant_spin;
    println!(
        "airball-autopilot: instance {} system {} plant {:?} gcs {} api {} signing {} (setup link {:?})",
        cfg.instance,
        links.core.system_id,
        cfg.plant,
        describe(links.gcs),
        describe(links.api),
        if stored.key.is_some() { "on" } else { "off" },
        links.core.signing_setup_link,
    );
    for ep in [links.gcs, links.api].into_iter().flatten() {
        if !ep.bind.ip().is_loopback() {
            eprintln!(
                "airball-autopilot: warning: MAVLink bound to {}: reachable from the network",
                ep.bind
            );
        }
    }
    let mut plant = PlantLink::connect(cfg.plant.clone(), plant_cfg).context("plant link")?;
    println!("airball-autopilot: plant connected");
    let stop_flag = stop.clone();
    let stats = runtime::run(
        &mut rt,
        &mut server,
        &mut plant,
        Duration::from_millis(4),
        &move || stop_flag.load(Ordering::Relaxed),
    );
    if !server.settle_saves(&mut rt, Duration::from_secs(1)) {
        eprintln!("airball-autopilot: a parameter or mission save did not finish before exit");
    }
    if let Err(e) = server.shutdown() {
        eprintln!("airball-autopilot: {e}");
    }
    let sim_s = stats.sim_time_us as f64 * 1e-6;
    println!(
        "airball-autopilot: stopped after {} ticks, {:.1} s sim in {:.1} s wall ({:.1}× real time), {} deadline misses, sensor dropouts {}",
        stats.ticks,
        sim_s,
        stats.wall_s,
        if stats.wall_s > 0.0 {
            sim_s / stats.wall_s
        } else {
            0.0
        },
        rt.deadline_misses,
        rt.vehicle.counters().sensor_dropouts,
    );
    let c = rt.vehicle.estimator_counters();
    println!(
        "airball-autopilot: estimator: mocap fused {} refused {} resets {} (refused {}) failures {} recoveries {}; GPS fused {} refused {}; restarts {}",
        c.mocap_fused,
        c.mocap_rejected,
        c.mocap_resets,
        c.mocap_reset_refused,
        c.mocap_failures,
        c.mocap_recoveries,
        c.gps_fused,
        c.gps_rejected,
        c.resets,
    );
    Ok(ExitCode::SUCCESS)
}

fn describe(ep: Option<UdpEndpoint>) -> String {
    ep.map_or_else(
        || "off".into(),
        |e| format!("udp://{}→{}", e.bind, e.remote),
    )
}

/// SIGINT and SIGTERM set the stop flag; the loop exits at its next frame or receive timeout,
/// or the process exits 2 s later if the loop is stuck reconnecting.
fn install_signal_handlers(stop: Arc<AtomicBool>) -> Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            rt.block_on(async move {
                let mut term =
                    match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                    {
                        Ok(t) => t,
                        Err(_) => return,
                    };
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
                stop.store(true, Ordering::Relaxed);
            });
            // The loop checks the flag every frame or receive timeout; a reconnect attempt may be
            // blocked in connect, so give it a grace period and then leave anyway.
            std::thread::sleep(Duration::from_secs(2));
            eprintln!("airball-autopilot: stopping (plant link not answering)");
            std::process::exit(0);
        })?;
    Ok(())
}

/// The local frame's origin from HOME_LAT / HOME_LON / HOME_ALT. The parameters are float32
/// (about 0.4 m of longitude resolution), the simulator's home is exact: a parameter that still
/// holds the float32 of its default names the exact default, so that the autopilot's origin is
/// the simulator's to the millimetre (a waypoint's latitude/longitude is flown where the
/// simulator says it is).
fn home_from_params(store: &ParamStore) -> GeoPoint {
    let exact = GeoPoint::FLORIDA_TECH;
    let get = |name: &str, default: f64| {
        let v = store.f64_or(name, default);
        if v as f32 == default as f32 {
            default
        } else {
            v
        }
    };
    GeoPoint {
        lat_deg: get("HOME_LAT", exact.lat_deg),
        lon_deg: get("HOME_LON", exact.lon_deg),
        alt_m: get("HOME_ALT", exact.alt_m),
    }
}

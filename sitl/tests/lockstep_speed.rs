//! Exchange speed at `--speed-factor max` with a trivial lockstep client replying zeros for 60 s
//! of sim time (instance 59). Prints the real-time factor; asserts only that the exchange is
//! exact (one frame per reply, 4 ms apart), not how fast it is.

mod lockstep_support;

use std::time::{Duration, Instant};

use lockstep_support::{Client, InProcess, SitlProcess, enter_lockstep};

const SIM_SECONDS: u64 = 60;

/// Reply to every frame for `SIM_SECONDS` of sim time; returns (exchanges, wall seconds).
fn drive(c: &mut Client) -> (u64, f64) {
    let mut f = enter_lockstep(c, 1);
    let t0 = f.time_us();
    let wall = Instant::now();
    let mut n = 0;
    while f.time_us() < t0 + SIM_SECONDS * 1_000_000 {
        c.reply(f.time_us());
        let next = c.recv_frame(Duration::from_secs(2)).expect("frame");
        assert_eq!(next.time_us(), f.time_us() + 4000);
        f = next;
        n += 1;
    }
    (n, wall.elapsed().as_secs_f64())
}

/// Server spin settings to measure: the default only, or a matrix when
/// `AIRBALL_SPEED_MATRIX` is set (`cargo test -p sitl --test lockstep_speed -- --nocapture`).
fn server_spins() -> Vec<&'static str> {
    if std::env::var_os("AIRBALL_SPEED_MATRIX").is_some() {
        vec!["0", "50", "200", "1000"]
    } else {
        vec!["200"]
    }
}

#[test]
fn real_time_factor_at_max_speed() {
    for spin in server_spins() {
        let args = [
            "--speed-factor",
            "max",
            "--quiet",
            "--truth-addr",
            "off",
            "--spin-us",
            spin,
        ];
        let mut p = SitlProcess::spawn(&args);
        for spin_client in [false, true] {
            let mut c = Client::connect(p.port);
            c.spin = if spin_client {
                Duration::from_micros(200)
            } else {
                Duration::ZERO
            };
            let (n, wall) = drive(&mut c);
            println!(
                "airball-sitl binary ({} build, server spins {spin} µs), client {}: {n} exchanges \
                 in {wall:.3} s wall = {:.0} exchanges/s, real-time factor {:.1}, {:.1} µs per \
                 exchange",
                if cfg!(debug_assertions) {
                    "debug"
                } else {
                    "release"
                },
                if spin_client { "spinning" } else { "blocking" },
                n as f64 / wall,
                SIM_SECONDS as f64 / wall,
                wall * 1e6 / n as f64
            );
            assert_eq!(n, SIM_SECONDS * 250);
        }
        p.signal("INT");
        assert_eq!(
            p.wait(Duration::from_secs(5)).and_then(|s| s.code()),
            Some(0)
        );
    }
    // The same in-process, blocking reads only (no spin), for comparison.
    let server = InProcess::start(59, |c| {
        c.speed = sitl::server::lockstep::Speed::Max;
        c.spin_us = 0;
        c.truth = None;
    });
    let mut c = Client::connect(server.port);
    let (n, wall) = drive(&mut c);
    println!(
        "in-process server, no spin: {n} exchanges in {wall:.3} s = {:.0} exchanges/s, \
         real-time factor {:.1}",
        n as f64 / wall,
        SIM_SECONDS as f64 / wall
    );
    drop(c);
    let s = server.stop();
    assert_eq!(s.exchanges + s.drained_replies, n + 1);
    paced_at_the_speed_factor();
}

/// `--speed-factor 4`: 1 s of sim time takes at least 0.25 s of wall time (how much more
/// depends on the machine's load: printed).
/// Runs after the max-speed measurement inside one test, since both use instance 59.
fn paced_at_the_speed_factor() {
    let server = InProcess::start(59, |c| {
        c.speed = sitl::server::lockstep::Speed::Factor(4.0);
        c.truth = None;
    });
    let mut c = Client::connect(server.port);
    let mut f = enter_lockstep(&mut c, 1);
    let t0 = f.time_us();
    let wall = Instant::now();
    while f.time_us() < t0 + 1_000_000 {
        c.reply(f.time_us());
        f = c.recv_frame(Duration::from_secs(2)).expect("frame");
    }
    let wall = wall.elapsed().as_secs_f64();
    println!(
        "speed factor 4: 1 s of sim time in {wall:.3} s wall (factor {:.2})",
        1.0 / wall
    );
    // The pacer may catch up at most its 100 ms lag allowance (MAX_LAG) after a host stall
    // before the measurement started (the anchor is older than the measurement), so 1 s of
    // sim time at 4× takes at least 0.25 s − 0.1 s.
    assert!(wall >= 0.149, "ran faster than the speed factor: {wall} s");
}

//! The real `airball-sitl` binary: flags, startup line, signals, summary (instances 57..=58).

mod lockstep_support;

use std::time::Duration;

use lockstep_support::{Client, SitlProcess, enter_lockstep, run_to_exit};

#[test]
fn bad_flags_exit_2_with_a_message() {
    let cases: &[(&[&str], &str)] = &[
        (&["--rate", "0"], "--rate"),
        (&["--rate", "1000", "--lockstep-rate", "300"], "multiple"),
        (&["--rate", "3000"], "whole number of µs"),
        (&["--speed-factor", "-1"], "speed-factor"),
        (&["--speed-factor", "fast"], "speed-factor"),
        (&["--speed-factor", "inf"], "speed-factor"),
        (&["--instance", "100"], "instance"),
        (&["--seed", "x"], "seed"),
        (&["--truth-addr", "nowhere"], "truth-addr"),
        (&["--bind", "not-an-ip"], "bind"),
        (&["--frobnicate"], "frobnicate"),
    ];
    for (args, needle) in cases {
        let (code, stderr) = run_to_exit(args);
        assert_eq!(code, Some(2), "{args:?}: {stderr}");
        assert!(
            stderr.contains(needle),
            "{args:?}: stderr lacks {needle:?}: {stderr}"
        );
    }
    let (code, stderr) = run_to_exit(&[
        "--instance",
        "57",
        "--airframe",
        "/nonexistent/airframe.toml",
    ]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("/nonexistent/airframe.toml"), "{stderr}");
    let (code, _) = run_to_exit(&["--help"]);
    assert_eq!(code, Some(0));
}

/// N from "... sim time X s, N exchanges, ..." in the summary line.
fn exchanges_in(out: &str) -> Option<u64> {
    let rest = out.split("summary: sim time ").nth(1)?;
    let field = rest.split(", ").nth(1)?;
    field.strip_suffix(" exchanges")?.parse().ok()
}

fn exchange_then_signal(sig: &str) {
    let mut p = SitlProcess::spawn(&["--speed-factor", "max", "--quiet"]);
    let instance = p.instance;
    assert!(p.startup_line.contains(&format!(
        "instance {instance} listening on tcp://127.0.0.1:{}",
        p.port
    )));
    assert!(
        p.startup_line
            .contains(&format!("truth udp://127.0.0.1:{}", 19410 + instance))
    );
    let mut c = Client::connect(p.port);
    let mut f = enter_lockstep(&mut c, 1);
    for _ in 0..9 {
        c.reply(f.time_us());
        f = c.recv_frame(Duration::from_secs(2)).expect("frame");
    }
    p.signal(sig);
    let status = p
        .wait(Duration::from_secs(5))
        .expect("exits after the signal");
    assert_eq!(status.code(), Some(0), "{sig}");
    let out = p.remaining_stdout().join("\n");
    // 10 replies; the first may instead drain a frame sent while freewheeling.
    let exchanges = exchanges_in(&out).expect("summary line");
    assert!((9..=10).contains(&exchanges), "{out}");
    assert!(out.contains("real-time factor"), "{out}");
}

#[test]
fn sigint_exits_cleanly_with_a_summary() {
    exchange_then_signal("INT");
}

#[test]
fn sigterm_exits_cleanly_with_a_summary() {
    exchange_then_signal("TERM");
}

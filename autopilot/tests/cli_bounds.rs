//! Issue 16 against the real `airball-autopilot` binary: every numeric flag outside its range
//! and every remote a loopback-bound link could never reach is refused at start with exit
//! status 2 and a message naming the flag (before: `--connect-timeout-s 1e300` panicked with
//! exit 101, a LAN remote behind `--bind 127.0.0.1` started with a link that never sends).

use std::process::{Command, Stdio};

fn run(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_airball-autopilot"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run airball-autopilot");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn out_of_range_flags_exit_2_naming_the_flag() {
    let cases: &[(&[&str], &str)] = &[
        (&["--connect-timeout-s", "1e300"], "0..=86400"),
        (&["--connect-timeout-s", "-1"], "--connect-timeout-s"),
        (&["--connect-timeout-s", "nan"], "--connect-timeout-s"),
        (
            &["--plant-spin-us", "18446744073709551615"],
            "--plant-spin-us",
        ),
        (&["--instance", "100"], "--instance"),
        (&["--parent-pid", "-5"], "--parent-pid"),
        (&["--gcs-remote", "127.0.0.1:0"], "port 0"),
        (
            &["--gcs-remote", "192.0.2.7:14550"],
            "not reachable from --bind",
        ),
        (&["--api-remote", "[::1]:14540"], "address family"),
        (&["--sim", "tcp:127.0.0.1:0"], "1..=65535"),
    ];
    for (args, needle) in cases {
        let (code, stderr) = run(args);
        assert_eq!(code, Some(2), "{args:?}: {stderr}");
        assert!(
            stderr.contains(needle),
            "{args:?}: stderr lacks {needle:?}: {stderr}"
        );
    }
}

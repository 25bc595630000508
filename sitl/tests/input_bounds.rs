//! Issue 16 against the real `airball-sitl` binary: every numeric flag and airframe field is
//! range-checked at start (exit 2, the flag or field named with its range), the ground-truth
//! socket binds `--bind` and denies MAV_CMD_INJECT_FAILURE without `--allow-failure-injection`,
//! and a physics state that turns non-finite stops the simulator with exit 3 and a message
//! (bad flags and files exit before any socket is bound; the running cases take a free instance).

mod lockstep_support;

use std::net::UdpSocket;
use std::path::PathBuf;
use std::time::Duration;

use lockstep_support::{Client, run_to_exit};
use mavlink_ext::airball::MavMessage;
use sitl::airframe::Airframe;

/// Each of these started (or panicked, or spun at 100 % CPU ignoring SIGTERM) before.
#[test]
fn out_of_range_flags_exit_2_naming_the_flag_and_range() {
    let cases: &[(&[&str], &str)] = &[
        (&["--speed-factor", "1e-300"], "0.001..=10000"),
        (&["--speed-factor", "1e300"], "--speed-factor"),
        (&["--lockstep-rate", "1e-300"], "--lockstep-rate"),
        (&["--lockstep-rate", "1e-300"], "10..=10000"),
        (&["--rate", "1e9"], "50..=100000"),
        (&["--truth-rate", "1e-300"], "--truth-rate"),
        (&["--spin-us", "18446744073709551615"], "--spin-us"),
        (&["--parent-pid", "0"], "--parent-pid"),
        (&["--truth-addr", "127.0.0.1:0"], "port 0"),
        // Bound to loopback, a truth or gate destination elsewhere could never be reached.
        (
            &["--truth-addr", "192.0.2.1:19410"],
            "not reachable from the bind address",
        ),
        (&["--gate", "192.0.2.1:5000"], "--gate"),
    ];
    for (args, needle) in cases {
        let (code, stderr) = run_to_exit(args);
        assert_eq!(code, Some(2), "{args:?}: {stderr}");
        assert!(
            stderr.contains(needle),
            "{args:?}: stderr lacks {needle:?}: {stderr}"
        );
    }
}

fn airframe_file(name: &str, edit: impl FnOnce(&mut Airframe)) -> PathBuf {
    let mut a = Airframe::default();
    edit(&mut a);
    let dir = std::env::temp_dir().join(format!("airball-sitl-bounds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch directory");
    let path = dir.join(format!("{name}.toml"));
    let text = a.to_toml_string().expect("serialise the airframe");
    std::fs::write(&path, text).expect("write the airframe");
    path
}

/// A change to the shipped airframe.
type Edit = Box<dyn FnOnce(&mut Airframe)>;

/// Airframes that parse but make no physical sense are refused at load, naming the field.
#[test]
fn nonsense_airframes_are_refused_at_start() {
    let cases: Vec<(&str, Edit, &str)> = vec![
        // Arms and sits in Takeoff forever on main.
        (
            "zero_thrust",
            Box::new(|a| a.thrust_table.force_g.iter_mut().for_each(|f| *f = 0.0)),
            "thrust_table.force_g",
        ),
        (
            "too_heavy",
            Box::new(|a| a.body.mass_kg = 12.0),
            "hover needs",
        ),
        (
            "triangle",
            Box::new(|a| a.body.inertia_diag_kg_m2 = [0.1, 0.1, 0.3]),
            "triangle inequality",
        ),
        // Turns the state into NaN on main.
        (
            "tiny_inertia",
            Box::new(|a| a.body.inertia_diag_kg_m2 = [1e-9; 3]),
            "body.inertia_diag_kg_m2",
        ),
        (
            "fast_servo",
            Box::new(|a| a.servos.time_constant_s = 1e-4),
            "servos.time_constant_s",
        ),
        (
            "fast_rotor",
            Box::new(|a| a.rotors.time_constant_up_s = 5e-4),
            "longer than the physics step",
        ),
    ];
    for (name, edit, needle) in cases {
        let path = airframe_file(name, edit);
        let (code, stderr) =
            run_to_exit(&["--instance", "44", "--airframe", path.to_str().unwrap()]);
        assert_eq!(code, Some(2), "{name}: {stderr}");
        assert!(
            stderr.contains(needle),
            "{name}: stderr lacks {needle:?}: {stderr}"
        );
    }
    // The time constants are checked against --rate, not only the file's default rate.
    let path = airframe_file("servo_2ms", |a| a.servos.time_constant_s = 0.002);
    let (code, stderr) = run_to_exit(&[
        "--instance",
        "44",
        "--airframe",
        path.to_str().unwrap(),
        "--rate",
        "250",
        "--lockstep-rate",
        "250",
    ]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("servos.time_constant_s"), "{stderr}");
}

/// The ground-truth socket of a simulator started without `--allow-failure-injection` is
/// bound to the bind address and answers INJECT_FAILURE with DENIED (the summary counts it).
#[test]
fn truth_socket_is_bound_to_loopback_and_denies_injection_without_the_flag() {
    use mavlink_ext::airball::{COMMAND_LONG_DATA, MavCmd, MavResult};
    use sitl::server::codec::{FrameParser, FrameWriter};
    let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
    rx.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let dest = rx.local_addr().unwrap().to_string();
    let mut p = lockstep_support::SitlProcess::spawn(&[
        "--speed-factor",
        "max",
        "--quiet",
        "--truth-addr",
        &dest,
    ]);
    // The physics (and the truth) start with the first autopilot; this one never replies, so
    // the simulator freewheels at real time.
    let _c = Client::connect(p.port);
    let mut buf = [0u8; 512];
    let mut parser = FrameParser::new();
    let (_, from) = rx.recv_from(&mut buf).expect("ground truth");
    assert!(from.ip().is_loopback(), "truth sent from {from}");
    assert!(
        p.startup_line.contains(&format!("from udp://{from}")),
        "startup line names the truth socket {from}: {}",
        p.startup_line
    );
    let mut w = FrameWriter::new(255, 190);
    w.push(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_INJECT_FAILURE,
        param1: 101.0,
        param2: 1.0,
        param3: 2.0,
        target_system: 1,
        target_component: 200,
        ..Default::default()
    }));
    rx.send_to(&w.out, from).unwrap();
    let result = loop {
        let n = rx.recv(&mut buf).expect("an ACK among the truth datagrams");
        parser.push(&buf[..n]);
        if let Some(r) = std::iter::from_fn(|| parser.next_frame()).find_map(|f| match f.msg {
            MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_INJECT_FAILURE => {
                Some(a.result)
            }
            _ => None,
        }) {
            break r;
        }
        parser.clear();
    };
    assert_eq!(result, MavResult::MAV_RESULT_DENIED);
    p.signal("INT");
    assert_eq!(
        p.wait(Duration::from_secs(10)).and_then(|s| s.code()),
        Some(0)
    );
    let out = p.remaining_stdout().join("\n");
    assert!(out.contains("failure injections denied 1"), "{out}");
}

/// A state that turns non-finite (an airframe the checks cannot refuse: no motor masses to
/// bound the inertia from below) stops the session with a STATUSTEXT, a message on stderr
/// and exit status 3, instead of streaming NaN.
#[test]
fn non_finite_state_stops_the_simulator_with_exit_3() {
    let path = airframe_file("diverges", |a| {
        a.body.inertia_diag_kg_m2 = [1e-9; 3];
        a.rotors.motor_mass_kg = 0.0;
    });
    let path_arg = path.to_str().unwrap().to_string();
    // The pool's start retries on another instance when a port is taken meanwhile.
    let mut p = lockstep_support::SitlProcess::spawn(&[
        "--speed-factor",
        "max",
        "--truth-addr",
        "off",
        "--airframe",
        &path_arg,
    ]);
    let mut c = Client::connect(p.port);
    let mut controls = [0.0f32; 16];
    controls[..6].fill(0.5);
    controls[6..12].fill(0.02);
    let mut t = 0;
    let mut statustext = None;
    // Armed lockstep replies until the simulator closes the link.
    while let Some(msg) = c.recv(Duration::from_secs(20)) {
        match msg {
            MavMessage::HIL_SENSOR(s) => {
                t = s.time_usec;
                c.send_controls(t, controls, true, true);
            }
            MavMessage::STATUSTEXT(s) => statustext = Some(s),
            _ => {}
        }
    }
    // A hang guard only: it exits as soon as the state is non-finite.
    let status = p
        .wait(Duration::from_secs(120))
        .expect("the simulator exits");
    let stderr = p.stderr_lines().join("\n");
    let rest = p.remaining_stdout().join("\n");
    assert_eq!(status.code(), Some(3), "stderr: {stderr}\nstdout: {rest}");
    assert!(stderr.contains("physics state non-finite"), "{stderr}");
    assert!(rest.contains("physics diverged at sim time"), "{rest}");
    let s = statustext.expect("a STATUSTEXT before the link closed");
    let text = String::from_utf8_lossy(&s.text.to_vec()).into_owned();
    assert!(text.contains("non-finite"), "{text} (last frame {t} µs)");
}

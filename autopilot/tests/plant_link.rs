//! Plant link over TCP against a fake simulator on 127.0.0.1, on ephemeral ports only (the
//! OS picks them at bind, so no vehicle or test elsewhere on the machine can hold them).
//! Wall-clock figures are printed, not asserted; a wall-clock lower bound (the link waited for
//! its timeout) is safe under any load and stays.

mod plant_common;

use std::net::{TcpListener, TcpStream};
use std::os::fd::{AsRawFd, OwnedFd};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use autopilot::plant::{Home, PlantError, PlantLink, PlantLinkConfig, PlantSpec};
use autopilot::types::{ActuatorOutputs, ROTORS};
use mavlink_ext::MavlinkReader;
use mavlink_ext::airball::{MavMessage, MavModeFlag};
use plant_common::*;

fn cfg() -> PlantLinkConfig {
    PlantLinkConfig {
        connect_timeout: Some(Duration::from_secs(10)),
        recv_timeout: Some(Duration::from_secs(5)),
        ..PlantLinkConfig::for_instance(70)
    }
}

/// A TCP socket bound to an ephemeral 127.0.0.1 port but not listening: a connect to it is
/// refused exactly as when no simulator runs, and no other process can take the port until
/// [`listen`] turns it into the simulator's listener. Returns (socket, port).
fn reserve_port() -> (OwnedFd, u16) {
    use nix::sys::socket::{AddressFamily, SockFlag, SockType, SockaddrIn, bind, getsockname};
    let fd = nix::sys::socket::socket(
        AddressFamily::Inet,
        SockType::Stream,
        SockFlag::empty(),
        None,
    )
    .expect("socket");
    bind(fd.as_raw_fd(), &SockaddrIn::new(127, 0, 0, 1, 0)).expect("bind 127.0.0.1:0");
    let port = getsockname::<SockaddrIn>(fd.as_raw_fd())
        .expect("getsockname")
        .port();
    (fd, port)
}

/// Start listening on a socket from [`reserve_port`].
fn listen(fd: OwnedFd) -> TcpListener {
    nix::sys::socket::listen(&fd, nix::sys::socket::Backlog::new(8).expect("backlog"))
        .expect("listen");
    TcpListener::from(fd)
}

/// A listener on an ephemeral 127.0.0.1 port, and the port.
fn listener() -> (TcpListener, u16) {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0");
    let port = l.local_addr().expect("local addr").port();
    (l, port)
}

fn spec(port: u16) -> PlantSpec {
    PlantSpec::parse(&format!("tcp:127.0.0.1:{port}")).expect("spec")
}

fn armed_outputs() -> ActuatorOutputs {
    ActuatorOutputs {
        thrust_n: [12.2; ROTORS],
        throttle: [0.25, 0.5, 0.75, 1.0, 0.0, 0.1],
        shaft_rad: [
            std::f64::consts::PI,
            0.0,
            -std::f64::consts::PI,
            0.0,
            1.0,
            -1.0,
        ],
        armed: true,
    }
}

#[test]
fn connects_late_simulator_and_exchanges_frames() {
    let home = Home::default();
    // The simulator comes up 300 ms after the autopilot starts connecting (its port is held
    // meanwhile, refusing connections).
    let (reserved, port) = reserve_port();
    let sim = thread::spawn(move || {
        thread::sleep(Duration::from_millis(300));
        let listener = listen(reserved);
        let (stream, _) = listener.accept().expect("accept");
        assert!(stream.nodelay().is_ok());
        let mut reader = MavlinkReader::new(stream.try_clone().expect("clone"));
        let mut w = stream;
        // First the autopilot's HEARTBEAT, as PX4 sends it.
        match read_until(&mut reader, |_| true) {
            MavMessage::HEARTBEAT(hb) => {
                assert_eq!(hb.autopilot as u8, 12);
                assert_eq!(hb.mavtype as u8, 13);
            }
            other => panic!("expected HEARTBEAT first, got {other:?}"),
        }
        for k in 1..=3u64 {
            send(&mut w, &full_frame(&home, k * 4000 + 20_000));
            let m = read_until(&mut reader, |m| {
                matches!(m, MavMessage::HIL_ACTUATOR_CONTROLS(_))
            });
            let MavMessage::HIL_ACTUATOR_CONTROLS(c) = m else {
                unreachable!()
            };
            assert_eq!(c.time_usec, k * 4000 + 20_000);
            assert_eq!(c.flags.bits(), 1, "lockstep flag");
            assert!(c.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
            assert!(
                c.mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
            );
            assert_eq!(&c.controls[..6], &[0.25, 0.5, 0.75, 1.0, 0.0, 0.1]);
            assert!((c.controls[6] - 0.5).abs() < 1e-6 && (c.controls[8] + 0.5).abs() < 1e-6);
            assert!(c.controls[12..].iter().all(|&x| x == 0.0));
        }
    });

    let t0 = Instant::now();
    let mut link = PlantLink::connect(spec(port), cfg()).expect("connect");
    assert!(
        t0.elapsed() >= Duration::from_millis(250),
        "connected before the sim listened?"
    );
    assert!(link.last_frame_wall().is_none());
    for k in 1..=3u64 {
        let f = link.recv_frame().expect("frame");
        let t = k * 4000 + 20_000;
        assert_eq!(f.imu.time_us, t);
        assert!((f.imu.accel_frd.z + 9.81).abs() < 1e-5);
        assert!((f.imu.gyro_frd.z - 0.003).abs() < 1e-7);
        let gps = f.gps.expect("gps");
        assert_eq!(gps.time_us, t, "GPS is stamped with the frame time");
        assert!(
            (gps.p_ned - nalgebra::Vector3::new(1.0, 2.0, -1.0)).norm() < 0.02,
            "{}",
            gps.p_ned
        );
        assert!((gps.v_ned.x - 0.5).abs() < 1e-9 && (gps.h_acc_m - 0.3).abs() < 1e-9);
        let mocap = f.mocap.expect("mocap");
        assert_eq!(
            mocap.time_us,
            t - 10_000,
            "mocap keeps its measurement time"
        );
        assert!((mocap.p_ned - nalgebra::Vector3::new(0.1, -0.2, -0.3)).norm() < 1e-6);
        let (_, _, yaw) = mocap.q_ned_frd.euler_angles();
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        let act = f.actuators.expect("actuator feedback");
        assert_eq!(act.rpm[5], 6000.0);
        assert!((act.shaft_rad[3] - 0.3).abs() < 1e-6);
        assert!(f.mag.is_some() && (f.baro.expect("baro").alt_m - 11.5).abs() < 1e-5);
        link.send_actuators(t, &armed_outputs()).expect("send");
    }
    assert!(
        link.last_frame_wall()
            .is_some_and(|w| w.elapsed() <= t0.elapsed()),
        "the last frame's wall time is one of this test's"
    );
    let c = link.counters();
    assert_eq!(
        (c.frames, c.sent, c.malformed, c.parse_errors),
        (3, 3, 0, 0)
    );
    sim.join().expect("fake sim");
}

#[test]
fn bad_input_is_skipped_counted_and_refused() {
    let (listener, port) = listener();
    let sim = thread::spawn(move || {
        let (mut w, _) = listener.accept().expect("accept");
        let mut bytes: Vec<u8> = vec![0x00, 0xFD, 0x05, 0x13, 0x37, 0xFE, 0x42]; // line noise
        let mut corrupt = frame_bytes(&hil_sensor(1000, false, false));
        let n = corrupt.len();
        corrupt[n - 3] ^= 0x5A; // payload byte: CRC no longer matches
        bytes.extend(corrupt);
        bytes.extend(frame_bytes(&MavMessage::HEARTBEAT(Default::default())));
        // Mocap in the wrong frame: dropped alone.
        let mut bad_odo = odometry(500);
        if let MavMessage::ODOMETRY(o) = &mut bad_odo {
            o.frame_id = mavlink_ext::airball::MavFrame::MAV_FRAME_BODY_FRD;
        }
        bytes.extend(frame_bytes(&bad_odo));
        // NaN gyro: the whole frame is refused.
        let mut nan = hil_sensor(2000, false, false);
        if let MavMessage::HIL_SENSOR(s) = &mut nan {
            s.ygyro = f32::NAN;
        }
        bytes.extend(frame_bytes(&nan));
        // A second IMU instance (id 1) does not drive the clock.
        let mut imu1 = hil_sensor(2500, false, false);
        if let MavMessage::HIL_SENSOR(s) = &mut imu1 {
            s.id = 1;
        }
        bytes.extend(frame_bytes(&imu1));
        bytes.extend(frame_bytes(&hil_sensor(3000, false, false)));
        send(&mut w, &bytes);
        thread::sleep(Duration::from_millis(200));
    });
    let mut link = PlantLink::connect(spec(port), cfg()).expect("connect");
    match link.recv_frame() {
        Err(PlantError::InvalidFrame { time_us: 2000 }) => {}
        other => panic!("expected the NaN frame refused, got {other:?}"),
    }
    let f = link.recv_frame().expect("good frame after the bad ones");
    assert_eq!(f.imu.time_us, 3000);
    assert!(f.mocap.is_none() && f.gps.is_none() && f.mag.is_none() && f.baro.is_none());
    let c = link.counters();
    println!("counters after bad input: {c:?}");
    assert_eq!(c.frames, 1);
    assert_eq!(c.refused_frames, 1);
    assert_eq!(c.refused_samples, 1);
    assert_eq!(c.ignored, 2, "HEARTBEAT and HIL_SENSOR id 1");
    assert!(
        c.malformed >= 2,
        "line noise and the corrupted frame: {}",
        c.malformed
    );
    sim.join().expect("fake sim");
}

#[test]
fn disconnect_is_reported_and_reconnect_resumes() {
    let (listener, port) = listener();
    let home = Home::default();
    let sim = thread::spawn(move || {
        {
            let (mut w, _) = listener.accept().expect("accept 1");
            send(&mut w, &full_frame(&home, 40_000));
            thread::sleep(Duration::from_millis(50));
        } // dropped: the simulator went away
        let (stream, _) = listener.accept().expect("accept 2");
        let mut reader = MavlinkReader::new(stream.try_clone().expect("clone"));
        let mut w = stream;
        // A reconnecting autopilot says hello again.
        assert!(matches!(
            read_until(&mut reader, |_| true),
            MavMessage::HEARTBEAT(_)
        ));
        send(&mut w, &full_frame(&home, 4000 + 20_000));
        let m = read_until(&mut reader, |m| {
            matches!(m, MavMessage::HIL_ACTUATOR_CONTROLS(_))
        });
        let MavMessage::HIL_ACTUATOR_CONTROLS(c) = m else {
            unreachable!()
        };
        assert!(
            !c.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
            "disarmed"
        );
        assert!(
            c.controls.iter().all(|&x| x == 0.0),
            "all zero when disarmed"
        );
    });
    let mut link = PlantLink::connect(spec(port), cfg()).expect("connect");
    assert_eq!(link.recv_frame().expect("frame").imu.time_us, 40_000);
    match link.recv_frame() {
        Err(PlantError::Disconnected(_)) => {}
        other => panic!("expected Disconnected, got {other:?}"),
    }
    link.reconnect().expect("reconnect");
    let f = link.recv_frame().expect("frame after reconnect");
    assert_eq!(f.imu.time_us, 24_000);
    assert_eq!(
        link.counters().time_regressions,
        0,
        "a reconnect restarts the clock check"
    );
    link.send_actuators(f.imu.time_us, &ActuatorOutputs::default())
        .expect("send");
    assert_eq!(link.counters().reconnects, 1);
    sim.join().expect("fake sim");
}

#[test]
fn connect_gives_up_after_its_timeout() {
    // A port held but never listening: every connect is refused, whatever else runs here.
    let (_reserved, port) = reserve_port();
    let t0 = Instant::now();
    let cfg = PlantLinkConfig {
        connect_timeout: Some(Duration::from_millis(300)),
        ..cfg()
    };
    match PlantLink::connect(spec(port), cfg) {
        Err(PlantError::ConnectTimeout { waited, .. }) => {
            assert!(waited >= Duration::from_millis(300));
        }
        Err(e) => panic!("expected ConnectTimeout, got {e}"),
        Ok(_) => panic!("nothing listens on {port}"),
    }
    // It gave up by itself (a link that ignored its timeout would retry forever and hang the
    // test); how soon after 300 ms depends on the machine's load and is only printed.
    println!("gave up after {:?} (timeout 300 ms)", t0.elapsed());
}

#[test]
fn receive_timeout_is_recoverable() {
    let (listener, port) = listener();
    let home = Home::default();
    // The frame is sent only after the link has reported its timeout, so the timeout cannot
    // lose a race against it on a slow machine.
    let (timed_out, wait_timeout) = mpsc::channel::<()>();
    let sim = thread::spawn(move || {
        let (mut w, _) = listener.accept().expect("accept");
        wait_timeout.recv().expect("the link timed out");
        send(&mut w, &full_frame(&home, 20_000));
        thread::sleep(Duration::from_millis(100));
    });
    let cfg = PlantLinkConfig {
        recv_timeout: Some(Duration::from_millis(150)),
        ..cfg()
    };
    let mut link = PlantLink::connect(spec(port), cfg).expect("connect");
    let t0 = Instant::now();
    assert!(matches!(link.recv_frame(), Err(PlantError::Timeout)));
    let waited = t0.elapsed();
    timed_out.send(()).expect("fake sim");
    assert!(waited >= Duration::from_millis(140), "{waited:?}");
    let f = loop {
        match link.recv_frame() {
            Err(PlantError::Timeout) => continue,
            other => break other.expect("frame after timeout"),
        }
    };
    assert_eq!(f.imu.time_us, 20_000);
    assert!(link.counters().timeouts >= 1);
    sim.join().expect("fake sim");
}

#[test]
fn lockstep_round_trips_stay_in_step() {
    const N: u64 = 3000;
    let (listener, port) = listener();
    let sim = thread::spawn(move || {
        let (stream, _) = listener.accept().expect("accept");
        stream.set_nodelay(true).expect("nodelay");
        let mut reader = MavlinkReader::new(stream.try_clone().expect("clone"));
        let mut w: TcpStream = stream;
        let frame_for = |k: u64| frame_bytes(&hil_sensor(k * 4000, false, false));
        let t0 = Instant::now();
        for k in 1..=N {
            send(&mut w, &frame_for(k));
            let m = read_until(&mut reader, |m| {
                matches!(m, MavMessage::HIL_ACTUATOR_CONTROLS(_))
            });
            let MavMessage::HIL_ACTUATOR_CONTROLS(c) = m else {
                unreachable!()
            };
            assert_eq!(c.time_usec, k * 4000);
        }
        t0.elapsed()
    });
    let mut link = PlantLink::connect(spec(port), cfg()).expect("connect");
    for _ in 0..N {
        let f = link.recv_frame().expect("frame");
        link.send_actuators(f.imu.time_us, &armed_outputs())
            .expect("send");
    }
    let total = sim.join().expect("fake sim");
    let per = total / N as u32;
    // A figure, not a verdict: it depends on the machine's load (the design figure is 6–66 µs;
    // `cargo bench -p autopilot` and `missions/benches/e2e_mavlink.rs` measure the exchange).
    println!(
        "lockstep round trip over loopback TCP (fake sim, blocking reads): {per:?} per exchange"
    );
}

#[test]
fn spec_parsing_and_errors() {
    assert_eq!(PlantSpec::default_sim(3), spec(4563));
    assert_eq!(
        PlantSpec::parse("serial:/dev/ttyACM0:921600").expect("serial"),
        PlantSpec::Serial {
            device: "/dev/ttyACM0".into(),
            baud: 921_600
        }
    );
    assert_eq!(
        PlantSpec::parse("tcp:[::1]:4560").expect("v6"),
        PlantSpec::Tcp {
            host: "::1".into(),
            port: 4560
        }
    );
    assert_eq!(
        PlantSpec::parse("tcp:[::1]:4560").expect("v6").to_string(),
        "tcp:[::1]:4560"
    );
    for bad in [
        "udp:1.2.3.4:5",
        "tcp:localhost",
        "tcp::4560",
        "tcp:h:0",
        "tcp:h:70000",
        "serial:/dev/x",
        "serial::9600",
        "serial:/dev/x:fast",
        "serial:/dev/x:0",
        "4560",
    ] {
        let err = PlantSpec::parse(bad).expect_err(bad);
        assert!(
            err.to_string().contains(bad),
            "error names the input: {err}"
        );
    }
}

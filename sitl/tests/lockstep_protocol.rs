//! Lockstep protocol tests against an in-process server (instances 50..=55).

mod lockstep_support;

use std::net::UdpSocket;
use std::time::Duration;

use lockstep_support::{Client, InProcess, controls_msg, enter_lockstep};
use mavlink_ext::airball::{COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult};
use sitl::airframe::Airframe;
use sitl::server::codec::{FrameParser, FrameWriter, STX_V2};
use sitl::server::lockstep::Speed;
use sitl::sim::Simulator;

const PERIOD_US: u64 = 4000;
const SECOND: Duration = Duration::from_secs(1);

#[test]
fn freewheels_then_steps_exactly_once_per_reply() {
    // Stalls are logged (and counted) after 150 ms here instead of 1 s.
    let server = InProcess::start(50, |c| c.stall_log_ms = 150);
    let mut c = Client::connect(server.port);
    // Freewheel: frames keep coming without any reply, one control period apart.
    let mut times = Vec::new();
    for _ in 0..5 {
        times.push(c.recv_frame(SECOND).expect("freewheel frame").time_us());
    }
    assert!(
        times.windows(2).all(|w| w[1] - w[0] == PERIOD_US),
        "{times:?}"
    );

    let mut f = enter_lockstep(&mut c, 10);
    for _ in 0..5 {
        // Not answered: the simulator holds (sim time frozen).
        assert!(
            c.recv_frame(Duration::from_millis(300)).is_none(),
            "sim advanced without a reply"
        );
        c.reply(f.time_us());
        let next = c.recv_frame(SECOND).expect("frame after reply");
        assert_eq!(next.time_us(), f.time_us() + PERIOD_US);
        f = next;
    }
    let summary = server.stop();
    assert_eq!(summary.exchanges + summary.drained_replies, 15, "{summary}");
    assert_eq!(
        summary.stalls, 5,
        "each 300 ms hold is one stall: {summary}"
    );
    assert!(summary.freewheel_frames >= 5, "{summary}");
}

#[test]
fn frame_order_and_message_rates() {
    let server = InProcess::max_speed(51);
    let mut c = Client::connect(server.port);
    let mut f = enter_lockstep(&mut c, 1);
    let t0 = f.time_us();
    let (mut gps, mut odom, mut hb, mut status, mut frames) = (0, 0, 0, 0, 0);
    // One second of sim time = 250 exchanges.
    while f.time_us() < t0 + 1_000_000 {
        frames += 1;
        let last = f.msgs.len() - 1;
        for (i, m) in f.msgs.iter().enumerate() {
            match m {
                MavMessage::HIL_GPS(g) => {
                    gps += 1;
                    assert_eq!(g.fix_type, 3);
                }
                MavMessage::ODOMETRY(o) => {
                    odom += 1;
                    assert!(o.time_usec <= f.time_us());
                }
                MavMessage::HEARTBEAT(_) => hb += 1,
                MavMessage::AIRBALL_ACTUATOR_STATUS(a) => {
                    status += 1;
                    assert_eq!(a.time_usec, f.time_us());
                }
                MavMessage::HIL_SENSOR(_) => assert_eq!(i, last, "HIL_SENSOR must end the frame"),
                other => panic!("unexpected {other:?}"),
            }
        }
        let bits = f.sensor.fields_updated.bits();
        assert_eq!(bits & 0x3F, 0x3F, "IMU bits on every frame");
        assert_eq!(f.sensor.id, 0);
        c.reply(f.time_us());
        f = c.recv_frame(SECOND).unwrap();
    }
    assert_eq!(frames, 250);
    assert_eq!(status, frames);
    // The same simulator, stepped alone the same way, produces the same sensor frames: the
    // server forwards every GPS fix and mocap pose, and the IMU values unchanged.
    let mut reference = Simulator::new(Airframe::default(), 0, 1000.0).unwrap();
    let (mut ref_gps, mut ref_odom) = (0, 0);
    while reference.time_us() < t0 + 1_000_000 {
        for _ in 0..4 {
            reference.step();
        }
        let r = reference.sample_sensors();
        if r.time_us >= t0 && r.time_us < t0 + 1_000_000 {
            ref_gps += usize::from(r.gps.is_some());
            ref_odom += usize::from(r.mocap.is_some());
        }
        if r.time_us == f.time_us() {
            assert_eq!(f.sensor.xacc, r.imu.accel_frd.x as f32);
            assert_eq!(f.sensor.zacc, r.imu.accel_frd.z as f32);
            assert_eq!(f.sensor.ygyro, r.imu.gyro_frd.y as f32);
        }
    }
    println!("in 1 s of sim time: {gps} HIL_GPS, {odom} mocap ODOMETRY, {hb} HEARTBEAT");
    assert_eq!((gps, odom), (ref_gps, ref_odom));
    assert!(
        gps >= 9 && odom >= 80,
        "sensor rates far too low: GPS {gps}, mocap {odom}"
    );
    assert!((1..=2).contains(&hb), "heartbeat {hb} in 1 s");
    server.stop();
}

fn shaft_cmd0(f: &lockstep_support::SimFrame) -> f32 {
    f.msgs
        .iter()
        .find_map(|m| match m {
            MavMessage::AIRBALL_ACTUATOR_STATUS(a) => Some(a.shaft_cmd[0]),
            _ => None,
        })
        .expect("AIRBALL_ACTUATOR_STATUS in every frame")
}

#[test]
fn motors_zeroed_after_commands_stop_for_0_2_s_and_when_disarmed() {
    let server = InProcess::start(52, |_| {});
    let mut c = Client::connect(server.port);
    let mut controls = [0.0f32; 16];
    controls[0] = 0.5;
    controls[6] = 0.25; // shaft 1 → π/2
    // Freewheel (no lockstep flag): the command is latched until the watchdog fires.
    let before = c.recv_frame(SECOND).unwrap().time_us();
    c.send_controls(before, controls, true, false);
    let is_cmd = |s: f32| (s - std::f32::consts::FRAC_PI_2).abs() < 1e-5;
    let mut first_cmd = None;
    let zero_at = loop {
        let f = c.recv_frame(SECOND).expect("freewheel frame");
        assert!(f.time_us() < before + 1_000_000, "motors never zeroed");
        let s = shaft_cmd0(&f);
        if is_cmd(s) {
            first_cmd.get_or_insert(f.time_us());
        } else if first_cmd.is_some() {
            assert_eq!(s, 0.0);
            break f.time_us();
        }
    };
    // The command is latched at a frame time t and first shows in the frame at t + 4 ms; the
    // watchdog fires at t + 200 ms, so the first zero frame is at t + 204 ms.
    assert_eq!(zero_at - first_cmd.take().unwrap(), 200_000);

    // Disarmed commands are zero whatever the channels say (checked in lockstep, where each
    // reply maps to exactly one frame).
    let f = enter_lockstep(&mut c, 10);
    c.send_controls(f.time_us(), controls, true, true);
    let f = c.recv_frame(SECOND).unwrap();
    assert!(is_cmd(shaft_cmd0(&f)));
    c.send_controls(f.time_us(), controls, false, true);
    let f = c.recv_frame(SECOND).unwrap();
    assert_eq!(shaft_cmd0(&f), 0.0, "disarmed must command zero");

    // Armed throttle reaches the rotors: 0.9 on rotors 1-4 spins them up within the motor lag
    // and the vehicle accelerates upwards (specific force well beyond 1 g).
    let mut lift = [0.0f32; 16];
    lift[..4].fill(0.9);
    let mut f = f;
    for _ in 0..125 {
        c.send_controls(f.time_us(), lift, true, true);
        f = c.recv_frame(SECOND).unwrap();
    }
    let status = f
        .msgs
        .iter()
        .find_map(|m| match m {
            MavMessage::AIRBALL_ACTUATOR_STATUS(a) => Some(a.clone()),
            _ => None,
        })
        .unwrap();
    for i in 0..4 {
        assert!((status.rpm_cmd[i] - 0.9 * 7372.0).abs() < 1.0, "{status:?}");
        assert!(
            (status.rpm_meas[i] / status.rpm_cmd[i] - 1.0).abs() < 0.02,
            "{status:?}"
        );
        assert!(
            (status.thrust_meas[i] / status.thrust_cmd[i] - 1.0).abs() < 0.03,
            "{status:?}"
        );
    }
    assert_eq!(status.rpm_cmd[4], 0.0);
    assert!(
        f.sensor.zacc < -15.0,
        "not accelerating up: zacc {}",
        f.sensor.zacc
    );
    server.stop();
}

#[test]
fn reconnecting_autopilot_is_served_and_physics_continued() {
    let server = InProcess::start(53, |_| {});
    let mut controls = [0.0f32; 16];
    controls[6] = 0.25;
    let last_a = {
        let mut a = Client::connect(server.port);
        let mut f = enter_lockstep(&mut a, 3);
        for _ in 0..10 {
            a.send_controls(f.time_us(), controls, true, true);
            f = a.recv_frame(SECOND).unwrap();
        }
        assert!((shaft_cmd0(&f) - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
        f.time_us()
    }; // disconnect
    std::thread::sleep(Duration::from_millis(400));
    let mut b = Client::connect(server.port);
    let first_b = b.recv_frame(SECOND).expect("served again");
    // The physics freewheeled while nobody was connected, and the watchdog zeroed the motors.
    assert!(
        first_b.time_us() >= last_a + 200_000,
        "{} vs {last_a}",
        first_b.time_us()
    );
    assert_eq!(shaft_cmd0(&first_b), 0.0);
    let mut f = enter_lockstep(&mut b, 3);
    for _ in 0..3 {
        assert!(b.recv_frame(Duration::from_millis(200)).is_none());
        b.reply(f.time_us());
        let next = b.recv_frame(SECOND).unwrap();
        assert_eq!(next.time_us(), f.time_us() + PERIOD_US);
        f = next;
    }
    let summary = server.stop();
    assert_eq!(summary.clients, 2);
}

fn set_interval(c: &mut Client, msg_id: f32, interval_us: f32) {
    c.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        param1: msg_id,
        param2: interval_us,
        ..Default::default()
    }));
}

#[test]
fn set_message_interval_streams_hil_state_quaternion() {
    let server = InProcess::max_speed(54);
    let mut c = Client::connect(server.port);
    let mut f = enter_lockstep(&mut c, 2);
    set_interval(&mut c, 115.0, 20_000.0);
    c.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: 1.0,
        ..Default::default()
    }));
    let (mut acks, mut hsq) = (Vec::new(), 0);
    let t0 = f.time_us();
    while f.time_us() < t0 + 500_000 {
        c.reply(f.time_us());
        f = c.recv_frame(SECOND).unwrap();
        for m in &f.msgs {
            match m {
                MavMessage::COMMAND_ACK(a) => acks.push((a.command, a.result, a.target_system)),
                MavMessage::HIL_STATE_QUATERNION(h) => {
                    hsq += 1;
                    assert_eq!(h.time_usec, f.time_us());
                    assert!((h.attitude_quaternion[0].abs() - 1.0).abs() < 1e-3);
                }
                _ => {}
            }
        }
    }
    assert_eq!(
        acks,
        vec![
            (
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                MavResult::MAV_RESULT_ACCEPTED,
                1
            ),
            (
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                MavResult::MAV_RESULT_UNSUPPORTED,
                1
            ),
        ]
    );
    assert!(
        (24..=26).contains(&hsq),
        "{hsq} HIL_STATE_QUATERNION in 0.5 s at 50 Hz"
    );
    // -1 switches the stream off.
    set_interval(&mut c, 115.0, -1.0);
    let mut after = 0;
    for _ in 0..50 {
        c.reply(f.time_us());
        f = c.recv_frame(SECOND).unwrap();
        after += f
            .msgs
            .iter()
            .filter(|m| matches!(m, MavMessage::HIL_STATE_QUATERNION(_)))
            .count();
    }
    assert!(after <= 1, "still streaming: {after}");
    server.stop();
}

#[test]
fn ground_truth_udp_at_50_hz_of_sim_time() {
    let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let truth_to = rx.local_addr().unwrap();
    rx.set_read_timeout(Some(Duration::from_millis(500)))
        .unwrap();
    // Read concurrently so that no datagram is lost to a full socket buffer.
    let reader = std::thread::spawn(move || {
        let mut p = FrameParser::new();
        let mut buf = [0u8; 1024];
        let mut msgs = Vec::new();
        while let Ok(n) = rx.recv(&mut buf) {
            p.push(&buf[..n]);
            while let Some(fr) = p.next_frame() {
                msgs.push(fr);
            }
        }
        msgs
    });
    // 10× rather than unpaced: the reader thread then never has to drain a burst larger than
    // the socket buffer, even on a loaded machine.
    let server = InProcess::start(55, |c| {
        c.speed = Speed::Factor(10.0);
        if let Some(t) = c.truth.as_mut() {
            t.addr = truth_to;
        }
    });
    let mut c = Client::connect(server.port);
    let mut f = enter_lockstep(&mut c, 1);
    let t0 = f.time_us();
    // Two seconds of sim time, far faster than real time.
    while f.time_us() < t0 + 2_000_000 {
        c.reply(f.time_us());
        f = c.recv_frame(SECOND).unwrap();
    }
    let t1 = f.time_us();
    let server_summary = server.stop();
    let (mut hsq_t, mut odom_t) = (Vec::new(), Vec::new());
    for fr in reader.join().unwrap() {
        assert_eq!((fr.header.system_id, fr.header.component_id), (1, 200));
        match fr.msg {
            MavMessage::HIL_STATE_QUATERNION(h) => hsq_t.push(h.time_usec),
            MavMessage::ODOMETRY(o) => {
                assert!(o.z.is_finite() && o.q[0].is_finite());
                odom_t.push(o.time_usec)
            }
            _ => {}
        }
    }
    let in_window: Vec<u64> = hsq_t
        .iter()
        .copied()
        .filter(|&t| t > t0 && t <= t1)
        .collect();
    assert_eq!(in_window.len(), 100, "2 s at 50 Hz: {}", in_window.len());
    assert!(in_window.windows(2).all(|w| w[1] - w[0] == 20_000));
    assert_eq!(hsq_t, odom_t);
    assert_eq!(
        server_summary.truth_sent as usize,
        hsq_t.len() + odom_t.len()
    );
}

#[test]
fn malformed_bytes_are_skipped_and_counted() {
    let server = InProcess::max_speed(56);
    let mut c = Client::connect(server.port);
    let mut f = enter_lockstep(&mut c, 2);
    // 1. Pure junk.
    c.send_raw(&[0x00, 0x11, 0x22, 0x33, 0x44, 0x55]);
    // 2. A reply with a broken checksum (must not count as a reply).
    let mut w = FrameWriter::new(1, 1);
    w.push(&controls_msg(f.time_us(), [0.0; 16], false, true));
    let n = w.out.len();
    w.out[n - 2] ^= 0x5A;
    c.send_raw(&w.out);
    // 3. An unknown message id.
    let mut unknown = vec![STX_V2, 3, 0, 0, 0, 1, 1, 0x21, 0x43, 0x65, 1, 2, 3];
    let crc = mavlink_ext::calculate_crc(&unknown[1..], 0);
    unknown.extend_from_slice(&crc.to_le_bytes());
    c.send_raw(&unknown);
    // 4. A truncated frame: header promising 200 bytes that never come.
    c.send_raw(&[STX_V2, 200, 0, 0, 7, 1, 1, 93, 0, 0]);
    assert!(
        c.recv_frame(Duration::from_millis(300)).is_none(),
        "a bad frame was taken as a reply"
    );
    // A valid reply right behind the garbage is still served.
    c.reply(f.time_us());
    let next = c.recv_frame(SECOND).expect("served after garbage");
    assert_eq!(next.time_us(), f.time_us() + PERIOD_US);
    f = next;
    // MAVLink 1 replies work too.
    let mut v1 = Vec::new();
    let header = mavlink_ext::MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    mavlink_ext::write_v1_msg(
        &mut v1,
        header,
        &controls_msg(f.time_us(), [0.0; 16], false, true),
    )
    .unwrap();
    c.send_raw(&v1);
    assert_eq!(
        c.recv_frame(SECOND).expect("v1 reply").time_us(),
        f.time_us() + PERIOD_US
    );
    drop(c);
    let s = server.stop();
    assert!(s.link.crc_errors >= 1, "{s}");
    assert_eq!(s.link.unknown_ids, 1, "{s}");
    assert_eq!(s.link.truncated, 1, "{s}");
    assert!(s.link.junk_bytes >= 6, "{s}");
}

//! Pure parts of the `airball` runner: framing, tlog format, clock and setpoint timing,
//! commands, take-off profile, log rows, command line.

use std::time::{Duration, Instant};

use clap::Parser;
use mavlink_ext::airball::{
    COMMAND_ACK_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag,
    MavResult, MavState, MavType, ODOMETRY_DATA, SYSTEM_TIME_DATA,
};
use missions::Mission;
use missions::runner::cli::{Cli, CliCommand, Speed, parse_speed};
use missions::runner::clock::{
    DualTimer, SetpointSchedule, VehicleClock, telemetry_time_us, time_boot_ms,
};
use missions::runner::command::{Command, CommandLink, Outcome, Poll};
use missions::runner::frame::{Encoder, split_frames};
use missions::runner::recorder::{TruthSample, build_row};
use missions::runner::setpoint::{PoseSetpoint, SentSetpoints};
use missions::runner::takeoff::{TakeoffConfig, takeoff_mission};
use missions::runner::tlog::{TlogWriter, parse_tlog};
use missions::runner::vehicle::px4;
use missions::runner::{run_dir_name, utc_timestamp};
use nalgebra::{UnitQuaternion, Vector3};

fn heartbeat(custom_mode: u32, armed: bool) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_HEXAROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: if armed {
            MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        } else {
            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        },
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

#[test]
fn frames_round_trip_through_split_and_decode() {
    let mut enc = Encoder::new(42, 7);
    let a = enc.encode(&heartbeat(px4::custom_mode(6, 0), true));
    let sp = PoseSetpoint::hold(
        1_234_000,
        Vector3::new(1.0, -2.0, -3.0),
        UnitQuaternion::identity(),
    );
    let b = enc.encode(&sp.to_message(1, 1));
    // Two frames in one datagram, with garbage before, between and after.
    let mut datagram = vec![0x00, 0x13];
    datagram.extend(&a);
    datagram.extend([0xFD, 0x05]); // a start byte that is no frame
    datagram.extend(&b);
    datagram.push(0x77);
    let frames = split_frames(&datagram);
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[0].bytes, &a[..]);
    assert_eq!(frames[1].bytes, &b[..]);
    assert_eq!((frames[0].system_id, frames[0].component_id), (42, 7));
    assert_eq!(frames[1].msg_id, 52002);
    match frames[1].decode() {
        Some(MavMessage::AIRBALL_POSE_SETPOINT(m)) => {
            assert_eq!(m.time_boot_ms, 1234);
            assert_eq!((m.x, m.y, m.z), (1.0, -2.0, -3.0));
            assert_eq!(m.q, [1.0, 0.0, 0.0, 0.0]);
        }
        other => panic!("not a pose setpoint: {other:?}"),
    }
    // Sequence numbers run on.
    assert_eq!(a[4], 0);
    assert_eq!(b[4], 1);
}

#[test]
fn a_corrupt_frame_is_skipped_and_the_next_one_found() {
    let mut enc = Encoder::new(1, 1);
    let mut bad = enc.encode(&heartbeat(0, false));
    let good = enc.encode(&heartbeat(0, true));
    let n = bad.len();
    bad[n - 1] ^= 0xFF; // checksum
    let mut datagram = bad.clone();
    datagram.extend(&good);
    let frames = split_frames(&datagram);
    assert_eq!(frames.len(), 1);
    assert_eq!(frames[0].bytes, &good[..]);
}

#[test]
fn tlog_records_are_timestamp_then_frame_and_read_back() {
    let mut enc = Encoder::new(255, 190);
    let f1 = enc.encode(&heartbeat(0, false));
    let f2 = enc.encode(&MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: 1,
        time_boot_ms: 99,
    }));
    let mut w = TlogWriter::new(Vec::new());
    w.write(1_700_000_000_000_001, &f1).unwrap();
    w.write(1_700_000_000_000_002, &f2).unwrap();
    assert_eq!(w.records(), 2);
    let bytes = w.into_inner().unwrap();
    // The format pymavlink reads: 8-byte big-endian µs, then the raw frame.
    assert_eq!(&bytes[..8], &1_700_000_000_000_001u64.to_be_bytes());
    assert_eq!(bytes[8], 0xFD);
    assert_eq!(bytes.len(), 16 + f1.len() + f2.len());
    let log = parse_tlog(&bytes).unwrap();
    assert_eq!(log.trailing_bytes, 0);
    assert_eq!(log.records.len(), 2);
    assert_eq!(log.records[0].unix_us, 1_700_000_000_000_001);
    assert_eq!(log.records[1].frame, f2);
    let frames = split_frames(&log.records[1].frame);
    assert!(matches!(frames[0].decode(), Some(MavMessage::SYSTEM_TIME(m)) if m.time_boot_ms == 99));
    // A record cut short by a kill is reported, not an error.
    let cut = &bytes[..bytes.len() - 3];
    let log = parse_tlog(cut).unwrap();
    assert_eq!(log.records.len(), 1);
    assert_eq!(log.trailing_bytes, 8 + f2.len() - 3);
    // Garbage after a timestamp is an error.
    let mut junk = bytes.clone();
    junk[8] = 0x00;
    assert!(parse_tlog(&junk).is_err());
}

#[test]
fn vehicle_clock_only_moves_forward_and_reads_boot_stamps() {
    let mut c = VehicleClock::default();
    assert_eq!(c.now_us(), None);
    assert!(c.observe(5_000));
    assert!(!c.observe(4_000), "reordered datagram");
    assert!(!c.observe(5_000));
    assert!(c.observe(6_000));
    assert_eq!(c.now_us(), Some(6_000));
    let st = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: 1_700_000_000_000_000,
        time_boot_ms: 1500,
    });
    assert_eq!(
        telemetry_time_us(&st),
        Some(1_500_000),
        "boot time, not UNIX time"
    );
    assert_eq!(telemetry_time_us(&heartbeat(0, false)), None);
}

#[test]
fn setpoints_are_due_every_interval_and_stamped_ahead() {
    let mut s = SetpointSchedule::new(50.0, 0.010);
    assert_eq!(s.interval_us(), 20_000);
    assert_eq!(s.due(1_000_000), Some(1_010_000));
    assert_eq!(s.due(1_004_000), None);
    assert_eq!(s.due(1_019_999), None);
    assert_eq!(s.due(1_020_000), Some(1_030_000));
    // After a stall: one setpoint now, not a burst.
    assert_eq!(
        s.due(5_000_400),
        Some(5_010_000),
        "rounded to the millisecond sent"
    );
    assert_eq!(s.due(5_000_500), None);
    s.reset();
    assert!(s.due(5_000_600).is_some());
    assert_eq!(time_boot_ms(5_010_000), 5010);
    assert_eq!(
        time_boot_ms((1u64 << 32) * 1000 + 7000),
        7,
        "wraps as the u32 field"
    );
    // Bad rates fall back to 50 Hz rather than dividing by zero.
    assert_eq!(SetpointSchedule::new(0.0, -1.0).interval_us(), 20_000);
    assert_eq!(SetpointSchedule::new(f64::NAN, 0.0).lookahead_us(), 0);
}

#[test]
fn dual_timer_fires_on_sim_or_wall_time() {
    let t0 = Instant::now();
    let mut d = DualTimer::new(0.5, 1.0);
    assert!(d.fire(Some(0), t0), "first call fires");
    assert!(!d.fire(Some(400_000), t0));
    assert!(d.fire(Some(500_000), t0), "0.5 s of sim time");
    assert!(!d.fire(Some(600_000), t0 + Duration::from_millis(500)));
    assert!(
        d.fire(Some(600_000), t0 + Duration::from_millis(1100)),
        "1 s of wall time"
    );
    assert!(!d.fire(None, t0 + Duration::from_millis(1200)));
}

#[test]
fn extrapolation_follows_velocity_acceleration_and_body_rate() {
    let sp = PoseSetpoint {
        stamp_us: 2_000_000,
        p_ned: Vector3::new(1.0, 0.0, -3.0),
        v_ned: Vector3::new(0.5, 0.0, 0.0),
        a_ned: Vector3::new(0.0, 2.0, 0.0),
        q_ned_frd: UnitQuaternion::identity(),
        omega_frd: Vector3::new(0.0, 0.0, 1.0),
    };
    let (p, q) = sp.extrapolate(2_100_000);
    assert!((p - Vector3::new(1.05, 0.01, -3.0)).norm() < 1e-12);
    assert!((q.angle() - 0.1).abs() < 1e-12);
    // Backwards too (a stamp ahead of the vehicle clock).
    let (p, _) = sp.extrapolate(1_900_000);
    assert!((p.x - 0.95).abs() < 1e-12);

    let mut sent = SentSetpoints::default();
    assert!(sent.tracked_at(0).is_none());
    sent.push(1_990_000, sp);
    let later = PoseSetpoint {
        stamp_us: 2_020_000,
        p_ned: Vector3::new(9.0, 9.0, 9.0),
        ..sp
    };
    sent.push(2_010_000, later);
    assert!(sent.tracked_at(1_980_000).is_none(), "nothing sent yet");
    let (p, _) = sent.tracked_at(2_000_000).unwrap();
    assert!(
        (p.x - 1.0).abs() < 1e-12,
        "the first one, extrapolated to its own stamp"
    );
    let (p, _) = sent.tracked_at(2_015_000).unwrap();
    assert!(p.x > 8.0, "the second one once sent");
}

#[test]
fn commands_resend_with_confirmation_and_finish_on_ack() {
    let t0 = Instant::now();
    let mut link = CommandLink::new(3, 1, Duration::from_millis(100), 3);
    assert_eq!(link.poll(t0), Poll::Idle);
    let msg = link.start(Command::arm(), t0);
    match &msg {
        MavMessage::COMMAND_LONG(m) => {
            assert_eq!(m.command, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
            assert_eq!(
                (m.target_system, m.target_component, m.confirmation),
                (3, 1, 0)
            );
            assert_eq!(m.param1, 1.0);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(link.poll(t0 + Duration::from_millis(50)), Poll::Waiting);
    match link.poll(t0 + Duration::from_millis(150)) {
        Poll::Resend(msg) => match *msg {
            MavMessage::COMMAND_LONG(m) => assert_eq!(m.confirmation, 1),
            other => panic!("{other:?}"),
        },
        other => panic!("{other:?}"),
    }
    let ack = |command, result| COMMAND_ACK_DATA {
        command,
        result,
        ..Default::default()
    };
    // An ACK of another command changes nothing; IN_PROGRESS restarts the wait.
    link.on_ack(
        &ack(MavCmd::MAV_CMD_NAV_LAND, MavResult::MAV_RESULT_ACCEPTED),
        t0,
    );
    link.on_ack(
        &ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_IN_PROGRESS,
        ),
        t0 + Duration::from_millis(240),
    );
    assert_eq!(link.poll(t0 + Duration::from_millis(300)), Poll::Waiting);
    link.on_ack(
        &ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        ),
        t0,
    );
    assert_eq!(
        link.poll(t0 + Duration::from_millis(301)),
        Poll::Finished(
            Command::arm(),
            Outcome::Ack(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
        )
    );
    assert!(!link.busy());
    // Without any answer: three sends, then NoAck.
    link.start(Command::land(), t0);
    assert!(matches!(
        link.poll(t0 + Duration::from_millis(101)),
        Poll::Resend(_)
    ));
    assert!(matches!(
        link.poll(t0 + Duration::from_millis(202)),
        Poll::Resend(_)
    ));
    assert!(matches!(
        link.poll(t0 + Duration::from_millis(303)),
        Poll::Finished(_, Outcome::NoAck)
    ));
}

#[test]
fn command_parameters_follow_the_standard() {
    let m = Command::set_mode(px4::MAIN_OFFBOARD, 0);
    assert_eq!(
        (m.cmd, m.params[0], m.params[1], m.params[2]),
        (MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 6.0, 0.0)
    );
    let m = Command::message_interval(52000, 50.0);
    assert_eq!((m.params[0], m.params[1]), (52000.0, 20_000.0));
    assert_eq!(Command::disarm(true).params[1], 21196.0);
    assert!(
        Command::land().params[6].is_nan(),
        "NaN altitude: land where it is"
    );
    assert_eq!(px4::custom_mode(6, 0), 6 << 16);
    assert_eq!(px4::custom_mode(4, 6), 4 << 16 | 6 << 24);
    assert_eq!(px4::decode(px4::custom_mode(4, 3)), (4, 3));
    assert_eq!(px4::name(px4::custom_mode(4, 6)), "AUTO.LAND");
    assert_eq!(px4::name(px4::custom_mode(6, 0)), "OFFBOARD");
}

#[test]
fn takeoff_climbs_from_rest_to_the_hover_point_and_holds() {
    let cfg = TakeoffConfig::default();
    cfg.validate().unwrap();
    let q0 = UnitQuaternion::from_euler_angles(0.01, -0.02, 0.3);
    let q1 = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.0);
    let hover = Vector3::new(0.0, 0.0, -3.0);
    let m = takeoff_mission(&cfg, &q0, &hover, &q1).unwrap();
    let climb = m.segments()[0].duration_s;
    assert!(
        (climb - 1.875 * 3.0 / cfg.climb_speed_mps).abs() < 1e-9,
        "{climb}"
    );
    assert!((m.duration() - climb - cfg.hold_s).abs() < 1e-9);
    let r = m.reference_at(0.0);
    assert!(r.p_ned.norm() < 1e-9 && r.v_ned.norm() < 1e-9);
    assert!(
        r.q_ned_frd.angle_to(&q0) < 1e-6,
        "starts at the resting attitude"
    );
    let mid = m.reference_at(climb / 2.0);
    assert!((mid.p_ned.z + 1.5).abs() < 1e-9);
    assert!(
        (mid.v_ned.z + 1.875 * 3.0 / climb).abs() < 1e-6,
        "peak climb rate"
    );
    let end = m.reference_at(m.duration());
    assert!((end.p_ned - hover).norm() < 1e-9 && end.v_ned.norm() < 1e-12);
    assert!(end.q_ned_frd.angle_to(&q1) < 1e-6);
    // A big turn slows the climb to the turn rate.
    let upside = UnitQuaternion::from_euler_angles(std::f64::consts::PI * 0.9, 0.0, 0.0);
    let m = takeoff_mission(&cfg, &q1, &hover, &upside).unwrap();
    assert!(m.segments()[0].duration_s > 1.875 * 162.0 / 45.0 - 1e-6);
    // Bad settings are refused.
    let bad = TakeoffConfig {
        capture_s: 5.0,
        ..cfg
    };
    assert!(bad.validate().is_err());
    let bad = TakeoffConfig {
        hover_height_m: f64::NAN,
        ..cfg
    };
    assert!(bad.validate().is_err());
}

#[test]
fn truth_odometry_velocity_is_turned_from_body_to_ned() {
    let q = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let odo = ODOMETRY_DATA {
        time_usec: 7_000_000,
        x: 1.0,
        y: 2.0,
        z: -3.0,
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        vx: 1.0, // forward, heading east
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    };
    let t = TruthSample::from_odometry(&odo).unwrap();
    assert!(
        (t.v_ned - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-6,
        "{:?}",
        t.v_ned
    );
    assert_eq!(t.time_us, 7_000_000);
    let bad = ODOMETRY_DATA { q: [0.0; 4], ..odo };
    assert!(TruthSample::from_odometry(&bad).is_none());

    let mission =
        Mission::load(concat!(env!("CARGO_MANIFEST_DIR"), "/maneuvers/hover.toml")).unwrap();
    let origin = Vector3::new(0.0, 0.0, -3.2);
    let r = mission.reference_at(1.0).offset(&origin);
    let offset = Vector3::new(0.0, 0.0, 0.1);
    let row = build_row(1.0, &r, &t, &offset, None, None);
    assert_eq!((row.ref_z_m, row.z_m), (-3.2, -2.9));
    assert!(
        row.sp_x_m.is_nan()
            && row.sp_qw.is_nan()
            && row.thrust_1_n.is_nan()
            && row.shaft_6_rad.is_nan()
    );
    assert_eq!(row.t_s, 1.0);
}

#[test]
fn command_line_parses_and_validates() {
    let cli = Cli::try_parse_from([
        "airball",
        "fly",
        "m.toml",
        "--speed-factor",
        "max",
        "--instance",
        "7",
        "--seed",
        "3",
    ])
    .unwrap();
    match cli.command {
        CliCommand::Fly(a) => {
            assert_eq!(a.speed_factor, Speed::Max);
            assert_eq!((a.procs.instance, a.procs.seed), (7, Some(3)));
            assert_eq!(a.setpoint_rate, 50.0);
            assert_eq!(a.out, None);
            // Unpaced, both processes spin before blocking unless told otherwise.
            assert_eq!(a.procs.spin_us_at(Speed::Max), 50);
            assert_eq!(a.procs.spin_us_at(Speed::Factor(10.0)), 0);
        }
        other => panic!("{other:?}"),
    }
    let cli = Cli::try_parse_from(["airball", "fly", "m.toml", "--spin-us", "0"]).unwrap();
    assert!(matches!(cli.command, CliCommand::Fly(a) if a.procs.spin_us_at(Speed::Max) == 0));
    let cli = Cli::try_parse_from(["airball", "fly", "m.toml"]).unwrap();
    // Unpaced by default: the lockstep gate keeps the vehicle within reach of the stream.
    assert!(
        matches!(cli.command, CliCommand::Fly(a) if a.speed_factor == Speed::Max && !a.no_lockstep)
    );
    let cli =
        Cli::try_parse_from(["airball", "sim", "--sitl-arg=--rate", "--sitl-arg", "2000"]).unwrap();
    match cli.command {
        CliCommand::Sim(a) => {
            assert_eq!(a.speed_factor, Speed::Factor(1.0));
            assert_eq!(a.procs.sitl_args, ["--rate", "2000"]);
        }
        other => panic!("{other:?}"),
    }
    for bad in [
        vec!["airball", "fly"],
        vec!["airball", "fly", "m.toml", "--speed-factor", "0"],
        vec!["airball", "fly", "m.toml", "--speed-factor", "fast"],
        vec!["airball", "fly", "m.toml", "--instance", "100"],
        vec!["airball", "fly", "m.toml", "--hover-height", "-1"],
        vec!["airball", "fly", "m.toml", "--setpoint-rate", "nan"],
        vec!["airball", "sim", "--bogus"],
        vec!["airball", "report"],
    ] {
        assert!(Cli::try_parse_from(&bad).is_err(), "{bad:?} accepted");
    }
    assert_eq!(parse_speed("MAX"), Ok(Speed::Max));
    assert_eq!(parse_speed("2.5"), Ok(Speed::Factor(2.5)));
    assert!(parse_speed("inf").is_err());
    assert_eq!(Speed::Max.to_string(), "max");
    assert_eq!(Speed::Factor(20.0).to_string(), "20");
}

#[test]
fn run_directories_are_named_by_utc_time() {
    assert_eq!(utc_timestamp(0), "19700101-000000");
    assert_eq!(utc_timestamp(951_782_400), "20000229-000000", "leap day");
    assert_eq!(utc_timestamp(1_700_000_000), "20231114-221320");
    assert_eq!(utc_timestamp(4_102_444_799), "20991231-235959");
    assert_eq!(run_dir_name("flips x/2", 0), "flips_x_2-19700101-000000");
}

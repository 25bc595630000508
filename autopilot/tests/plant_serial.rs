//! Plant link over a serial port, tested through a pseudo-terminal pair.

mod plant_common;

use std::time::Duration;

use autopilot::plant::{Home, PlantError, PlantLink, PlantLinkConfig, PlantSpec};
use autopilot::types::{ActuatorOutputs, ROTORS};
use mavlink_ext::MavlinkReader;
use mavlink_ext::airball::MavMessage;
use plant_common::*;
use serialport::{SerialPort, TTYPort};

fn cfg() -> PlantLinkConfig {
    PlantLinkConfig {
        recv_timeout: Some(Duration::from_secs(5)),
        ..PlantLinkConfig::for_instance(71)
    }
}

/// The I/O board's side: answer `frames` lockstep frames, checking each reply.
fn board(mut master: TTYPort, frames: u64) -> std::thread::JoinHandle<()> {
    master.set_timeout(Duration::from_secs(5)).expect("timeout");
    std::thread::spawn(move || {
        let home = Home::default();
        let mut reader = MavlinkReader::new(master.try_clone_native().expect("clone"));
        assert!(matches!(
            read_until(&mut reader, |_| true),
            MavMessage::HEARTBEAT(_)
        ));
        for k in 1..=frames {
            send(&mut master, &full_frame(&home, 20_000 + k * 4000));
            let m = read_until(&mut reader, |m| {
                matches!(m, MavMessage::HIL_ACTUATOR_CONTROLS(_))
            });
            let MavMessage::HIL_ACTUATOR_CONTROLS(c) = m else {
                unreachable!()
            };
            assert_eq!(c.time_usec, 20_000 + k * 4000);
            assert!((c.controls[0] - 0.5).abs() < 1e-6);
        }
    })
}

fn run_frames(link: &mut PlantLink, frames: u64) {
    let out = ActuatorOutputs {
        throttle: [0.5; ROTORS],
        armed: true,
        ..Default::default()
    };
    for k in 1..=frames {
        let f = link.recv_frame().expect("frame over serial");
        assert_eq!(f.imu.time_us, 20_000 + k * 4000);
        assert!(f.gps.is_some() && f.mocap.is_some() && f.actuators.is_some());
        link.send_actuators(f.imu.time_us, &out)
            .expect("send over serial");
    }
}

#[test]
fn lockstep_over_a_pty_opened_by_path() {
    let (master, slave) = TTYPort::pair().expect("pty pair");
    let device = slave.name().expect("slave name");
    let spec = PlantSpec::parse(&format!("serial:{device}:921600")).expect("spec");
    let board = board(master, 50);
    let mut link = PlantLink::connect(spec, cfg()).expect("open the pty slave");
    drop(slave); // the link holds its own descriptor
    run_frames(&mut link, 50);
    board.join().expect("board");
    assert_eq!(link.counters().frames, 50);
    // The board is gone (master closed): the link reports it rather than hanging.
    match link.recv_frame() {
        Err(PlantError::Disconnected(_)) | Err(PlantError::Timeout) => {}
        other => panic!("expected a dead link, got {other:?}"),
    }
}

#[test]
fn lockstep_over_an_open_port() {
    let (master, slave) = TTYPort::pair().expect("pty pair");
    let board = board(master, 20);
    let mut link = PlantLink::from_serial_port(slave, cfg()).expect("link");
    run_frames(&mut link, 20);
    board.join().expect("board");
    assert!(matches!(
        link.reconnect(),
        Err(PlantError::NotReconnectable)
    ));
}

#[test]
fn missing_device_is_a_clear_error() {
    let spec = PlantSpec::parse("serial:/dev/does-not-exist-h5:115200").expect("spec");
    match PlantLink::connect(spec, cfg()) {
        Err(PlantError::Connect { spec, reason }) => {
            assert!(spec.contains("/dev/does-not-exist-h5"), "{spec}: {reason}");
        }
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("opened a device that does not exist"),
    }
}

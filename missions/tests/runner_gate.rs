//! The lockstep gate between the autopilot and the simulator, with stand-in TCP endpoints:
//! sensors wait for the allowed time, everything else passes, a stuck gate opens by itself.

#![allow(clippy::unwrap_used)]

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use mavlink_ext::airball::{HIL_ACTUATOR_CONTROLS_DATA, HIL_SENSOR_DATA, MavMessage};
use missions::runner::frame::{Encoder, split_frames};
use missions::runner::gate::{GATE_ESCAPE, Gate, LockstepProxy, hil_sensor_time_us};

/// Read frames from `s` until `want` HIL_SENSOR times arrived or `timeout` passed.
fn read_sensor_times(
    s: &mut TcpStream,
    buf: &mut Vec<u8>,
    want: usize,
    timeout: Duration,
) -> Vec<u64> {
    s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    let deadline = Instant::now() + timeout;
    let mut times = Vec::new();
    let mut chunk = [0u8; 4096];
    while times.len() < want && Instant::now() < deadline {
        if let Ok(n) = s.read(&mut chunk) {
            buf.extend_from_slice(&chunk[..n]);
        }
        let frames = split_frames(buf);
        let used: usize = frames.iter().map(|f| f.bytes.len()).sum();
        times.extend(frames.iter().filter_map(|f| hil_sensor_time_us(f.bytes)));
        if used == buf.len() {
            buf.clear();
        }
    }
    times
}

#[test]
fn sensors_wait_at_the_gate_and_actuator_frames_pass() {
    let sim_listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let gate = Gate::new();
    gate.allow_until(20_000);
    let mut proxy = LockstepProxy::bind(sim_listener.local_addr().unwrap(), gate.clone()).unwrap();
    let proxy_addr = proxy.local_addr().unwrap();
    let mut ap = TcpStream::connect(proxy_addr).unwrap();
    proxy
        .connect(Duration::from_secs(5), &mut || Ok(()))
        .unwrap();
    let (mut sim, _) = sim_listener.accept().unwrap();

    // The simulator sends ten sensor frames 4 ms apart, all at once.
    let mut enc = Encoder::new(1, 200);
    let mut bytes = Vec::new();
    for k in 0..10u64 {
        bytes.extend(enc.encode(&MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
            time_usec: k * 4000 + 4000,
            ..Default::default()
        })));
    }
    sim.write_all(&bytes).unwrap();
    let mut buf = Vec::new();
    let first = read_sensor_times(&mut ap, &mut buf, 10, Duration::from_millis(200));
    assert_eq!(
        first,
        vec![4000, 8000, 12000, 16000, 20000],
        "only up to the allowed time"
    );
    // The other direction is not gated.
    let mut ap_enc = Encoder::new(1, 1);
    let act = ap_enc.encode(&MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec: 20_000,
        flags: mavlink_ext::airball::HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
        ..Default::default()
    }));
    ap.write_all(&act).unwrap();
    let mut got = vec![0u8; act.len()];
    sim.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    sim.read_exact(&mut got).unwrap();
    assert_eq!(got, act);
    // Raising the gate lets the rest through.
    gate.allow_until(40_000);
    let rest = read_sensor_times(&mut ap, &mut buf, 5, Duration::from_secs(2));
    assert_eq!(rest, vec![24000, 28000, 32000, 36000, 40000]);
    assert_eq!(gate.escapes(), 0);
    assert!(gate.held_us() > 0);
}

#[test]
fn a_gate_left_closed_opens_by_itself() {
    let sim_listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let gate = Gate::new();
    gate.allow_until(0);
    let mut proxy = LockstepProxy::bind(sim_listener.local_addr().unwrap(), gate.clone()).unwrap();
    let mut ap = TcpStream::connect(proxy.local_addr().unwrap()).unwrap();
    proxy
        .connect(Duration::from_secs(5), &mut || Ok(()))
        .unwrap();
    let (mut sim, _) = sim_listener.accept().unwrap();
    let mut enc = Encoder::new(1, 200);
    sim.write_all(&enc.encode(&MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
        time_usec: 1_000_000,
        ..Default::default()
    })))
    .unwrap();
    let t = Instant::now();
    let mut buf = Vec::new();
    let times = read_sensor_times(&mut ap, &mut buf, 1, Duration::from_secs(3));
    assert_eq!(times, vec![1_000_000]);
    assert!(t.elapsed() >= GATE_ESCAPE - Duration::from_millis(50));
    assert_eq!(gate.escapes(), 1);
}

#[test]
fn the_proxy_gives_up_when_told_or_when_nobody_connects() {
    let sim_listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let mut proxy = LockstepProxy::bind(sim_listener.local_addr().unwrap(), Gate::new()).unwrap();
    let err = proxy
        .connect(Duration::from_secs(5), &mut || {
            Err("airball-autopilot exited".into())
        })
        .unwrap_err();
    assert!(err.contains("exited"), "{err}");
    let err = proxy
        .connect(Duration::from_millis(50), &mut || Ok(()))
        .unwrap_err();
    assert!(err.contains("did not connect"), "{err}");
}

//! Scheduled fault injection (sitl::faults, Air-Ball extension of MAV_CMD_INJECT_FAILURE on the
//! ground-truth socket): param4 = sim time [s] at which the change lands. Sent over a real
//! loopback UDP socket; the fault must land at exactly the first physics step starting at or
//! after that time, identical to a twin that had the fault applied there in code, and the
//! COMMAND_ACK (ACCEPTED = scheduled) must come at once.

use std::net::UdpSocket;
use std::time::Duration;

use mavlink_ext::airball::{COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult};
use nalgebra::Vector3;
use sitl::airframe::Airframe;
use sitl::server::codec::{FrameParser, FrameWriter};
use sitl::sim::{ActuatorCommand, Simulator, VehicleState};
use sitl::truth::{TruthConfig, TruthStream};

const G: f64 = 9.80665;
const PHYSICS_HZ: f64 = 1000.0;

/// A simulator hovering 3 m up on rotors 1-4 at hover speed.
fn hovering(seed: u64) -> Simulator {
    let mut sim = Simulator::new(Airframe::default(), seed, PHYSICS_HZ).expect("sim");
    let throttle = sim
        .thrust_curve()
        .command_for_thrust(sim.airframe().body.mass_kg * G / 4.0);
    let rpm = throttle * sim.thrust_curve().max_rpm();
    sim.set_state(&VehicleState::at_rest(Vector3::new(0.0, 0.0, -3.0)));
    sim.set_actuator_state(&[rpm, rpm, rpm, rpm, 0.0, 0.0], &[0.0; 6]);
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[..4].fill(throttle);
    sim.set_command(&cmd);
    sim
}

/// A truth stream that obeys injection, and the test's socket that has learnt its address.
fn truth_link(sim: &Simulator) -> (TruthStream, UdpSocket, std::net::SocketAddr) {
    let rx = UdpSocket::bind("127.0.0.1:0").expect("bind");
    rx.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let mut t = TruthStream::new(&TruthConfig {
        allow_failure_injection: true,
        ..TruthConfig::loopback(rx.local_addr().expect("addr"))
    })
    .expect("truth stream");
    t.send(&sim.truth());
    let mut buf = [0u8; 512];
    let (_, sim_addr) = rx.recv_from(&mut buf).expect("truth datagram");
    let _ = rx.recv_from(&mut buf).expect("truth datagram");
    (t, rx, sim_addr)
}

/// Send INJECT_FAILURE(unit, type, instance, param4 = time) and return the COMMAND_ACK result.
fn inject(
    t: &mut TruthStream,
    rx: &UdpSocket,
    to: std::net::SocketAddr,
    sim: &mut Simulator,
    params: [f32; 4],
) -> MavResult {
    let mut w = FrameWriter::new(255, 190);
    w.push(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_INJECT_FAILURE,
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        target_system: 1,
        target_component: 200,
        ..Default::default()
    }));
    rx.send_to(&w.out, to).expect("send");
    // Loopback delivery is immediate; poll until the kernel has it (no physics step between).
    for _ in 0..1000 {
        if t.poll_commands(sim) > 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut p = FrameParser::new();
    let mut buf = [0u8; 512];
    loop {
        let n = rx.recv(&mut buf).expect("a COMMAND_ACK");
        p.push(&buf[..n]);
        while let Some(f) = p.next_frame() {
            if let MavMessage::COMMAND_ACK(a) = f.msg {
                return a.result;
            }
        }
    }
}

#[test]
fn a_scheduled_rotor_failure_lands_at_its_physics_step_and_matches_a_twin() {
    let mut sim = hovering(7);
    let mut twin = hovering(7);
    let (mut t, rx, to) = truth_link(&sim);
    sim.step_n(100);
    twin.step_n(100);
    // Rotor 2 off at 0.5 s (exact in f32), scheduled 0.4 s ahead: ACCEPTED at once.
    let r = inject(&mut t, &rx, to, &mut sim, [101.0, 1.0, 2.0, 0.5]);
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    assert!(
        !sim.faults().any(),
        "a scheduled fault must not apply at once"
    );
    assert_eq!(sim.scheduled_faults(), 1);
    // Steps starting at 0.100 .. 0.499 s: no fault.
    while sim.time_us() < 500_000 {
        sim.step();
        twin.step();
        assert!(!sim.faults().any(), "applied early at {} µs", sim.time_us());
    }
    assert_eq!(sim.time_us(), 500_000);
    // The step starting at 0.500 s carries it; the twin gets it in code at the same point.
    twin.set_rotor_failed(1, true);
    sim.step();
    twin.step();
    assert!(sim.faults().rotor_off[1] && sim.scheduled_faults() == 0);
    for _ in 0..500 {
        sim.step();
        twin.step();
    }
    let (a, b) = (sim.truth(), twin.truth());
    assert_eq!(a.p_ned, b.p_ned, "not the same flight as the twin");
    assert_eq!(a.q_ned_frd, b.q_ned_frd);
    assert_eq!(a.actuators.rpm, b.actuators.rpm);
    // And the fault did something: rotor 2 spun down.
    assert!(a.actuators.rpm[1] < 0.5 * a.actuators.rpm[0]);
}

#[test]
fn a_time_between_steps_lands_at_the_next_step_and_the_past_is_refused() {
    let mut sim = hovering(3);
    let (mut t, rx, to) = truth_link(&sim);
    sim.step_n(10);
    // 0.0205 s: between the steps starting at 20 and 21 ms → the one at 21 ms.
    let r = inject(&mut t, &rx, to, &mut sim, [6.0, 1.0, 0.0, 0.0205]);
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    while sim.time_us() <= 21_000 {
        assert!(!sim.faults().mocap_off, "early at {} µs", sim.time_us());
        sim.step();
    }
    assert!(sim.faults().mocap_off);
    // A time already past: TEMPORARILY_REJECTED, nothing changes.
    let r = inject(&mut t, &rx, to, &mut sim, [4.0, 1.0, 0.0, 0.01]);
    assert_eq!(r, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    // Negative time: DENIED; NaN / 0: now, as PX4.
    let r = inject(&mut t, &rx, to, &mut sim, [4.0, 1.0, 0.0, -1.0]);
    assert_eq!(r, MavResult::MAV_RESULT_DENIED);
    assert!(!sim.faults().gps_off && sim.scheduled_faults() == 0);
    let r = inject(&mut t, &rx, to, &mut sim, [4.0, 1.0, 0.0, f32::NAN]);
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    assert!(sim.faults().gps_off);
    // reset() forgets what is scheduled.
    let r = inject(&mut t, &rx, to, &mut sim, [4.0, 0.0, 0.0, 1.0]);
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    sim.reset();
    assert_eq!(sim.scheduled_faults(), 0);
}

//! The lockstep gate between the ground station and the simulator: the runner's [`Gate`]
//! against the simulator's own end (`sitl::server::gate::SimGate`) over loopback UDP. Frames
//! wait for the allowed time, a stuck gate opens by itself, and the simulator's hold reports
//! reach the runner.

#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

use missions::runner::gate::{GATE_ESCAPE, Gate};
use sitl::server::gate::SimGate;

/// A gate pair: the station, and the simulator's end after its hello arrived.
fn pair() -> (std::sync::Arc<Gate>, SimGate) {
    let gate = Gate::bind().unwrap();
    let sim = SimGate::connect(gate.local_addr().unwrap()).unwrap();
    let t = Instant::now();
    while !gate.connected() {
        // A hang guard only: the hello crosses loopback at once.
        assert!(t.elapsed() < Duration::from_secs(60), "no hello");
        std::thread::sleep(Duration::from_millis(1));
    }
    (gate, sim)
}

/// Let a datagram cross loopback.
fn settle() {
    std::thread::sleep(Duration::from_millis(20));
}

#[test]
fn frames_wait_for_the_allowed_time_and_pass_when_raised() {
    let (gate, mut sim) = pair();
    assert!(!sim.wait_for(1_000_000), "open until told otherwise");
    gate.allow_until(20_000);
    settle();
    for t in [4000, 8000, 12_000, 16_000, 20_000] {
        assert!(!sim.wait_for(t), "{t} is allowed");
    }
    let raiser = {
        let gate = gate.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(40));
            gate.allow_until(40_000);
        })
    };
    let t = Instant::now();
    assert!(sim.wait_for(24_000), "held until raised");
    let held = t.elapsed();
    raiser.join().unwrap();
    assert!(held >= Duration::from_millis(30), "{held:?}");
    assert!(held < GATE_ESCAPE, "{held:?}");
    for t in [28_000, 32_000, 36_000, 40_000] {
        assert!(!sim.wait_for(t), "{t} is allowed");
    }
    let s = sim.stats();
    assert_eq!((s.holds, s.escapes), (1, 0));
    settle();
    assert_eq!(gate.held_us(), s.held_us, "the simulator's report");
    assert_eq!(gate.escapes(), 0);
    gate.open();
    settle();
    assert!(!sim.wait_for(u64::MAX - 1), "open again");
}

#[test]
fn a_gate_left_closed_opens_by_itself_and_says_so() {
    let (gate, mut sim) = pair();
    gate.allow_until(0);
    settle();
    let t = Instant::now();
    assert!(sim.wait_for(1_000_000));
    assert!(t.elapsed() >= GATE_ESCAPE - Duration::from_millis(5));
    settle();
    assert_eq!(gate.escapes(), 1);
    assert!(gate.held_us() >= 400_000);
}

#[test]
fn an_allowance_set_before_the_hello_is_sent_when_it_arrives() {
    let gate = Gate::bind().unwrap();
    gate.allow_until(8000);
    let mut sim = SimGate::connect(gate.local_addr().unwrap()).unwrap();
    settle();
    // The next change reads the hello and sends the allowance in force.
    gate.allow_until(12_000);
    settle();
    assert!(!sim.wait_for(12_000));
    assert_eq!(sim.allowed_us(), 12_000);
}

//! One full physics step (actuators, moving masses, RK4 rigid body with contact, IMU
//! accumulation and mocap measurement) and the 250 Hz sensor sample on top of it.
//!
//! Target (DESIGN §8): under 1 µs per step. Run:
//! `CARGO_TARGET_DIR=... cargo bench -p sitl --bench physics_step`.

// criterion_group! generates an undocumented function.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;
use sitl::airframe::Airframe;
use sitl::sim::{ActuatorCommand, Simulator, VehicleState};

const G: f64 = 9.80665;

/// A simulator hovering in the air at the level allocation (rotors 1-4 at m g / 4).
fn hovering() -> (Simulator, ActuatorCommand) {
    let a = Airframe::default();
    let mut sim = Simulator::new(a.clone(), 1, 1000.0).expect("default simulator");
    let thr = sim
        .thrust_curve()
        .command_for_thrust(a.body.mass_kg * G / 4.0);
    let rpm = thr * a.rotors.max_rpm;
    sim.set_state(&VehicleState::at_rest(Vector3::new(0.0, 0.0, -5.0)));
    sim.set_actuator_state(&[rpm, rpm, rpm, rpm, 0.0, 0.0], &[0.0; 6]);
    let mut cmd = ActuatorCommand::default();
    cmd.throttle[..4].fill(thr);
    sim.set_command(&cmd);
    (sim, cmd)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("physics_step");
    group.throughput(Throughput::Elements(1));

    let (mut sim, _) = hovering();
    group.bench_function("hover_in_air", |b| {
        b.iter(|| {
            sim.step();
            black_box(sim.time_us())
        })
    });

    // Shafts slewing (servo rate limit active, CoG moving, gyroscopic shaft-rate terms) with all
    // six rotors spinning; re-placed periodically so the open-loop vehicle stays near hover.
    let (mut sim, mut cmd) = hovering();
    cmd.throttle[4] = 0.2;
    cmd.throttle[5] = 0.2;
    let mut k = 0u32;
    group.bench_function("all_rotors_slewing_shafts", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            if k.is_multiple_of(200) {
                let s = if (k / 200).is_multiple_of(2) {
                    0.5
                } else {
                    -0.5
                };
                cmd.shaft_rad = [s, -s, s, -s, 2.0 * s, -2.0 * s];
                sim.set_command(&cmd);
            }
            if k.is_multiple_of(20_000) {
                sim.set_state(&VehicleState::at_rest(Vector3::new(0.0, 0.0, -5.0)));
            }
            sim.step();
            black_box(sim.time_us())
        })
    });

    let mut sim = Simulator::new(Airframe::default(), 1, 1000.0).expect("default simulator");
    group.bench_function("resting_on_ground", |b| {
        b.iter(|| {
            sim.step();
            black_box(sim.time_us())
        })
    });

    // The lockstep pattern: 4 physics steps + one sensor frame per 250 Hz exchange, per step.
    group.throughput(Throughput::Elements(4));
    let (mut sim, _) = hovering();
    group.bench_function("4_steps_plus_sensor_frame", |b| {
        b.iter(|| {
            sim.step_n(4);
            black_box(sim.sample_sensors())
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

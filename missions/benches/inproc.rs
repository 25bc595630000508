//! In-process closed loop speed (DESIGN §8: Monte Carlo "near the compute limit"; issue 7:
//! ≥ 2000× real time per core).
//!
//! - `inproc/flight/<mission>`: one whole in-process flight (engage, take-off, mission, land)
//!   on one thread; the real-time factor is printed before the measurement, with the wall time
//!   per second of sim time of each stage of the loop;
//! - `inproc/tick/*`: the two halves of one control tick in hover (4 physics steps + sensor
//!   sample; the vehicle's step), so that 250 × (advance + control) is the loop's floor per
//!   second of sim time.
//!
//! Run: `CARGO_TARGET_DIR=... cargo bench -p missions --bench inproc`.

// criterion_group! generates an undocumented function.
#![allow(missing_docs)]

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use missions::Mission;
use missions::inproc::{InprocConfig, Rig, fly_default};
use sitl::airframe::Airframe;

fn maneuver(file: &str) -> Mission {
    let path = format!("{}/maneuvers/{file}", env!("CARGO_MANIFEST_DIR"));
    match Mission::load(&path) {
        Ok(m) => m,
        Err(e) => panic!("{path}: {e}"),
    }
}

/// Print the real-time factor and the stage profile of one flight.
fn report(name: &str, mission: &Mission) {
    let cfg = InprocConfig {
        profile: true,
        ..InprocConfig::default()
    };
    let Ok(out) = fly_default(mission, Airframe::default(), 7, &cfg) else {
        return;
    };
    let st = out.stats;
    let stages = st.stages.map_or(String::new(), |s| {
        let k = 1e6 / st.sim_s;
        s.named()
            .iter()
            .map(|(n, t)| format!("{n} {:.0}", t * k))
            .collect::<Vec<_>>()
            .join(", ")
    });
    println!(
        "inproc {name}: {:.1} s sim in {:.3} s wall = {:.0}× real time (profiled); µs per sim s: {stages}",
        st.sim_s,
        st.wall_s,
        st.real_time_factor()
    );
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("inproc");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    for name in ["hover", "pitch_85", "flips_x"] {
        let mission = maneuver(&format!("{name}.toml"));
        report(name, &mission);
        let cfg = InprocConfig::default();
        g.bench_function(format!("flight/{name}"), |b| {
            b.iter(|| {
                fly_default(black_box(&mission), Airframe::default(), 7, &cfg)
                    .map(|o| o.stats.ticks)
            })
        });
    }
    g.finish();

    // A rig hovering on its own: stream a hold 1 m above the resting pose, OFFBOARD and arm as
    // soon as the estimate allows (retried every 0.5 s), then let it climb and settle. (The
    // pose setpoint is flown as given, unshaped: a 1 m step is gentle, a 3 m one saturates.)
    let mut rig = match Rig::new(
        Airframe::default(),
        7,
        autopilot::vehicle::VehicleConfig::default(),
    ) {
        Ok(r) => r,
        Err(e) => panic!("rig: {e}"),
    };
    let mut hold = None;
    for k in 0..10_000u32 {
        let e = rig.vehicle.status().estimate;
        let now = rig.now_us();
        if hold.is_none() && e.attitude_valid && e.position_valid {
            let mut h = autopilot::types::PoseReference::hold(e.p_ned, e.q_ned_frd);
            h.p_ned.z -= 1.0;
            hold = Some(h);
        }
        // A ground station's heartbeat, or the link-loss failsafe lands the vehicle.
        rig.vehicle.gcs_heartbeat(now);
        if let Some(h) = hold {
            rig.vehicle.set_pose_target(now, h);
            if !rig.vehicle.armed() && k % 125 == 0 {
                let _ = rig.vehicle.request(
                    now,
                    autopilot::commander::Request::SetMode(
                        autopilot::commander::FlightMode::Offboard,
                    ),
                );
                let _ = rig
                    .vehicle
                    .request(now, autopilot::commander::Request::Arm { force: false });
            }
        }
        rig.tick();
    }
    let Some(hold) = hold else {
        panic!("no valid estimate for the tick benches");
    };
    assert!(rig.vehicle.armed(), "the tick benches need a flying rig");
    println!(
        "tick benches: rig at {:.2} m, mode {:?}",
        -rig.sim.truth().p_ned.z,
        rig.vehicle.mode()
    );
    // Both benches fly whole ticks (so the vehicle keeps hovering) and time one half each.
    let mut g = c.benchmark_group("inproc/tick");
    g.bench_function("advance: 4 physics steps + sensor sample", |b| {
        b.iter_custom(|iters| {
            let mut spent = Duration::ZERO;
            for _ in 0..iters {
                let now = rig.now_us();
                rig.vehicle.gcs_heartbeat(now);
                rig.vehicle.set_pose_target(now, hold);
                let t = Instant::now();
                let frame = black_box(rig.advance());
                spent += t.elapsed();
                rig.control(&frame);
            }
            spent
        })
    });
    g.bench_function(
        "control: vehicle step (estimator, controller, allocation)",
        |b| {
            b.iter_custom(|iters| {
                let mut spent = Duration::ZERO;
                for _ in 0..iters {
                    let now = rig.now_us();
                    rig.vehicle.gcs_heartbeat(now);
                    rig.vehicle.set_pose_target(now, hold);
                    let frame = rig.advance();
                    let t = Instant::now();
                    rig.control(black_box(&frame));
                    spent += t.elapsed();
                }
                spent
            })
        },
    );
    g.finish();
    println!(
        "hover rig at {:.2} m after the tick benches (armed: {})",
        -rig.sim.truth().p_ned.z,
        rig.vehicle.armed()
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);

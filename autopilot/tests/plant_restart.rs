//! A plant that restarts under a flying vehicle (a simulator killed and started again, an I/O
//! board reset): its clock starts again at zero with the vehicle at rest. The vehicle must
//! disarm at once, send nothing but stopped outputs to the new plant, start its estimate over,
//! and be able to fly again.

mod common;

use autopilot::vehicle::Vehicle;
use common::Rig;
use nalgebra::Vector3;
use sitl::airframe::Airframe;
use sitl::sim::Simulator;

#[test]
fn a_restarted_plant_clock_disarms_stops_the_outputs_and_the_vehicle_flies_again() {
    let mut rig = Rig::new(61);
    rig.arm_offboard();
    let ground = rig.vehicle.status().estimate.p_ned;
    rig.climb_to(ground - Vector3::z() * 2.0, 3.0);
    assert!(rig.vehicle.armed());
    assert!(rig.truth().p_ned.z < ground.z - 1.5, "hovering");
    let before = rig.vehicle.counters().plant_sessions;

    // The plant restarts: a new simulator, its clock at zero, the sphere on the ground.
    rig.sim = Simulator::new(Airframe::default(), 62, 1000.0).expect("simulator");
    rig.tick();
    assert!(!rig.vehicle.armed(), "disarmed on the restarted plant");
    assert_eq!(rig.vehicle.counters().plant_sessions, before + 1);
    let start = rig.truth().p_ned;
    let mut max_throttle: f64 = 0.0;
    for _ in 0..750 {
        rig.tick();
        let out = rig.vehicle.status().outputs;
        max_throttle = out.throttle.iter().fold(max_throttle, |m, t| m.max(*t));
    }
    // 3 s on the ground: nothing spun up, nothing moved the sphere.
    assert_eq!(max_throttle, 0.0);
    let slid = (rig.truth().p_ned - start).norm();
    assert!(slid < 0.01, "moved {slid} m");
    // The estimate started over: at rest, where the new plant's sphere is.
    let e = rig.vehicle.status().estimate;
    assert!(e.position_valid && e.v_ned.norm() < 0.05, "{e:?}");
    assert!((e.p_ned - rig.truth().p_ned).norm() < 0.01, "{e:?}");

    // And it flies again.
    rig.arm_offboard();
    let ground = rig.vehicle.status().estimate.p_ned;
    rig.climb_to(ground - Vector3::z() * 1.0, 2.0);
    let err = (rig.truth().p_ned - (ground - Vector3::z())).norm();
    assert!(err < 0.02, "hover error after the restart {err} m");
}

#[test]
fn a_frame_a_little_late_is_ignored_not_taken_for_a_restart() {
    let mut rig = Rig::new(63);
    rig.arm_offboard();
    rig.run_for(0.5);
    let now = rig.now_us();
    let frame = rig.sim.sample_sensors();
    let inputs = common::to_inputs(&autopilot::plant::geo::Home::default(), &frame);
    let mut v: Vehicle = rig.vehicle.clone();
    v.step(now - 8_000, &inputs);
    assert!(v.armed());
    assert_eq!(
        v.counters().plant_sessions,
        rig.vehicle.counters().plant_sessions
    );
    assert_eq!(
        v.counters().clock_faults,
        rig.vehicle.counters().clock_faults + 1
    );
}

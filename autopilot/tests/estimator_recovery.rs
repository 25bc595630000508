//! The estimator against the simulator when its velocity starts wrong: started (or restarted)
//! in flight at 11.6 m/s, the first mocap pose places the position only, and the velocity has
//! to come from the track of the poses that follow (issue 12: the position-only re-alignment
//! never recovered and every later pose failed the gate).

mod estimator_common;

use autopilot::estimator::EstimatorConfig;
use estimator_common::*;
use nalgebra::{UnitQuaternion, Vector3};
use sitl::sim::VehicleState;

#[test]
fn started_in_fast_flight_the_velocity_comes_from_the_mocap_track() {
    for seed in [1u64, 2, 3] {
        let mut rig = Rig::new(seed, EstimatorConfig::default());
        rig.start_in_air(&VehicleState {
            p_ned: Vector3::new(0.0, 0.0, -100.0),
            v_ned: Vector3::new(8.0, -3.0, -7.8),
            q_ned_frd: UnitQuaternion::from_euler_angles(0.2, -0.1, 0.5),
            omega_frd: Vector3::new(3.0, -1.5, 2.1),
        });
        let hover = hover_throttle(&rig.sim);
        // 3 s of a tumbling flight (it falls through 100 m only after about 7 s); scored
        // from 0.5 s on.
        let errors = rig.run(3.0, 0.5, Feed::ALL, tumble_command(hover));
        errors.print(&format!("seed {seed}, started at 11.6 m/s"));
        let c = rig.est.counters();
        println!("{c:?}");
        assert!(
            errors.pos_mm.max < 10.0,
            "position max {} mm",
            errors.pos_mm.max
        );
        assert!(
            errors.vel_mm_s.max < 150.0,
            "velocity max {} mm/s",
            errors.vel_mm_s.max
        );
        assert!(c.mocap_resets >= 1 && c.mocap_failures == 0, "{c:?}");
        assert!(c.mocap_fused > 250, "{c:?}");
        assert!(rig.last.position_valid);
    }
}

//! The vehicle contract (`vehicle-contract`) tied across its users in the autopilot and the
//! simulator:
//! - one geodesy: the simulator's GPS and ground truth (`sitl::environment::GeoProjection`),
//!   the plant link's GPS fix conversion (`autopilot::plant::geo::Home`) and the links' mission
//!   items and GLOBAL_POSITION_INT (`autopilot::link::GeoPoint`) map a point to the same metre;
//! - one rotor table: the model's thrust directions and spins are the physics';
//! - one channel map: what the outputs stage encodes is what the simulator decodes.

use autopilot::link::GeoPoint;
use autopilot::model::geometry;
use autopilot::plant::geo::Home;
use autopilot::types::ActuatorOutputs;
use nalgebra::Vector3;
use sitl::airframe::EnvironmentConfig;
use sitl::environment::GeoProjection;
use sitl::geometry::Geometry;
use sitl::sim::ActuatorCommand;

#[test]
fn simulator_gps_plant_link_and_mission_items_share_one_projection() {
    let env = EnvironmentConfig::default();
    let sim = GeoProjection::new(&env);
    let home = Home {
        lat_deg: env.home_lat_deg,
        lon_deg: env.home_lon_deg,
        alt_m: env.home_alt_m,
    };
    let origin = home.point();
    assert_eq!(
        origin,
        GeoPoint::FLORIDA_TECH,
        "the simulator's default home is the origin"
    );
    for n in [-2000.0, -100.0, 0.0, 0.37, 100.0, 1500.0] {
        for e in [-1800.0, -0.4, 0.0, 100.0, 2500.0] {
            let p_ned = Vector3::new(n, e, -12.5);
            // What the simulated GPS reports for the vehicle at p_ned ...
            let (lat_deg, lon_deg, alt_m) = sim.to_geodetic(&p_ned);
            let g = GeoPoint {
                lat_deg,
                lon_deg,
                alt_m,
            };
            // ... is p_ned to the plant link's GPS conversion and to a mission item there ...
            let gps = home.to_ned(lat_deg, lon_deg, alt_m);
            let item = origin.to_ned(&g);
            assert!((gps - p_ned).norm() < 1e-6, "GPS fix {gps} for {p_ned}");
            assert!(
                (item - p_ned).norm() < 1e-6,
                "mission item {item} for {p_ned}"
            );
            // ... and GLOBAL_POSITION_INT of the estimate p_ned is the simulator's point.
            let reported = origin.from_ned(&p_ned);
            assert!(
                (reported.lat_deg - lat_deg).abs() < 1e-11,
                "{reported:?} vs {g:?}"
            );
            assert!(
                (reported.lon_deg - lon_deg).abs() < 1e-11,
                "{reported:?} vs {g:?}"
            );
            assert!((reported.alt_m - alt_m).abs() < 1e-9);
        }
    }
}

#[test]
fn model_and_physics_share_the_rotor_table() {
    let physics = Geometry::new(0.35);
    for (i, r) in physics.rotors.iter().enumerate() {
        assert_eq!(geometry::arm_axis_frd(i), r.arm_axis_frd, "rotor {}", i + 1);
        assert_eq!(geometry::spin(i), r.spin, "rotor {}", i + 1);
        for k in -8..8 {
            let delta = f64::from(k) * 0.85;
            let (s, c) = delta.sin_cos();
            let d = (geometry::thrust_dir_frd(i, delta) - r.thrust_dir_frd(c, s)).norm();
            assert!(d < 1e-15, "rotor {} at {delta} rad: {d}", i + 1);
        }
    }
}

#[test]
fn the_simulator_decodes_what_the_outputs_stage_encodes() {
    let out = ActuatorOutputs {
        thrust_n: [0.0; 6],
        throttle: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        shaft_rad: [-6.0, -1.5, 0.0, 0.7, 3.1, 6.2],
        armed: true,
    };
    let cmd = ActuatorCommand::from_controls(&out.to_controls());
    for i in 0..6 {
        assert!(
            (cmd.throttle[i] - out.throttle[i]).abs() < 1e-7,
            "rotor {}",
            i + 1
        );
        assert!(
            (cmd.shaft_rad[i] - out.shaft_rad[i]).abs() < 1e-6,
            "rotor {}",
            i + 1
        );
    }
    let disarmed = ActuatorOutputs {
        armed: false,
        ..out
    };
    assert_eq!(
        ActuatorCommand::from_controls(&disarmed.to_controls()),
        ActuatorCommand::default()
    );
}

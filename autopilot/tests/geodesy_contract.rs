//! The one geodesy, tied across its users: the simulator's GPS and ground truth
//! (`sitl::environment::GeoProjection`), the plant link's GPS fix conversion
//! (`autopilot::plant::geo::Home`) and the links' mission items and GLOBAL_POSITION_INT
//! (`autopilot::link::GeoPoint`) all map a point to the same metre.

use autopilot::link::GeoPoint;
use autopilot::plant::geo::Home;
use nalgebra::Vector3;
use sitl::airframe::EnvironmentConfig;
use sitl::environment::GeoProjection;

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

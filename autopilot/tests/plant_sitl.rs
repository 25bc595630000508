//! The plant link and the estimator against the real simulator server (in-process thread) on
//! an ephemeral 127.0.0.1 port (nothing else on the machine can hold it), unpaced lockstep,
//! compared with the server's ground truth (HIL_STATE_QUATERNION, requested through the link).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use autopilot::estimator::{Estimator, EstimatorConfig};
use autopilot::plant::{Home, PlantLink, PlantLinkConfig, PlantSpec};
use autopilot::types::ActuatorOutputs;
use nalgebra::{Quaternion, UnitQuaternion};
use sitl::airframe::Airframe;
use sitl::server::lockstep::Speed;
use sitl::server::{Server, ServerConfig};
use sitl::sim::Simulator;

#[test]
fn lockstep_with_the_simulator_and_estimate_matches_truth() {
    let airframe = Airframe::default();
    let env = airframe.environment;
    let home = Home {
        lat_deg: env.home_lat_deg,
        lon_deg: env.home_lon_deg,
        alt_m: env.home_alt_m,
    };
    let sim = Simulator::new(airframe, 31, 1000.0).expect("simulator");
    let cfg = ServerConfig {
        speed: Speed::Max,
        truth: None,
        quiet: true,
        bind: ([127, 0, 0, 1], 0).into(),
        ..ServerConfig::for_instance(76)
    };
    let mut server = Server::bind(cfg, sim).expect("bind 127.0.0.1:0");
    let port = server.local_addr().expect("server address").port();
    let stop = Arc::new(AtomicBool::new(false));
    let stop_srv = Arc::clone(&stop);
    let srv = std::thread::spawn(move || server.run(&stop_srv));

    let link_cfg = PlantLinkConfig {
        home,
        request_ground_truth: true,
        connect_timeout: Some(Duration::from_secs(10)),
        recv_timeout: Some(Duration::from_secs(5)),
        ..PlantLinkConfig::for_instance(76)
    };
    let spec = PlantSpec::parse(&format!("tcp:127.0.0.1:{port}")).expect("spec");
    let mut link = PlantLink::connect(spec, link_cfg).expect("connect");
    let mut est = Estimator::new(EstimatorConfig::default());
    let (mut n_cmp, mut worst_att_deg, mut worst_pos_mm) = (0, 0.0f64, 0.0f64);
    let mut last_time = 0;
    let t0 = Instant::now();
    const FRAMES: u64 = 2500; // 10 s of sim time at 250 Hz
    for k in 0..FRAMES {
        let f = link.recv_frame().expect("frame from the simulator");
        assert!(
            k == 0 || f.imu.time_us == last_time + 4000,
            "lockstep: one period per frame"
        );
        last_time = f.imu.time_us;
        let e = est.update(&f);
        link.send_actuators(f.imu.time_us, &ActuatorOutputs::default())
            .expect("send");
        let Some(t) = link.ground_truth() else {
            continue;
        };
        if t.time_usec != e.time_us || e.time_us < 1_000_000 {
            continue;
        }
        let [w, x, y, z] = t.attitude_quaternion.map(f64::from);
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let p = home.to_ned(
            f64::from(t.lat) * 1e-7,
            f64::from(t.lon) * 1e-7,
            f64::from(t.alt) * 1e-3,
        );
        worst_att_deg = worst_att_deg.max(e.q_ned_frd.angle_to(&q).to_degrees());
        worst_pos_mm = worst_pos_mm.max((e.p_ned - p).norm() * 1e3);
        assert!(e.attitude_valid && e.position_valid);
        n_cmp += 1;
    }
    let wall = t0.elapsed();
    let c = link.counters();
    println!(
        "{FRAMES} lockstep frames with airball-sitl in {wall:?} ({:.0}× real time); {n_cmp} truth \
         comparisons: worst attitude {worst_att_deg:.3}°, worst position {worst_pos_mm:.1} mm \
         (truth lat/lon carry 1e-7° ≈ 11 mm); {c:?}",
        FRAMES as f64 * 0.004 / wall.as_secs_f64()
    );
    assert!(n_cmp > 1000, "ground truth arrives when requested");
    assert!(worst_att_deg < 0.1 && worst_pos_mm < 25.0);
    assert_eq!((c.malformed, c.parse_errors, c.refused_frames), (0, 0, 0));
    assert!(c.frames == FRAMES && c.sent == FRAMES);
    drop(link);
    stop.store(true, Ordering::Relaxed);
    srv.join().expect("server thread");
}

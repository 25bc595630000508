//! The in-process closed loop flies mission files as `airball fly` does and scores them with
//! the report's own tolerance check.

use missions::Mission;
use missions::inproc::{InprocConfig, fly_default};
use sitl::airframe::Airframe;

fn maneuver(file: &str) -> Mission {
    let path = format!("{}/maneuvers/{file}", env!("CARGO_MANIFEST_DIR"));
    Mission::load(&path).expect("mission file")
}

#[test]
fn hover_passes_and_is_deterministic() {
    let mission = maneuver("hover.toml");
    let cfg = InprocConfig::default();
    let a = fly_default(&mission, Airframe::default(), 7, &cfg).expect("flown");
    println!(
        "{:?} pos rms {:?} max {:?} att rms {:?} max {:?}; {:?}",
        a.error,
        a.summary.position_rms_m,
        a.summary.position_max_m,
        a.summary.attitude_rms_deg,
        a.summary.attitude_max_deg,
        a.stats
    );
    assert!(a.pass(), "{:?} {:?}", a.error, a.summary.failures);
    assert!(a.stats.landed);
    let b = fly_default(&mission, Airframe::default(), 7, &cfg).expect("flown");
    assert_eq!(a.rows, b.rows);
}

//! Write a report for a mission flown by a stand-in "vehicle" that lags the reference by 40 ms
//! and wobbles by a few millimetres: shows the report format without running the simulator.
//!
//! `cargo run -p missions --example synthetic_report -- missions/maneuvers/flips_x.toml /tmp/out`

use missions::Mission;
use missions::report::{LogRow, LogSample, write_report};
use nalgebra::{UnitQuaternion, Vector3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (Some(file), Some(out)) = (args.next(), args.next()) else {
        return Err("usage: synthetic_report MISSION.toml OUT_DIR".into());
    };
    let mission = Mission::load(&file)?;
    let lag_s = 0.04;
    let rows: Vec<LogRow> = (0..=(mission.duration() * 250.0) as usize)
        .map(|k| {
            let t = k as f64 / 250.0;
            let r = mission.reference_at(t);
            let late = mission.reference_at(t - lag_s);
            let wobble = Vector3::new((3.1 * t).sin(), (2.3 * t).cos(), (1.7 * t).sin()) * 0.003;
            let q_wobble = UnitQuaternion::from_scaled_axis(wobble * 0.5);
            LogRow::from(&LogSample {
                t_s: t,
                p_ref_ned: r.p_ned,
                q_ref_ned_frd: r.q_ned_frd,
                p_ned: late.p_ned + wobble,
                v_ned: late.v_ned,
                q_ned_frd: late.q_ned_frd * q_wobble,
                omega_frd: late.omega_frd,
                p_sp_ned: r.p_ned,
                q_sp_wxyz: [r.q_ned_frd.w, r.q_ned_frd.i, r.q_ned_frd.j, r.q_ned_frd.k],
                thrust_n: [12.21, 12.21, 12.21, 12.21, 0.0, 0.0],
                rpm: [2637.0; 6],
                shaft_rad: [0.0; 6],
            })
        })
        .collect();
    let report = write_report(&out, &rows, &mission)?;
    print!("{}", report.summary.to_markdown());
    for f in &report.files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

//! `airball`: start the Air-Ball SITL for a ground station (`sim`), fly a mission file over
//! MAVLink and write its report (`fly`), rebuild a report (`report`), or fly Monte Carlo
//! campaigns in process (`batch`, `batch-merge`).
//!
//! Exit status: 0 pass, 1 a tolerance was missed, 2 bad arguments, 3 error, 130 interrupted.

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use missions::report::Summary;
use missions::runner::cli::{Cli, CliCommand};
use missions::runner::{exit, fly, report_dir, sim};

fn print_summary(summary: &Summary) {
    for s in &summary.segments {
        let fmt = |v: Option<f64>, scale: f64| {
            v.map_or("–".to_string(), |x| format!("{:.2}", x * scale))
        };
        println!(
            "  {:>2} {:<22} {}  pos max {} mm rms {} mm, att max {}° rms {}°{}",
            s.index,
            s.name,
            if s.pass { "pass" } else { "FAIL" },
            fmt(s.position_max_m, 1000.0),
            fmt(s.position_rms_m, 1000.0),
            fmt(s.attitude_max_deg, 1.0),
            fmt(s.attitude_rms_deg, 1.0),
            if s.failures.is_empty() {
                String::new()
            } else {
                format!("  ({})", s.failures.join("; "))
            }
        );
    }
    for f in &summary.failures {
        println!("  run: {f}");
    }
    println!(
        "{}: {}",
        summary.mission,
        if summary.pass { "PASS" } else { "FAIL" }
    );
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let interrupted = Arc::new(AtomicBool::new(false));
    {
        let flag = interrupted.clone();
        if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
            eprintln!("airball: cannot handle Ctrl-C: {e}");
            return ExitCode::from(exit::ERROR);
        }
    }
    match cli.command {
        CliCommand::Sim(args) => match sim(&args, &interrupted) {
            Ok(()) => ExitCode::from(exit::PASS),
            Err(e) => {
                eprintln!("airball sim: {e:#}");
                ExitCode::from(exit::ERROR)
            }
        },
        CliCommand::Fly(args) => match fly(&args, &interrupted) {
            Ok(result) => {
                if let Some(s) = &result.summary {
                    print_summary(s);
                }
                let st = &result.stats;
                println!(
                    "mission {:.1} s sim in {:.1} s wall ({:.0}× real time), largest setpoint gap {:.3} s sim",
                    st.mission_sim_s, st.mission_wall_s, st.mission_speed, st.max_setpoint_gap_s
                );
                if let Some(e) = &result.error {
                    eprintln!("airball fly: {e}");
                }
                println!("run directory: {}", result.dir.display());
                ExitCode::from(result.exit_code())
            }
            Err(e) => {
                eprintln!("airball fly: {e:#}");
                let bad_file = matches!(
                    e.downcast_ref::<missions::MissionError>(),
                    Some(
                        missions::MissionError::Parse { .. }
                            | missions::MissionError::Invalid { .. }
                    )
                );
                let code = if interrupted.load(Ordering::Relaxed) {
                    exit::INTERRUPTED
                } else if bad_file {
                    // A mission field out of range or nonsense: refused like a bad flag.
                    exit::USAGE
                } else {
                    exit::ERROR
                };
                ExitCode::from(code)
            }
        },
        CliCommand::Batch(args) => {
            ExitCode::from(missions::batch::command::batch(&args, &interrupted))
        }
        CliCommand::BatchMerge(args) => {
            ExitCode::from(missions::batch::command::batch_merge(&args))
        }
        CliCommand::Report(args) => match report_dir(&args.dir) {
            Ok(summary) => {
                print_summary(&summary);
                ExitCode::from(if summary.pass { exit::PASS } else { exit::FAIL })
            }
            Err(e) => {
                eprintln!("airball report: {e:#}");
                ExitCode::from(exit::ERROR)
            }
        },
    }
}

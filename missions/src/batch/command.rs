//! The `airball batch` and `airball batch-merge` commands: arguments to options, a progress
//! bar (indicatif, as `airball fly`), the printed summary and the exit status.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::results::RunRecord;
use super::vary::Variations;
use super::{BatchError, BatchOptions, BatchOutcome, KeepLogs, default_jobs, merge, run_batch};
use crate::error::MissionError;
use crate::runner::cli::{BatchArgs, BatchMergeArgs, LogsArg};
use crate::runner::{exit, run_dir_name};

/// Options of `airball batch` from its arguments (`now_unix_s` names the default directory).
pub fn options(args: &BatchArgs, now_unix_s: u64) -> Result<BatchOptions, BatchError> {
    let variations =
        Variations::parse(&args.vary).map_err(|e| BatchError::Invalid(e.to_string()))?;
    let stem = args
        .mission
        .file_stem()
        .map_or("mission".into(), |s| s.to_string_lossy().into_owned());
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("batch-{}", run_dir_name(&stem, now_unix_s)))
    });
    Ok(BatchOptions {
        mission: args.mission.clone(),
        runs: args.runs,
        seed: args.seed,
        jobs: args.jobs.map(|j| j as usize),
        out,
        shard: args.shard,
        variations,
        airframe: args.airframe.clone(),
        land: !args.no_land,
        logs: match args.logs {
            LogsArg::None => KeepLogs::None,
            LogsArg::Failed => KeepLogs::Failed,
            LogsArg::All => KeepLogs::All,
        },
        profile: args.profile,
    })
}

fn fmt_mm(v: Option<f64>) -> String {
    v.map_or("–".into(), |x| format!("{x:.2}"))
}

/// One line per run for logs (no terminal).
fn run_line(r: &RunRecord) -> String {
    format!(
        "run {:>5} {}  pos rms {} max {} mm, att rms {} max {}°{}",
        r.run,
        if r.pass { "pass" } else { "FAIL" },
        fmt_mm(r.pos_rms_mm),
        fmt_mm(r.pos_max_mm),
        r.att_rms_deg.map_or("–".into(), |x| format!("{x:.3}")),
        r.att_max_deg.map_or("–".into(), |x| format!("{x:.3}")),
        if r.failure.is_empty() {
            String::new()
        } else {
            format!("  ({})", r.failure)
        }
    )
}

fn print_outcome(o: &BatchOutcome, min_pass_rate: f64) -> u8 {
    print!("{}", o.summary.to_text());
    let t = &o.timing;
    println!(
        "{} runs, {:.1} s of sim time in {:.2} s wall on {} threads: {:.0}× real time per core, \
         {:.0}× in all",
        t.runs,
        t.sim_s,
        t.wall_s,
        t.jobs,
        t.rtf_per_core(),
        t.rtf_total()
    );
    if let Some(stages) = t.us_per_sim_s() {
        let total: f64 = stages.iter().map(|s| s.1).sum();
        let parts: Vec<String> = stages
            .iter()
            .map(|(name, us)| format!("{name} {us:.0}"))
            .collect();
        println!(
            "µs of wall time per s of sim time: {} (total {total:.0})",
            parts.join(", ")
        );
    }
    println!("campaign directory: {}", o.dir.display());
    if o.summary.pass_rate + 1e-12 >= min_pass_rate {
        exit::PASS
    } else {
        println!(
            "pass rate {:.1} % below --min-pass-rate {:.1} %",
            100.0 * o.summary.pass_rate,
            100.0 * min_pass_rate
        );
        exit::FAIL
    }
}

fn error_code(what: &str, e: &BatchError) -> u8 {
    eprintln!("airball {what}: {e}");
    match e {
        BatchError::Interrupted => exit::INTERRUPTED,
        // A mission or airframe field out of range or nonsense: refused like a bad flag.
        BatchError::Mission(MissionError::Parse { .. } | MissionError::Invalid { .. })
        | BatchError::Airframe(
            sitl::airframe::AirframeError::Parse { .. }
            | sitl::airframe::AirframeError::Invalid { .. },
        ) => exit::USAGE,
        _ => exit::ERROR,
    }
}

/// `airball batch`: returns the exit status.
pub fn batch(args: &BatchArgs, interrupted: &AtomicBool) -> u8 {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let opts = match options(args, now) {
        Ok(o) => o,
        Err(e) => return error_code("batch", &e),
    };
    let count = match opts.shard {
        Some(s) => s.runs(opts.runs).count() as u64,
        None => opts.runs,
    };
    let visible = !args.quiet && std::io::stdout().is_terminal();
    let bar = ProgressBar::with_draw_target(
        Some(count),
        if visible {
            ProgressDrawTarget::stdout()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{wide_bar}] {pos}/{len} runs {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.enable_steady_tick(Duration::from_millis(120));
    if !args.quiet {
        let shard = opts.shard.map_or(String::new(), |s| {
            format!(" (shard {}/{})", s.index, s.count)
        });
        let line = format!(
            "{}: {count} runs{shard} on {} threads, seed {}, {}",
            opts.mission.display(),
            default_jobs(opts.jobs),
            opts.seed,
            opts.variations.describe().join(" ")
        );
        if visible {
            bar.println(line);
        } else {
            println!("{line}");
        }
    }
    let failed = AtomicU64::new(0);
    let on_run = |r: &RunRecord, done: u64| {
        if !r.pass {
            failed.fetch_add(1, Ordering::Relaxed);
        }
        if visible {
            bar.set_position(done);
            bar.set_message(format!("{} failed", failed.load(Ordering::Relaxed)));
        } else if !args.quiet {
            println!("{}", run_line(r));
        }
    };
    let result = run_batch(&opts, interrupted, &on_run);
    bar.finish_and_clear();
    match result {
        Ok(o) => print_outcome(&o, args.min_pass_rate),
        Err(e) => error_code("batch", &e),
    }
}

/// `airball batch-merge`: returns the exit status.
pub fn batch_merge(args: &BatchMergeArgs) -> u8 {
    let out = args
        .out
        .clone()
        .or_else(|| args.dirs.first().cloned())
        .unwrap_or_else(|| PathBuf::from("."));
    match merge::merge(&args.dirs, &out) {
        Ok(o) => print_outcome(&o, args.min_pass_rate),
        Err(e) => error_code("batch-merge", &e),
    }
}

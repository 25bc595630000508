//! `airball batch`: Monte Carlo campaigns of a mission flown in process ([`crate::inproc`]) on
//! every core, with airframe variations drawn per run ([`vary`]), a results table
//! ([`results`]), statistics ([`stats`]), error histograms ([`plot`]) and sharding across
//! machines ([`merge`]; docs/batch.md for Slurm job arrays and Kubernetes indexed Jobs).
//!
//! A campaign directory holds `campaign.json` (what was flown), `mission.toml`,
//! `results.csv` (one row per run), `summary.md` / `summary.json` (success rate, percentiles,
//! failed runs), `errors.svg` and `timing.json` (wall time and real-time factors: the one file
//! that differs between two runs of the same campaign). A shard writes `shard-K-of-N.json` and
//! `shard-K-of-N.csv` instead; `airball batch-merge` turns any complete set of shards into the
//! files the unsharded campaign writes, byte for byte.

pub mod command;
pub mod merge;
pub mod plot;
pub mod results;
pub mod rng;
pub mod stats;
pub mod vary;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sitl::airframe::{Airframe, AirframeError};

use crate::inproc::{InprocConfig, InprocError, InprocOutcome, StageTimes, fly};
use crate::report::{LogWriter, ReportError, write_report};
use crate::{Mission, MissionError};
use results::{CampaignMeta, FORMAT, RunRecord, Shard, fnv1a64_hex};
use stats::{CampaignSummary, summarize_campaign};
use vary::Variations;

/// Which runs keep their flight log and report (`runs/run-NNNNN/` in the campaign directory).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum KeepLogs {
    /// None (the table only).
    #[default]
    None,
    /// Failed runs.
    Failed,
    /// Every run.
    All,
}

/// Settings of a campaign (or one shard of it).
#[derive(Debug, Clone)]
pub struct BatchOptions {
    /// Mission file.
    pub mission: PathBuf,
    /// Runs in the whole campaign.
    pub runs: u64,
    /// Campaign seed.
    pub seed: u64,
    /// Threads (default: every core).
    pub jobs: Option<usize>,
    /// Output directory.
    pub out: PathBuf,
    /// This shard only.
    pub shard: Option<Shard>,
    /// Variations.
    pub variations: Variations,
    /// Base airframe file (default: the shipped one).
    pub airframe: Option<PathBuf>,
    /// Land after each mission.
    pub land: bool,
    /// Per-run logs to keep.
    pub logs: KeepLogs,
    /// Time the stages of every tick ([`Timing::stages`]).
    pub profile: bool,
}

/// Called after each run with its record and the number of runs done (from any thread).
pub type OnRun<'a> = &'a (dyn Fn(&RunRecord, u64) + Sync);

/// Why a campaign could not run.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// The mission file.
    #[error(transparent)]
    Mission(#[from] MissionError),
    /// The airframe file.
    #[error(transparent)]
    Airframe(#[from] AirframeError),
    /// Writing or reading results.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// JSON.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// The thread pool.
    #[error("thread pool: {0}")]
    Pool(String),
    /// Bad settings or inconsistent shards.
    #[error("{0}")]
    Invalid(String),
    /// Ctrl-C.
    #[error("interrupted")]
    Interrupted,
}

/// Wall-clock figures of a campaign (not part of the deterministic results).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Threads used (summed over merged shards).
    pub jobs: u64,
    /// Runs flown.
    pub runs: u64,
    /// Sim time flown [s].
    pub sim_s: f64,
    /// Sum of the runs' own wall times [s] (thread time spent flying).
    pub run_wall_s: f64,
    /// Wall time of the campaign [s] (of the slowest shard when merged).
    pub wall_s: f64,
    /// Thread time per stage summed over the runs, when profiled.
    #[serde(default)]
    pub stages: Option<StageTimes>,
}

impl Timing {
    /// Wall time per second of sim time of each stage [µs], when profiled.
    pub fn us_per_sim_s(&self) -> Option<Vec<(&'static str, f64)>> {
        let st = self.stages?;
        let k = if self.sim_s > 0.0 {
            1e6 / self.sim_s
        } else {
            0.0
        };
        Some(st.named().iter().map(|(n, s)| (*n, s * k)).collect())
    }

    /// Real-time factor per core: sim time per wall second of one thread flying.
    pub fn rtf_per_core(&self) -> f64 {
        if self.run_wall_s > 0.0 {
            self.sim_s / self.run_wall_s
        } else {
            0.0
        }
    }

    /// Real-time factor of the whole campaign (all threads).
    pub fn rtf_total(&self) -> f64 {
        if self.wall_s > 0.0 {
            self.sim_s / self.wall_s
        } else {
            0.0
        }
    }
}

/// What a campaign (or shard, or merge) produced.
#[derive(Debug, Clone)]
pub struct BatchOutcome {
    /// The directory written.
    pub dir: PathBuf,
    /// Statistics of the runs in this result (the shard's runs for a shard).
    pub summary: CampaignSummary,
    /// Timing.
    pub timing: Timing,
    /// Files written.
    pub files: Vec<PathBuf>,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Write `text` to `dir/name` through a temporary file (shards sharing a directory may write
/// the same file at once).
fn write_atomic(dir: &Path, name: &str, text: &str) -> Result<PathBuf, ReportError> {
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    std::fs::write(&tmp, text).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, &path).map_err(io_err(&path))?;
    Ok(path)
}

/// The campaign's fixed inputs, shared by every run.
struct Campaign {
    meta: CampaignMeta,
    mission: Mission,
    mission_text: String,
    base: Airframe,
    variations: Variations,
    flight: InprocConfig,
}

impl Campaign {
    fn new(o: &BatchOptions) -> Result<Self, BatchError> {
        if o.runs == 0 {
            return Err(BatchError::Invalid("--runs must be at least 1".into()));
        }
        let mission_text =
            std::fs::read_to_string(&o.mission).map_err(|source| MissionError::Io {
                file: o.mission.clone(),
                source,
            })?;
        let mission = Mission::from_toml_str(&mission_text, &o.mission)?;
        let (base, airframe) = match &o.airframe {
            Some(p) => (Airframe::load(p)?, p.display().to_string()),
            None => (Airframe::default(), "default".to_string()),
        };
        let airframe_toml = base
            .to_toml_string()
            .map_err(|e| BatchError::Invalid(format!("airframe: {e}")))?;
        let tol = mission.default_tolerance();
        let flight = InprocConfig {
            land: o.land,
            profile: o.profile,
            ..InprocConfig::default()
        };
        Ok(Self {
            meta: CampaignMeta {
                format: FORMAT,
                version: env!("CARGO_PKG_VERSION").to_string(),
                mission: mission.name().to_string(),
                mission_hash: fnv1a64_hex(mission_text.as_bytes()),
                position_max_tol_m: tol.position_max_m,
                attitude_max_tol_deg: tol.attitude_max_deg,
                airframe,
                airframe_hash: fnv1a64_hex(airframe_toml.as_bytes()),
                seed: o.seed,
                runs: o.runs,
                vary: o.variations.describe(),
                land: o.land,
                shard: o.shard,
            },
            mission,
            mission_text,
            base,
            variations: o.variations,
            flight,
        })
    }

    /// Fly run `run`; `Err` only when interrupted.
    fn fly_run(
        &self,
        run: u64,
        stop: &AtomicBool,
    ) -> Result<(RunRecord, Option<InprocOutcome>), InprocError> {
        let p = self.variations.sample(self.meta.seed, run);
        let airframe = p.apply(&self.base);
        let vehicle = autopilot::vehicle::VehicleConfig::default();
        match fly(
            &self.mission,
            airframe,
            p.sim_seed,
            vehicle,
            &self.flight,
            Some(stop),
        ) {
            Ok(out) => Ok((RunRecord::new(run, &p, &out), Some(out))),
            Err(InprocError::Interrupted) => Err(InprocError::Interrupted),
            Err(e) => Ok((RunRecord::unflown(run, &p, e.to_string()), None)),
        }
    }
}

/// Keep run `record`'s log and report under `dir/runs/`.
fn keep_log(
    dir: &Path,
    mission: &Mission,
    record: &RunRecord,
    out: &InprocOutcome,
) -> Result<(), ReportError> {
    let run_dir = dir.join("runs").join(format!("run-{:05}", record.run));
    std::fs::create_dir_all(&run_dir).map_err(io_err(&run_dir))?;
    let mut w = LogWriter::create(run_dir.join("log.csv"))?;
    for row in &out.rows {
        w.write(row)?;
    }
    w.flush()?;
    write_report(&run_dir, &out.rows, mission)?;
    Ok(())
}

/// Threads to use: `jobs`, or every core.
pub fn default_jobs(jobs: Option<usize>) -> usize {
    jobs.filter(|j| *j > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Fly a campaign (or one shard) and write its directory; `stop` ends it early (no files).
pub fn run_batch(
    o: &BatchOptions,
    stop: &AtomicBool,
    on_run: OnRun<'_>,
) -> Result<BatchOutcome, BatchError> {
    let campaign = Campaign::new(o)?;
    let runs: Vec<u64> = match o.shard {
        Some(s) => s.runs(o.runs).collect(),
        None => (0..o.runs).collect(),
    };
    std::fs::create_dir_all(&o.out).map_err(io_err(&o.out))?;
    let jobs = default_jobs(o.jobs);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| BatchError::Pool(e.to_string()))?;
    let wall = Instant::now();
    let done = AtomicU64::new(0);
    let run_wall_ns = AtomicU64::new(0);
    let stages = std::sync::Mutex::new(StageTimes::default());
    let flown: Result<Vec<RunRecord>, BatchError> = pool.install(|| {
        runs.par_iter()
            .map(|&k| {
                let t = Instant::now();
                let (record, out) = campaign
                    .fly_run(k, stop)
                    .map_err(|_| BatchError::Interrupted)?;
                run_wall_ns.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
                if let Some(st) = out.as_ref().and_then(|o| o.stats.stages)
                    && let Ok(mut sum) = stages.lock()
                {
                    *sum = sum.add(&st);
                }
                let keep = match o.logs {
                    KeepLogs::None => false,
                    KeepLogs::Failed => !record.pass,
                    KeepLogs::All => true,
                };
                if let (true, Some(out)) = (keep, &out) {
                    keep_log(&o.out, &campaign.mission, &record, out)?;
                }
                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                on_run(&record, n);
                Ok(record)
            })
            .collect()
    });
    let records = flown?;
    let timing = Timing {
        jobs: jobs as u64,
        runs: records.len() as u64,
        sim_s: records.iter().map(|r| r.sim_s).sum(),
        run_wall_s: run_wall_ns.load(Ordering::Relaxed) as f64 * 1e-9,
        wall_s: wall.elapsed().as_secs_f64(),
        stages: if o.profile {
            stages.into_inner().ok()
        } else {
            None
        },
    };
    let mut files = vec![write_atomic(
        &o.out,
        "mission.toml",
        &campaign.mission_text,
    )?];
    match o.shard {
        Some(s) => files.extend(merge::write_shard(
            &o.out,
            &s,
            &campaign.meta,
            &records,
            &timing,
        )?),
        None => files.extend(write_outputs(&o.out, &campaign.meta, &records, &timing)?),
    }
    Ok(BatchOutcome {
        dir: o.out.clone(),
        summary: summarize_campaign(&campaign.meta, &records),
        timing,
        files,
    })
}

/// Write a whole campaign's files (the unsharded run and the merge write the same).
pub fn write_outputs(
    dir: &Path,
    meta: &CampaignMeta,
    records: &[RunRecord],
    timing: &Timing,
) -> Result<Vec<PathBuf>, BatchError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let summary = summarize_campaign(meta, records);
    let results = dir.join("results.csv");
    results::write_csv_file(&results, records)?;
    let svg = plot::write_error_histograms(&dir.join("errors.svg"), meta, records)?;
    Ok(vec![
        write_atomic(dir, "campaign.json", &serde_json::to_string_pretty(meta)?)?,
        results,
        write_atomic(dir, "summary.md", &summary.to_markdown())?,
        write_atomic(dir, "summary.json", &summary.to_json()?)?,
        svg,
        write_atomic(dir, "timing.json", &serde_json::to_string_pretty(timing)?)?,
    ])
}

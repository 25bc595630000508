//! Shards: each writes `shard-K-of-N.json` (the campaign, the shard, its timing) and
//! `shard-K-of-N.csv` (its runs); [`merge`] checks that a set of them is one whole campaign
//! (same settings, every shard once, every run once and in its own shard) and writes the
//! campaign's files exactly as the unsharded run writes them.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::results::{CampaignMeta, RunRecord, Shard, read_csv_file, write_csv_file};
use super::stats::summarize_campaign;
use super::{BatchError, BatchOutcome, Timing, write_atomic, write_outputs};
use crate::report::ReportError;

/// The JSON file of a shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardFile {
    /// The campaign (its `shard` set).
    pub meta: CampaignMeta,
    /// The shard's wall-clock figures.
    pub timing: Timing,
}

/// Write shard `s`'s partial result into `dir`.
pub fn write_shard(
    dir: &Path,
    s: &Shard,
    meta: &CampaignMeta,
    records: &[RunRecord],
    timing: &Timing,
) -> Result<Vec<PathBuf>, BatchError> {
    let stem = s.stem();
    let csv = dir.join(format!("{stem}.csv"));
    write_csv_file(&csv, records)?;
    let file = ShardFile {
        meta: meta.clone(),
        timing: *timing,
    };
    let json = write_atomic(
        dir,
        &format!("{stem}.json"),
        &serde_json::to_string_pretty(&file)?,
    )?;
    Ok(vec![json, csv])
}

/// Shard JSON files (`shard-*-of-*.json`) in `dir`, sorted by name.
fn shard_files(dir: &Path) -> Result<Vec<PathBuf>, BatchError> {
    let entries = std::fs::read_dir(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut out: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("shard-") && n.ends_with(".json"))
        })
        .collect();
    out.sort();
    Ok(out)
}

/// Merge the shards found in `dirs` (each may hold any number of them) into `out`.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<BatchOutcome, BatchError> {
    let mut shards: Vec<(ShardFile, PathBuf)> = Vec::new();
    for dir in dirs {
        for json in shard_files(dir)? {
            let text = std::fs::read_to_string(&json).map_err(|source| ReportError::Io {
                path: json.clone(),
                source,
            })?;
            let file: ShardFile = serde_json::from_str(&text)
                .map_err(|e| BatchError::Invalid(format!("{}: {e}", json.display())))?;
            shards.push((file, json));
        }
    }
    let Some((first, _)) = shards.first() else {
        return Err(BatchError::Invalid(format!(
            "no shard-*-of-*.json in {}",
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    };
    let meta = CampaignMeta {
        shard: None,
        ..first.meta.clone()
    };
    let count = first.meta.shard.map_or(0, |s| s.count);
    let mut seen = vec![false; count as usize];
    let mut records: Vec<RunRecord> = Vec::new();
    let mut timing = Timing::default();
    for (file, json) in &shards {
        let name = json.display();
        meta.same_campaign(&file.meta)
            .map_err(|e| BatchError::Invalid(format!("{name}: {e}")))?;
        let s = file
            .meta
            .shard
            .filter(|s| s.count == count)
            .ok_or_else(|| BatchError::Invalid(format!("{name}: not a shard of {count}")))?;
        let slot = &mut seen[s.index as usize];
        if *slot {
            return Err(BatchError::Invalid(format!(
                "{name}: shard {}/{count} given twice",
                s.index
            )));
        }
        *slot = true;
        let part = read_csv_file(&json.with_extension("csv"))?;
        let expected: Vec<u64> = s.runs(meta.runs).collect();
        let got: Vec<u64> = part.iter().map(|r| r.run).collect();
        if got != expected {
            return Err(BatchError::Invalid(format!(
                "{name}: does not hold exactly the runs of shard {}/{count} ({} rows, {} expected)",
                s.index,
                got.len(),
                expected.len()
            )));
        }
        records.extend(part);
        timing.jobs += file.timing.jobs;
        timing.runs += file.timing.runs;
        timing.sim_s += file.timing.sim_s;
        timing.run_wall_s += file.timing.run_wall_s;
        timing.wall_s = timing.wall_s.max(file.timing.wall_s);
        timing.stages = match (timing.stages, file.timing.stages) {
            (Some(a), Some(b)) => Some(a.add(&b)),
            (a, b) => a.or(b),
        };
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, s)| !**s)
        .map(|(k, _)| k.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(BatchError::Invalid(format!(
            "shards missing of {count}: {}",
            missing.join(", ")
        )));
    }
    records.sort_by_key(|r| r.run);
    let mut files = Vec::new();
    if let Some((_, json)) = shards.first()
        && let Some(src) = json.parent().map(|d| d.join("mission.toml"))
        && let Ok(text) = std::fs::read_to_string(&src)
    {
        std::fs::create_dir_all(out).map_err(|source| ReportError::Io {
            path: out.to_path_buf(),
            source,
        })?;
        files.push(write_atomic(out, "mission.toml", &text)?);
    }
    files.extend(write_outputs(out, &meta, &records, &timing)?);
    Ok(BatchOutcome {
        dir: out.to_path_buf(),
        summary: summarize_campaign(&meta, &records),
        timing,
        files,
    })
}

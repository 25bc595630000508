//! The results table of a campaign (one row per run, CSV) and the campaign's identity
//! (`campaign.json`, and per shard `shard-K-of-N.json`).
//!
//! Everything in the table is a function of the campaign settings and the run index (no wall
//! time), and floats are written in their shortest round-trip form, so a table read back and
//! written again is byte-identical: what makes a merged sharded campaign equal to the
//! unsharded one.

use std::io::{Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::vary::RunParams;
use crate::inproc::InprocOutcome;
use crate::report::ReportError;

/// Version of the table and meta layout.
pub const FORMAT: u32 = 1;

/// One run of a campaign: its drawn parameters and its tracking errors over the mission's
/// checked samples (the report's definitions: ‖p − p_ref‖, angle of q_ref⁻¹ ⊗ q).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run index k (0-based; run k is the same in any shard).
    pub run: u64,
    /// Sensor-noise seed of the simulator.
    pub sim_seed: u64,
    /// Mass multiplier.
    pub mass_scale: f64,
    /// Ixx multiplier.
    pub inertia_x_scale: f64,
    /// Iyy multiplier.
    pub inertia_y_scale: f64,
    /// Izz multiplier.
    pub inertia_z_scale: f64,
    /// CoG offset, FRD x [mm].
    pub cog_x_mm: f64,
    /// CoG offset, FRD y [mm].
    pub cog_y_mm: f64,
    /// CoG offset, FRD z [mm].
    pub cog_z_mm: f64,
    /// Thrust-constant multiplier.
    pub thrust_scale: f64,
    /// Rotor time-constant multiplier.
    pub motor_tau_scale: f64,
    /// Servo rate-limit multiplier.
    pub servo_rate_scale: f64,
    /// Servo time-constant multiplier.
    pub servo_tau_scale: f64,
    /// RMS position error [mm] (empty without checked samples).
    pub pos_rms_mm: Option<f64>,
    /// Maximum position error [mm].
    pub pos_max_mm: Option<f64>,
    /// RMS attitude error [deg].
    pub att_rms_deg: Option<f64>,
    /// Maximum attitude error [deg].
    pub att_max_deg: Option<f64>,
    /// Segments outside their tolerance.
    pub segments_failed: u32,
    /// Within every tolerance of the mission file, flown to the end.
    pub pass: bool,
    /// Sim time of the run [s].
    pub sim_s: f64,
    /// First reason for a failure (empty when it passed).
    pub failure: String,
}

/// A failure reason on one line (CSV cells may hold commas, not line breaks we rely on).
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

impl RunRecord {
    /// The record of run `run` flown with `p`.
    pub fn new(run: u64, p: &RunParams, outcome: &InprocOutcome) -> Self {
        let s = &outcome.summary;
        let segments_failed = s.segments.iter().filter(|g| !g.pass).count() as u32;
        let failure = outcome
            .error
            .clone()
            .or_else(|| {
                s.segments
                    .iter()
                    .find(|g| !g.pass)
                    .map(|g| format!("segment {} {}: {}", g.index, g.name, g.failures.join("; ")))
            })
            .or_else(|| s.failures.first().cloned())
            .unwrap_or_default();
        let mut r = Self::unflown(run, p, String::new());
        r.pos_rms_mm = s.position_rms_m.map(|x| x * 1e3);
        r.pos_max_mm = s.position_max_m.map(|x| x * 1e3);
        r.att_rms_deg = s.attitude_rms_deg;
        r.att_max_deg = s.attitude_max_deg;
        r.segments_failed = segments_failed;
        r.pass = outcome.pass();
        r.sim_s = outcome.stats.sim_s;
        r.failure = one_line(&failure);
        r
    }

    /// A run that could not be flown at all (e.g. the varied airframe was refused).
    pub fn unflown(run: u64, p: &RunParams, reason: String) -> Self {
        Self {
            run,
            sim_seed: p.sim_seed,
            mass_scale: p.mass_scale,
            inertia_x_scale: p.inertia_scale[0],
            inertia_y_scale: p.inertia_scale[1],
            inertia_z_scale: p.inertia_scale[2],
            cog_x_mm: p.cog_offset_m[0] * 1e3,
            cog_y_mm: p.cog_offset_m[1] * 1e3,
            cog_z_mm: p.cog_offset_m[2] * 1e3,
            thrust_scale: p.thrust_scale,
            motor_tau_scale: p.motor_tau_scale,
            servo_rate_scale: p.servo_rate_scale,
            servo_tau_scale: p.servo_tau_scale,
            pos_rms_mm: None,
            pos_max_mm: None,
            att_rms_deg: None,
            att_max_deg: None,
            segments_failed: 0,
            pass: false,
            sim_s: 0.0,
            failure: one_line(&reason),
        }
    }
}

/// Write the table (header + rows in the order given).
pub fn write_csv<W: Write>(out: W, records: &[RunRecord]) -> Result<(), ReportError> {
    let mut w = csv::Writer::from_writer(out);
    for r in records {
        w.serialize(r)?;
    }
    w.flush().map_err(csv::Error::from)?;
    Ok(())
}

/// Read a table written by [`write_csv`].
pub fn read_csv<R: Read>(input: R) -> Result<Vec<RunRecord>, ReportError> {
    let mut rd = csv::Reader::from_reader(input);
    let mut out = Vec::new();
    for r in rd.deserialize() {
        out.push(r?);
    }
    Ok(out)
}

/// Write the table to a file.
pub fn write_csv_file(path: &Path, records: &[RunRecord]) -> Result<(), ReportError> {
    let file = std::fs::File::create(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    write_csv(std::io::BufWriter::new(file), records)
}

/// Read a table from a file.
pub fn read_csv_file(path: &Path) -> Result<Vec<RunRecord>, ReportError> {
    let file = std::fs::File::open(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_csv(std::io::BufReader::new(file))
}

/// Shard `index` of `count`: runs index, index + count, index + 2·count, … (strided, so every
/// shard gets a like mix of runs and the same amount of work).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 0-based shard index (Slurm `SLURM_ARRAY_TASK_ID` with `--array=0-(K-1)`, Kubernetes
    /// `JOB_COMPLETION_INDEX`).
    pub index: u64,
    /// Number of shards K.
    pub count: u64,
}

impl Shard {
    /// Parse `k/K` with 0 ≤ k < K.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("`{s}` is not k/K (e.g. 0/8)"))?;
        let k: u64 = k
            .trim()
            .parse()
            .map_err(|_| format!("`{k}` is not a shard index"))?;
        let n: u64 = n
            .trim()
            .parse()
            .map_err(|_| format!("`{n}` is not a shard count"))?;
        if n == 0 || k >= n {
            return Err(format!("shard {k}/{n}: need 0 ≤ k < K"));
        }
        Ok(Self { index: k, count: n })
    }

    /// The run indices of this shard in a campaign of `runs`.
    pub fn runs(&self, runs: u64) -> impl Iterator<Item = u64> + use<> {
        (self.index..runs).step_by(self.count.max(1) as usize)
    }

    /// File stem of this shard's partial result (`shard-0003-of-0016`).
    pub fn stem(&self) -> String {
        format!("shard-{:04}-of-{:04}", self.index, self.count)
    }
}

/// What identifies a campaign (every shard of it carries the same, apart from `shard`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignMeta {
    /// Table layout version ([`FORMAT`]).
    pub format: u32,
    /// `missions` crate version that flew it.
    pub version: String,
    /// Mission name.
    pub mission: String,
    /// FNV-1a 64 of the mission file's text (hex): shards of other files do not merge.
    pub mission_hash: String,
    /// Default tolerances of the mission (for the plot): max position error [m].
    pub position_max_tol_m: f64,
    /// Default max attitude error [deg].
    pub attitude_max_tol_deg: f64,
    /// Airframe file flown (`default` for the shipped one).
    pub airframe: String,
    /// FNV-1a 64 of the base airframe's TOML serialisation (hex).
    pub airframe_hash: String,
    /// Campaign seed.
    pub seed: u64,
    /// Runs in the whole campaign.
    pub runs: u64,
    /// Variations, canonical specs.
    pub vary: Vec<String>,
    /// Whether each run lands after the mission.
    pub land: bool,
    /// This shard, `None` for a whole campaign.
    pub shard: Option<Shard>,
}

impl CampaignMeta {
    /// Whether `other` belongs to the same campaign (everything but the shard agrees).
    pub fn same_campaign(&self, other: &CampaignMeta) -> Result<(), String> {
        let mut a = self.clone();
        let mut b = other.clone();
        a.shard = None;
        b.shard = None;
        if a == b {
            return Ok(());
        }
        let fields = [
            ("format", a.format != b.format),
            ("version", a.version != b.version),
            (
                "mission",
                a.mission != b.mission || a.mission_hash != b.mission_hash,
            ),
            ("airframe", a.airframe_hash != b.airframe_hash),
            ("seed", a.seed != b.seed),
            ("runs", a.runs != b.runs),
            ("vary", a.vary != b.vary),
            ("land", a.land != b.land),
        ];
        let differ: Vec<&str> = fields.iter().filter(|f| f.1).map(|f| f.0).collect();
        Err(format!("different campaign ({})", differ.join(", ")))
    }
}

/// FNV-1a 64-bit hash as 16 hex digits (Fowler–Noll–Vo; a fingerprint, not a security hash).
pub fn fnv1a64_hex(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_runs() {
        let mut all: Vec<u64> = (0..4)
            .flat_map(|k| Shard::parse(&format!("{k}/4")).expect("shard").runs(10))
            .collect();
        all.sort_unstable();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        assert_eq!(
            Shard::parse("1/3")
                .expect("shard")
                .runs(10)
                .collect::<Vec<_>>(),
            [1, 4, 7]
        );
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn table_round_trips_byte_for_byte() {
        let mut r = RunRecord::unflown(3, &RunParams::nominal(99), "a, \"quoted\"\nreason".into());
        r.pos_rms_mm = Some(1.0 / 3.0);
        r.att_max_deg = Some(0.1 + 0.2);
        let mut first = Vec::new();
        write_csv(
            &mut first,
            &[
                r.clone(),
                RunRecord::unflown(4, &RunParams::nominal(1), String::new()),
            ],
        )
        .expect("write");
        let back = read_csv(first.as_slice()).expect("read");
        assert_eq!(back[0], r);
        let mut second = Vec::new();
        write_csv(&mut second, &back).expect("write");
        assert_eq!(first, second);
    }

    #[test]
    fn fnv_reference_values() {
        assert_eq!(fnv1a64_hex(b""), "cbf29ce484222325");
        assert_eq!(fnv1a64_hex(b"a"), "af63dc4c8601ec8c");
    }
}

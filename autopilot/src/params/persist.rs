//! Parameter persistence: a TOML file of the values that differ from their defaults.
//!
//! Saving is atomic: the text goes to a temporary file in the same directory, is fsynced, and is
//! renamed over the old file (then the directory is fsynced), so a crash leaves either the old
//! or the new file, never a torn one. The writes run on the save writer thread
//! ([`super::writer`]), never in the control loop, and a PARAM_SET is acknowledged only once
//! its value is on disk ([`super::ParamProtocol`]). A file that cannot be parsed is reported
//! and *left alone*: the store keeps its defaults and sets are refused until the operator
//! deals with the file, because silently overwriting it would lose the parameters it holds
//! (DESIGN §8). An empty file (or blanks and comments only, e.g. `touch params.toml`) is an
//! empty table: defaults, and saves replace it. Storing only non-default values lets new
//! default values reach existing installations.

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use super::registry::ParamKind;
use super::store::{ParamStore, ParamValue};
use super::writer::{SaveSlot, SaveWriter};

/// Errors of the parameter file.
#[derive(Debug, thiserror::Error)]
pub enum ParamFileError {
    /// Reading or writing failed.
    #[error("parameter file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or lacks the `[params]` table.
    #[error("parameter file {path} is corrupt ({reason}); defaults kept, file left untouched")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Parser message.
        reason: String,
    },
    /// Saving is blocked because the file on disk was corrupt at start.
    #[error("not saving parameters: {0} was corrupt at start and is kept for inspection")]
    Blocked(PathBuf),
}

/// What loading did, entry by entry.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadReport {
    /// Entries applied.
    pub applied: usize,
    /// Names not in the registry (ignored).
    pub unknown: Vec<String>,
    /// Entries refused (name, reason); the parameter keeps its default.
    pub rejected: Vec<(String, String)>,
}

/// The result of opening the parameter file at start.
#[derive(Debug)]
pub enum LoadOutcome {
    /// No path configured.
    Disabled,
    /// No file yet: defaults, and the first change creates it.
    NoFile,
    /// Loaded.
    Loaded(LoadReport),
    /// The file exists but could not be used; defaults are in effect and saves are blocked.
    Failed(ParamFileError),
}

/// Read `path` into `store`.
pub fn load_file(path: &Path, store: &mut ParamStore) -> Result<LoadReport, ParamFileError> {
    let text = fs::read_to_string(path).map_err(|source| ParamFileError::Io {
        path: path.to_owned(),
        source,
    })?;
    let corrupt = |reason: String| ParamFileError::Corrupt {
        path: path.to_owned(),
        reason,
    };
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| corrupt(e.message().to_owned()))?;
    if table.is_empty() {
        // Empty, blank or only comments (`touch params.toml`): no values, every default.
        // Nothing is lost by writing over it, so it does not block saves as a corrupt file does.
        return Ok(LoadReport::default());
    }
    let params = table
        .get("params")
        .and_then(toml::Value::as_table)
        .ok_or_else(|| corrupt("no [params] table".to_owned()))?;
    let mut report = LoadReport::default();
    for (name, value) in params {
        let Some(index) = store.index_of(name) else {
            report.unknown.push(name.clone());
            continue;
        };
        let kind = store.def(index).map(|d| d.kind);
        let v = match (kind, value) {
            (Some(ParamKind::Int32), toml::Value::Integer(i)) => {
                i32::try_from(*i).ok().map(ParamValue::Int32)
            }
            (Some(ParamKind::Int32), toml::Value::Float(x))
                if x.fract() == 0.0 && x.abs() <= f64::from(i32::MAX) =>
            {
                Some(ParamValue::Int32(*x as i32))
            }
            (Some(ParamKind::Float), toml::Value::Float(x)) => Some(ParamValue::Float(*x as f32)),
            (Some(ParamKind::Float), toml::Value::Integer(i)) => Some(ParamValue::Float(*i as f32)),
            _ => None,
        };
        match v.map(|v| store.set_index(index, v)) {
            Some(Ok(_)) => report.applied += 1,
            Some(Err(e)) => report.rejected.push((name.clone(), e.to_string())),
            None => report
                .rejected
                .push((name.clone(), format!("bad value {value}"))),
        }
    }
    Ok(report)
}

/// The file text for `store` (non-default values only, in wire order).
pub fn render(store: &ParamStore) -> String {
    let mut s =
        String::from("# Air-Ball autopilot parameters: values that differ from the defaults.\n");
    s.push_str("# Written atomically by the autopilot; edit only while it is stopped.\n[params]\n");
    for (i, (def, value)) in store.iter().enumerate() {
        if store.is_default(i) {
            continue;
        }
        match value {
            ParamValue::Int32(v) => s.push_str(&format!("{} = {v}\n", def.name)),
            // `{:?}` keeps a decimal point, so the value reads back as a float; f32 → f64 via
            // its shortest decimal form keeps the value exact.
            ParamValue::Float(v) => s.push_str(&format!(
                "{} = {:?}\n",
                def.name,
                v.to_string().parse::<f64>().unwrap_or(f64::from(v))
            )),
        }
    }
    s
}

/// The temporary file a save writes before renaming it over `path` (same directory, so the
/// rename is atomic; hidden, so an operator does not mistake it for the live file).
pub fn temp_path(path: &Path) -> PathBuf {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "params".to_owned());
    dir.join(format!(".{name}.tmp"))
}

/// Replace `path` with `bytes` atomically: temporary file in the same directory, written and
/// fsynced, renamed over `path`, then the directory fsynced. A process killed at any instant
/// leaves `path` either as it was or complete with `bytes` (rename(2) is atomic), and a crash of
/// the machine after this returns cannot bring the old content back. A kill inside leaves at
/// most the temporary file behind, which the next save overwrites.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_mode(path, bytes, 0o666)
}

/// [`write_atomic`] with the new file created with permission bits `mode` (before the umask),
/// e.g. 0o600 for a secret. A stale temporary from a killed save is removed first, so it can
/// neither lend its permissions nor make the exclusive create fail.
pub fn write_atomic_mode(path: &Path, bytes: &[u8], mode: u32) -> std::io::Result<()> {
    let tmp = write_temp(path, bytes, mode)?;
    commit_temp(path, &tmp)
}

/// The first half of [`write_atomic_mode`]: `bytes` in the temporary file beside `path`,
/// fsynced; returns its path. On error nothing is left behind.
pub(super) fn write_temp(path: &Path, bytes: &[u8], mode: u32) -> std::io::Result<PathBuf> {
    let tmp = temp_path(path);
    let write = || -> std::io::Result<()> {
        let _ = fs::remove_file(&tmp);
        let mut f = OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(mode)
            .open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    };
    if let Err(e) = write() {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    Ok(tmp)
}

/// The second half: rename `tmp` over `path`, then fsync the directory so the rename itself is
/// durable. A directory that cannot be fsynced fails the save (the caller must not claim
/// durability it does not have; the file is valid either way), except for file systems that
/// do not implement a directory fsync (EINVAL), where the rename is all there is.
pub(super) fn commit_temp(path: &Path, tmp: &Path) -> std::io::Result<()> {
    if let Err(e) = fs::rename(tmp, path) {
        let _ = fs::remove_file(tmp);
        return Err(e);
    }
    let dir = match tmp.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    match File::open(dir)?.sync_all() {
        Err(e) if e.raw_os_error() == Some(nix::errno::Errno::EINVAL as i32) => Ok(()),
        r => r,
    }
}

/// Write `store` to `path` atomically ([`write_atomic`]).
pub fn save_file(path: &Path, store: &ParamStore) -> Result<(), ParamFileError> {
    write_atomic(path, render(store).as_bytes()).map_err(|source| ParamFileError::Io {
        path: path.to_owned(),
        source,
    })
}

/// Counters of the persistence layer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PersistStats {
    /// Successful saves.
    pub saves: u64,
    /// Saves that failed (I/O).
    pub save_errors: u64,
    /// Saves refused because the file was corrupt at start.
    pub blocked: u64,
}

/// Where parameters are stored, whether saving is allowed, and the save in flight on the
/// writer thread ([`SaveSlot`]).
#[derive(Debug, Default)]
pub struct ParamPersistence {
    slot: Option<SaveSlot>,
    blocked: bool,
    blocked_count: u64,
}

impl ParamPersistence {
    /// No persistence (tests, read-only runs).
    pub fn disabled() -> Self {
        Self::default()
    }

    /// Load `path` into `store` and remember it for saves, which go through a new writer
    /// thread ([`SaveWriter::spawn`]). A missing or empty file is fine; a corrupt or unreadable
    /// one leaves the defaults in `store` and blocks saving (see module docs).
    pub fn open(path: impl Into<PathBuf>, store: &mut ParamStore) -> (Self, LoadOutcome) {
        let writer = SaveWriter::spawn().map_err(|e| format!("cannot start the save writer: {e}"));
        Self::open_with(path, store, writer)
    }

    /// [`Self::open`] with saves through `writer` (shared with the mission file; tests).
    pub fn open_with(
        path: impl Into<PathBuf>,
        store: &mut ParamStore,
        writer: Result<SaveWriter, String>,
    ) -> (Self, LoadOutcome) {
        let path = path.into();
        // A process killed inside a save leaves its temporary file; it was never the live file
        // (the rename did not happen), so it holds nothing the live file lacks.
        let _ = fs::remove_file(temp_path(&path));
        let with = |blocked| Self {
            slot: Some(SaveSlot::new(path.clone(), 0o666, writer.clone())),
            blocked,
            blocked_count: 0,
        };
        if !path.exists() {
            return (with(false), LoadOutcome::NoFile);
        }
        let mut scratch = store.clone();
        match load_file(&path, &mut scratch) {
            Ok(report) => {
                *store = scratch;
                (with(false), LoadOutcome::Loaded(report))
            }
            Err(e) => (with(true), LoadOutcome::Failed(e)),
        }
    }

    /// The configured file.
    pub fn path(&self) -> Option<&Path> {
        self.slot.as_ref().map(SaveSlot::path)
    }

    /// Saving is blocked (corrupt file at start).
    pub fn is_blocked(&self) -> bool {
        self.blocked
    }

    /// The writer thread, to share with the mission file (`None` when disabled or when it
    /// could not be started).
    pub fn writer(&self) -> Option<SaveWriter> {
        self.slot.as_ref().and_then(SaveSlot::writer)
    }

    /// Counters.
    pub fn stats(&self) -> PersistStats {
        PersistStats {
            saves: self.slot.as_ref().map_or(0, |s| s.writes),
            save_errors: self.slot.as_ref().map_or(0, |s| s.failures),
            blocked: self.blocked_count,
        }
    }

    /// Why a change cannot be saved now, if it cannot (blocked; counted).
    pub(super) fn refuse_blocked(&mut self) -> Option<ParamFileError> {
        let path = self
            .slot
            .as_ref()
            .filter(|_| self.blocked)?
            .path()
            .to_owned();
        self.blocked_count += 1;
        Some(ParamFileError::Blocked(path))
    }

    /// The save slot (`None` when disabled).
    pub(super) fn slot_mut(&mut self) -> Option<&mut SaveSlot> {
        self.slot.as_mut()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("airball-persist-{tag}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).expect("scratch dir");
        d
    }

    #[test]
    fn write_atomic_replaces_the_whole_file_and_leaves_no_temporary() {
        let d = scratch_dir("replace");
        let path = d.join("params.toml");
        write_atomic(&path, b"[params]\nA = 1\n").expect("first write");
        write_atomic(&path, b"[params]\n").expect("second, shorter write");
        assert_eq!(fs::read(&path).expect("read"), b"[params]\n");
        assert!(!temp_path(&path).exists());
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn a_save_killed_midway_is_invisible_and_its_temporary_is_cleared_at_open() {
        let d = scratch_dir("killed");
        let path = d.join("params.toml");
        let mut store = ParamStore::new();
        store
            .set("MIS_TAKEOFF_ALT", ParamValue::Float(4.0))
            .expect("in range");
        save_file(&path, &store).expect("save");
        // What a SIGKILL between create and rename leaves: a torn temporary beside the file.
        fs::write(temp_path(&path), b"[params]\nMIS_TAKEOFF_A").expect("torn temp");
        let mut loaded = ParamStore::new();
        let (p, outcome) = ParamPersistence::open(&path, &mut loaded);
        assert!(
            matches!(outcome, LoadOutcome::Loaded(ref r) if r.applied == 1),
            "{outcome:?}"
        );
        assert!(!p.is_blocked());
        assert_eq!(loaded.get_f32("MIS_TAKEOFF_ALT"), Some(4.0));
        assert!(!temp_path(&path).exists(), "stale temporary not cleared");
        let _ = fs::remove_dir_all(&d);
    }

    #[test]
    fn temp_path_is_a_hidden_sibling() {
        assert_eq!(
            temp_path(Path::new("/a/b/params.toml")),
            PathBuf::from("/a/b/.params.toml.tmp")
        );
        assert_eq!(
            temp_path(Path::new("p.toml")),
            PathBuf::from("./.p.toml.tmp")
        );
    }
}

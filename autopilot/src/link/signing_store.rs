//! Persistence of the signing key and timestamp, next to the parameter file (`<params>.signing`).
//!
//! The file is PX4's `MAVLINK_SECRET_FILE` layout: the 32-byte key then the timestamp as a
//! little-endian u64 [10 µs ticks since 2015-01-01], 40 bytes; an all-zero key means signing
//! off. It is written like the parameter file (autopilot/src/params/persist.rs): a temporary
//! file in the same directory created with mode 0600 (the key is a secret), fsynced, renamed over
//! the old one, then the directory fsynced, so a crash leaves the old or the new file, never a
//! torn key. A file of the wrong size is reported and signing starts off; it is replaced only
//! when an operator sets a key again (it holds nothing recoverable). Nothing here prints the key.

use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use super::signing::{KEY_LEN, SecretKey};
use crate::params::write_atomic_mode;

/// Size of the file [bytes]: key then timestamp.
pub const FILE_LEN: usize = KEY_LEN + 8;

/// Errors of the signing file.
#[derive(Debug, thiserror::Error)]
pub enum SigningFileError {
    /// Reading or writing failed.
    #[error("signing file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file does not have the 40-byte layout.
    #[error("signing file {path} is {len} bytes, not {FILE_LEN}; signing starts off")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Its size [bytes].
        len: usize,
    },
}

/// What was stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StoredSigning {
    /// The key (None = signing off).
    pub key: Option<SecretKey>,
    /// The timestamp last saved [10 µs ticks since 2015-01-01].
    pub timestamp: u64,
    /// The file is readable or writable by group or others (it should be 0600).
    pub loose_permissions: bool,
}

/// The result of opening the signing file at start.
#[derive(Debug)]
pub enum SigningLoad {
    /// No path: signing state lives in memory only.
    Disabled,
    /// No file yet.
    NoFile,
    /// Loaded.
    Loaded(StoredSigning),
    /// Unusable file: signing starts off, the file stays until a key is set again.
    Failed(SigningFileError),
}

impl SigningLoad {
    /// The state to start from (off for everything but a loaded file).
    pub fn stored(&self) -> StoredSigning {
        match self {
            Self::Loaded(s) => *s,
            _ => StoredSigning::default(),
        }
    }
}

/// Counters of the signing file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SigningStoreStats {
    /// Successful saves.
    pub saves: u64,
    /// Failed saves.
    pub save_errors: u64,
}

/// Where the signing state is kept.
#[derive(Debug, Default)]
pub struct SigningStore {
    path: Option<PathBuf>,
    stats: SigningStoreStats,
}

/// The signing file that goes with a parameter file: `<params>.signing`.
pub fn path_for_params(params: &Path) -> PathBuf {
    let mut s = params.as_os_str().to_owned();
    s.push(".signing");
    PathBuf::from(s)
}

/// Read a signing file.
pub fn load_file(path: &Path) -> Result<StoredSigning, SigningFileError> {
    let io = |source| SigningFileError::Io {
        path: path.to_owned(),
        source,
    };
    let bytes = fs::read(path).map_err(io)?;
    if bytes.len() != FILE_LEN {
        return Err(SigningFileError::Corrupt {
            path: path.to_owned(),
            len: bytes.len(),
        });
    }
    let mut key = [0u8; KEY_LEN];
    key.copy_from_slice(&bytes[..KEY_LEN]);
    let mut ts = [0u8; 8];
    ts.copy_from_slice(&bytes[KEY_LEN..]);
    let mode = fs::metadata(path).map_err(io)?.permissions().mode();
    Ok(StoredSigning {
        key: SecretKey::new(key),
        timestamp: u64::from_le_bytes(ts),
        loose_permissions: mode & 0o077 != 0,
    })
}

/// Write the signing state to `path` atomically (0600 temp file, fsync, rename, dir fsync).
pub fn save_file(
    path: &Path,
    key: Option<&SecretKey>,
    timestamp: u64,
) -> Result<(), SigningFileError> {
    let mut bytes = [0u8; FILE_LEN];
    if let Some(k) = key {
        bytes[..KEY_LEN].copy_from_slice(k.bytes());
    }
    bytes[KEY_LEN..].copy_from_slice(&timestamp.to_le_bytes());
    write_atomic_mode(path, &bytes, 0o600).map_err(|source| SigningFileError::Io {
        path: path.to_owned(),
        source,
    })
}

impl SigningStore {
    /// No file: the key lives until the process ends.
    pub fn disabled() -> Self {
        Self::default()
    }

    /// Open `path` (which need not exist yet).
    pub fn open(path: impl Into<PathBuf>) -> (Self, SigningLoad) {
        let path = path.into();
        let load = if !path.exists() {
            SigningLoad::NoFile
        } else {
            match load_file(&path) {
                Ok(s) => SigningLoad::Loaded(s),
                Err(e) => SigningLoad::Failed(e),
            }
        };
        (
            Self {
                path: Some(path),
                stats: SigningStoreStats::default(),
            },
            load,
        )
    }

    /// Save (no-op without a path).
    pub fn save(
        &mut self,
        key: Option<&SecretKey>,
        timestamp: u64,
    ) -> Result<(), SigningFileError> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        match save_file(path, key, timestamp) {
            Ok(()) => {
                self.stats.saves += 1;
                Ok(())
            }
            Err(e) => {
                self.stats.save_errors += 1;
                Err(e)
            }
        }
    }

    /// The file, if any.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// Counters.
    pub fn stats(&self) -> SigningStoreStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("airball-signing-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn round_trip_with_mode_0600_and_px4_layout() {
        let d = dir("rt");
        let path = path_for_params(&d.join("params.toml"));
        assert_eq!(path.file_name().unwrap(), "params.toml.signing");
        let (mut store, load) = SigningStore::open(&path);
        assert!(matches!(load, SigningLoad::NoFile));
        let key = SecretKey::new([0xAB; 32]).unwrap();
        store.save(Some(&key), 0x0102_0304_0506).unwrap();
        let bytes = fs::read(&path).unwrap();
        assert_eq!(bytes.len(), 40);
        assert_eq!(&bytes[..32], &[0xAB; 32]);
        assert_eq!(&bytes[32..], &0x0102_0304_0506u64.to_le_bytes());
        let mode = fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        let (_, load) = SigningStore::open(&path);
        let s = load.stored();
        assert_eq!(s.key, Some(key));
        assert_eq!(s.timestamp, 0x0102_0304_0506);
        assert!(!s.loose_permissions);
        assert!(
            fs::read_dir(&d).unwrap().all(|e| !e
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".tmp")),
            "no temp file left"
        );
        fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn disabled_state_and_bad_files() {
        let d = dir("bad");
        let path = d.join("p.signing");
        let (mut store, _) = SigningStore::open(&path);
        store.save(None, 42).unwrap();
        let s = load_file(&path).unwrap();
        assert_eq!(
            (s.key, s.timestamp),
            (None, 42),
            "zero key = off, clock kept"
        );
        fs::write(&path, [1u8; 12]).unwrap();
        let (_, load) = SigningStore::open(&path);
        assert!(matches!(
            load,
            SigningLoad::Failed(SigningFileError::Corrupt { len: 12, .. })
        ));
        assert_eq!(load.stored(), StoredSigning::default());
        fs::set_permissions(&path, fs::Permissions::from_mode(0o644)).unwrap();
        fs::write(&path, [1u8; 40]).unwrap();
        assert!(load_file(&path).unwrap().loose_permissions);
        let mut none = SigningStore::disabled();
        assert!(none.save(None, 1).is_ok() && none.path().is_none());
        fs::remove_dir_all(&d).unwrap();
    }
}

//! The save writer's test-only hold hook from the test side (`autopilot::params::writer`
//! docs): arm it, wait until a save sits between its fsynced temporary file and the rename,
//! release it. Everything blocks on FIFOs; nothing depends on timing.
#![allow(dead_code)]

use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Duration;

use autopilot::params::SaveWriter;

/// A fresh directory under the system temp dir (emptied at the start, kept after for debugging).
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("airball-durable-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Per-write wait of the tests' `settle_saves` (a hang guard, not a timing bound).
pub const SETTLE: Duration = Duration::from_secs(60);

pub struct Hold {
    pub dir: PathBuf,
}

impl Hold {
    /// The hook's directory with its two FIFOs, and a writer thread that uses it.
    pub fn new(dir: &Path) -> (Self, SaveWriter) {
        let dir = dir.join("hold");
        fs::create_dir_all(&dir).expect("hold dir");
        for fifo in ["held", "release"] {
            let st = std::process::Command::new("mkfifo")
                .arg(dir.join(fifo))
                .status()
                .expect("mkfifo");
            assert!(st.success(), "mkfifo {fifo}");
        }
        let writer = SaveWriter::spawn_with_hold(Some(dir.clone())).expect("writer thread");
        (Self { dir }, writer)
    }

    /// The next save holds inside its window.
    pub fn arm(&self) {
        fs::write(self.dir.join("arm"), b"").expect("arm");
    }

    /// Block until a save is held; returns its temporary file.
    pub fn wait_held(&self) -> PathBuf {
        let mut line = String::new();
        fs::File::open(self.dir.join("held"))
            .and_then(|mut f| f.read_to_string(&mut line))
            .expect("read held");
        PathBuf::from(line.trim_end())
    }

    /// Let the held save go on (rename, directory fsync).
    pub fn release(&self) {
        drop(
            fs::OpenOptions::new()
                .write(true)
                .open(self.dir.join("release"))
                .expect("release"),
        );
    }
}

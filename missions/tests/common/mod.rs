//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use missions::Mission;

/// Every shipped maneuver file, sorted.
pub fn maneuver_files() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("maneuvers");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("maneuvers/ is readable")
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// Load a shipped maneuver by stem.
pub fn maneuver(stem: &str) -> Mission {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("maneuvers")
        .join(format!("{stem}.toml"));
    Mission::load(path).unwrap_or_else(|e| panic!("{e}"))
}

/// A fresh scratch directory for one test.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("missions-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

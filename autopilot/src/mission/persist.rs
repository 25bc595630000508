//! The stored plans on disk, so that a restarted autopilot keeps its mission, geofence and
//! rally points (PX4 keeps them in dataman across reboots).
//!
//! One TOML file next to the parameter file (`<params>.mission`), every item in its
//! MISSION_ITEM_INT wire form, written by the parameters' save writer thread
//! ([`crate::params::SaveWriter`]: temp, fsync, rename, directory fsync) whenever a plan is
//! accepted or cleared; the MISSION_ACK leaves only once the write is on disk, and a write that
//! fails turns it into an error ([`super::MissionProtocol::poll_saves`]). A file that does not
//! parse, or holds an item the protocol would refuse, is reported and left untouched; the plans
//! start empty and the next accepted upload replaces it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::item::{MissionItem, MissionType};
use crate::link::geo::GeoPoint;
use crate::params::{SaveSlot, SaveWriter};

/// The three plans, indexed by [`MissionType::index`].
pub type Plans = [Vec<MissionItem>; 3];

/// `<params>.mission` for parameter file `<params>`.
pub fn mission_path_for_params(params: &Path) -> PathBuf {
    let mut name = params.as_os_str().to_owned();
    name.push(".mission");
    PathBuf::from(name)
}

/// One item as stored (the wire fields).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct StoredItem {
    seq: u16,
    frame: u8,
    command: u16,
    current: u8,
    autocontinue: bool,
    params: [f32; 4],
    x: i32,
    y: i32,
    z: f32,
}

#[derive(Debug, Default, Serialize, Deserialize)]
struct StoredPlans {
    #[serde(default)]
    mission: Vec<StoredItem>,
    #[serde(default)]
    fence: Vec<StoredItem>,
    #[serde(default)]
    rally: Vec<StoredItem>,
}

/// The plan types in [`Plans`] order.
pub(super) const TYPES: [MissionType; 3] =
    [MissionType::Mission, MissionType::Fence, MissionType::Rally];

fn to_stored(items: &[MissionItem]) -> Vec<StoredItem> {
    items
        .iter()
        .map(|i| StoredItem {
            seq: i.seq,
            frame: i.frame,
            command: i.command,
            current: i.current,
            autocontinue: i.autocontinue,
            params: i.params,
            x: i.x,
            y: i.y,
            z: i.z,
        })
        .collect()
}

/// What opening the file found.
#[derive(Debug)]
pub enum MissionLoad {
    /// No file configured (no parameter file).
    Disabled,
    /// No file yet.
    NoFile,
    /// The stored plans, each item checked as an upload would be.
    Loaded(Box<Plans>),
    /// Unusable: why (the file is left as it is).
    Failed(String),
}

/// Counters of the mission file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MissionFileStats {
    /// Successful writes.
    pub saves: u64,
    /// Failed writes.
    pub save_errors: u64,
}

/// Where the plans are stored (or nowhere), and the write in flight.
#[derive(Debug, Default)]
pub struct MissionFile {
    slot: Option<SaveSlot>,
}

impl MissionFile {
    /// No file: plans live in memory only.
    pub fn disabled() -> Self {
        Self::default()
    }

    /// Use `path` with a writer thread of its own ([`Self::open_with`]).
    pub fn open(path: PathBuf, origin: &GeoPoint, max_range_m: f64) -> (Self, MissionLoad) {
        let writer = SaveWriter::spawn().map_err(|e| format!("cannot start the save writer: {e}"));
        Self::open_with(path, origin, max_range_m, writer)
    }

    /// Use `path`, written through `writer` (the parameter file's), and read the plans stored
    /// there; each item is validated against `origin` and `max_range_m` as an upload is.
    pub fn open_with(
        path: PathBuf,
        origin: &GeoPoint,
        max_range_m: f64,
        writer: Result<SaveWriter, String>,
    ) -> (Self, MissionLoad) {
        let load = match std::fs::read_to_string(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => MissionLoad::NoFile,
            Err(e) => MissionLoad::Failed(format!("{}: {e}", path.display())),
            Ok(text) => match parse(&text, origin, max_range_m) {
                Ok(plans) => MissionLoad::Loaded(Box::new(plans)),
                Err(e) => MissionLoad::Failed(format!("{}: {e}", path.display())),
            },
        };
        (
            Self {
                slot: Some(SaveSlot::new(path, 0o666, writer)),
            },
            load,
        )
    }

    /// The file's text for `plans`.
    pub fn render(plans: &Plans) -> Result<String, String> {
        let stored = StoredPlans {
            mission: to_stored(&plans[0]),
            fence: to_stored(&plans[1]),
            rally: to_stored(&plans[2]),
        };
        toml::to_string(&stored).map_err(|e| e.to_string())
    }

    /// The file, if any.
    pub fn path(&self) -> Option<&Path> {
        self.slot.as_ref().map(SaveSlot::path)
    }

    /// The write slot (`None` when disabled).
    pub(super) fn slot_mut(&mut self) -> Option<&mut SaveSlot> {
        self.slot.as_mut()
    }

    /// Counters.
    pub fn stats(&self) -> MissionFileStats {
        MissionFileStats {
            saves: self.slot.as_ref().map_or(0, |s| s.writes),
            save_errors: self.slot.as_ref().map_or(0, |s| s.failures),
        }
    }
}

fn parse(text: &str, origin: &GeoPoint, max_range_m: f64) -> Result<Plans, String> {
    let stored: StoredPlans = toml::from_str(text).map_err(|e| e.to_string())?;
    let mut plans: Plans = Default::default();
    for (t, items) in TYPES
        .iter()
        .zip([stored.mission, stored.fence, stored.rally])
    {
        for (n, s) in items.iter().enumerate() {
            let item = MissionItem {
                seq: s.seq,
                frame: s.frame,
                command: s.command,
                current: s.current,
                autocontinue: s.autocontinue,
                params: s.params,
                x: s.x,
                y: s.y,
                z: s.z,
                mission_type: *t,
            };
            if usize::from(s.seq) != n {
                return Err(format!("{t:?} item {n} has seq {}", s.seq));
            }
            item.validate(origin, max_range_m)
                .map_err(|e| format!("{t:?} item {n} refused ({e:?})"))?;
            plans[t.index()].push(item);
        }
    }
    Ok(plans)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::cmd;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("airball-mission-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("params.toml.mission")
    }

    fn waypoint(seq: u16, north_m: f64) -> MissionItem {
        let origin = GeoPoint::FLORIDA_TECH;
        MissionItem {
            seq,
            frame: 6,
            command: cmd::NAV_WAYPOINT,
            current: 0,
            autocontinue: true,
            params: [0.0, 0.0, 0.0, f32::NAN],
            x: ((origin.lat_deg + north_m / 111_111.0) * 1e7) as i32,
            y: (origin.lon_deg * 1e7) as i32,
            z: 3.0,
            mission_type: MissionType::Mission,
        }
    }

    #[test]
    fn plans_round_trip_and_bad_files_are_reported_untouched() {
        let origin = GeoPoint::FLORIDA_TECH;
        let path = scratch("roundtrip");
        let (_, load) = MissionFile::open(path.clone(), &origin, 1000.0);
        assert!(matches!(load, MissionLoad::NoFile));
        let plans: Plans = [vec![waypoint(0, 1.0), waypoint(1, 2.0)], vec![], vec![]];
        std::fs::write(&path, MissionFile::render(&plans).unwrap()).unwrap();
        let (_, load) = MissionFile::open(path.clone(), &origin, 1000.0);
        let MissionLoad::Loaded(back) = load else {
            panic!("{load:?}")
        };
        // NaN yaw survives as NaN; compare the wire fields bit for bit.
        assert_eq!(back[0].len(), 2);
        for (a, b) in back[0].iter().zip(&plans[0]) {
            assert_eq!(
                (a.seq, a.command, a.x, a.y, a.z),
                (b.seq, b.command, b.x, b.y, b.z)
            );
            assert_eq!(a.params.map(f32::to_bits), b.params.map(f32::to_bits));
        }
        // Beyond the range an upload would accept: refused as a whole, file left as it is.
        let (_, load) = MissionFile::open(path.clone(), &origin, 0.5);
        assert!(
            matches!(load, MissionLoad::Failed(ref e) if e.contains("refused")),
            "{load:?}"
        );
        std::fs::write(&path, "mission = [ {seq = 0").unwrap();
        let (_, load) = MissionFile::open(path.clone(), &origin, 1000.0);
        assert!(matches!(load, MissionLoad::Failed(_)), "{load:?}");
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "mission = [ {seq = 0"
        );
        // Items out of sequence are refused too.
        let gap: Plans = [vec![waypoint(1, 1.0)], vec![], vec![]];
        std::fs::write(&path, MissionFile::render(&gap).unwrap()).unwrap();
        let (_, load) = MissionFile::open(path, &origin, 1000.0);
        assert!(
            matches!(load, MissionLoad::Failed(ref e) if e.contains("seq")),
            "{load:?}"
        );
    }
}

//! Mission items: the wire form (kept exactly, so a download returns what was uploaded), the
//! validation Air-Ball applies on upload, and typed views for the onboard executor.
//!
//! Supported (mission type 0): NAV_WAYPOINT 16, NAV_LOITER_TIME 19, NAV_RETURN_TO_LAUNCH 20,
//! NAV_LAND 21, NAV_TAKEOFF 22, DO_CHANGE_SPEED 178 and MAV_CMD_AIRBALL_NAV_POSE 52100 (params
//! 1-4 a unit quaternion FRD → NED, x/y/z a position). Frames GLOBAL (0) ≡ GLOBAL_INT (5),
//! GLOBAL_RELATIVE_ALT (3) ≡ GLOBAL_RELATIVE_ALT_INT (6), LOCAL_NED (1), and MISSION (2) for
//! commands without a position (mavlink_compat.md §7). Fence (type 1: NAV_FENCE_* 5000-5004) and
//! rally (type 2: NAV_RALLY_POINT 5100) items in global frames are stored, not flown.
//! MISSION_ITEM_INT encodes x/y as degE7 in global frames and metres × 1e4 in local frames.

use nalgebra::{Quaternion, UnitQuaternion};

use crate::link::geo::GeoPoint;
use crate::link::wire::{Reader, RxFrame, Writer};

/// MAV_CMD values used in missions.
pub mod cmd {
    /// NAV_WAYPOINT.
    pub const NAV_WAYPOINT: u16 = 16;
    /// NAV_LOITER_TIME.
    pub const NAV_LOITER_TIME: u16 = 19;
    /// NAV_RETURN_TO_LAUNCH.
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    /// NAV_LAND.
    pub const NAV_LAND: u16 = 21;
    /// NAV_TAKEOFF.
    pub const NAV_TAKEOFF: u16 = 22;
    /// DO_CHANGE_SPEED.
    pub const DO_CHANGE_SPEED: u16 = 178;
    /// NAV_FENCE_RETURN_POINT (first fence command).
    pub const NAV_FENCE_RETURN_POINT: u16 = 5000;
    /// NAV_FENCE_CIRCLE_EXCLUSION (last fence command).
    pub const NAV_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
    /// NAV_RALLY_POINT.
    pub const NAV_RALLY_POINT: u16 = 5100;
    /// MAV_CMD_AIRBALL_NAV_POSE (airball.xml).
    pub const AIRBALL_NAV_POSE: u16 = 52100;
}

/// MAV_FRAME values used in missions.
pub mod frame {
    /// GLOBAL (AMSL altitude).
    pub const GLOBAL: u8 = 0;
    /// LOCAL_NED.
    pub const LOCAL_NED: u8 = 1;
    /// MISSION (no position).
    pub const MISSION: u8 = 2;
    /// GLOBAL_RELATIVE_ALT (altitude above home).
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    /// GLOBAL_INT (≡ GLOBAL).
    pub const GLOBAL_INT: u8 = 5;
    /// GLOBAL_RELATIVE_ALT_INT (≡ GLOBAL_RELATIVE_ALT).
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;
}

/// Mission type (MAV_MISSION_TYPE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MissionType {
    /// Flight plan.
    Mission,
    /// Geofence.
    Fence,
    /// Rally points.
    Rally,
}

impl MissionType {
    /// From the wire value (255 = ALL is handled by the callers that accept it).
    pub fn from_wire(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Mission),
            1 => Some(Self::Fence),
            2 => Some(Self::Rally),
            _ => None,
        }
    }

    /// Wire value.
    pub fn wire(self) -> u8 {
        match self {
            Self::Mission => 0,
            Self::Fence => 1,
            Self::Rally => 2,
        }
    }

    /// Dense index (store slots).
    pub fn index(self) -> usize {
        usize::from(self.wire())
    }
}

/// Why an item was refused; maps to MAV_MISSION_RESULT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemError {
    /// MAV_MISSION_UNSUPPORTED_FRAME.
    UnsupportedFrame,
    /// MAV_MISSION_UNSUPPORTED (command).
    Unsupported,
    /// MAV_MISSION_INVALID_PARAMn (1..=7; 5/6/7 are x/y/z).
    InvalidParam(u8),
}

impl ItemError {
    /// MAV_MISSION_RESULT wire value.
    pub fn result_code(self) -> u8 {
        match self {
            Self::UnsupportedFrame => 2,
            Self::Unsupported => 3,
            Self::InvalidParam(n) => 5 + n.clamp(1, 7),
        }
    }
}

/// One mission item in MISSION_ITEM_INT form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    /// Sequence number.
    pub seq: u16,
    /// MAV_FRAME wire value.
    pub frame: u8,
    /// MAV_CMD wire value.
    pub command: u16,
    /// `current` flag as uploaded.
    pub current: u8,
    /// Continue to the next item automatically.
    pub autocontinue: bool,
    /// Params 1-4.
    pub params: [f32; 4],
    /// x: latitude degE7 (global frames) or north m × 1e4 (local frames).
    pub x: i32,
    /// y: longitude degE7 or east m × 1e4.
    pub y: i32,
    /// z: altitude [m] (global) or down [m] (LOCAL_NED).
    pub z: f32,
    /// Mission type.
    pub mission_type: MissionType,
}

/// A decoded MISSION_ITEM(_INT) with its addressing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ItemMsg {
    /// The item (mission_type already validated).
    pub item: MissionItem,
    /// Raw mission_type (an unknown value is refused by the protocol).
    pub mission_type_raw: u8,
    /// Target system.
    pub target_system: u8,
    /// Target component.
    pub target_component: u8,
}

fn is_global(f: u8) -> bool {
    matches!(
        f,
        frame::GLOBAL
            | frame::GLOBAL_INT
            | frame::GLOBAL_RELATIVE_ALT
            | frame::GLOBAL_RELATIVE_ALT_INT
    )
}

fn is_relative(f: u8) -> bool {
    matches!(
        f,
        frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_RELATIVE_ALT_INT
    )
}

fn round_i32(v: f64) -> i32 {
    if v.is_finite() {
        v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    } else {
        i32::MAX
    }
}

impl MissionItem {
    /// Decode MISSION_ITEM_INT (73) by hand: its command and frame may be values the dialect
    /// lacks, and the vehicle must still answer with a MISSION_ACK.
    pub fn decode_int(f: &RxFrame) -> ItemMsg {
        let r = Reader(&f.payload);
        let mt = r.u8(37);
        ItemMsg {
            item: MissionItem {
                params: [r.f32(0), r.f32(4), r.f32(8), r.f32(12)],
                x: r.i32(16),
                y: r.i32(20),
                z: r.f32(24),
                seq: r.u16(28),
                command: r.u16(30),
                frame: r.u8(34),
                current: r.u8(35),
                autocontinue: r.u8(36) != 0,
                mission_type: MissionType::from_wire(mt).unwrap_or(MissionType::Mission),
            },
            mission_type_raw: mt,
            target_system: r.u8(32),
            target_component: r.u8(33),
        }
    }

    /// Decode the legacy float MISSION_ITEM (39), converting x/y to the INT encoding.
    pub fn decode_float(f: &RxFrame) -> ItemMsg {
        let mut m = Self::decode_int(f);
        let r = Reader(&f.payload);
        let (x, y) = (f64::from(r.f32(16)), f64::from(r.f32(20)));
        let scale = if is_global(m.item.frame) {
            1e7
        } else if m.item.frame == frame::MISSION {
            1.0
        } else {
            1e4
        };
        m.item.x = round_i32(x * scale);
        m.item.y = round_i32(y * scale);
        m
    }

    /// MISSION_ITEM_INT payload (hand-encoded: the command is echoed as uploaded).
    pub fn encode_int(&self, target_system: u8, target_component: u8) -> Vec<u8> {
        let mut w = Writer::default();
        for p in self.params {
            w.f32(p);
        }
        w.i32(self.x)
            .i32(self.y)
            .f32(self.z)
            .u16(self.seq)
            .u16(self.command);
        w.u8(target_system)
            .u8(target_component)
            .u8(self.frame)
            .u8(self.current)
            .u8(u8::from(self.autocontinue));
        w.u8(self.mission_type.wire());
        w.0
    }

    /// Legacy MISSION_ITEM payload (x/y back to floats).
    pub fn encode_float(&self, target_system: u8, target_component: u8) -> Vec<u8> {
        let scale = if is_global(self.frame) {
            1e-7
        } else if self.frame == frame::MISSION {
            1.0
        } else {
            1e-4
        };
        let mut w = Writer::default();
        for p in self.params {
            w.f32(p);
        }
        w.f32((f64::from(self.x) * scale) as f32)
            .f32((f64::from(self.y) * scale) as f32)
            .f32(self.z);
        w.u16(self.seq).u16(self.command);
        w.u8(target_system)
            .u8(target_component)
            .u8(self.frame)
            .u8(self.current)
            .u8(u8::from(self.autocontinue));
        w.u8(self.mission_type.wire());
        w.0
    }

    fn has_position(&self) -> bool {
        matches!(
            self.command,
            cmd::NAV_WAYPOINT
                | cmd::NAV_LOITER_TIME
                | cmd::NAV_LAND
                | cmd::NAV_TAKEOFF
                | cmd::AIRBALL_NAV_POSE
        ) || (cmd::NAV_FENCE_RETURN_POINT..=cmd::NAV_FENCE_CIRCLE_EXCLUSION).contains(&self.command)
            || self.command == cmd::NAV_RALLY_POINT
    }

    /// Global take-off/land items may leave lat/lon at 0 = "where the vehicle is".
    fn here_allowed(&self) -> bool {
        matches!(self.command, cmd::NAV_TAKEOFF | cmd::NAV_LAND)
    }

    /// Check the item for its mission type. `origin` (the local frame's geodetic origin) bounds
    /// positions to `max_range_m` around it.
    pub fn validate(&self, origin: &GeoPoint, max_range_m: f64) -> Result<(), ItemError> {
        let command_ok = match self.mission_type {
            MissionType::Mission => matches!(
                self.command,
                cmd::NAV_WAYPOINT
                    | cmd::NAV_LOITER_TIME
                    | cmd::NAV_RETURN_TO_LAUNCH
                    | cmd::NAV_LAND
                    | cmd::NAV_TAKEOFF
                    | cmd::DO_CHANGE_SPEED
                    | cmd::AIRBALL_NAV_POSE
            ),
            MissionType::Fence => (cmd::NAV_FENCE_RETURN_POINT..=cmd::NAV_FENCE_CIRCLE_EXCLUSION)
                .contains(&self.command),
            MissionType::Rally => self.command == cmd::NAV_RALLY_POINT,
        };
        if !command_ok {
            return Err(ItemError::Unsupported);
        }
        let frame_ok = if !self.has_position() {
            is_global(self.frame) || self.frame == frame::LOCAL_NED || self.frame == frame::MISSION
        } else if self.command == cmd::AIRBALL_NAV_POSE {
            self.frame == frame::LOCAL_NED || is_relative(self.frame)
        } else if self.mission_type == MissionType::Mission {
            is_global(self.frame) || self.frame == frame::LOCAL_NED
        } else {
            is_global(self.frame)
        };
        if !frame_ok {
            return Err(ItemError::UnsupportedFrame);
        }
        self.validate_params()?;
        if self.has_position() {
            self.validate_position(origin, max_range_m)?;
        }
        Ok(())
    }

    fn validate_params(&self) -> Result<(), ItemError> {
        let p = self.params;
        match self.command {
            cmd::NAV_LOITER_TIME if !(p[0].is_finite() && p[0] >= 0.0) => {
                Err(ItemError::InvalidParam(1))
            }
            cmd::NAV_WAYPOINT if p[0].is_finite() && p[0] < 0.0 => Err(ItemError::InvalidParam(1)),
            cmd::DO_CHANGE_SPEED
                if !(p[1].is_finite() && (p[1] == -1.0 || (0.0..=50.0).contains(&p[1]))) =>
            {
                Err(ItemError::InvalidParam(2))
            }
            cmd::AIRBALL_NAV_POSE => {
                let q = Quaternion::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                    f64::from(p[2]),
                    f64::from(p[3]),
                );
                if let Some(bad) = (0..4).find(|&i| !p[i].is_finite()) {
                    return Err(ItemError::InvalidParam(bad as u8 + 1));
                }
                if (q.norm() - 1.0).abs() > 0.02 {
                    Err(ItemError::InvalidParam(1))
                } else {
                    Ok(())
                }
            }
            _ => Ok(()),
        }
    }

    fn validate_position(&self, origin: &GeoPoint, max_range_m: f64) -> Result<(), ItemError> {
        let z_needed = !matches!(self.command, cmd::NAV_LAND);
        if z_needed && !self.z.is_finite() {
            return Err(ItemError::InvalidParam(7));
        }
        if self.here_allowed() && is_global(self.frame) && self.x == 0 && self.y == 0 {
            return Ok(());
        }
        if is_global(self.frame) {
            if !(-900_000_000..=900_000_000).contains(&self.x) {
                return Err(ItemError::InvalidParam(5));
            }
            if !(-1_800_000_000..=1_800_000_000).contains(&self.y) {
                return Err(ItemError::InvalidParam(6));
            }
        }
        let Some(p) = self.position_ned(origin, origin.alt_m) else {
            return Ok(());
        };
        if p[0].is_some_and(|n| n.abs() > max_range_m) {
            return Err(ItemError::InvalidParam(5));
        }
        if p[1].is_some_and(|e| e.abs() > max_range_m) {
            return Err(ItemError::InvalidParam(6));
        }
        if p[2].is_some_and(|d| d.abs() > max_range_m) {
            return Err(ItemError::InvalidParam(7));
        }
        Ok(())
    }

    /// The item's target in the local NED frame about `origin`, per axis (`None` = keep the
    /// current value: lat/lon 0 on a global take-off or land item, a NaN altitude on land).
    /// `home_alt_m` resolves relative-altitude frames. `None` for items without a position.
    pub fn position_ned(&self, origin: &GeoPoint, home_alt_m: f64) -> Option<[Option<f64>; 3]> {
        if !self.has_position() {
            return None;
        }
        let z = self.z.is_finite().then_some(f64::from(self.z));
        if self.frame == frame::LOCAL_NED {
            return Some([
                Some(f64::from(self.x) * 1e-4),
                Some(f64::from(self.y) * 1e-4),
                z,
            ]);
        }
        if !is_global(self.frame) {
            return None;
        }
        let alt_amsl = z.map(|z| {
            if is_relative(self.frame) {
                home_alt_m + z
            } else {
                z
            }
        });
        let down = alt_amsl.map(|a| origin.alt_m - a);
        if self.here_allowed() && self.x == 0 && self.y == 0 {
            return Some([None, None, down]);
        }
        let g = GeoPoint {
            lat_deg: f64::from(self.x) * 1e-7,
            lon_deg: f64::from(self.y) * 1e-7,
            alt_m: origin.alt_m,
        };
        let ned = origin.to_ned(&g);
        Some([Some(ned.x), Some(ned.y), down])
    }

    /// The attitude of an AIRBALL_NAV_POSE item (normalised).
    pub fn attitude(&self) -> Option<UnitQuaternion<f64>> {
        if self.command != cmd::AIRBALL_NAV_POSE {
            return None;
        }
        let p = self.params.map(f64::from);
        let q = Quaternion::new(p[0], p[1], p[2], p[3]);
        (q.norm() > 0.5 && q.coords.iter().all(|c| c.is_finite()))
            .then(|| UnitQuaternion::from_quaternion(q))
    }
}

/// CRC-32 (IEEE 802.3, reflected) over the items' wire fields: the `opaque_id` of MISSION_ACK /
/// MISSION_COUNT and MISSION_CURRENT's `mission_id`, so a client can tell whether its cached
/// plan is current. Never 0 for a non-empty plan (0 means "no id" on the wire).
pub fn plan_crc(items: &[MissionItem]) -> u32 {
    if items.is_empty() {
        return 0;
    }
    let mut crc = 0xFFFF_FFFFu32;
    for it in items {
        for b in it.encode_int(0, 0) {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
    }
    (!crc).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(frame: u8, x: i32, y: i32, z: f32) -> MissionItem {
        MissionItem {
            seq: 0,
            frame,
            command: cmd::NAV_WAYPOINT,
            current: 0,
            autocontinue: true,
            params: [0.0, 0.2, 0.0, f32::NAN],
            x,
            y,
            z,
            mission_type: MissionType::Mission,
        }
    }

    #[test]
    fn int_and_float_encodings_round_trip() {
        let it = wp(
            frame::GLOBAL_RELATIVE_ALT_INT,
            280_653_000,
            -806_236_000,
            5.0,
        );
        let f = RxFrame::from_raw(255, 190, 73, &it.encode_int(1, 1));
        assert_eq!(MissionItem::decode_int(&f).item.x, it.x);
        let f = RxFrame::from_raw(255, 190, 39, &it.encode_float(1, 1));
        let back = MissionItem::decode_float(&f).item;
        // float32 latitude resolution at 28° is ~2e-6 deg.
        assert!((back.x - it.x).abs() <= 20, "{} vs {}", back.x, it.x);
        assert_eq!(
            (back.command, back.frame, back.seq),
            (it.command, it.frame, it.seq)
        );
    }

    #[test]
    fn validation_and_local_positions() {
        let o = GeoPoint::FLORIDA_TECH;
        assert_eq!(
            wp(frame::LOCAL_NED, 10_000, -20_000, -3.0).validate(&o, 1e4),
            Ok(())
        );
        let p = wp(frame::LOCAL_NED, 10_000, -20_000, -3.0)
            .position_ned(&o, o.alt_m)
            .unwrap();
        assert_eq!(p, [Some(1.0), Some(-2.0), Some(-3.0)]);
        assert_eq!(
            wp(7, 0, 0, 0.0).validate(&o, 1e4),
            Err(ItemError::UnsupportedFrame)
        );
        assert_eq!(
            wp(frame::GLOBAL_INT, 0, 0, 10.0).validate(&o, 1e4),
            Err(ItemError::InvalidParam(5))
        );
        assert_eq!(
            wp(frame::LOCAL_NED, 0, 0, f32::NAN).validate(&o, 1e4),
            Err(ItemError::InvalidParam(7))
        );
        let mut pose = wp(frame::LOCAL_NED, 0, 0, -2.0);
        pose.command = cmd::AIRBALL_NAV_POSE;
        pose.params = [0.5, 0.5, 0.5, 0.5];
        assert_eq!(pose.validate(&o, 1e4), Ok(()));
        assert!(pose.attitude().is_some());
        pose.params = [1.0, 1.0, 0.0, 0.0];
        assert_eq!(pose.validate(&o, 1e4), Err(ItemError::InvalidParam(1)));
        pose.frame = frame::GLOBAL_INT;
        pose.params = [1.0, 0.0, 0.0, 0.0];
        assert_eq!(pose.validate(&o, 1e4), Err(ItemError::UnsupportedFrame));
        let mut unk = wp(frame::LOCAL_NED, 0, 0, 0.0);
        unk.command = 33_333;
        assert_eq!(unk.validate(&o, 1e4), Err(ItemError::Unsupported));
    }

    #[test]
    fn crc_changes_with_content() {
        let a = [wp(frame::LOCAL_NED, 1, 2, 3.0)];
        let b = [wp(frame::LOCAL_NED, 1, 2, 4.0)];
        assert_ne!(plan_crc(&a), plan_crc(&b));
        assert_eq!(plan_crc(&[]), 0);
    }
}

//! Flight modes and failsafe actions, with the PX4 `custom_mode` encoding
//! (`px4_custom_mode.h`: `custom_mode = main << 16 | sub << 24`).

/// PX4 main mode numbers.
const MAIN_POSCTL: u8 = 3;
const MAIN_AUTO: u8 = 4;
const MAIN_OFFBOARD: u8 = 6;
const MAIN_TERMINATION: u8 = 10;
/// PX4 AUTO sub modes.
const SUB_TAKEOFF: u8 = 2;
const SUB_LOITER: u8 = 3;
const SUB_MISSION: u8 = 4;
const SUB_RTL: u8 = 5;
const SUB_LAND: u8 = 6;

/// The navigation state flying the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlightMode {
    /// AUTO.LOITER: hold the position (and a level attitude with the current yaw).
    Hold,
    /// AUTO.TAKEOFF: climb to the take-off altitude, then Hold.
    Takeoff,
    /// AUTO.LAND: descend level at the landing speed, then disarm.
    Land,
    /// AUTO.RTL: return above home, then land.
    Rtl,
    /// AUTO.MISSION: fly the stored mission onboard.
    Mission,
    /// OFFBOARD: fly external setpoints (position, attitude, full pose).
    Offboard,
    /// POSCTL: without RC this behaves as Hold (PX4 SITL has no RC either).
    Position,
    /// TERMINATION: motors off.
    Termination,
    /// A mode PX4 knows that Air-Ball does not fly (manual, acro, ...): always refused.
    Unsupported,
}

impl FlightMode {
    /// PX4 (main, sub) mode numbers.
    pub fn px4_main_sub(self) -> (u8, u8) {
        match self {
            Self::Hold => (MAIN_AUTO, SUB_LOITER),
            Self::Takeoff => (MAIN_AUTO, SUB_TAKEOFF),
            Self::Land => (MAIN_AUTO, SUB_LAND),
            Self::Rtl => (MAIN_AUTO, SUB_RTL),
            Self::Mission => (MAIN_AUTO, SUB_MISSION),
            Self::Offboard => (MAIN_OFFBOARD, 0),
            Self::Position => (MAIN_POSCTL, 0),
            Self::Termination => (MAIN_TERMINATION, 0),
            Self::Unsupported => (0, 0),
        }
    }

    /// HEARTBEAT `custom_mode` in the PX4 encoding.
    pub fn px4_custom_mode(self) -> u32 {
        let (main, sub) = self.px4_main_sub();
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    /// Decode PX4 (main, sub) as sent in DO_SET_MODE p2/p3 (AUTO with sub 0 means MISSION).
    pub fn from_px4(main: u8, sub: u8) -> Self {
        match (main, sub) {
            (MAIN_AUTO, SUB_LOITER) => Self::Hold,
            (MAIN_AUTO, SUB_TAKEOFF) => Self::Takeoff,
            (MAIN_AUTO, SUB_LAND) => Self::Land,
            (MAIN_AUTO, SUB_RTL) => Self::Rtl,
            (MAIN_AUTO, SUB_MISSION) | (MAIN_AUTO, 0) => Self::Mission,
            (MAIN_OFFBOARD, _) => Self::Offboard,
            (MAIN_POSCTL, _) => Self::Position,
            (MAIN_TERMINATION, _) => Self::Termination,
            _ => Self::Unsupported,
        }
    }

    /// Decode a full PX4 `custom_mode` (SET_MODE message, QGC).
    pub fn from_px4_custom_mode(custom_mode: u32) -> Self {
        Self::from_px4(
            ((custom_mode >> 16) & 0xff) as u8,
            (custom_mode >> 24) as u8,
        )
    }

    /// Whether a GCS link loss matters in this mode (PX4 ignores it in Land and Takeoff).
    pub fn is_gcs_loss_relevant(self) -> bool {
        !matches!(self, Self::Land | Self::Termination)
    }
}

/// What a failsafe does (PX4 `COM_OBL_ACT` / `NAV_DLL_ACT` numbering is mapped by the params).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailsafeAction {
    /// Do nothing.
    None,
    /// Hold position.
    Hold,
    /// Land at the current position.
    Land,
    /// Return to launch.
    Rtl,
    /// Motors off at once.
    Terminate,
    /// Disarm.
    Disarm,
}

impl FailsafeAction {
    /// PX4 `COM_OBL_ACT`: 0 Position (→ Hold here: no RC), 1 Altitude (→ Hold), 2 Manual
    /// (→ Hold), 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm.
    pub fn from_px4_obl_act(v: i32) -> Self {
        match v {
            3 => Self::Rtl,
            4 => Self::Land,
            6 => Self::Terminate,
            7 => Self::Disarm,
            _ => Self::Hold,
        }
    }

    /// PX4 `NAV_DLL_ACT`: 0 disabled, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm.
    pub fn from_px4_dll_act(v: i32) -> Self {
        match v {
            1 => Self::Hold,
            2 => Self::Rtl,
            3 => Self::Land,
            5 => Self::Terminate,
            6 => Self::Disarm,
            _ => Self::None,
        }
    }
}

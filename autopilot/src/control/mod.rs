//! Sliding mode control on SE(3) (DESIGN §4).
//!
//! The thesis's boundary-layer SMC (Slotine & Li 1991, ch. 7; seed thesis ch. 5), lifted from
//! Euler angles to quaternions so that no attitude is singular, in the combined geometric/SMC
//! form of control_literature §2.2 (Lee, Leok, McClamroch 2010 for the rotational feed-forward).
//! Pure: no I/O, no clock reads, no heap allocation in [`SmcController::update`].
//!
//! - [`attitude`]: quaternion attitude error with a hysteretic shortest-path sign;
//! - [`config`]: gains ([`SmcConfig`]) and their MAVLink parameter names ([`SMC_PARAMS`]);
//! - [`smc`]: the controller ([`SmcController`]) and its status ([`SmcStatus`]).

pub mod attitude;
pub mod config;
pub mod smc;

pub use config::{GainError, GainSpec, SMC_PARAMS, SmcConfig};
pub use smc::{ControlMode, SmcController, SmcState, SmcStatus};

//! The Air-Ball vehicle contract: knowledge the autopilot and the simulator must share exactly,
//! written once (DESIGN §2). `autopilot` and `sitl` never depend on each other; both depend on
//! this crate (and on `mavlink-ext` for the wire).
//!
//! - [`geo`]: geodetic points and the one local NED projection about an origin (WGS-84 radii of
//!   curvature), used for GPS fixes, mission items, GLOBAL_POSITION_INT, the ground-truth stream
//!   and the simulated GPS alike, so a point given in latitude/longitude is the same metre in
//!   every process;
//! - [`rotors`]: the rotor table (numbering, arm axes, zero-angle directions, spins, pairs);
//! - [`channels`]: the HIL_ACTUATOR_CONTROLS channel map as one encode/decode pair.

pub mod channels;
pub mod geo;
pub mod rotors;

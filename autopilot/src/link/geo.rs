//! Geodetic points for the links: the one local projection of the vehicle contract
//! ([`vehicle_contract::geo`]), shared with the plant link's GPS conversion and the simulator.

pub use vehicle_contract::geo::{GeoPoint, LocalProjection, deg_to_e7};

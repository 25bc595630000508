//! Air-Ball autopilot.
//!
//! One vehicle loop, in stage order:
//! links → commander → setpoints → estimator → controller → allocation → outputs.
//!
//! Module map:
//! - [`types`]: the data that flows between stages;
//! - [`model`]: the nominal vehicle model (geometry, mass, inertia, rotor constants);
//! - [`estimator`]: attitude, rate, position and velocity from IMU, mocap and GPS;
//! - [`control`]: sliding mode control on SE(3);
//! - [`allocation`]: wrench → rotor thrusts and shaft angles;
//! - [`commander`]: arming, modes and failsafes;
//! - [`health`]: failed rotors, stuck servos and IMU loss found from measurements, and the
//!   reactions (allocation reconfiguration, hold or land);
//! - [`guidance`]: the setpoints stage (hold, take-off, land, offboard, mission execution);
//! - [`mission`]: the MAVLink mission protocol and onboard execution;
//! - [`params`]: the parameter registry, protocol and persistent store;
//! - [`link`]: MAVLink links to ground stations and APIs;
//! - [`plant`]: the simulator / hardware I/O link (HIL messages, lockstep);
//! - [`runtime`]: the vehicle bound to its links and plant (the process's loop);
//! - [`vehicle`]: the loop that runs the stages in order, once per control tick.

pub mod allocation;
pub mod commander;
pub mod control;
pub mod estimator;
pub mod guidance;
pub mod health;
pub mod link;
pub mod mission;
pub mod model;
pub mod params;
pub mod plant;
pub mod runtime;
pub mod types;
pub mod vehicle;

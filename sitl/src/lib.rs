//! Air-Ball software-in-the-loop simulator.
//!
//! The plant of DESIGN §3: a quaternion rigid body integrated with fixed-step RK4, six rotors
//! with first-order thrust lag, drag torque and gyroscopic terms, six shaft servos with lag,
//! rate limit and ±360° travel, moving motor masses, body drag, ground contact, and seeded
//! sensors. The [`sim::Simulator`] is the one entry point; the binary `airball-sitl` serves it
//! over the PX4 simulator MAVLink API ([`server`]) and streams ground truth ([`truth`]).

pub mod airframe;
pub mod environment;
pub mod geometry;
pub mod rigid_body;
pub mod rotor;
pub mod sensors;
pub mod server;
pub mod servo;
pub mod sim;
pub mod truth;

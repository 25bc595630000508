//! Air-Ball software-in-the-loop simulator.
//!
//! The plant of DESIGN §3: a quaternion rigid body integrated with fixed-step RK4, six rotors
//! with first-order thrust lag, drag torque and gyroscopic terms, six shaft servos with lag,
//! rate limit and ±360° travel, moving motor masses, body drag, ground contact, and seeded
//! sensors. The [`sim::Simulator`] is the one entry point; the binary `airball-sitl` serves it
//! over the PX4 simulator MAVLink API.

pub mod sim;

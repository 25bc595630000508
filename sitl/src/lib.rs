//! Air-Ball software-in-the-loop simulator.
//!
//! The plant of DESIGN §3: a quaternion rigid body integrated with fixed-step RK4, six rotors
//! with first-order thrust lag, drag torque and gyroscopic terms, six shaft servos with lag,
//! rate limit and ±360° travel, moving motor masses, body drag, ground contact, and seeded
//! sensors. The [`sim::Simulator`] is the one entry point; the binary `airball-sitl` serves it
//! over the PX4 simulator MAVLink API ([`server`]) and streams ground truth ([`truth`]).
//!
//! Faults ([`faults`]): sensor dropouts (gyro, accelerometer, magnetometer, barometer, GPS,
//! motion capture), failed rotors and stuck shaft servos, injected with PX4's
//! `MAV_CMD_INJECT_FAILURE` on the ground-truth UDP socket or the HIL link, or in code with
//! [`sim::Simulator::apply_fault`]. The autopilot is never told; it sees what a real vehicle
//! would (missing samples, RPM and shaft angles that do not follow their commands).

pub mod airframe;
pub mod environment;
pub mod faults;
pub mod geometry;
pub mod rigid_body;
pub mod rotor;
pub mod sensors;
pub mod server;
pub mod servo;
pub mod sim;
pub mod truth;

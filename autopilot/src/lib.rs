//! Air-Ball autopilot.
//!
//! One vehicle loop, in stage order:
//! links → commander → setpoints → estimator → controller → allocation → outputs.

pub mod types;

//! Physics step benchmark (filled by the physics work).
#![allow(missing_docs)]
fn main() {}

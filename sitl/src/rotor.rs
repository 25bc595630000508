//! rotor (in progress).

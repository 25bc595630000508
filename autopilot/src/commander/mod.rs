//! commander (in progress).

//! mission (in progress).

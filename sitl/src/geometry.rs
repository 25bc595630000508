//! geometry (in progress).

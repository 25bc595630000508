//! plant (in progress).

//! airframe (in progress).

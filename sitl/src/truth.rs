//! truth (in progress).

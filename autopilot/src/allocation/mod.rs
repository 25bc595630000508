//! allocation (in progress).

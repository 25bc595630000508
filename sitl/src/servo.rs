//! servo (in progress).

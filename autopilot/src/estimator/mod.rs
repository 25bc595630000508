//! estimator (in progress).

//! rigid_body (in progress).

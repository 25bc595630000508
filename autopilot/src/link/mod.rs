//! link (in progress).

//! The networked service: REST maps and plans, WebSocket robot sessions, OpenAPI.
//!
//! A thin layer over the pure core in [`crate::map`], [`crate::plan`] and [`crate::local`].

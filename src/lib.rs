//! fusion-nav: a path-planning service for mobile robots.
//!
//! It implements the fusion planner of Zong & Lin (2025), "Fusion of Improved A* Algorithm
//! and Optimal Dynamic Window Approach for Mobile Robot Path Planning": an improved A*
//! global planner with Bezier smoothing, fused with an optimised Dynamic Window Approach.
//!
//! The core ([`geom`], [`map`], [`plan`], [`local`], [`fleet`], [`sim`]) is pure and deterministic:
//! no async, no sockets, no clock except the planner's own deadline and timing report.
//! [`service`] and [`cli`] are the outer layers; [`wire`] holds the JSON objects both
//! print, and [`svg`] draws maps, paths and time series for reports.
//!
//! The outer layers are the `service` feature (on by default). Without it
//! (`--no-default-features`) the crate is the core alone, and builds without axum, tokio,
//! tower, hyper, utoipa or serde_json: the compiler keeps the core from reaching for them.
#![warn(missing_docs)]

#[cfg(feature = "service")]
pub mod cli;
pub mod fleet;
pub mod geom;
pub mod local;
pub mod map;
pub mod plan;
#[cfg(feature = "service")]
pub mod service;
pub mod sim;
pub mod svg;
#[cfg(feature = "service")]
pub mod wire;

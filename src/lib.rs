//! fusion-nav: a path-planning service for mobile robots.
//!
//! It implements the fusion planner of Zong & Lin (2025), "Fusion of Improved A* Algorithm
//! and Optimal Dynamic Window Approach for Mobile Robot Path Planning": an improved A*
//! global planner with Bezier smoothing, fused with an optimised Dynamic Window Approach.
//!
//! The core ([`geom`], [`map`], [`plan`], [`local`], [`sim`]) is pure and deterministic:
//! no async, no sockets, no clock except the planner's own deadline and timing report.
//! [`service`] and [`cli`] are the outer layers; [`wire`] holds the JSON objects both
//! print, and [`svg`] draws maps, paths and time series for reports.
#![warn(missing_docs)]

pub mod cli;
pub mod geom;
pub mod local;
pub mod map;
pub mod plan;
pub mod service;
pub mod sim;
pub mod svg;
pub mod wire;

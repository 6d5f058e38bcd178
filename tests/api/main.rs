//! Black-box tests of the service over real sockets: a server bound to 127.0.0.1:0, an
//! HTTP client (reqwest) and a WebSocket client (tokio-tungstenite).

mod helpers;

mod errors;
mod fleet_robots;
mod fleet_stream;
mod hardening_http;
mod hardening_maps;
mod hardening_sessions;
mod limits;
mod maps;
mod openapi;
mod persistence;
mod plan;
mod robot;
mod service_paths;
mod ws;
mod zones;

//! sgnav: the navigation brain for fleets of robots. SG-Nav object-goal navigation as a
//! long-running service: sessions are actors, frames go in, decisions come out.
//!
//! Dependency direction: `api → session → {perception, mapping, navigation, graph,
//! reasoning} → llm`;
//! `sim` and `bench` are clients of the public API.

pub mod api;
pub mod bench;
pub mod bench_geometry;
pub mod bench_llm;
pub mod bench_plan;
pub mod config;
pub mod contract;
pub mod fuzzing;
pub mod llm;
pub mod metrics;
pub mod session;
pub mod sim_launch;
pub mod telemetry;

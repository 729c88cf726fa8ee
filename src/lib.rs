//! sgnav: the navigation brain for fleets of robots. SG-Nav object-goal navigation as a
//! long-running service: sessions are actors, frames go in, decisions come out.
//!
//! Dependency direction: `api → {auth, session → {compute, storage, llm, sgnav-core
//! (perception, mapping, navigation, graph, reasoning)}}`; `compute` (the thread pool for
//! per-frame work) knows no session; `auth` (keys, roles, tickets) knows no
//! transport; `storage` keeps frames and decisions as wire types;
//! `sim` and `bench` are clients of the public API.

pub mod api;
pub mod auth;
pub mod bench;
pub mod bench_capacity;
pub mod bench_episode;
pub mod bench_geometry;
pub mod bench_gpu_host;
pub mod bench_graph;
pub mod bench_isolation;
pub mod bench_llm;
pub mod bench_plan;
pub mod bench_skfmm;
pub mod bench_storage;
pub mod compute;
pub mod config;
pub mod contract;
pub mod fuzzing;
pub mod incident;
pub mod llm;
pub mod metrics;
pub mod replay;
pub mod session;
pub mod sim_launch;
pub mod storage;
pub mod telemetry;

//! sgnav-sim: ObjectNav episodes for sgnav, played through the public API only.
//!
//! Houses composed from the 120 artist-made AI2-THOR rooms (or loaded from a scene file), a
//! CPU ray caster for depth and instance images, a noisy open-vocabulary detector with
//! seeded false positives, the simulator's own ground-truth planner for success and SPL,
//! and the episode runner with its reports. It depends on the service only through
//! `sgnav-client` (the wire contract), so a change to the contract breaks it at compile
//! time or in its tests.

pub mod agent;
pub mod bench_support;
pub mod bvh;
pub mod camera;
pub mod client;
pub mod detector;
pub mod episode;
pub mod fuzzing;
pub mod geodesic;
pub mod graph_eval;
pub mod grid;
pub mod hallway;
pub mod house;
pub mod metrics;
pub mod oracle;
pub mod parry_cast;
pub mod play;
pub mod procthor;
pub mod render;
pub mod report;
pub mod runner;
pub mod scene;
pub mod seed_report;

pub use grid::GroundTruthGrid;
pub use scene::{DoorGap, House, OrientedBox, Room, SceneError, SceneFile, SceneObject, Wall};

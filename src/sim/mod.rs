//! Simulated houses and sensors: a scene format, ProcTHOR/iTHOR room import, house composition,
//! a CPU ray caster for depth and instance images, and a noisy object detector on top of it.

pub mod agent;
pub mod bvh;
pub mod detector;
pub mod geodesic;
pub mod grid;
pub mod hallway;
pub mod house;
pub mod procthor;
pub mod render;
pub mod scene;

pub use grid::GroundTruthGrid;
pub use scene::{DoorGap, House, OrientedBox, Room, SceneError, SceneFile, SceneObject, Wall};
pub mod client;
pub mod episode;
pub mod graph_eval;
pub mod metrics;
pub mod oracle;
pub mod play;
pub mod report;
pub mod runner;

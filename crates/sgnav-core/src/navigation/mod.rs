//! Decisions: the per-session navigator and the parts it is made of, each named for its job:
//!
//! - [`mapper`]: the occupancy grid from depth, collisions from pose feedback;
//! - [`goal_tracker`]: which goal candidate is pursued, believed or rejected (re-perception);
//! - [`frontier_select`]: which frontier to explore, per policy;
//! - [`controller`]: the local controller turning a path into discrete actions;
//! - [`explainer`]: the explanation of an exploration decision;
//! - [`planning`]: the planner's mask, reachable frontiers and approach cells;
//! - [`navigator`]: the order they run in, one frame in and one decision out.

pub mod controller;
mod decision;
pub mod explainer;
pub mod frontier_select;
mod goal;
pub mod goal_tracker;
mod map_render;
pub mod mapper;
mod navigator;
pub mod planning;
mod policy;
pub mod stuck;
pub mod visibility;

pub use decision::{
    Action, Decision, Explanation, FrontierInfo, GoalCandidate, GoalRejection, Mode,
    RejectionCause, SubgraphExplanation, Target, TargetKind, Timings,
};
pub use goal::{GoalObject, best_candidate};
pub use map_render::MapSketch;
pub use navigator::{
    Ingested, MapImage, NavParams, Navigator, SNAPSHOT_FORMAT_VERSION, SnapshotError,
};
pub use policy::{OptionError, Policy, Reasoner};

//! Decisions: the per-session navigator (map update, goal tracking, frontier choice,
//! local control) and the types it answers with.

mod decision;
mod goal;
mod map_render;
mod navigator;
mod policy;

pub use decision::{
    Action, Decision, Explanation, FrontierInfo, GoalCandidate, Mode, SubgraphExplanation, Target,
    TargetKind, Timings,
};
pub use goal::{GoalObject, best_candidate};
pub use navigator::{Ingested, MapImage, NavParams, Navigator};
pub use policy::{OptionError, Policy, Reasoner};

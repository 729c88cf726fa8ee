//! The public contract v1 as Rust types: every HTTP JSON body the service reads or writes
//! (`openapi.yaml`), with the gRPC messages converted to and from them in
//! [`crate::convert`]. The service serialises these, the simulator and other Rust clients
//! deserialise them, and `tests/contract.rs` checks them field by field against the spec,
//! so the contract is written down once.

mod de;
mod decision;
mod graph;
mod history;
mod request;
mod session;

pub use decision::{
    Action, Decision, Explanation, FrontierInfo, GoalCandidate, GoalRejection, Mode, ReasoningStep,
    SubgraphExplanation, Target, TargetKind, Timings,
};
pub use graph::{
    BBox3, EdgeKind, EdgeRange, GraphEdge, GraphNode, LabelCount, NodeKind, Provenance, SceneGraph,
};
pub use history::{DecisionPage, DecisionRecord};
pub use request::{
    AgentRequest, CameraRequest, CreateSessionRequest, DetectionJson, FrameJson, ImageJson,
    MaskJson, OptionsRequest, PoseJson,
};
pub use session::{
    AgentSpec, CameraSpec, OptionsSpec, Problem, ReasoningStats, SessionInfo, SessionList,
    SessionOutcome, SessionState,
};

/// Prefix of every problem `type`; the slug after it is stable across releases.
pub const PROBLEM_TYPE_PREFIX: &str = "urn:sgnav:problem:";

/// The navigation policies of contract v1 (`options.policy`).
pub const POLICIES: [&str; 4] = ["fbe", "random-frontier", "sgnav-no-rp", "sgnav"];
/// The reasoners of contract v1 (`options.reasoner`).
pub const REASONERS: [&str; 2] = ["embedded", "llm"];

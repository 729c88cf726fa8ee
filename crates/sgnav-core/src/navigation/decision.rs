//! The navigator's decision for one frame. The service converts it field for field to the
//! public contract (`sgnav_client::wire::Decision`).

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Action {
    MoveForward,
    TurnLeft,
    TurnRight,
    Stop,
}

impl Action {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::MoveForward => "move_forward",
            Self::TurnLeft => "turn_left",
            Self::TurnRight => "turn_right",
            Self::Stop => "stop",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    LookAround,
    Explore,
    Verify,
    Approach,
    Done,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::LookAround => "look_around",
            Self::Explore => "explore",
            Self::Verify => "verify",
            Self::Approach => "approach",
            Self::Done => "done",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetKind {
    Frontier,
    Object,
    None,
}

impl TargetKind {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Frontier => "frontier",
            Self::Object => "object",
            Self::None => "none",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    pub kind: TargetKind,
    pub frontier_id: Option<u32>,
    pub node_id: Option<String>,
    /// World `[x, y]` metres.
    pub position: Option<[f64; 2]>,
    /// Geodesic distance from the agent, metres.
    pub distance_m: Option<f64>,
    pub score: Option<f64>,
    pub reason: String,
}

impl Target {
    pub fn none(reason: impl Into<String>) -> Self {
        Self {
            kind: TargetKind::None,
            frontier_id: None,
            node_id: None,
            position: None,
            distance_m: None,
            score: None,
            reason: reason.into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SubgraphExplanation {
    pub center: String,
    pub nodes: Vec<String>,
    pub edges: Vec<String>,
    pub distance_m: f64,
    pub reason: String,
    /// The chain of thought's questions and answers, `(question, answer)`, in order.
    pub steps: Vec<(String, String)>,
    /// `llm` when the LLM answered this subgraph's chain of thought, `rule` when the
    /// embedded reasoner did (also while it stands in for an LLM answer not back yet).
    pub provenance: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Explanation {
    pub summary: String,
    pub subgraphs: Vec<SubgraphExplanation>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GoalCandidate {
    pub node_id: String,
    pub label: String,
    pub credibility: f64,
    pub threshold: f64,
    pub observations: u32,
    /// World `[x, y]` of the object's centre, metres.
    pub position: [f64; 2],
    /// Top-down distance from the agent centre to the object's footprint, metres.
    pub distance_m: f64,
}

/// A goal candidate the navigator gave up on at this frame, and why (e.g. re-perception
/// did not reach its credibility threshold, or it was not seen again up close).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GoalRejection {
    pub node_id: String,
    pub label: String,
    /// World `[x, y]` of the object's centre, metres.
    pub position: [f64; 2],
    pub reason: String,
    pub cause: RejectionCause,
}

/// Why a candidate was given up: the evidence did not make it credible (re-perception,
/// sightings, misses), or the agent could not get to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum RejectionCause {
    Verification,
    Unreachable,
}

impl RejectionCause {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Verification => "verification",
            Self::Unreachable => "unreachable",
        }
    }
}

/// A frontier the planner could reach this frame, with the score it was ranked by
/// (SG-Nav's Σ P_sub / D, or 1 / distance for the distance-only policies).
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierInfo {
    pub id: u32,
    /// World `[x, y]` of the frontier cell the agent would drive to.
    pub position: [f64; 2],
    pub distance_m: f64,
    pub score: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    pub decode: f64,
    pub map: f64,
    /// Scene-graph fusion.
    pub graph: f64,
    /// Landing reasoner answers and scoring subgraphs, including any wait for the LLM
    /// (bounded by the decision deadline).
    pub reason: f64,
    pub plan: f64,
    pub total: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub seq: u64,
    /// Frames processed by this session, this one included.
    pub step: u64,
    pub action: Action,
    /// Next world `[x, y]` the robot should drive to, for robots that steer themselves.
    pub waypoint: Option<[f64; 2]>,
    /// World `[x, y]` points from the agent to the target.
    pub path: Vec<[f64; 2]>,
    pub mode: Mode,
    pub target: Target,
    pub explanation: Explanation,
    pub goal_candidate: Option<GoalCandidate>,
    /// Candidates given up at this frame (absent when none).
    pub goal_rejections: Vec<GoalRejection>,
    /// Reachable frontiers and their scores when exploring (empty otherwise).
    pub frontiers: Vec<FrontierInfo>,
    pub timings_ms: Timings,
}

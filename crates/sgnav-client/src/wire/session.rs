//! Sessions as the service reports them, and the RFC 9457 problem body of every error.

use super::decision::Mode;
use serde::{Deserialize, Serialize};

/// Resolved agent body and motion model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AgentSpec {
    pub height_m: f64,
    pub radius_m: f64,
    pub forward_step_m: f64,
    pub turn_deg: f64,
    pub camera_height_m: f64,
}

/// Resolved camera, always with full intrinsics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraSpec {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// Resolved options; `policy` is one of [`super::POLICIES`], `reasoner` of
/// [`super::REASONERS`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptionsSpec {
    pub policy: String,
    pub reasoner: String,
    pub seed: u64,
    pub max_steps: u32,
    pub success_distance_m: f64,
    pub sync_llm: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SessionState {
    Active,
    Failed,
    Closed,
}

impl SessionState {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Active => "active",
            Self::Failed => "failed",
            Self::Closed => "closed",
        }
    }
}

/// How a session's search ended, from its decisions: `unfinished` until a decision in
/// mode `done`, then `found` (stopped at a goal object), `budget` (the step budget ran
/// out) or `gave_up` (nothing left to explore or verify).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SessionOutcome {
    #[default]
    Unfinished,
    Found,
    GaveUp,
    Budget,
}

impl SessionOutcome {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Unfinished => "unfinished",
            Self::Found => "found",
            Self::GaveUp => "gave_up",
            Self::Budget => "budget",
        }
    }
}

/// Reasoner traffic of one session, for operators and the dashboard.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ReasoningStats {
    /// Questions the LLM pool dispatched to an endpoint for this session (zero with the
    /// embedded reasoner); edge pairs merged into one prompt count one each.
    pub llm_calls: u64,
    /// Questions this session asked of the pool, however they were answered.
    pub llm_questions: u64,
    /// Questions answered by the LLM (by a request, a cache hit or a shared flight).
    pub llm_answered: u64,
    /// Questions answered from the pool's cache at once.
    pub llm_cache_hits: u64,
    /// Questions that failed (deadline, breaker open, endpoint error, invalid reply).
    pub llm_failed: u64,
    /// Questions the embedded reasoner answered because the LLM's failed.
    pub llm_fallbacks: u64,
    /// Subgraph scores, summed over decisions, that were the embedded reasoner's stand-in
    /// for an LLM answer not back by the decision deadline (or failed).
    pub llm_stand_in_scores: u64,
    /// Requests the paper's protocol would have sent by now without a cache: one batched
    /// edge prompt per frame with new objects, plus four chain-of-thought prompts per
    /// subgraph on every frame whose decision used subgraph scores. Zero for the
    /// distance-only policies.
    pub uncached_protocol_requests: u64,
    /// Subgraph chains of thought answered by the reasoner.
    pub chains_run: u64,
    /// Subgraph chains of thought answered from the signature cache.
    pub cache_hits: u64,
    /// `cache_hits / (chains_run + cache_hits)`; absent before the first scoring.
    pub cache_hit_rate: Option<f64>,
}

/// The public view of a session (`GET /v1/sessions/{id}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionInfo {
    pub session_id: String,
    pub goal: String,
    pub goal_label: String,
    pub camera: CameraSpec,
    pub agent: AgentSpec,
    pub options: OptionsSpec,
    pub state: SessionState,
    pub step: u64,
    pub frames: u64,
    pub mode: Mode,
    pub last_seq: Option<u64>,
    pub created_at_s: f64,
    pub last_decision_at_s: Option<f64>,
    pub error: Option<String>,
    pub reasoning: ReasoningStats,
    /// How the search ended (`unfinished` while it goes on).
    #[serde(default)]
    pub outcome: SessionOutcome,
    /// Why the session closed (`deleted`, `idle`, `shutdown`, `dropped`); absent while open.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub close_reason: Option<String>,
    /// When the session closed, Unix seconds; absent while open.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closed_at_s: Option<f64>,
    /// The name of the API key that created the session; absent when it was created
    /// with authentication off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub owner: Option<String>,
}

/// `GET /v1/sessions`: live sessions by creation time; with `include_recent=true`,
/// then the recently closed or failed sessions the service still keeps, newest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionList {
    pub sessions: Vec<SessionInfo>,
}

/// RFC 9457 problem details body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Problem {
    /// [`super::PROBLEM_TYPE_PREFIX`] + a stable slug.
    #[serde(rename = "type")]
    pub problem_type: String,
    pub title: String,
    pub status: u16,
    pub detail: String,
    /// The JSON path of the input at fault, for input errors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
}

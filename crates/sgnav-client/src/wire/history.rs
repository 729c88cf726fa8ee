//! A session's decision history as `GET /v1/sessions/{id}/decisions` pages it
//! (`openapi.yaml` `DecisionPage`, proto `ListDecisionsResponse`).

use super::decision::Decision;
use super::session::SessionInfo;
use serde::{Deserialize, Serialize};

/// One decision as the service kept it, with what the timeline needs beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionRecord {
    /// When the service made the decision, Unix seconds.
    pub decided_at_s: f64,
    /// The scene graph's version right after this decision; `GET .../graph?version=` with it
    /// returns the graph as it was then (or the nearest older snapshot still kept).
    pub graph_version: u64,
    /// The camera position of the frame that led to this decision, `[x, y, z]` metres in
    /// the world frame: the trajectory up to a step is these positions.
    pub position: [f64; 3],
    /// The camera's heading for that frame: its optical axis projected on the floor,
    /// radians counter-clockwise from world +x.
    pub heading_rad: f64,
    pub decision: Decision,
}

/// One page of a session's decisions in `seq` order, for live and recently closed sessions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionPage {
    /// The session as it is now (live) or as it ended (closed, failed).
    pub session: SessionInfo,
    pub decisions: Vec<DecisionRecord>,
    /// Pass as `after_seq` for the next page; absent when this page reached the newest
    /// decision kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub next_after_seq: Option<u64>,
    /// Oldest decisions no longer kept: the history is a bounded ring.
    pub dropped: u64,
}

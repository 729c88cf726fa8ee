//! What the service remembers of a session beyond its actor: its decisions, its scene
//! graph per version and, once it has closed or failed, its final state and map, so that
//! `GET /v1/sessions/{id}/decisions`, `.../graph?version=` and the dashboard's timeline work
//! for live sessions and for recently closed ones alike.
//!
//! [`HistoryStore`] is the seam a durable store can fill later; [`MemoryHistory`] is the
//! in-memory one the service runs with today. Everything it holds is bounded:
//! - decisions: a ring of `history.decisions` per session (oldest dropped, and counted);
//! - graph versions: every version is kept as the changes from the one before
//!   ([`GraphLog`]), at most `history.graph_changes` node and edge changes per session;
//!   beyond that the oldest are folded into the oldest version kept, so the earliest
//!   versions stop being reachable first (asked for, they are `snapshot-gone`);
//! - map snapshots (the occupancy PNG): at most `history.map_snapshots` per session, taken
//!   every `k` steps; when full, every other one is dropped and `k` doubles, so they too
//!   span the whole session (and a session of n steps renders only about
//!   `map_snapshots * (1 + log2(n / map_snapshots) / 2)` of them: 56 for 500 steps at 16);
//! - closed sessions: at most `history.recent_sessions`, each for `history.recent_ttl_s`
//!   seconds after it closed; the oldest go first.

use super::graph_log::GraphLog;
use dashmap::DashMap;
use serde::{Deserialize, Serialize};
use sgnav_client::wire::{Decision, DecisionRecord, SceneGraph, SessionInfo};
use sgnav_core::navigation::MapImage;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// `[history]` in the configuration: the bounds of [`MemoryHistory`].
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HistoryConfig {
    /// Decisions kept per session (a ring: the oldest are dropped).
    pub decisions: usize,
    /// Scene-graph node and edge changes kept per session (every version after the oldest
    /// kept is rebuilt from them).
    pub graph_changes: usize,
    /// Occupancy-map snapshots kept per session (0: none; otherwise at least 2).
    pub map_snapshots: usize,
    /// Closed or failed sessions kept readable at once.
    pub recent_sessions: usize,
    /// How long a closed session stays readable, seconds.
    pub recent_ttl_s: f64,
}

impl Default for HistoryConfig {
    fn default() -> Self {
        Self {
            decisions: 2000,
            graph_changes: 10_000,
            map_snapshots: 16,
            recent_sessions: 32,
            recent_ttl_s: 3600.0,
        }
    }
}

/// Page size when a request names none, and the largest one served.
pub const DEFAULT_PAGE: usize = 200;
pub const MAX_PAGE: usize = 1000;

/// One page of decisions, oldest first.
#[derive(Debug, Clone, PartialEq)]
pub struct Page {
    pub decisions: Vec<DecisionRecord>,
    /// The last returned seq when more are kept after it.
    pub next_after_seq: Option<u64>,
    /// Decisions dropped from the front of the ring so far.
    pub dropped: u64,
}

/// Where the agent was for one decision: the camera position of the frame that led to it
/// (world frame, metres) and its heading (the optical axis projected on the floor, radians
/// counter-clockwise from world +x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentPlace {
    pub position: [f64; 3],
    pub heading_rad: f64,
}

/// A map snapshot: the map as it was right after the decision at `step`.
#[derive(Debug, Clone, PartialEq)]
pub struct MapSnapshot {
    pub step: u64,
    pub map: MapImage,
}

/// Why a graph snapshot was not found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphLookupError {
    #[error("the service keeps no history for session {0}")]
    UnknownSession(String),
    #[error(
        "no graph snapshot at or before version {asked} is kept (the oldest kept is {oldest:?})"
    )]
    VersionGone { asked: u64, oldest: Option<u64> },
}

/// Where sessions' histories live. Calls for a session the store does not know (never
/// opened, or evicted) are ignored or answer `None`.
pub trait HistoryStore: Send + Sync {
    /// Starts the history of a new session.
    fn open(&self, id: &str);
    /// Appends a decision; `graph_version` is the graph's version right after it.
    fn record_decision(
        &self,
        id: &str,
        decided_at_s: f64,
        graph_version: u64,
        place: AgentPlace,
        decision: Arc<Decision>,
    );
    /// Keeps a snapshot of the graph at its version.
    fn record_graph(&self, id: &str, graph: Arc<SceneGraph>);
    /// Whether a map snapshot taken after the decision at `step` would be kept: the caller
    /// renders the map only then.
    fn wants_map(&self, id: &str, step: u64) -> bool;
    /// Keeps a snapshot of the map after the decision at `step`.
    fn record_map(&self, id: &str, step: u64, map: MapImage);
    /// The newest map snapshot taken at or before `step`.
    fn map_at(&self, id: &str, step: u64) -> Option<MapSnapshot>;
    /// The session ended: keeps its final state and map for the recent-sessions window.
    fn close(&self, id: &str, info: SessionInfo, map: Option<MapImage>);
    /// The session is being closed (deleted): until its actor calls [`Self::close`], it is
    /// readable as closed with `info` (no map). Does nothing once it is closed.
    fn closing(&self, id: &str, info: SessionInfo);
    /// Decisions with `seq > after_seq` (all kept when `None`), at most `limit` of them.
    fn decisions(&self, id: &str, after_seq: Option<u64>, limit: usize) -> Option<Page>;
    /// The newest snapshot at or before `version`, or the newest of all for `None`.
    fn graph_at(&self, id: &str, version: Option<u64>)
    -> Result<Arc<SceneGraph>, GraphLookupError>;
    /// A closed session's final state, while it is kept.
    fn closed_info(&self, id: &str) -> Option<SessionInfo>;
    /// A closed session's last map, while it is kept.
    fn closed_map(&self, id: &str) -> Option<MapImage>;
    /// Closed sessions still kept, newest first.
    fn recent(&self) -> Vec<SessionInfo>;
}

struct Kept {
    decided_at_s: f64,
    graph_version: u64,
    place: AgentPlace,
    decision: Arc<Decision>,
}

struct Closed {
    info: SessionInfo,
    map: Option<MapImage>,
    at: Instant,
}

#[derive(Default)]
struct SessionLog {
    decisions: VecDeque<Kept>,
    dropped: u64,
    /// Ascending by version.
    graphs: Option<GraphLog>,
    /// Ascending by step, taken every `map_every` steps.
    maps: Vec<MapSnapshot>,
    map_every: u64,
    closed: Option<Closed>,
}

/// The in-memory [`HistoryStore`], bounded as the module doc says.
pub struct MemoryHistory {
    cfg: HistoryConfig,
    sessions: DashMap<Arc<str>, Arc<Mutex<SessionLog>>>,
}

fn lock(log: &Mutex<SessionLog>) -> MutexGuard<'_, SessionLog> {
    // A panic while holding this lock leaves a consistent ring (every update is one push
    // or pop), so a poisoned lock is still safe to use.
    log.lock().unwrap_or_else(|e| e.into_inner())
}

impl MemoryHistory {
    pub fn new(cfg: HistoryConfig) -> Self {
        Self {
            cfg,
            sessions: DashMap::new(),
        }
    }

    fn log(&self, id: &str) -> Option<Arc<Mutex<SessionLog>>> {
        self.sessions.get(id).map(|e| e.value().clone())
    }

    fn ttl(&self) -> Duration {
        Duration::from_secs_f64(self.cfg.recent_ttl_s.max(0.0))
    }

    /// Forgets closed sessions past their time, then the oldest beyond the count.
    fn prune(&self) {
        let ttl = self.ttl();
        let mut closed: Vec<(Instant, Arc<str>)> = Vec::new();
        let mut expired: Vec<Arc<str>> = Vec::new();
        for entry in self.sessions.iter() {
            if let Some(c) = &lock(entry.value()).closed {
                if c.at.elapsed() >= ttl {
                    expired.push(entry.key().clone());
                } else {
                    closed.push((c.at, entry.key().clone()));
                }
            }
        }
        closed.sort_by_key(|c| std::cmp::Reverse(c.0));
        expired.extend(
            closed
                .into_iter()
                .skip(self.cfg.recent_sessions)
                .map(|(_, id)| id),
        );
        for id in expired {
            self.sessions.remove(&id);
        }
    }
}

/// Keeps the first and every other one after it.
fn thin<T>(items: &mut Vec<T>) {
    let mut i = 0;
    items.retain(|_| {
        i += 1;
        i % 2 == 1
    });
}

impl HistoryStore for MemoryHistory {
    fn open(&self, id: &str) {
        let log = SessionLog {
            map_every: 1,
            ..SessionLog::default()
        };
        self.sessions
            .insert(Arc::from(id), Arc::new(Mutex::new(log)));
    }

    fn record_decision(
        &self,
        id: &str,
        decided_at_s: f64,
        graph_version: u64,
        place: AgentPlace,
        decision: Arc<Decision>,
    ) {
        let Some(log) = self.log(id) else { return };
        let mut log = lock(&log);
        if self.cfg.decisions == 0 {
            log.dropped += 1;
            return;
        }
        while log.decisions.len() >= self.cfg.decisions {
            log.decisions.pop_front();
            log.dropped += 1;
        }
        log.decisions.push_back(Kept {
            decided_at_s,
            graph_version,
            place,
            decision,
        });
    }

    fn record_graph(&self, id: &str, graph: Arc<SceneGraph>) {
        let Some(log) = self.log(id) else { return };
        let mut log = lock(&log);
        match &mut log.graphs {
            Some(graphs) => graphs.push(graph),
            None => log.graphs = Some(GraphLog::new(graph, self.cfg.graph_changes)),
        }
    }

    fn wants_map(&self, id: &str, step: u64) -> bool {
        if self.cfg.map_snapshots == 0 {
            return false;
        }
        let Some(log) = self.log(id) else {
            return false;
        };
        let log = lock(&log);
        match log.maps.last() {
            None => true,
            Some(last) => step >= last.step.saturating_add(log.map_every),
        }
    }

    fn record_map(&self, id: &str, step: u64, map: MapImage) {
        if self.cfg.map_snapshots == 0 {
            return;
        }
        let Some(log) = self.log(id) else { return };
        let mut log = lock(&log);
        if log.maps.last().is_some_and(|m| m.step >= step) {
            return;
        }
        if log.maps.len() >= self.cfg.map_snapshots.max(2) {
            thin(&mut log.maps);
            log.map_every = log.map_every.saturating_mul(2);
        }
        log.maps.push(MapSnapshot { step, map });
    }

    fn map_at(&self, id: &str, step: u64) -> Option<MapSnapshot> {
        let log = self.log(id)?;
        let log = lock(&log);
        log.maps.iter().rev().find(|m| m.step <= step).cloned()
    }

    fn close(&self, id: &str, info: SessionInfo, map: Option<MapImage>) {
        if let Some(log) = self.log(id) {
            let mut log = lock(&log);
            // Closed when `closing` said so, if it did: the order of closing stays put.
            let at = log.closed.as_ref().map_or_else(Instant::now, |c| c.at);
            log.closed = Some(Closed { info, map, at });
        }
        self.prune();
    }

    fn closing(&self, id: &str, info: SessionInfo) {
        if let Some(log) = self.log(id) {
            let mut log = lock(&log);
            if log.closed.is_none() {
                log.closed = Some(Closed {
                    info,
                    map: None,
                    at: Instant::now(),
                });
            }
        }
        self.prune();
    }

    fn decisions(&self, id: &str, after_seq: Option<u64>, limit: usize) -> Option<Page> {
        let log = self.log(id)?;
        let log = lock(&log);
        let start = match after_seq {
            Some(after) => log.decisions.partition_point(|k| k.decision.seq <= after),
            None => 0,
        };
        let limit = limit.clamp(1, MAX_PAGE);
        let decisions: Vec<DecisionRecord> = log
            .decisions
            .iter()
            .skip(start)
            .take(limit)
            .map(|k| DecisionRecord {
                decided_at_s: k.decided_at_s,
                graph_version: k.graph_version,
                position: k.place.position,
                heading_rad: k.place.heading_rad,
                decision: k.decision.as_ref().clone(),
            })
            .collect();
        let more = start + decisions.len() < log.decisions.len();
        let next_after_seq = if more {
            decisions.last().map(|r| r.decision.seq)
        } else {
            None
        };
        Some(Page {
            decisions,
            next_after_seq,
            dropped: log.dropped,
        })
    }

    fn graph_at(
        &self,
        id: &str,
        version: Option<u64>,
    ) -> Result<Arc<SceneGraph>, GraphLookupError> {
        let log = self
            .log(id)
            .ok_or_else(|| GraphLookupError::UnknownSession(id.to_string()))?;
        let log = lock(&log);
        let graphs = log.graphs.as_ref();
        let found = match version {
            None => graphs.map(GraphLog::newest),
            Some(v) => graphs.and_then(|g| g.at(v)),
        };
        found.ok_or(GraphLookupError::VersionGone {
            asked: version.unwrap_or(0),
            oldest: graphs.map(GraphLog::oldest_version),
        })
    }

    fn closed_info(&self, id: &str) -> Option<SessionInfo> {
        let log = self.log(id)?;
        let log = lock(&log);
        let closed = log.closed.as_ref()?;
        (closed.at.elapsed() < self.ttl()).then(|| closed.info.clone())
    }

    fn closed_map(&self, id: &str) -> Option<MapImage> {
        let log = self.log(id)?;
        let log = lock(&log);
        let closed = log.closed.as_ref()?;
        if closed.at.elapsed() >= self.ttl() {
            return None;
        }
        closed.map.clone()
    }

    fn recent(&self) -> Vec<SessionInfo> {
        self.prune();
        let mut all: Vec<(Instant, SessionInfo)> = self
            .sessions
            .iter()
            .filter_map(|e| {
                lock(e.value())
                    .closed
                    .as_ref()
                    .map(|c| (c.at, c.info.clone()))
            })
            .collect();
        all.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.session_id.cmp(&b.1.session_id)));
        all.into_iter().map(|(_, info)| info).collect()
    }
}

#[cfg(test)]
#[path = "history_tests.rs"]
mod tests;

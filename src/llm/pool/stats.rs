//! What the pool tells about itself: per-session counters (what fairness looks like from
//! each robot, reported in each session's `reasoning` block) and the [`PoolStatus`]
//! snapshot behind `GET /v1/llm` and the LLM benchmark.

use super::super::prompts::TEMPLATE_VERSION;
use super::super::query::Priority;
use super::LlmPool;
use super::inflight::lock;
use std::collections::HashMap;
use std::sync::atomic::Ordering;
use std::time::Duration;
use tokio::time::Instant;

/// Per-session counters: what fairness looks like from each robot.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SessionLlmStats {
    pub submitted: u64,
    pub cache_hits: u64,
    pub joined_in_flight: u64,
    /// Questions dispatched to an endpoint on this session's behalf.
    pub dispatched: u64,
    pub answered: u64,
    pub failed: u64,
    pub fallbacks: u64,
    /// Most questions (of any session) dispatched while one of this session's waited.
    pub max_waited_dispatches: u64,
    pub max_queue_wait_ms: f64,
}

/// The counters of every session the pool has seen and not forgotten.
#[derive(Default)]
pub(super) struct Sessions(HashMap<String, SessionLlmStats>);

impl Sessions {
    /// The counters of `session`, created at zero on first use.
    pub fn entry(&mut self, session: &str) -> &mut SessionLlmStats {
        self.0.entry(session.to_string()).or_default()
    }

    /// A copy of the counters of `session`; all zero for an unknown one.
    pub fn get(&self, session: &str) -> SessionLlmStats {
        self.0.get(session).cloned().unwrap_or_default()
    }

    pub fn remove(&mut self, session: &str) {
        self.0.remove(session);
    }

    /// Counts one of `session`'s questions leaving the queue after `waited` in it, while
    /// `waited_dispatches` other questions went first; keeps the maxima.
    pub fn note_dispatch(&mut self, session: &str, waited_dispatches: u64, waited: Duration) {
        let s = self.entry(session);
        s.dispatched += 1;
        s.max_waited_dispatches = s.max_waited_dispatches.max(waited_dispatches);
        s.max_queue_wait_ms = s.max_queue_wait_ms.max(waited.as_secs_f64() * 1000.0);
    }

    /// Counts one waiter of `session` getting an answer (`ok`) or a failure.
    pub fn note_outcome(&mut self, session: &str, ok: bool) {
        let s = self.entry(session);
        if ok {
            s.answered += 1;
        } else {
            s.failed += 1;
        }
    }

    /// Every session's counters, ordered by session id.
    pub fn snapshot(&self) -> Vec<SessionStatus> {
        let mut out: Vec<SessionStatus> = self
            .0
            .iter()
            .map(|(id, s)| SessionStatus {
                session_id: id.clone(),
                stats: s.clone(),
            })
            .collect();
        out.sort_by(|a, b| a.session_id.cmp(&b.session_id));
        out
    }
}

/// A snapshot for `GET /v1/llm` and the benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PoolStatus {
    pub template_version: &'static str,
    pub endpoints: Vec<EndpointStatus>,
    pub queue: QueueStatus,
    pub caches: CacheStatus,
    pub requests_sent: u64,
    pub sessions: Vec<SessionStatus>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct EndpointStatus {
    pub name: String,
    pub base_url: String,
    pub model: String,
    pub dialect: &'static str,
    pub breaker: &'static str,
    pub in_flight: u64,
    pub max_concurrent: usize,
    pub requests: u64,
    pub failures: u64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct QueueStatus {
    pub decision: usize,
    pub edge: usize,
    pub capacity: usize,
    pub per_session: usize,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct CacheCounts {
    pub entries: usize,
    pub hits: u64,
    pub misses: u64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct CacheStatus {
    pub category: CacheCounts,
    pub exact: CacheCounts,
    pub unanswerable: usize,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct SessionStatus {
    pub session_id: String,
    #[serde(flatten)]
    pub stats: SessionLlmStats,
}

impl LlmPool {
    /// Endpoints with their breakers, queue depths, cache counts and every session's
    /// counters, as of now.
    pub fn status(&self) -> PoolStatus {
        let inner = &self.inner;
        let now = Instant::now();
        let st = lock(&inner.state);
        PoolStatus {
            template_version: TEMPLATE_VERSION,
            endpoints: inner
                .endpoints
                .iter()
                .map(|e| EndpointStatus {
                    name: e.name.clone(),
                    base_url: e.cfg.base_url.clone(),
                    model: e.cfg.model.clone(),
                    dialect: e.cfg.dialect.as_str(),
                    breaker: lock(&e.breaker).state(now).as_str(),
                    in_flight: e.in_flight.load(Ordering::Relaxed),
                    max_concurrent: e.cfg.max_concurrent,
                    requests: e.requests.load(Ordering::Relaxed),
                    failures: e.failures.load(Ordering::Relaxed),
                })
                .collect(),
            queue: QueueStatus {
                decision: st.queue.len_of(Priority::Decision),
                edge: st.queue.len_of(Priority::Edge),
                capacity: inner.cfg.queue_capacity,
                per_session: inner.cfg.per_session_queue,
            },
            caches: CacheStatus {
                category: CacheCounts {
                    entries: st.category.len(),
                    hits: st.category.hits,
                    misses: st.category.misses,
                },
                exact: CacheCounts {
                    entries: st.exact.len(),
                    hits: st.exact.hits,
                    misses: st.exact.misses,
                },
                unanswerable: st.unanswerable.len(),
            },
            requests_sent: inner.requests_sent.load(Ordering::Relaxed),
            sessions: st.sessions.snapshot(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::config::{Dialect, EndpointConfig, LlmConfig};
    use super::super::super::query::Query;
    use super::*;
    use std::sync::Arc;
    use tokio::sync::Notify;

    #[test]
    fn dispatches_keep_the_worst_wait_and_outcomes_are_counted_per_session() {
        let mut s = Sessions::default();
        s.note_dispatch("a", 3, Duration::from_millis(40));
        s.note_dispatch("a", 1, Duration::from_millis(90));
        s.note_outcome("a", true);
        s.note_outcome("a", false);
        s.note_outcome("a", true);
        let a = s.get("a");
        assert_eq!(a.dispatched, 2);
        assert_eq!(a.max_waited_dispatches, 3);
        assert!((a.max_queue_wait_ms - 90.0).abs() < 1e-9, "{a:?}");
        assert_eq!((a.answered, a.failed), (2, 1));
        assert_eq!(
            s.get("b"),
            SessionLlmStats::default(),
            "unknown reads as zero"
        );
        s.remove("a");
        assert_eq!(s.get("a"), SessionLlmStats::default());
    }

    #[test]
    fn the_snapshot_lists_sessions_by_id() {
        let mut s = Sessions::default();
        for id in ["robot-c", "robot-a", "robot-b"] {
            s.entry(id).submitted += 1;
        }
        let ids: Vec<String> = s.snapshot().into_iter().map(|x| x.session_id).collect();
        assert_eq!(ids, ["robot-a", "robot-b", "robot-c"]);
    }

    #[test]
    fn status_shows_endpoints_queue_and_sessions() {
        let pool = LlmPool::idle(LlmConfig {
            endpoints: vec![EndpointConfig {
                name: Some("gpu".into()),
                base_url: "http://127.0.0.1:1/v1".into(),
                model: "m".into(),
                api_key: None,
                dialect: Dialect::JsonObject,
                max_concurrent: 2,
            }],
            queue_capacity: 10,
            per_session_queue: 5,
            ..LlmConfig::default()
        });
        let q = Query::Relation {
            object1: "bed".into(),
            object2: "pillow".into(),
        };
        let _t = pool.submit("robot-a", q, Arc::new(Notify::new()));
        let status = pool.status();
        assert_eq!(status.template_version, TEMPLATE_VERSION);
        let e = &status.endpoints[0];
        assert_eq!(
            (e.name.as_str(), e.dialect, e.breaker),
            ("gpu", "json_object", "closed")
        );
        assert_eq!((e.in_flight, e.max_concurrent, e.requests), (0, 2, 0));
        assert_eq!((status.queue.decision, status.queue.edge), (0, 1));
        assert_eq!((status.queue.capacity, status.queue.per_session), (10, 5));
        assert_eq!(status.caches.category.misses, 1);
        assert_eq!(status.requests_sent, 0);
        assert_eq!(status.sessions.len(), 1);
        assert_eq!(status.sessions[0].stats.submitted, 1);
        let json = serde_json::to_value(&status).expect("serialises");
        assert_eq!(json["sessions"][0]["session_id"], "robot-a");
        assert_eq!(
            json["sessions"][0]["submitted"], 1,
            "counters are flattened"
        );
    }
}

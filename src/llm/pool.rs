//! The LLM pool every session shares: a bounded fair queue, single-flight, two caches,
//! per-question deadlines, retries, a breaker per endpoint, and edge prompts merged across
//! sessions.
//!
//! Nothing here blocks a caller: [`LlmPool::submit`] returns a [`Ticket`] at once, and the
//! answer (or the reason there is none) lands in it later and wakes the session's
//! [`Notify`]. Sessions decide for themselves how long to wait and what to use meanwhile.
//!
//! This file is the handle and its public API (submitting, counting fallbacks, per-session
//! counters); the jobs behind it live in child modules:
//! - [`inflight`]: tickets and single-flight bookkeeping (who waits for which question),
//! - [`dispatch`]: the dispatcher task, merging edge pairs into one prompt, one request,
//! - [`retry`]: one request's attempts, backoff and `Retry-After`,
//! - [`endpoints`]: choosing an endpoint and releasing its slot through its breaker,
//! - [`stats`]: per-session counters and the status snapshot.
//!
//! Time is tokio's clock ([`tokio::time::Instant`]): the same as the system's monotonic
//! clock in the service, and one that tests can pause and advance.

mod dispatch;
mod endpoints;
mod inflight;
mod retry;
mod stats;

pub use inflight::Ticket;
pub use stats::{PoolStatus, SessionLlmStats};

use super::cache::BoundedCache;
use super::config::LlmConfig;
use super::metrics::{CacheLabels, LlmMetrics, PriorityLabels, ReasonLabels};
use super::query::{Priority, Query, Reply};
use super::queue::{FairQueue, QueueError};
use endpoints::Endpoint;
use inflight::{Flights, lock};
use stats::Sessions;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::Notify;
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;

/// Why a question got no LLM answer; the caller falls back to the embedded reasoner.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LlmError {
    #[error("the LLM queue is full")]
    QueueFull,
    #[error("this session has too many LLM questions waiting")]
    SessionQueueFull,
    #[error("every LLM endpoint's circuit breaker is open")]
    BreakerOpen,
    #[error("the question's deadline passed")]
    Deadline,
    #[error("LLM endpoint failed: {0}")]
    Endpoint(String),
    #[error("the LLM's reply was invalid twice: {0}")]
    InvalidReply(String),
    #[error("this question got an invalid reply before; not asked again")]
    Unanswerable,
    #[error("the LLM pool is shutting down")]
    ShuttingDown,
}

impl LlmError {
    pub fn label(&self) -> &'static str {
        match self {
            Self::QueueFull => "queue_full",
            Self::SessionQueueFull => "session_queue_full",
            Self::BreakerOpen => "breaker_open",
            Self::Deadline => "deadline",
            Self::Endpoint(_) => "endpoint",
            Self::InvalidReply(_) => "invalid_reply",
            Self::Unanswerable => "unanswerable",
            Self::ShuttingDown => "shutting_down",
        }
    }
}

impl From<QueueError> for LlmError {
    fn from(e: QueueError) -> Self {
        match e {
            QueueError::Full => Self::QueueFull,
            QueueError::SessionFull => Self::SessionQueueFull,
        }
    }
}

/// Everything behind the pool's one lock.
struct State {
    queue: FairQueue<Query>,
    flights: Flights,
    category: BoundedCache<Query, Reply>,
    exact: BoundedCache<u128, String>,
    unanswerable: BoundedCache<Query, ()>,
    sessions: Sessions,
}

struct Inner {
    cfg: LlmConfig,
    http: reqwest::Client,
    endpoints: Vec<Endpoint>,
    state: Mutex<State>,
    /// Wakes the dispatcher: a question was queued or an endpoint slot was freed.
    wake: Notify,
    metrics: LlmMetrics,
    shutdown: CancellationToken,
    requests_sent: AtomicU64,
}

/// The shared pool. Cheap to clone.
#[derive(Clone)]
pub struct LlmPool {
    inner: Arc<Inner>,
}

impl Inner {
    /// The pool's state with nothing queued, cached or counted; no task is started.
    fn new(cfg: LlmConfig, metrics: LlmMetrics, shutdown: CancellationToken) -> Self {
        let endpoints = cfg
            .endpoints
            .iter()
            .map(|e| Endpoint::new(e, &cfg))
            .collect();
        let state = State {
            queue: FairQueue::new(
                cfg.queue_capacity,
                cfg.per_session_queue,
                cfg.prioritize_decisions,
            ),
            flights: Flights::default(),
            category: BoundedCache::new(cfg.cache_capacity),
            exact: BoundedCache::new(cfg.cache_capacity),
            unanswerable: BoundedCache::new(cfg.cache_capacity),
            sessions: Sessions::default(),
        };
        Self {
            http: reqwest::Client::new(),
            endpoints,
            state: Mutex::new(state),
            wake: Notify::new(),
            metrics,
            shutdown,
            requests_sent: AtomicU64::new(0),
            cfg,
        }
    }

    fn count_cache(&self, cache: &'static str, result: &'static str) {
        self.metrics
            .cache_lookups
            .get_or_create(&CacheLabels { cache, result })
            .inc();
    }

    fn count_failed(&self, e: &LlmError) {
        self.metrics
            .questions_failed
            .get_or_create(&ReasonLabels { reason: e.label() })
            .inc();
    }

    fn set_depth_gauges(&self, st: &State) {
        for p in Priority::ALL {
            self.metrics
                .queue_depth
                .get_or_create(&PriorityLabels {
                    priority: p.as_str(),
                })
                .set(st.queue.len_of(p) as i64);
        }
    }
}

impl LlmPool {
    /// Starts the dispatcher; it stops when `shutdown` is cancelled.
    pub fn start(cfg: LlmConfig, metrics: LlmMetrics, shutdown: CancellationToken) -> Self {
        let inner = Arc::new(Inner::new(cfg, metrics, shutdown));
        tokio::spawn(dispatch::dispatch_loop(inner.clone()));
        Self { inner }
    }

    pub fn config(&self) -> &LlmConfig {
        &self.inner.cfg
    }

    pub fn has_endpoints(&self) -> bool {
        !self.inner.endpoints.is_empty()
    }

    /// HTTP requests sent so far (all sessions, retries included).
    pub fn requests_sent(&self) -> u64 {
        self.inner.requests_sent.load(Ordering::Relaxed)
    }

    /// Asks `query` for `session`. Answered from the cache, joined to an identical question
    /// in flight, or queued; errors (queue full, breaker open) land in the ticket at once.
    pub fn submit(&self, session: &str, query: Query, notify: Arc<Notify>) -> Ticket {
        self.submit_with_lifetime(session, query, notify, None)
    }

    /// [`LlmPool::submit`] with the question's lifetime given instead of the configured
    /// one (a `sync_llm` session waits as long as its sync timeout).
    pub fn submit_with_lifetime(
        &self,
        session: &str,
        query: Query,
        notify: Arc<Notify>,
        lifetime: Option<Duration>,
    ) -> Ticket {
        let inner = &self.inner;
        if inner.shutdown.is_cancelled() {
            return Ticket::filled(Err(LlmError::ShuttingDown), notify);
        }
        let priority = query.priority();
        let now = Instant::now();
        let deadline = now
            + lifetime.unwrap_or_else(|| {
                Duration::from_millis(match priority {
                    Priority::Decision => inner.cfg.request_deadline_ms,
                    Priority::Edge => inner.cfg.edge_deadline_ms,
                })
            });
        let mut st = lock(&inner.state);
        st.sessions.entry(session).submitted += 1;
        if inner.cfg.cache_answers {
            if let Some(reply) = st.category.get(&query) {
                inner.count_cache("category", "hit");
                st.sessions.entry(session).cache_hits += 1;
                return Ticket::filled(Ok(reply), notify);
            }
            inner.count_cache("category", "miss");
        }
        if st.unanswerable.peek(&query).is_some() {
            return Ticket::filled(Err(LlmError::Unanswerable), notify);
        }
        let ticket = Ticket::empty(notify);
        if st.flights.join(&query, session, &ticket, deadline) {
            inner.metrics.singleflight_joins.inc();
            st.sessions.entry(session).joined_in_flight += 1;
            return ticket;
        }
        if let Err(e) = st.queue.push(session, priority, query.clone()) {
            let e = LlmError::from(e);
            inner.count_failed(&e);
            st.sessions.entry(session).failed += 1;
            ticket.fill(Err(e));
            return ticket;
        }
        st.flights
            .start(query, session, ticket.clone(), deadline, now);
        inner.set_depth_gauges(&st);
        drop(st);
        inner.wake.notify_one();
        ticket
    }

    /// Counts an answer the embedded reasoner gave instead of the LLM.
    pub fn record_fallback(&self, session: &str, reason: &'static str) {
        self.inner
            .metrics
            .fallbacks
            .get_or_create(&ReasonLabels { reason })
            .inc();
        lock(&self.inner.state).sessions.entry(session).fallbacks += 1;
    }

    /// Counts subgraph scores that decisions took from the embedded reasoner while the
    /// LLM's answer was outstanding or failed.
    pub fn record_stand_ins(&self, n: u64) {
        self.inner.metrics.stand_in_scores.inc_by(n);
    }

    /// This session's counters; all zero for a session the pool has not seen.
    pub fn session_stats(&self, session: &str) -> SessionLlmStats {
        lock(&self.inner.state).sessions.get(session)
    }

    /// Drops a closed session's counters.
    pub fn forget_session(&self, session: &str) {
        lock(&self.inner.state).sessions.remove(session);
    }

    /// A pool whose dispatcher is not running: what `submit` does is visible in the state
    /// and nothing is ever sent.
    #[cfg(test)]
    fn idle(cfg: LlmConfig) -> Self {
        Self {
            inner: Arc::new(Inner::new(cfg, test_metrics(), CancellationToken::new())),
        }
    }
}

#[cfg(test)]
fn test_metrics() -> LlmMetrics {
    let mut registry = prometheus_client::registry::Registry::default();
    LlmMetrics::register(&mut registry)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn distance(object: &str) -> Query {
        Query::ObjectDistance {
            object: object.into(),
            goal: "tv".into(),
        }
    }

    fn ticket(pool: &LlmPool, session: &str, q: Query) -> Ticket {
        pool.submit(session, q, Arc::new(Notify::new()))
    }

    #[test]
    fn a_new_question_is_queued_once_and_identical_ones_join_it() {
        let pool = LlmPool::idle(LlmConfig::default());
        let a = ticket(&pool, "a", distance("sofa"));
        let b = ticket(&pool, "b", distance("sofa"));
        assert_eq!((a.result(), b.result()), (None, None));
        let st = lock(&pool.inner.state);
        assert_eq!(st.queue.len_of(Priority::Decision), 1, "asked once");
        assert_eq!(st.flights.waiters(&distance("sofa")), 2);
        drop(st);
        assert_eq!(pool.session_stats("a").submitted, 1);
        assert_eq!(pool.session_stats("b").joined_in_flight, 1);
        assert_eq!(pool.session_stats("a").joined_in_flight, 0);
    }

    #[test]
    fn cached_and_unanswerable_questions_are_answered_at_once() {
        let pool = LlmPool::idle(LlmConfig::default());
        let reply = Reply::Distance {
            distance_m: 2.0,
            reason: "r".into(),
        };
        {
            let mut st = lock(&pool.inner.state);
            st.category.insert(distance("sofa"), reply.clone());
            st.unanswerable.insert(distance("lamp"), ());
        }
        assert_eq!(
            ticket(&pool, "a", distance("sofa")).result(),
            Some(Ok(reply))
        );
        assert_eq!(
            ticket(&pool, "a", distance("lamp")).result(),
            Some(Err(LlmError::Unanswerable))
        );
        assert!(lock(&pool.inner.state).queue.is_empty(), "nothing queued");
        let s = pool.session_stats("a");
        assert_eq!((s.submitted, s.cache_hits), (2, 1));
    }

    #[test]
    fn without_answer_caching_an_answered_question_is_asked_again() {
        let pool = LlmPool::idle(LlmConfig {
            cache_answers: false,
            ..LlmConfig::default()
        });
        let reply = Reply::Distance {
            distance_m: 2.0,
            reason: "r".into(),
        };
        lock(&pool.inner.state)
            .category
            .insert(distance("sofa"), reply.clone());
        let t = ticket(&pool, "a", distance("sofa"));
        assert_eq!(t.result(), None, "not answered from the cache");
        assert_eq!(lock(&pool.inner.state).queue.len_of(Priority::Decision), 1);
        // Its answer lands but is not kept for the next asker.
        pool.inner.resolve(&distance("lamp"), Ok(reply));
        assert_eq!(lock(&pool.inner.state).category.len(), 1);
        assert_eq!(pool.session_stats("a").cache_hits, 0);
    }

    #[test]
    fn a_full_queue_answers_at_once_and_counts_the_failure() {
        let pool = LlmPool::idle(LlmConfig {
            queue_capacity: 2,
            per_session_queue: 1,
            ..LlmConfig::default()
        });
        assert_eq!(ticket(&pool, "a", distance("sofa")).result(), None);
        assert_eq!(
            ticket(&pool, "a", distance("bed")).result(),
            Some(Err(LlmError::SessionQueueFull))
        );
        assert_eq!(ticket(&pool, "b", distance("bed")).result(), None);
        assert_eq!(
            ticket(&pool, "c", distance("sink")).result(),
            Some(Err(LlmError::QueueFull))
        );
        assert_eq!(pool.session_stats("a").failed, 1);
        assert_eq!(pool.session_stats("c").failed, 1);
    }

    #[test]
    fn a_shut_down_pool_refuses_and_forgotten_sessions_read_as_zero() {
        let pool = LlmPool::idle(LlmConfig::default());
        pool.record_fallback("a", "deadline");
        assert_eq!(pool.session_stats("a").fallbacks, 1);
        pool.forget_session("a");
        assert_eq!(pool.session_stats("a").fallbacks, 0);
        pool.inner.shutdown.cancel();
        assert_eq!(
            ticket(&pool, "a", distance("sofa")).result(),
            Some(Err(LlmError::ShuttingDown))
        );
        assert!(lock(&pool.inner.state).queue.is_empty());
    }

    #[test]
    fn error_labels_are_distinct() {
        let all = [
            LlmError::QueueFull,
            LlmError::SessionQueueFull,
            LlmError::BreakerOpen,
            LlmError::Deadline,
            LlmError::Endpoint(String::new()),
            LlmError::InvalidReply(String::new()),
            LlmError::Unanswerable,
            LlmError::ShuttingDown,
        ];
        let labels: std::collections::BTreeSet<&str> = all.iter().map(LlmError::label).collect();
        assert_eq!(labels.len(), all.len());
        assert_eq!(LlmError::from(QueueError::Full), LlmError::QueueFull);
    }
}

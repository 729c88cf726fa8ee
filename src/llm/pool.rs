//! The LLM pool every session shares: a bounded fair queue, single-flight, two caches,
//! per-question deadlines, retries, a breaker per endpoint, and edge prompts merged across
//! sessions.
//!
//! Nothing here blocks a caller: [`LlmPool::submit`] returns a [`Ticket`] at once, and the
//! answer (or the reason there is none) lands in it later and wakes the session's
//! [`Notify`]. Sessions decide for themselves how long to wait and what to use meanwhile.

use super::breaker::{Breaker, BreakerState};
use super::cache::BoundedCache;
use super::client::{self, AttemptError, Completion};
use super::config::{EndpointConfig, LlmConfig};
use super::metrics::{
    CacheLabels, EndpointLabels, LlmMetrics, PriorityLabels, ReasonLabels, RequestLabels,
    TemplateLabels, TokenLabels,
};
use super::prompts::{self, Prompt, TEMPLATE_VERSION};
use super::query::{Priority, Query, Reply};
use super::queue::{Dequeued, FairQueue, QueueError};
use rand::{Rng, SeedableRng};
use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::Notify;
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

struct Slot {
    result: Mutex<Option<Result<Reply, LlmError>>>,
    notify: Arc<Notify>,
}

/// Where one question's answer lands.
#[derive(Clone)]
pub struct Ticket(Arc<Slot>);

impl Ticket {
    fn filled(result: Result<Reply, LlmError>, notify: Arc<Notify>) -> Self {
        Self(Arc::new(Slot {
            result: Mutex::new(Some(result)),
            notify,
        }))
    }

    fn empty(notify: Arc<Notify>) -> Self {
        Self(Arc::new(Slot {
            result: Mutex::new(None),
            notify,
        }))
    }

    /// The outcome, once there is one.
    pub fn result(&self) -> Option<Result<Reply, LlmError>> {
        lock(&self.0.result).clone()
    }

    fn fill(&self, r: Result<Reply, LlmError>) {
        *lock(&self.0.result) = Some(r);
        self.0.notify.notify_one();
    }
}

/// A poisoned lock only means another task panicked mid-update of plain data; the data is
/// still usable, and one session's panic must not stop the pool for all.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

struct Waiter {
    session: String,
    ticket: Ticket,
}

/// One question queued or running, with everyone waiting for it (single-flight).
struct Flight {
    waiters: Vec<Waiter>,
    deadline: Instant,
    enqueued: Instant,
}

/// Per-session counters: what fairness looks like from each robot.
#[derive(Debug, Clone, Default, serde::Serialize)]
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

struct State {
    queue: FairQueue<Query>,
    flights: HashMap<Query, Flight>,
    category: BoundedCache<Query, Reply>,
    exact: BoundedCache<u128, String>,
    unanswerable: BoundedCache<Query, ()>,
    sessions: HashMap<String, SessionLlmStats>,
}

struct Endpoint {
    cfg: EndpointConfig,
    name: String,
    breaker: Mutex<Breaker>,
    in_flight: AtomicU64,
    requests: AtomicU64,
    failures: AtomicU64,
}

struct Inner {
    cfg: LlmConfig,
    http: reqwest::Client,
    endpoints: Vec<Endpoint>,
    state: Mutex<State>,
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

/// What runs as one HTTP request.
enum Work {
    Single(Dequeued<Query>),
    Edge(Vec<Dequeued<Query>>),
}

enum Choice {
    Use(usize),
    Busy,
    AllOpen,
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

fn exact_key(model: &str, prompt: &Prompt) -> u128 {
    let half = |salt: u8| {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        salt.hash(&mut h);
        TEMPLATE_VERSION.hash(&mut h);
        prompt.template.hash(&mut h);
        model.hash(&mut h);
        prompt.system.hash(&mut h);
        prompt.user.hash(&mut h);
        prompt.schema.to_string().hash(&mut h);
        h.finish()
    };
    (u128::from(half(1)) << 64) | u128::from(half(2))
}

impl LlmPool {
    /// Starts the dispatcher; it stops when `shutdown` is cancelled.
    pub fn start(cfg: LlmConfig, metrics: LlmMetrics, shutdown: CancellationToken) -> Self {
        let endpoints = cfg
            .endpoints
            .iter()
            .map(|e| Endpoint {
                name: e.display_name(),
                cfg: e.clone(),
                breaker: Mutex::new(Breaker::new(
                    cfg.breaker_failures,
                    Duration::from_millis(cfg.breaker_cooldown_ms),
                )),
                in_flight: AtomicU64::new(0),
                requests: AtomicU64::new(0),
                failures: AtomicU64::new(0),
            })
            .collect();
        let state = State {
            queue: FairQueue::new(cfg.queue_capacity, cfg.per_session_queue),
            flights: HashMap::new(),
            category: BoundedCache::new(cfg.cache_capacity),
            exact: BoundedCache::new(cfg.cache_capacity),
            unanswerable: BoundedCache::new(cfg.cache_capacity),
            sessions: HashMap::new(),
        };
        let inner = Arc::new(Inner {
            http: reqwest::Client::new(),
            endpoints,
            state: Mutex::new(state),
            wake: Notify::new(),
            metrics,
            shutdown,
            requests_sent: AtomicU64::new(0),
            cfg,
        });
        tokio::spawn(dispatch_loop(inner.clone()));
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
        let deadline = Instant::now()
            + lifetime.unwrap_or_else(|| {
                Duration::from_millis(match priority {
                    Priority::Decision => inner.cfg.request_deadline_ms,
                    Priority::Edge => inner.cfg.edge_deadline_ms,
                })
            });
        let mut st = lock(&inner.state);
        st.sessions
            .entry(session.to_string())
            .or_default()
            .submitted += 1;
        if let Some(reply) = st.category.get(&query) {
            inner.count_cache("category", "hit");
            st.sessions
                .entry(session.to_string())
                .or_default()
                .cache_hits += 1;
            return Ticket::filled(Ok(reply), notify);
        }
        inner.count_cache("category", "miss");
        if st.unanswerable.peek(&query).is_some() {
            return Ticket::filled(Err(LlmError::Unanswerable), notify);
        }
        let ticket = Ticket::empty(notify);
        if let Some(f) = st.flights.get_mut(&query) {
            f.waiters.push(Waiter {
                session: session.to_string(),
                ticket: ticket.clone(),
            });
            f.deadline = f.deadline.max(deadline);
            inner.metrics.singleflight_joins.inc();
            st.sessions
                .entry(session.to_string())
                .or_default()
                .joined_in_flight += 1;
            return ticket;
        }
        if let Err(e) = st.queue.push(session, priority, query.clone()) {
            let e = LlmError::from(e);
            inner.count_failed(&e);
            st.sessions.entry(session.to_string()).or_default().failed += 1;
            ticket.fill(Err(e));
            return ticket;
        }
        st.flights.insert(
            query,
            Flight {
                waiters: vec![Waiter {
                    session: session.to_string(),
                    ticket: ticket.clone(),
                }],
                deadline,
                enqueued: Instant::now(),
            },
        );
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
        let mut st = lock(&self.inner.state);
        st.sessions
            .entry(session.to_string())
            .or_default()
            .fallbacks += 1;
    }

    /// Counts subgraph scores that decisions took from the embedded reasoner while the
    /// LLM's answer was outstanding or failed.
    pub fn record_stand_ins(&self, n: u64) {
        self.inner.metrics.stand_in_scores.inc_by(n);
    }

    pub fn session_stats(&self, session: &str) -> SessionLlmStats {
        lock(&self.inner.state)
            .sessions
            .get(session)
            .cloned()
            .unwrap_or_default()
    }

    /// Drops a closed session's counters.
    pub fn forget_session(&self, session: &str) {
        lock(&self.inner.state).sessions.remove(session);
    }

    pub fn status(&self) -> PoolStatus {
        let inner = &self.inner;
        let now = Instant::now();
        let st = lock(&inner.state);
        let mut sessions: Vec<SessionStatus> = st
            .sessions
            .iter()
            .map(|(id, s)| SessionStatus {
                session_id: id.clone(),
                stats: s.clone(),
            })
            .collect();
        sessions.sort_by(|a, b| a.session_id.cmp(&b.session_id));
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
            sessions,
        }
    }
}

impl Inner {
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

    fn publish_breaker(&self, e: &Endpoint, now: Instant) {
        let state = lock(&e.breaker).state(now);
        let v = match state {
            BreakerState::Closed => 0,
            BreakerState::HalfOpen => 1,
            BreakerState::Open => 2,
        };
        self.metrics
            .breaker_state
            .get_or_create(&EndpointLabels {
                endpoint: e.name.clone(),
            })
            .set(v);
    }

    /// The least busy endpoint with a free slot whose breaker admits a request.
    fn choose_endpoint(&self, now: Instant) -> Choice {
        let mut any_admissible = false;
        let mut order: Vec<usize> = (0..self.endpoints.len()).collect();
        order.sort_by_key(|&i| self.endpoints[i].in_flight.load(Ordering::Relaxed));
        for i in order {
            let e = &self.endpoints[i];
            let mut b = lock(&e.breaker);
            if b.state(now) == BreakerState::Open {
                continue;
            }
            any_admissible = true;
            let busy = e.in_flight.load(Ordering::Relaxed) >= e.cfg.max_concurrent as u64;
            if !busy && b.try_acquire(now) {
                e.in_flight.fetch_add(1, Ordering::Relaxed);
                return Choice::Use(i);
            }
        }
        if any_admissible {
            Choice::Busy
        } else {
            Choice::AllOpen
        }
    }

    /// Takes the waiters of `query` and hands each its result.
    fn resolve(&self, query: &Query, result: Result<Reply, LlmError>) {
        let mut st = lock(&self.state);
        match &result {
            Ok(reply) => st.category.insert(query.clone(), reply.clone()),
            Err(LlmError::InvalidReply(_)) => st.unanswerable.insert(query.clone(), ()),
            Err(_) => {}
        }
        if let Err(e) = &result {
            self.count_failed(e);
        }
        let Some(flight) = st.flights.remove(query) else {
            return;
        };
        for w in flight.waiters {
            let s = st.sessions.entry(w.session.clone()).or_default();
            if result.is_ok() {
                s.answered += 1;
            } else {
                s.failed += 1;
            }
            w.ticket.fill(result.clone());
        }
    }

    fn note_dispatch(&self, st: &mut State, d: &Dequeued<Query>, now: Instant) {
        let waited_s = st
            .flights
            .get(&d.job)
            .map(|f| now.saturating_duration_since(f.enqueued).as_secs_f64())
            .unwrap_or(0.0);
        let labels = PriorityLabels {
            priority: d.priority.as_str(),
        };
        self.metrics
            .queue_wait_seconds
            .get_or_create(&labels)
            .observe(waited_s);
        self.metrics
            .queue_wait_dispatches
            .get_or_create(&labels)
            .observe(d.waited_dispatches as f64);
        let s = st.sessions.entry(d.session.clone()).or_default();
        s.dispatched += 1;
        s.max_waited_dispatches = s.max_waited_dispatches.max(d.waited_dispatches);
        s.max_queue_wait_ms = s.max_queue_wait_ms.max(waited_s * 1000.0);
    }

    /// Pops the next request's questions, dropping those whose deadline already passed.
    fn next_work(&self, st: &mut State, now: Instant) -> (Option<Work>, Vec<Query>) {
        let mut expired = Vec::new();
        loop {
            let Some(first) = st.queue.pop() else {
                return (None, expired);
            };
            if st.flights.get(&first.job).is_none_or(|f| f.deadline <= now) {
                expired.push(first.job);
                continue;
            }
            self.note_dispatch(st, &first, now);
            if first.priority != Priority::Edge {
                return (Some(Work::Single(first)), expired);
            }
            let mut batch = vec![first];
            let more = st
                .queue
                .pop_many(Priority::Edge, self.cfg.batch_max_pairs.saturating_sub(1));
            for d in more {
                if st.flights.get(&d.job).is_none_or(|f| f.deadline <= now) {
                    expired.push(d.job);
                } else {
                    self.note_dispatch(st, &d, now);
                    batch.push(d);
                }
            }
            return (Some(Work::Edge(batch)), expired);
        }
    }
}

async fn dispatch_loop(inner: Arc<Inner>) {
    loop {
        let now = Instant::now();
        let mut fail_all = Vec::new();
        let mut expired = Vec::new();
        let mut launched = None;
        {
            let mut st = lock(&inner.state);
            if !st.queue.is_empty() {
                match inner.choose_endpoint(now) {
                    Choice::Use(i) => {
                        let (work, exp) = inner.next_work(&mut st, now);
                        expired = exp;
                        match work {
                            Some(w) => launched = Some((i, w)),
                            None => release_slot(&inner, i, Release::Neutral),
                        }
                    }
                    Choice::Busy => {}
                    Choice::AllOpen => {
                        while let Some(d) = st.queue.pop() {
                            fail_all.push(d.job);
                        }
                    }
                }
                inner.set_depth_gauges(&st);
            }
        }
        for q in expired {
            inner.resolve(&q, Err(LlmError::Deadline));
        }
        for q in fail_all {
            inner.resolve(&q, Err(LlmError::BreakerOpen));
        }
        if let Some((i, work)) = launched {
            tokio::spawn(run_work(inner.clone(), i, work));
            continue;
        }
        tokio::select! {
            _ = inner.shutdown.cancelled() => break,
            _ = inner.wake.notified() => {}
        }
    }
    // Fail everything still queued so no session waits on a pool that is gone.
    let queued: Vec<Query> = {
        let mut st = lock(&inner.state);
        std::iter::from_fn(|| st.queue.pop())
            .map(|d| d.job)
            .collect()
    };
    for q in queued {
        inner.resolve(&q, Err(LlmError::ShuttingDown));
    }
}

enum Release {
    Success,
    Failure,
    Neutral,
}

fn release_slot(inner: &Inner, i: usize, how: Release) {
    let Some(e) = inner.endpoints.get(i) else {
        return;
    };
    let now = Instant::now();
    {
        let mut b = lock(&e.breaker);
        let before = b.times_opened;
        match how {
            Release::Success => b.on_success(),
            Release::Failure => b.on_failure(now),
            Release::Neutral => b.on_neutral(),
        }
        if b.times_opened > before {
            inner
                .metrics
                .breaker_opened
                .get_or_create(&EndpointLabels {
                    endpoint: e.name.clone(),
                })
                .inc();
            tracing::warn!(endpoint = %e.name, "LLM endpoint breaker opened");
        }
    }
    e.in_flight.fetch_sub(1, Ordering::Relaxed);
    inner.publish_breaker(e, now);
    inner.wake.notify_one();
}

/// The result of one request: a completion's content or why there is none.
enum Outcome {
    Content(String),
    /// The error, and whether an attempt failed in a way that counts against the endpoint.
    Failed(LlmError, bool),
}

async fn run_work(inner: Arc<Inner>, endpoint_index: usize, work: Work) {
    let Some(endpoint) = inner.endpoints.get(endpoint_index) else {
        return;
    };
    let (queries, prompt): (Vec<Query>, Prompt) = match work {
        Work::Single(d) => {
            let p = prompts::prompt_for(&d.job);
            (vec![d.job], p)
        }
        Work::Edge(batch) => {
            let sessions: std::collections::BTreeSet<&str> =
                batch.iter().map(|d| d.session.as_str()).collect();
            inner.metrics.batch_sessions.observe(sessions.len() as f64);
            inner.metrics.batch_pairs.observe(batch.len() as f64);
            let pairs: Vec<(String, String)> = batch
                .iter()
                .filter_map(|d| match &d.job {
                    Query::Relation { object1, object2 } => {
                        Some((object1.clone(), object2.clone()))
                    }
                    _ => None,
                })
                .collect();
            let qs = batch.into_iter().map(|d| d.job).collect();
            (qs, prompts::edge_prompt(&pairs))
        }
    };
    let deadline = {
        let st = lock(&inner.state);
        queries
            .iter()
            .filter_map(|q| st.flights.get(q).map(|f| f.deadline))
            .max()
            .unwrap_or_else(Instant::now)
    };
    let is_edge = queries.len() > 1 || matches!(queries.first(), Some(Query::Relation { .. }));
    let parse = |content: &str| -> Result<Vec<Reply>, String> {
        if is_edge {
            prompts::parse_edge_reply(content, queries.len())
                .map(|v| v.into_iter().map(Reply::Relation).collect())
                .map_err(|e| e.to_string())
        } else {
            match queries.first() {
                Some(q) => prompts::parse_reply(q, content)
                    .map(|r| vec![r])
                    .map_err(|e| e.to_string()),
                None => Err("no question".to_string()),
            }
        }
    };
    let key = exact_key(&endpoint.cfg.model, &prompt);
    let cached = lock(&inner.state).exact.get(&key);
    inner.count_cache("exact", if cached.is_some() { "hit" } else { "miss" });
    let mut release = Release::Neutral;
    let replies = match cached.map(|c| parse(&c)) {
        Some(Ok(r)) => Ok(r),
        _ => {
            let max_tokens = if is_edge {
                inner
                    .cfg
                    .max_tokens
                    .saturating_mul(queries.len() as u32)
                    .min(4096)
            } else {
                inner.cfg.max_tokens
            };
            let mut invalid_tries = 0;
            loop {
                match attempt_with_retries(&inner, endpoint, &prompt, max_tokens, deadline).await {
                    Outcome::Content(c) => {
                        release = Release::Success;
                        match parse(&c) {
                            Ok(r) => {
                                lock(&inner.state).exact.insert(key, c);
                                break Ok(r);
                            }
                            Err(why) => {
                                count_request(&inner, endpoint, &prompt, "invalid_reply");
                                invalid_tries += 1;
                                if invalid_tries >= 2 || Instant::now() >= deadline {
                                    break Err(LlmError::InvalidReply(why));
                                }
                            }
                        }
                    }
                    Outcome::Failed(e, endpoint_failed) => {
                        if endpoint_failed {
                            release = Release::Failure;
                        }
                        break Err(e);
                    }
                }
            }
        }
    };
    release_slot(&inner, endpoint_index, release);
    match replies {
        Ok(rs) => {
            for (q, r) in queries.iter().zip(rs) {
                inner.resolve(q, Ok(r));
            }
        }
        Err(e) => {
            for q in &queries {
                inner.resolve(q, Err(e.clone()));
            }
        }
    }
}

fn count_request(inner: &Inner, endpoint: &Endpoint, prompt: &Prompt, outcome: &'static str) {
    inner
        .metrics
        .requests
        .get_or_create(&RequestLabels {
            endpoint: endpoint.name.clone(),
            template: prompt.template,
            outcome,
        })
        .inc();
}

/// Backoff before retry `n` (from 0): full jitter over an exponential ceiling, or the
/// server's `Retry-After` when it gave one.
fn backoff(cfg: &LlmConfig, n: u32, retry_after: Option<Duration>) -> Duration {
    if let Some(ra) = retry_after {
        return ra.min(Duration::from_millis(cfg.retry_max_ms.max(1)));
    }
    let ceiling_ms = cfg
        .retry_base_ms
        .saturating_mul(1u64 << n.min(16))
        .min(cfg.retry_max_ms)
        .max(1);
    // Jitter exists to spread clients apart, so it is seeded from the clock on purpose.
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ u64::from(n));
    Duration::from_millis(rng.gen_range(ceiling_ms / 2..=ceiling_ms))
}

/// HTTP attempts until one succeeds, a non-retryable error, the retry budget or the
/// deadline.
async fn attempt_with_retries(
    inner: &Inner,
    endpoint: &Endpoint,
    prompt: &Prompt,
    max_tokens: u32,
    deadline: Instant,
) -> Outcome {
    let mut retries = 0;
    loop {
        let now = Instant::now();
        let Some(remaining) = deadline
            .checked_duration_since(now)
            .filter(|d| !d.is_zero())
        else {
            return Outcome::Failed(LlmError::Deadline, false);
        };
        let timeout = remaining.min(Duration::from_millis(inner.cfg.attempt_timeout_ms));
        endpoint.requests.fetch_add(1, Ordering::Relaxed);
        inner.requests_sent.fetch_add(1, Ordering::Relaxed);
        let started = Instant::now();
        let result: Result<Completion, AttemptError> = tokio::select! {
            r = client::complete(&inner.http, &endpoint.cfg, prompt, max_tokens, timeout) => r,
            _ = inner.shutdown.cancelled() => return Outcome::Failed(LlmError::ShuttingDown, false),
        };
        match result {
            Ok(c) => {
                count_request(inner, endpoint, prompt, "ok");
                inner
                    .metrics
                    .request_seconds
                    .get_or_create(&TemplateLabels {
                        template: prompt.template,
                    })
                    .observe(started.elapsed().as_secs_f64());
                for (direction, n) in [
                    ("prompt", c.prompt_tokens),
                    ("completion", c.completion_tokens),
                ] {
                    inner
                        .metrics
                        .tokens
                        .get_or_create(&TokenLabels {
                            endpoint: endpoint.name.clone(),
                            direction,
                        })
                        .inc_by(n);
                }
                return Outcome::Content(c.content);
            }
            Err(e) => {
                count_request(inner, endpoint, prompt, e.label());
                if e.is_endpoint_failure() {
                    endpoint.failures.fetch_add(1, Ordering::Relaxed);
                }
                tracing::debug!(endpoint = %endpoint.name, error = %e, "LLM attempt failed");
                let failed = e.is_endpoint_failure();
                if !e.retryable() || retries >= inner.cfg.max_retries {
                    return Outcome::Failed(
                        if matches!(e, AttemptError::Timeout(_)) {
                            LlmError::Deadline
                        } else {
                            LlmError::Endpoint(e.to_string())
                        },
                        failed,
                    );
                }
                let wait = backoff(&inner.cfg, retries, e.retry_after());
                if Instant::now() + wait >= deadline {
                    return Outcome::Failed(LlmError::Endpoint(e.to_string()), failed);
                }
                retries += 1;
                inner
                    .metrics
                    .retries
                    .get_or_create(&EndpointLabels {
                        endpoint: endpoint.name.clone(),
                    })
                    .inc();
                tokio::select! {
                    _ = tokio::time::sleep(wait) => {}
                    _ = inner.shutdown.cancelled() => return Outcome::Failed(LlmError::ShuttingDown, false),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_honours_retry_after_and_caps() {
        let cfg = LlmConfig::default();
        assert_eq!(
            backoff(&cfg, 0, Some(Duration::from_secs(2))),
            Duration::from_secs(2)
        );
        assert_eq!(
            backoff(&cfg, 0, Some(Duration::from_secs(600))),
            Duration::from_millis(cfg.retry_max_ms)
        );
        for n in 0..20 {
            let b = backoff(&cfg, n, None);
            assert!(b <= Duration::from_millis(cfg.retry_max_ms), "{b:?}");
            assert!(b >= Duration::from_millis(cfg.retry_base_ms / 2), "{b:?}");
        }
    }
}

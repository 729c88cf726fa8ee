//! The dispatcher: one task that takes questions off the fair queue whenever an endpoint
//! has a free slot, drops those whose deadline passed, merges queued edge pairs (of any
//! session) into one edge prompt of up to `llm.batch_max_pairs`, and runs each request in
//! its own task: exact-prompt cache, HTTP attempts with retries, reply validation (an
//! invalid reply is asked once more), then every question of the request is settled.

use super::super::client::{self, AttemptError};
use super::super::metrics::{
    EndpointLabels, PriorityLabels, RequestLabels, TemplateLabels, TokenLabels,
};
use super::super::prompts::{self, Prompt, TEMPLATE_VERSION};
use super::super::query::{Priority, Query, Reply};
use super::super::queue::Dequeued;
use super::endpoints::{self, Choice, Endpoint, Release};
use super::inflight::lock;
use super::retry::{self, Outcome};
use super::{Inner, LlmError, State};
use std::hash::{Hash, Hasher};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use tokio::time::Instant;

/// What runs as one HTTP request.
enum Work {
    Single(Dequeued<Query>),
    Edge(Vec<Dequeued<Query>>),
}

/// Key of the exact-prompt cache: the rendered prompt, its template version and the model.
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

impl Inner {
    /// Records that `d` leaves the queue at `now`: queue-wait metrics and the session's
    /// dispatch counters.
    fn note_dispatch(&self, st: &mut State, d: &Dequeued<Query>, now: Instant) {
        let waited = st.flights.waited(&d.job, now);
        let labels = PriorityLabels {
            priority: d.priority.as_str(),
        };
        self.metrics
            .queue_wait_seconds
            .get_or_create(&labels)
            .observe(waited.as_secs_f64());
        self.metrics
            .queue_wait_dispatches
            .get_or_create(&labels)
            .observe(d.waited_dispatches as f64);
        st.sessions
            .note_dispatch(&d.session, d.waited_dispatches, waited);
    }

    /// Pops the next request's questions, dropping those whose deadline passed by `now`:
    /// a decision-path question alone, or the first edge pair with up to
    /// `batch_max_pairs - 1` more queued ones. Returns the work (none when nothing live is
    /// queued) and the dropped questions.
    fn next_work(&self, st: &mut State, now: Instant) -> (Option<Work>, Vec<Query>) {
        let mut expired = Vec::new();
        loop {
            let Some(first) = st.queue.pop() else {
                return (None, expired);
            };
            if !st.flights.is_live(&first.job, now) {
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
                if st.flights.is_live(&d.job, now) {
                    self.note_dispatch(st, &d, now);
                    batch.push(d);
                } else {
                    expired.push(d.job);
                }
            }
            return (Some(Work::Edge(batch)), expired);
        }
    }
}

/// Runs until the pool's shutdown token is cancelled, then fails everything still queued
/// with [`LlmError::ShuttingDown`] so no session waits on a pool that is gone.
pub(super) async fn dispatch_loop(inner: Arc<Inner>) {
    loop {
        let now = Instant::now();
        let mut fail_all = Vec::new();
        let mut expired = Vec::new();
        let mut launched = None;
        {
            let mut st = lock(&inner.state);
            if !st.queue.is_empty() {
                match endpoints::choose(&inner.endpoints, now) {
                    Choice::Use(i) => {
                        let (work, exp) = inner.next_work(&mut st, now);
                        expired = exp;
                        match work {
                            Some(w) => launched = Some((i, w)),
                            None => inner.release_slot(i, Release::Neutral),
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

/// The questions of `work` and the one prompt that asks them all.
fn prompt_for(inner: &Inner, work: Work) -> (Vec<Query>, Prompt) {
    match work {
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
    }
}

/// One request on endpoint `endpoint_index` (whose slot the dispatcher took): answered
/// from the exact-prompt cache or by the endpoint, validated, then every question settled
/// and the slot given back.
async fn run_work(inner: Arc<Inner>, endpoint_index: usize, work: Work) {
    let Some(endpoint) = inner.endpoints.get(endpoint_index) else {
        return;
    };
    let (queries, prompt) = prompt_for(&inner, work);
    let deadline = {
        let st = lock(&inner.state);
        queries
            .iter()
            .filter_map(|q| st.flights.deadline(q))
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
    let cached = if inner.cfg.cache_answers {
        let cached = lock(&inner.state).exact.get(&key);
        inner.count_cache("exact", if cached.is_some() { "hit" } else { "miss" });
        cached
    } else {
        None
    };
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
                match request(&inner, endpoint, &prompt, max_tokens, deadline).await {
                    Outcome::Content(c) => {
                        release = Release::Success;
                        match parse(&c) {
                            Ok(r) => {
                                if inner.cfg.cache_answers {
                                    lock(&inner.state).exact.insert(key, c);
                                }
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
    inner.release_slot(endpoint_index, release);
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

/// HTTP attempts of `prompt` against `endpoint` under the pool's retry policy, each one
/// counted: requests sent, outcome by template, latency and tokens, endpoint failures,
/// retries.
async fn request(
    inner: &Inner,
    endpoint: &Endpoint,
    prompt: &Prompt,
    max_tokens: u32,
    deadline: Instant,
) -> Outcome {
    let attempt = |timeout| {
        endpoint.requests.fetch_add(1, Ordering::Relaxed);
        inner.requests_sent.fetch_add(1, Ordering::Relaxed);
        let started = Instant::now();
        async move {
            match client::complete(&inner.http, &endpoint.cfg, prompt, max_tokens, timeout).await {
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
                    Ok(c.content)
                }
                Err(e) => {
                    count_request(inner, endpoint, prompt, e.label());
                    if e.is_endpoint_failure() {
                        endpoint.failures.fetch_add(1, Ordering::Relaxed);
                    }
                    tracing::debug!(endpoint = %endpoint.name, error = %e, "LLM attempt failed");
                    Err::<String, AttemptError>(e)
                }
            }
        }
    };
    let on_retry = || {
        inner
            .metrics
            .retries
            .get_or_create(&EndpointLabels {
                endpoint: endpoint.name.clone(),
            })
            .inc();
    };
    retry::with_retries(&inner.cfg, deadline, &inner.shutdown, attempt, on_retry).await
}

#[cfg(test)]
mod tests {
    use super::super::super::config::{Dialect, EndpointConfig, LlmConfig};
    use super::super::{LlmPool, Ticket, test_metrics};
    use super::*;
    use std::time::Duration;
    use tokio::sync::Notify;
    use tokio_util::sync::CancellationToken;

    fn relation(a: &str, b: &str) -> Query {
        Query::Relation {
            object1: a.into(),
            object2: b.into(),
        }
    }

    fn distance(object: &str) -> Query {
        Query::ObjectDistance {
            object: object.into(),
            goal: "tv".into(),
        }
    }

    fn submit(pool: &LlmPool, session: &str, q: Query, lifetime_s: u64) -> Ticket {
        pool.submit_with_lifetime(
            session,
            q,
            Arc::new(Notify::new()),
            Some(Duration::from_secs(lifetime_s)),
        )
    }

    fn jobs(work: &Work) -> Vec<Query> {
        match work {
            Work::Single(d) => vec![d.job.clone()],
            Work::Edge(b) => b.iter().map(|d| d.job.clone()).collect(),
        }
    }

    #[test]
    fn decision_questions_go_alone_and_edge_pairs_of_all_sessions_are_merged() {
        let pool = LlmPool::idle(LlmConfig {
            batch_max_pairs: 2,
            ..LlmConfig::default()
        });
        submit(&pool, "a", relation("chair", "table"), 60);
        submit(&pool, "b", relation("bed", "pillow"), 60);
        submit(&pool, "c", relation("sofa", "tv"), 60);
        submit(&pool, "c", distance("sofa"), 60);
        let inner = &pool.inner;
        let now = Instant::now();
        let mut st = lock(&inner.state);
        let (work, expired) = inner.next_work(&mut st, now);
        assert!(expired.is_empty());
        let work = work.expect("work");
        assert!(matches!(work, Work::Single(_)), "decision path first");
        assert_eq!(jobs(&work), [distance("sofa")]);
        let (work, _) = inner.next_work(&mut st, now);
        let work = work.expect("work");
        assert!(matches!(work, Work::Edge(_)));
        assert_eq!(
            jobs(&work),
            [relation("chair", "table"), relation("bed", "pillow")],
            "two sessions' pairs in one prompt, up to batch_max_pairs"
        );
        let (work, _) = inner.next_work(&mut st, now);
        assert_eq!(jobs(&work.expect("work")), [relation("sofa", "tv")]);
        assert!(inner.next_work(&mut st, now).0.is_none());
        assert_eq!(st.sessions.get("c").dispatched, 2);
        assert_eq!(st.sessions.get("a").dispatched, 1);
    }

    #[test]
    fn questions_past_their_deadline_are_dropped_not_sent() {
        let pool = LlmPool::idle(LlmConfig::default());
        submit(&pool, "a", relation("chair", "table"), 1);
        submit(&pool, "b", relation("bed", "pillow"), 100);
        submit(&pool, "a", relation("sofa", "tv"), 1);
        submit(&pool, "b", distance("sofa"), 1);
        let inner = &pool.inner;
        let later = Instant::now() + Duration::from_secs(10);
        let mut st = lock(&inner.state);
        let (work, expired) = inner.next_work(&mut st, later);
        assert_eq!(jobs(&work.expect("work")), [relation("bed", "pillow")]);
        assert_eq!(
            expired,
            [
                distance("sofa"),
                relation("chair", "table"),
                relation("sofa", "tv")
            ]
        );
        assert_eq!(st.sessions.get("a").dispatched, 0);
    }

    #[test]
    fn the_exact_cache_key_covers_model_and_prompt() {
        let p = prompts::edge_prompt(&[("bed".into(), "pillow".into())]);
        let q = prompts::edge_prompt(&[("bed".into(), "lamp".into())]);
        assert_eq!(exact_key("m", &p), exact_key("m", &p));
        assert_ne!(exact_key("m", &p), exact_key("other", &p));
        assert_ne!(exact_key("m", &p), exact_key("m", &q));
    }

    fn endpoint(max_concurrent: usize) -> EndpointConfig {
        EndpointConfig {
            name: Some("never".into()),
            base_url: "http://127.0.0.1:1/v1".into(),
            model: "m".into(),
            api_key: None,
            dialect: Dialect::None,
            max_concurrent,
        }
    }

    async fn outcome(t: &Ticket, notify: &Notify) -> Result<Reply, LlmError> {
        loop {
            if let Some(r) = t.result() {
                return r;
            }
            notify.notified().await;
        }
    }

    #[tokio::test]
    async fn without_an_admissible_endpoint_questions_fail_at_once_as_breaker_open() {
        let pool = LlmPool::start(
            LlmConfig::default(),
            test_metrics(),
            CancellationToken::new(),
        );
        let notify = Arc::new(Notify::new());
        let t = pool.submit("a", distance("sofa"), notify.clone());
        assert_eq!(outcome(&t, &notify).await, Err(LlmError::BreakerOpen));
        assert_eq!(pool.requests_sent(), 0);
        assert_eq!(pool.session_stats("a").failed, 1);
    }

    #[tokio::test]
    async fn shutdown_fails_what_is_still_queued() {
        // An endpoint with no slot at all: the questions stay queued, nothing is sent.
        let shutdown = CancellationToken::new();
        let cfg = LlmConfig {
            endpoints: vec![endpoint(0)],
            ..LlmConfig::default()
        };
        let pool = LlmPool::start(cfg, test_metrics(), shutdown.clone());
        let notify = Arc::new(Notify::new());
        let tickets: Vec<Ticket> = ["sofa", "bed"]
            .into_iter()
            .map(|o| pool.submit("a", distance(o), notify.clone()))
            .collect();
        assert_eq!(pool.status().queue.decision, 2, "waiting for a slot");
        shutdown.cancel();
        for t in &tickets {
            assert_eq!(outcome(t, &notify).await, Err(LlmError::ShuttingDown));
        }
        assert_eq!(pool.requests_sent(), 0);
        assert_eq!(pool.status().queue.decision, 0);
    }
}

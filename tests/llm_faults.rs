//! The LLM pool's failure handling against a fault-injection endpoint: a small
//! OpenAI-compatible HTTP server (named as a fake; it exists only to produce the failures a
//! real server produces rarely and on no schedule): 429 with `Retry-After`, 500s, invalid
//! JSON, and edge replies held until the test releases them. The happy path against a real
//! model is in `tests/llm.rs`; the exact waits of the retry policy are unit-tested on a
//! paused clock in `src/llm/pool/retry.rs`.
//!
//! Nothing here sleeps or reads a clock: answers are awaited through the tickets' `Notify`,
//! and the held edge replies make the order of requests the test's.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};
use sgnav::llm::{Dialect, EndpointConfig, LlmConfig, LlmError, LlmPool, Query, Reply, Ticket};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use tokio::sync::{Notify, Semaphore};
use tokio_util::sync::CancellationToken;

#[derive(Clone, Copy)]
enum Script {
    /// 429 with `Retry-After: {0}` (seconds) on the first call, then a valid reply.
    RateLimitOnce(u64),
    /// Always 500.
    AlwaysFail,
    /// Always prose without JSON.
    Garbage,
    /// Answers edge prompts with "near" for every pair, recording pairs per request; each
    /// reply waits for a permit of `release`, and each arrival is announced on `arrived`.
    HeldEdges,
}

#[derive(Clone)]
struct FaultInjectionLlm {
    script: Script,
    calls: Arc<AtomicUsize>,
    pairs_per_request: Arc<std::sync::Mutex<Vec<usize>>>,
    arrived: tokio::sync::mpsc::UnboundedSender<usize>,
    release: Arc<Semaphore>,
}

async fn chat(State(s): State<FaultInjectionLlm>, axum::Json(body): axum::Json<Value>) -> Response {
    let n = s.calls.fetch_add(1, Ordering::SeqCst);
    let reply = |content: &str| {
        axum::Json(json!({
            "choices": [{"message": {"role": "assistant", "content": content}}],
            "usage": {"prompt_tokens": 10, "completion_tokens": 5}
        }))
        .into_response()
    };
    match s.script {
        Script::RateLimitOnce(retry_after_s) if n == 0 => (
            StatusCode::TOO_MANY_REQUESTS,
            [("retry-after", retry_after_s.to_string())],
            "slow down",
        )
            .into_response(),
        Script::RateLimitOnce(_) => {
            assert_eq!(body["response_format"]["type"], "json_object");
            reply("```json\n{\"distance\": 1.5, \"reason\": \"close\"}\n```")
        }
        Script::AlwaysFail => (StatusCode::INTERNAL_SERVER_ERROR, "boom").into_response(),
        Script::Garbage => reply("I think they are pretty close to each other."),
        Script::HeldEdges => {
            let n = body["response_format"]["schema"]["properties"]["relationships"]["minItems"]
                .as_u64()
                .unwrap_or(0) as usize;
            s.pairs_per_request.lock().expect("lock").push(n);
            let _ = s.arrived.send(n);
            let permit = s.release.acquire().await.expect("release semaphore");
            permit.forget();
            reply(&json!({"relationships": vec!["near"; n]}).to_string())
        }
    }
}

async fn fake(script: Script) -> (String, Arc<AtomicUsize>) {
    let f = fake_recording(script).await;
    (f.url, f.calls)
}

/// A running fault-injection endpoint and what it recorded.
struct Fake {
    url: String,
    calls: Arc<AtomicUsize>,
    pairs_per_request: Arc<std::sync::Mutex<Vec<usize>>>,
    /// Pairs of each request, as it arrives (held-edges script).
    arrived: tokio::sync::mpsc::UnboundedReceiver<usize>,
    /// One permit lets one held reply go (held-edges script).
    release: Arc<Semaphore>,
}

async fn fake_recording(script: Script) -> Fake {
    let calls = Arc::new(AtomicUsize::new(0));
    let pairs = Arc::new(std::sync::Mutex::new(Vec::new()));
    let (arrived_tx, arrived) = tokio::sync::mpsc::unbounded_channel();
    let release = Arc::new(Semaphore::new(0));
    let app = axum::Router::new()
        .route("/v1/chat/completions", axum::routing::post(chat))
        .with_state(FaultInjectionLlm {
            script,
            calls: calls.clone(),
            pairs_per_request: pairs.clone(),
            arrived: arrived_tx,
            release: release.clone(),
        });
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(async move { axum::serve(listener, app).await });
    Fake {
        url: format!("http://{addr}/v1"),
        calls,
        pairs_per_request: pairs,
        arrived,
        release,
    }
}

fn pool(base_url: String, max_retries: u32) -> LlmPool {
    pool_with(base_url, max_retries, |_| {})
}

fn pool_with(base_url: String, max_retries: u32, tweak: impl FnOnce(&mut LlmConfig)) -> LlmPool {
    let mut cfg = LlmConfig {
        endpoints: vec![EndpointConfig {
            name: Some("fake".into()),
            base_url,
            model: "m".into(),
            api_key: None,
            dialect: Dialect::JsonObject,
            max_concurrent: 1,
        }],
        breaker_failures: 2,
        breaker_cooldown_ms: 60_000,
        retry_base_ms: 10,
        retry_max_ms: 2_000,
        max_retries,
        ..LlmConfig::default()
    };
    tweak(&mut cfg);
    let mut registry = prometheus_client::registry::Registry::default();
    let metrics = sgnav::llm::LlmMetrics::register(&mut registry);
    LlmPool::start(cfg, metrics, CancellationToken::new())
}

fn question(object: &str) -> Query {
    Query::ObjectDistance {
        object: object.into(),
        goal: "tv".into(),
    }
}

async fn answer(pool: &LlmPool, q: Query) -> Result<Reply, LlmError> {
    answer_for(pool, "s1", q).await
}

async fn answer_for(pool: &LlmPool, session: &str, q: Query) -> Result<Reply, LlmError> {
    let notify = Arc::new(Notify::new());
    let ticket = pool.submit(session, q, notify.clone());
    outcome(&ticket, &notify).await
}

/// Waits for the ticket's outcome. The pool fills a ticket before it notifies, and a
/// `Notify` keeps a wake-up that comes before the wait, so none is missed.
async fn outcome(ticket: &Ticket, notify: &Notify) -> Result<Reply, LlmError> {
    loop {
        if let Some(r) = ticket.result() {
            return r;
        }
        notify.notified().await;
    }
}

#[tokio::test]
async fn retries_a_429_and_repairs_the_reply() {
    let (url, calls) = fake(Script::RateLimitOnce(1)).await;
    let cfg_pool = pool(url, 1);
    let r = answer(&cfg_pool, question("sofa")).await;
    assert_eq!(
        r,
        Ok(Reply::Distance {
            distance_m: 1.5,
            reason: "close".into()
        })
    );
    assert_eq!(calls.load(Ordering::SeqCst), 2, "one retry");
    // The same question again is a cache hit: no third call.
    assert!(answer(&cfg_pool, question("sofa")).await.is_ok());
    assert_eq!(calls.load(Ordering::SeqCst), 2);
    assert_eq!(cfg_pool.status().caches.category.hits, 1);
}

#[tokio::test]
async fn a_retry_after_beyond_the_deadline_is_not_waited_for() {
    // With the server's 30 s the retry would end after the question's 10 s deadline, so
    // the pool gives up at once; had it ignored Retry-After, its 10 ms backoff would have
    // retried and been answered.
    let (url, calls) = fake(Script::RateLimitOnce(30)).await;
    let p = pool_with(url, 3, |c| {
        c.request_deadline_ms = 10_000;
        c.retry_max_ms = 60_000;
    });
    let r = answer(&p, question("sofa")).await;
    assert!(
        matches!(&r, Err(LlmError::Endpoint(m)) if m.contains("429")),
        "{r:?}"
    );
    assert_eq!(calls.load(Ordering::SeqCst), 1, "no retry");
}

#[tokio::test]
async fn the_breaker_opens_and_fails_fast() {
    let (url, calls) = fake(Script::AlwaysFail).await;
    let p = pool(url, 0);
    for object in ["a", "b"] {
        assert!(matches!(
            answer(&p, question(object)).await,
            Err(LlmError::Endpoint(_))
        ));
    }
    assert_eq!(p.status().endpoints[0].breaker, "open");
    assert_eq!(answer(&p, question("c")).await, Err(LlmError::BreakerOpen));
    assert_eq!(
        calls.load(Ordering::SeqCst),
        2,
        "an open breaker sends nothing"
    );
}

#[tokio::test]
async fn an_invalid_reply_is_retried_once_then_not_asked_again() {
    let (url, calls) = fake(Script::Garbage).await;
    let p = pool(url, 0);
    assert!(matches!(
        answer(&p, question("lamp")).await,
        Err(LlmError::InvalidReply(_))
    ));
    assert_eq!(
        calls.load(Ordering::SeqCst),
        2,
        "one retry of an invalid reply"
    );
    assert_eq!(
        answer(&p, question("lamp")).await,
        Err(LlmError::Unanswerable)
    );
    assert_eq!(calls.load(Ordering::SeqCst), 2);
    assert_eq!(
        p.status().endpoints[0].breaker,
        "closed",
        "bad answers are not outages"
    );
}

fn relation(a: &str, b: &str) -> Query {
    Query::Relation {
        object1: a.into(),
        object2: b.into(),
    }
}

#[tokio::test]
async fn queued_pairs_of_several_sessions_share_one_prompt_and_identical_ones_one_flight() {
    let mut fake = fake_recording(Script::HeldEdges).await;
    let p = pool(fake.url.clone(), 0);
    let notify = Arc::new(Notify::new());
    // The first pair occupies the only slot: its request is held at the endpoint.
    let first = p.submit("robot-a", relation("chair", "table"), notify.clone());
    assert_eq!(
        fake.arrived.recv().await,
        Some(1),
        "the first request, one pair"
    );
    // What arrives meanwhile waits and is merged; the duplicate joins its flight.
    let waiting: Vec<Ticket> = [
        ("robot-a", relation("sofa", "tv")),
        ("robot-b", relation("bed", "pillow")),
        ("robot-c", relation("bed", "pillow")),
    ]
    .into_iter()
    .map(|(session, q)| p.submit(session, q, notify.clone()))
    .collect();
    assert_eq!(p.status().queue.edge, 2, "two distinct pairs queued");
    fake.release.add_permits(1);
    assert_eq!(
        fake.arrived.recv().await,
        Some(2),
        "two sessions' pairs in one prompt, the duplicate pair asked once"
    );
    fake.release.add_permits(1);
    for t in std::iter::once(&first).chain(&waiting) {
        assert_eq!(
            outcome(t, &notify).await,
            Ok(Reply::Relation(Some("near".into())))
        );
    }
    assert_eq!(fake.calls.load(Ordering::SeqCst), 2);
    assert_eq!(*fake.pairs_per_request.lock().expect("lock"), vec![1, 2]);
    let status = p.status();
    let joined: u64 = status
        .sessions
        .iter()
        .map(|s| s.stats.joined_in_flight)
        .sum();
    assert_eq!(joined, 1);
}

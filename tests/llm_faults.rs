//! The LLM pool's failure handling against a fault-injection endpoint: a small
//! OpenAI-compatible HTTP server (named as a fake; it exists only to produce the failures a
//! real server produces rarely and on no schedule): 429 with `Retry-After`, 500s, invalid
//! JSON. The happy path against a real model is in `tests/llm.rs`.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};
use sgnav::llm::{Dialect, EndpointConfig, LlmConfig, LlmError, LlmPool, Query, Reply};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;
use tokio::sync::Notify;
use tokio_util::sync::CancellationToken;

#[derive(Clone, Copy)]
enum Script {
    /// 429 with `Retry-After: 1` on the first call, then a valid reply.
    RateLimitOnce,
    /// Always 500.
    AlwaysFail,
    /// Always prose without JSON.
    Garbage,
    /// Answers edge prompts with "near" for every pair, slowly, recording pairs per request.
    SlowEdges,
}

#[derive(Clone)]
struct FaultInjectionLlm {
    script: Script,
    calls: Arc<AtomicUsize>,
    pairs_per_request: Arc<std::sync::Mutex<Vec<usize>>>,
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
        Script::RateLimitOnce if n == 0 => (
            StatusCode::TOO_MANY_REQUESTS,
            [("retry-after", "1")],
            "slow down",
        )
            .into_response(),
        Script::RateLimitOnce => {
            assert_eq!(body["response_format"]["type"], "json_object");
            reply("```json\n{\"distance\": 1.5, \"reason\": \"close\"}\n```")
        }
        Script::AlwaysFail => (StatusCode::INTERNAL_SERVER_ERROR, "boom").into_response(),
        Script::Garbage => reply("I think they are pretty close to each other."),
        Script::SlowEdges => {
            let n = body["response_format"]["schema"]["properties"]["relationships"]["minItems"]
                .as_u64()
                .unwrap_or(0) as usize;
            s.pairs_per_request.lock().expect("lock").push(n);
            tokio::time::sleep(Duration::from_millis(300)).await;
            reply(&json!({"relationships": vec!["near"; n]}).to_string())
        }
    }
}

async fn fake(script: Script) -> (String, Arc<AtomicUsize>) {
    let (url, calls, _) = fake_recording(script).await;
    (url, calls)
}

async fn fake_recording(
    script: Script,
) -> (String, Arc<AtomicUsize>, Arc<std::sync::Mutex<Vec<usize>>>) {
    let calls = Arc::new(AtomicUsize::new(0));
    let pairs = Arc::new(std::sync::Mutex::new(Vec::new()));
    let app = axum::Router::new()
        .route("/v1/chat/completions", axum::routing::post(chat))
        .with_state(FaultInjectionLlm {
            script,
            calls: calls.clone(),
            pairs_per_request: pairs.clone(),
        });
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(async move { axum::serve(listener, app).await });
    (format!("http://{addr}/v1"), calls, pairs)
}

fn pool(base_url: String, max_retries: u32) -> LlmPool {
    let cfg = LlmConfig {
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
    for _ in 0..100 {
        if let Some(r) = ticket.result() {
            return r;
        }
        let _ = tokio::time::timeout(Duration::from_millis(100), notify.notified()).await;
    }
    panic!("no answer within 10 s");
}

#[tokio::test]
async fn retries_a_429_after_retry_after_and_repairs_the_reply() {
    let (url, calls) = fake(Script::RateLimitOnce).await;
    let cfg_pool = pool(url, 1);
    let started = std::time::Instant::now();
    let r = answer(&cfg_pool, question("sofa")).await;
    assert_eq!(
        r,
        Ok(Reply::Distance {
            distance_m: 1.5,
            reason: "close".into()
        })
    );
    assert_eq!(calls.load(Ordering::SeqCst), 2, "one retry");
    assert!(
        started.elapsed() >= Duration::from_millis(900),
        "Retry-After: 1 was not honoured"
    );
    // The same question again is a cache hit: no third call.
    assert!(answer(&cfg_pool, question("sofa")).await.is_ok());
    assert_eq!(calls.load(Ordering::SeqCst), 2);
    assert_eq!(cfg_pool.status().caches.category.hits, 1);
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
    let (url, calls, pairs) = fake_recording(Script::SlowEdges).await;
    let p = pool(url, 0);
    // The first pair occupies the only slot; what arrives meanwhile waits and is merged.
    let first = tokio::spawn({
        let p = p.clone();
        async move { answer_for(&p, "robot-a", relation("chair", "table")).await }
    });
    tokio::time::sleep(Duration::from_millis(100)).await;
    let waiting = [
        ("robot-a", relation("sofa", "tv")),
        ("robot-b", relation("bed", "pillow")),
        ("robot-c", relation("bed", "pillow")),
    ];
    let handles: Vec<_> = waiting
        .into_iter()
        .map(|(session, q)| {
            let p = p.clone();
            tokio::spawn(async move { answer_for(&p, session, q).await })
        })
        .collect();
    assert_eq!(
        first.await.expect("join"),
        Ok(Reply::Relation(Some("near".into())))
    );
    for h in handles {
        assert_eq!(
            h.await.expect("join"),
            Ok(Reply::Relation(Some("near".into())))
        );
    }
    assert_eq!(calls.load(Ordering::SeqCst), 2);
    assert_eq!(
        *pairs.lock().expect("lock"),
        vec![1, 2],
        "two sessions' pairs in one prompt, the duplicate pair asked once"
    );
    let status = p.status();
    let joined: u64 = status
        .sessions
        .iter()
        .map(|s| s.stats.joined_in_flight)
        .sum();
    assert_eq!(joined, 1);
}

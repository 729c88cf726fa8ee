//! A stand-in OpenAI-compatible endpoint for tests that need LLM traffic but not a model
//! (the dashboard's fleet view plots the pool's queue, latency, breakers and per-session
//! dispatches): `POST /v1/chat/completions` answers every request with the smallest reply
//! that satisfies the JSON schema the request carries (`response_format.schema`, the
//! `json_object` dialect, or `response_format.json_schema.schema`). The real-model path is
//! `tests/llm.rs`; failures are `tests/llm_faults.rs`.

use axum::response::{IntoResponse, Response};
use serde_json::{Map, Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A value that satisfies `schema` (the subset of JSON Schema the prompts use): the first
/// `enum` choice, objects with every property, arrays of `minItems` (at least one),
/// numbers within `minimum`/`maximum`.
pub fn instance(schema: &Value) -> Value {
    instance_as(schema, Answers::First)
}

/// Which valid reply a stub gives: two stubs that answer differently let a test tell
/// whether a session asked its LLM again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answers {
    /// The first `enum` choice, numbers in the middle of their range.
    First,
    /// The last `enum` choice, numbers three quarters up their range (or larger).
    Last,
}

/// [`instance`], answering as `answers` says.
pub fn instance_as(schema: &Value, answers: Answers) -> Value {
    let choices = schema["enum"].as_array();
    let pick = match answers {
        Answers::First => choices.and_then(|a| a.first()),
        Answers::Last => choices.and_then(|a| a.last()),
    };
    if let Some(choice) = pick {
        return choice.clone();
    }
    match schema["type"].as_str() {
        Some("object") => {
            let mut out = Map::new();
            if let Some(props) = schema["properties"].as_object() {
                for (name, sub) in props {
                    out.insert(name.clone(), instance_as(sub, answers));
                }
            }
            Value::Object(out)
        }
        Some("array") => {
            let n = schema["minItems"].as_u64().unwrap_or(1).max(1);
            Value::Array(
                (0..n)
                    .map(|_| instance_as(&schema["items"], answers))
                    .collect(),
            )
        }
        Some("number") | Some("integer") => {
            let lo = schema["minimum"].as_f64();
            let hi = schema["maximum"].as_f64();
            let v = match (lo, hi, answers) {
                (Some(lo), Some(hi), Answers::First) => (lo + hi) / 2.0,
                (Some(lo), Some(hi), Answers::Last) => lo + 0.75 * (hi - lo),
                (Some(lo), None, Answers::First) => lo + 1.0,
                (Some(lo), None, Answers::Last) => lo + 4.0,
                (None, Some(hi), Answers::First) => hi.min(1.5),
                (None, Some(hi), Answers::Last) => hi.min(4.0),
                (None, None, Answers::First) => 1.5,
                (None, None, Answers::Last) => 4.0,
            };
            if schema["type"] == "integer" {
                json!(v.round() as i64)
            } else {
                json!(v)
            }
        }
        Some("boolean") => json!(true),
        _ => json!("near"),
    }
}

/// A running stub: its base URL (for `llm.endpoints[].base_url`) and how many requests
/// it has answered.
pub struct LlmStub {
    pub base_url: String,
    pub requests: Arc<AtomicU64>,
}

impl LlmStub {
    pub fn answered(&self) -> u64 {
        self.requests.load(Ordering::SeqCst)
    }
}

pub async fn start() -> LlmStub {
    start_answering(Answers::First).await
}

/// A stub that answers as `answers` says.
pub async fn start_answering(answers: Answers) -> LlmStub {
    let requests = Arc::new(AtomicU64::new(0));
    let counter = requests.clone();
    let app = axum::Router::new().route(
        "/v1/chat/completions",
        axum::routing::post(move |axum::Json(body): axum::Json<Value>| {
            let counter = counter.clone();
            async move {
                counter.fetch_add(1, Ordering::SeqCst);
                let format = &body["response_format"];
                let schema = if format["schema"].is_object() {
                    &format["schema"]
                } else {
                    &format["json_schema"]["schema"]
                };
                let content = instance_as(schema, answers).to_string();
                let reply: Response = axum::Json(json!({
                    "choices": [{"message": {"role": "assistant", "content": content}}],
                    "usage": {"prompt_tokens": 10, "completion_tokens": 5}
                }))
                .into_response();
                reply
            }
        }),
    );
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind the LLM stub");
    let addr = listener.local_addr().expect("stub address");
    tokio::spawn(async move { axum::serve(listener, app).await });
    LlmStub {
        base_url: format!("http://{addr}/v1"),
        requests,
    }
}

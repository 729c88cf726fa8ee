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
    if let Some(first) = schema["enum"].as_array().and_then(|a| a.first()) {
        return first.clone();
    }
    match schema["type"].as_str() {
        Some("object") => {
            let mut out = Map::new();
            if let Some(props) = schema["properties"].as_object() {
                for (name, sub) in props {
                    out.insert(name.clone(), instance(sub));
                }
            }
            Value::Object(out)
        }
        Some("array") => {
            let n = schema["minItems"].as_u64().unwrap_or(1).max(1);
            Value::Array((0..n).map(|_| instance(&schema["items"])).collect())
        }
        Some("number") | Some("integer") => {
            let lo = schema["minimum"].as_f64();
            let hi = schema["maximum"].as_f64();
            let v = match (lo, hi) {
                (Some(lo), Some(hi)) => (lo + hi) / 2.0,
                (Some(lo), None) => lo + 1.0,
                (None, Some(hi)) => hi.min(1.5),
                (None, None) => 1.5,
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
                let content = instance(schema).to_string();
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

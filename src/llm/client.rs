//! One HTTP attempt against an OpenAI-compatible `POST /chat/completions`, with the
//! endpoint's structured-output dialect. Retrying, deadlines and breakers are the pool's.

use super::config::{Dialect, EndpointConfig};
use super::prompts::Prompt;
use serde_json::{Value, json};
use std::time::Duration;

/// What one successful attempt returned.
#[derive(Debug, Clone)]
pub struct Completion {
    pub content: String,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
}

/// Why an attempt failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AttemptError {
    #[error("HTTP {status}: {body}")]
    Status {
        status: u16,
        retry_after: Option<Duration>,
        body: String,
    },
    #[error("connection failed: {0}")]
    Connect(String),
    #[error("timed out after {0:?}")]
    Timeout(Duration),
    #[error("malformed completion: {0}")]
    Malformed(String),
}

impl AttemptError {
    /// Worth another try within the deadline: overload (429, 503) and connection errors.
    pub fn retryable(&self) -> bool {
        match self {
            Self::Status { status, .. } => matches!(status, 429 | 503),
            Self::Connect(_) => true,
            Self::Timeout(_) | Self::Malformed(_) => false,
        }
    }

    /// Counts against the endpoint's health (not a bad answer from a healthy server).
    pub fn is_endpoint_failure(&self) -> bool {
        match self {
            Self::Status { status, .. } => *status >= 500 || *status == 429,
            Self::Connect(_) | Self::Timeout(_) => true,
            Self::Malformed(_) => false,
        }
    }

    pub fn retry_after(&self) -> Option<Duration> {
        match self {
            Self::Status { retry_after, .. } => *retry_after,
            _ => None,
        }
    }

    /// A short label for metrics.
    pub fn label(&self) -> &'static str {
        match self {
            Self::Status { status: 429, .. } => "http_429",
            Self::Status { status, .. } if *status >= 500 => "http_5xx",
            Self::Status { .. } => "http_4xx",
            Self::Connect(_) => "connect",
            Self::Timeout(_) => "timeout",
            Self::Malformed(_) => "malformed",
        }
    }
}

/// The request body for `prompt` in the endpoint's dialect.
pub fn request_body(endpoint: &EndpointConfig, prompt: &Prompt, max_tokens: u32) -> Value {
    let mut body = json!({
        "model": endpoint.model,
        "messages": [
            {"role": "system", "content": prompt.system},
            {"role": "user", "content": prompt.user},
        ],
        "temperature": 0.0,
        "seed": 0,
        "max_tokens": max_tokens,
        "stream": false,
    });
    let format = match endpoint.dialect {
        Dialect::JsonSchema => Some(json!({
            "type": "json_schema",
            "json_schema": {
                "name": prompt.template.replace('.', "_"),
                "schema": prompt.schema,
                "strict": true,
            }
        })),
        Dialect::JsonObject => Some(json!({"type": "json_object", "schema": prompt.schema})),
        Dialect::None => None,
    };
    if let (Some(f), Some(obj)) = (format, body.as_object_mut()) {
        obj.insert("response_format".to_string(), f);
    }
    body
}

/// `Retry-After` in seconds (the HTTP-date form is rare from LLM servers and ignored).
fn parse_retry_after(headers: &reqwest::header::HeaderMap) -> Option<Duration> {
    let v = headers.get(reqwest::header::RETRY_AFTER)?.to_str().ok()?;
    let secs: f64 = v.trim().parse().ok()?;
    (secs.is_finite() && secs >= 0.0).then(|| Duration::from_secs_f64(secs.min(3600.0)))
}

/// Longest error body kept for logs.
const MAX_ERROR_BODY: usize = 300;

/// One attempt, bounded by `timeout`.
pub async fn complete(
    http: &reqwest::Client,
    endpoint: &EndpointConfig,
    prompt: &Prompt,
    max_tokens: u32,
    timeout: Duration,
) -> Result<Completion, AttemptError> {
    let url = format!(
        "{}/chat/completions",
        endpoint.base_url.trim_end_matches('/')
    );
    let mut req = http
        .post(url)
        .timeout(timeout)
        .json(&request_body(endpoint, prompt, max_tokens));
    if let Some(key) = &endpoint.api_key {
        req = req.bearer_auth(key);
    }
    let classify = |e: reqwest::Error| {
        if e.is_timeout() {
            AttemptError::Timeout(timeout)
        } else if e.is_connect() || e.is_request() {
            AttemptError::Connect(e.to_string())
        } else {
            AttemptError::Malformed(e.to_string())
        }
    };
    let resp = req.send().await.map_err(classify)?;
    let status = resp.status();
    if !status.is_success() {
        let retry_after = parse_retry_after(resp.headers());
        let body: String = resp
            .text()
            .await
            .unwrap_or_default()
            .chars()
            .take(MAX_ERROR_BODY)
            .collect();
        return Err(AttemptError::Status {
            status: status.as_u16(),
            retry_after,
            body,
        });
    }
    let v: Value = resp.json().await.map_err(classify)?;
    let content = v
        .pointer("/choices/0/message/content")
        .and_then(Value::as_str)
        .ok_or_else(|| AttemptError::Malformed("no choices[0].message.content".into()))?
        .to_string();
    let tokens = |name: &str| {
        v.pointer(&format!("/usage/{name}"))
            .and_then(Value::as_u64)
            .unwrap_or(0)
    };
    Ok(Completion {
        content,
        prompt_tokens: tokens("prompt_tokens"),
        completion_tokens: tokens("completion_tokens"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::llm::prompts::edge_prompt;

    fn endpoint(dialect: Dialect) -> EndpointConfig {
        EndpointConfig {
            name: None,
            base_url: "http://127.0.0.1:1/v1".into(),
            model: "m".into(),
            api_key: None,
            dialect,
            max_concurrent: 1,
        }
    }

    #[test]
    fn dialects_shape_response_format() {
        let p = edge_prompt(&[("a".into(), "b".into())]);
        let b = request_body(&endpoint(Dialect::JsonSchema), &p, 10);
        assert_eq!(b["response_format"]["type"], "json_schema");
        assert_eq!(b["response_format"]["json_schema"]["name"], "edge_v1");
        let b = request_body(&endpoint(Dialect::JsonObject), &p, 10);
        assert_eq!(b["response_format"]["type"], "json_object");
        assert!(b["response_format"]["schema"].is_object());
        let b = request_body(&endpoint(Dialect::None), &p, 10);
        assert!(b.get("response_format").is_none());
        assert_eq!(b["temperature"], 0.0);
    }

    #[test]
    fn error_classes() {
        let e = AttemptError::Status {
            status: 429,
            retry_after: Some(Duration::from_secs(2)),
            body: String::new(),
        };
        assert!(e.retryable() && e.is_endpoint_failure());
        assert_eq!(e.retry_after(), Some(Duration::from_secs(2)));
        let e = AttemptError::Status {
            status: 400,
            retry_after: None,
            body: String::new(),
        };
        assert!(!e.retryable() && !e.is_endpoint_failure());
        assert!(AttemptError::Connect("x".into()).retryable());
    }
}

//! Configuration of the LLM pool: which OpenAI-compatible endpoints to use, and the limits
//! that keep a slow or broken endpoint from stalling robots.

use serde::{Deserialize, Serialize};

/// How an endpoint is asked for structured output. Servers disagree: OpenAI, vLLM,
/// llama.cpp's `llama-server` and Ollama take `json_schema`; llama-cpp-python's server
/// rejects that and takes `json_object` with a `schema`; anything else gets plain text that
/// we parse and repair. Replies are validated whichever dialect was used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dialect {
    JsonSchema,
    JsonObject,
    None,
}

impl Dialect {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::JsonSchema => "json_schema",
            Self::JsonObject => "json_object",
            Self::None => "none",
        }
    }
}

/// One OpenAI-compatible server (`POST {base_url}/chat/completions`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EndpointConfig {
    /// Name used in metrics and logs; defaults to the base URL.
    #[serde(default)]
    pub name: Option<String>,
    /// For example `http://127.0.0.1:8000/v1`.
    pub base_url: String,
    pub model: String,
    /// Sent as `Authorization: Bearer ...` when set.
    #[serde(default)]
    pub api_key: Option<String>,
    #[serde(default = "default_dialect")]
    pub dialect: Dialect,
    /// Requests in flight to this endpoint at once.
    #[serde(default = "default_max_concurrent")]
    pub max_concurrent: usize,
}

fn default_dialect() -> Dialect {
    Dialect::JsonSchema
}

fn default_max_concurrent() -> usize {
    4
}

impl EndpointConfig {
    pub fn display_name(&self) -> String {
        self.name.clone().unwrap_or_else(|| self.base_url.clone())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LlmConfig {
    /// No endpoints: sessions asking for `reasoner: llm` are refused with 422.
    pub endpoints: Vec<EndpointConfig>,
    /// Questions waiting for an endpoint across all sessions; beyond this a question is
    /// answered by the embedded reasoner at once.
    pub queue_capacity: usize,
    /// Questions one session may have waiting; keeps a chatty session from filling the queue.
    pub per_session_queue: usize,
    /// How long a frame's decision waits for decision-path answers before it uses what is
    /// known (the embedded reasoner's answer) and lets the LLM's answer improve later frames.
    pub decision_deadline_ms: u64,
    /// Lifetime of a decision-path question (chain-of-thought steps, room types) in the pool.
    pub request_deadline_ms: u64,
    /// Lifetime of an edge-relation question; edges are not on the decision path.
    pub edge_deadline_ms: u64,
    /// Longest one HTTP attempt may take.
    pub attempt_timeout_ms: u64,
    /// Retries after a 429, a 503 or a connection error (with jittered backoff and
    /// `Retry-After` honoured), within the question's deadline.
    pub max_retries: u32,
    pub retry_base_ms: u64,
    pub retry_max_ms: u64,
    /// Consecutive failures that open an endpoint's circuit breaker.
    pub breaker_failures: u32,
    /// How long an open breaker refuses requests before letting one probe through.
    pub breaker_cooldown_ms: u64,
    /// Object pairs merged into one edge prompt (from one or several sessions).
    pub batch_max_pairs: usize,
    /// Answers kept in each cache.
    pub cache_capacity: usize,
    /// Answer a question from the pool's caches (by question and by exact prompt) when it
    /// was answered before. Off, every question is sent (identical questions in flight
    /// still share one request); `sgnav bench --gpu-host` compares the two.
    pub cache_answers: bool,
    /// Serve decision-path questions (chain-of-thought steps, room types) before edge
    /// questions. Off, the queue serves both classes in arrival order (sessions still take
    /// turns within each); `sgnav bench --gpu-host` compares the two.
    pub prioritize_decisions: bool,
    /// A question that failed is answered by the embedded reasoner for this long before it
    /// is sent again.
    pub retry_failed_after_ms: u64,
    /// Longest a `sync_llm` session's frame waits for all its answers.
    pub sync_timeout_ms: u64,
    /// Longest reply, in tokens, for one question (an edge prompt gets this per pair).
    pub max_tokens: u32,
}

impl Default for LlmConfig {
    fn default() -> Self {
        Self {
            endpoints: Vec::new(),
            queue_capacity: 4096,
            per_session_queue: 256,
            decision_deadline_ms: 300,
            request_deadline_ms: 20_000,
            edge_deadline_ms: 60_000,
            attempt_timeout_ms: 15_000,
            max_retries: 3,
            retry_base_ms: 100,
            retry_max_ms: 5_000,
            breaker_failures: 3,
            breaker_cooldown_ms: 5_000,
            batch_max_pairs: 16,
            cache_capacity: 50_000,
            cache_answers: true,
            prioritize_decisions: true,
            retry_failed_after_ms: 5_000,
            sync_timeout_ms: 300_000,
            max_tokens: 96,
        }
    }
}

impl LlmConfig {
    /// Every problem with the values, so start-up can list them all at once.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        let mut need_positive = |name: &str, v: u64| {
            if v == 0 {
                out.push(format!("llm.{name} must be positive"));
            }
        };
        need_positive("queue_capacity", self.queue_capacity as u64);
        need_positive("per_session_queue", self.per_session_queue as u64);
        need_positive("request_deadline_ms", self.request_deadline_ms);
        need_positive("edge_deadline_ms", self.edge_deadline_ms);
        need_positive("attempt_timeout_ms", self.attempt_timeout_ms);
        need_positive("breaker_failures", self.breaker_failures as u64);
        need_positive("batch_max_pairs", self.batch_max_pairs as u64);
        need_positive("cache_capacity", self.cache_capacity as u64);
        need_positive("sync_timeout_ms", self.sync_timeout_ms);
        need_positive("max_tokens", self.max_tokens as u64);
        for (i, e) in self.endpoints.iter().enumerate() {
            let ok_scheme = e.base_url.starts_with("http://") || e.base_url.starts_with("https://");
            if !ok_scheme || reqwest::Url::parse(&e.base_url).is_err() {
                out.push(format!(
                    "llm.endpoints[{i}].base_url must be an http(s) URL, got {:?}",
                    e.base_url
                ));
            }
            if e.model.trim().is_empty() {
                out.push(format!("llm.endpoints[{i}].model must not be empty"));
            }
            if e.max_concurrent == 0 {
                out.push(format!(
                    "llm.endpoints[{i}].max_concurrent must be positive"
                ));
            }
        }
        out
    }
}

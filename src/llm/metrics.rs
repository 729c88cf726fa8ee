//! The pool's Prometheus families, registered in the service's registry under `sgnav_llm_*`.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RequestLabels {
    pub endpoint: String,
    pub template: &'static str,
    pub outcome: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct EndpointLabels {
    pub endpoint: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct TokenLabels {
    pub endpoint: String,
    pub direction: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct TemplateLabels {
    pub template: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct PriorityLabels {
    pub priority: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct CacheLabels {
    pub cache: &'static str,
    pub result: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct ReasonLabels {
    pub reason: &'static str,
}

#[derive(Clone)]
pub struct LlmMetrics {
    pub requests: Family<RequestLabels, Counter>,
    pub tokens: Family<TokenLabels, Counter>,
    pub request_seconds: Family<TemplateLabels, Histogram>,
    pub retries: Family<EndpointLabels, Counter>,
    pub breaker_state: Family<EndpointLabels, Gauge>,
    pub breaker_opened: Family<EndpointLabels, Counter>,
    pub queue_depth: Family<PriorityLabels, Gauge>,
    pub queue_wait_seconds: Family<PriorityLabels, Histogram>,
    pub queue_wait_dispatches: Family<PriorityLabels, Histogram>,
    pub cache_lookups: Family<CacheLabels, Counter>,
    pub singleflight_joins: Counter,
    pub questions_failed: Family<ReasonLabels, Counter>,
    pub fallbacks: Family<ReasonLabels, Counter>,
    pub stand_in_scores: Counter,
    pub batch_pairs: Histogram,
    pub batch_sessions: Histogram,
}

fn seconds_histogram() -> Histogram {
    // 1 ms .. ~65 s: from a cached-prompt reply to a loaded GPU host's worst case.
    Histogram::new(exponential_buckets(1e-3, 2.0, 17))
}

fn count_histogram() -> Histogram {
    Histogram::new(exponential_buckets(1.0, 2.0, 12))
}

impl LlmMetrics {
    pub fn register(registry: &mut Registry) -> Self {
        let m = Self {
            requests: Family::default(),
            tokens: Family::default(),
            request_seconds: Family::new_with_constructor(seconds_histogram as fn() -> Histogram),
            retries: Family::default(),
            breaker_state: Family::default(),
            breaker_opened: Family::default(),
            queue_depth: Family::default(),
            queue_wait_seconds: Family::new_with_constructor(
                seconds_histogram as fn() -> Histogram,
            ),
            queue_wait_dispatches: Family::new_with_constructor(
                count_histogram as fn() -> Histogram,
            ),
            cache_lookups: Family::default(),
            singleflight_joins: Counter::default(),
            questions_failed: Family::default(),
            fallbacks: Family::default(),
            stand_in_scores: Counter::default(),
            batch_pairs: count_histogram(),
            batch_sessions: count_histogram(),
        };
        let r = registry;
        r.register(
            "llm_requests",
            "HTTP requests to LLM endpoints, by template and outcome",
            m.requests.clone(),
        );
        r.register(
            "llm_tokens",
            "Tokens reported by endpoints",
            m.tokens.clone(),
        );
        r.register(
            "llm_request_duration_seconds",
            "Latency of successful LLM requests",
            m.request_seconds.clone(),
        );
        r.register("llm_retries", "Retried LLM attempts", m.retries.clone());
        r.register(
            "llm_breaker_state",
            "Circuit breaker per endpoint: 0 closed, 1 half-open, 2 open",
            m.breaker_state.clone(),
        );
        r.register(
            "llm_breaker_opened",
            "Times an endpoint's breaker opened",
            m.breaker_opened.clone(),
        );
        r.register(
            "llm_queue_depth",
            "Questions waiting for an endpoint",
            m.queue_depth.clone(),
        );
        r.register(
            "llm_queue_wait_seconds",
            "Time questions waited in the queue",
            m.queue_wait_seconds.clone(),
        );
        r.register(
            "llm_queue_wait_dispatches",
            "Questions of any session dispatched while one waited (fairness)",
            m.queue_wait_dispatches.clone(),
        );
        r.register(
            "llm_cache_lookups",
            "Cache lookups: category (question-level) and exact (prompt text)",
            m.cache_lookups.clone(),
        );
        r.register(
            "llm_singleflight_joins",
            "Questions that joined an identical question already in flight",
            m.singleflight_joins.clone(),
        );
        r.register(
            "llm_questions_failed",
            "Questions the pool could not answer, by reason",
            m.questions_failed.clone(),
        );
        r.register(
            "llm_fallbacks",
            "Questions answered by the embedded reasoner because the LLM's failed, by reason",
            m.fallbacks.clone(),
        );
        r.register(
            "llm_stand_in_scores",
            "Subgraph scores decisions took from the embedded reasoner while the LLM's answer was outstanding or failed",
            m.stand_in_scores.clone(),
        );
        r.register(
            "llm_batch_pairs",
            "Object pairs per edge prompt",
            m.batch_pairs.clone(),
        );
        r.register(
            "llm_batch_sessions",
            "Sessions whose pairs were merged into one edge prompt",
            m.batch_sessions.clone(),
        );
        m
    }
}

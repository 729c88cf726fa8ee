//! A **simulated** GPU LLM host, used only by `sgnav bench --gpu-host`: an OpenAI-compatible
//! `POST /v1/chat/completions` that answers every request with JSON valid against the
//! request's schema, after a latency drawn from a published vLLM concurrency sweep
//! (Llama-3.1-8B on one H100). No model runs; the answers' content is arbitrary but
//! schema-valid, so the service parses and uses them like real ones. It exists because no
//! GPU is available here, and it is never part of the service.
//!
//! Latency of a request that arrives while `c` requests are in flight (itself included):
//! `TTFT(c) · m + tokens · TPOT(c)`, where
//! - `TTFT(c)` and `TPOT(c)` are interpolated linearly between the sweep's points
//!   (concurrency 1, 16, 64); past 64 both grow in proportion to `c / 64`, since the sweep's
//!   total throughput has stopped growing there (1,384 tok/s at 16, 1,312 at 64);
//! - `m` is a log-normal factor of mean 1 whose σ = 0.89 gives p99 / mean = 465 / 87, the
//!   sweep's TTFT tail at 64; the same shape is used at every concurrency (the sweep gives
//!   no tail below 64), which is an assumption of this simulator;
//! - `tokens` is the answer's length at 4 characters per token (an approximation of a
//!   BPE tokenizer on short English and JSON).
//!
//! A request's latency is fixed when it arrives: later arrivals do not slow it down, which
//! a real continuous-batching server would do a little.

use axum::extract::State;
use axum::routing::{get, post};
use axum::{Json, Router};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Map, Value, json};
use std::hash::{Hash, Hasher};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;
use tokio::time::Instant;

/// One point of the published sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepPoint {
    pub concurrency: f64,
    pub ttft_ms: f64,
    pub tpot_ms: f64,
}

/// vLLM serving Llama-3.1-8B on one H100 (TTFT and TPOT means at each concurrency).
pub const VLLM_H100_LLAMA31_8B: [SweepPoint; 3] = [
    SweepPoint {
        concurrency: 1.0,
        ttft_ms: 14.0,
        tpot_ms: 6.5,
    },
    SweepPoint {
        concurrency: 16.0,
        ttft_ms: 42.0,
        tpot_ms: 10.9,
    },
    SweepPoint {
        concurrency: 64.0,
        ttft_ms: 87.0,
        tpot_ms: 46.9,
    },
];

/// σ of the log-normal TTFT factor: mean 1 and p99 = 465 / 87 of the mean.
pub const TTFT_TAIL_SIGMA: f64 = 0.89;

/// Characters per output token.
const CHARS_PER_TOKEN: usize = 4;

/// The sweep's knee: past it, more concurrency buys no throughput.
pub const KNEE_CONCURRENCY: usize = 16;

/// Mean TTFT and TPOT in milliseconds at `concurrency` requests in flight.
pub fn mean_latency_ms(concurrency: usize) -> (f64, f64) {
    let sweep = &VLLM_H100_LLAMA31_8B;
    let c = (concurrency.max(1)) as f64;
    let last = sweep[sweep.len() - 1];
    if c >= last.concurrency {
        let k = c / last.concurrency;
        return (last.ttft_ms * k, last.tpot_ms * k);
    }
    for w in sweep.windows(2) {
        let (a, b) = (w[0], w[1]);
        if c <= b.concurrency {
            let t = (c - a.concurrency) / (b.concurrency - a.concurrency);
            return (
                a.ttft_ms + t * (b.ttft_ms - a.ttft_ms),
                a.tpot_ms + t * (b.tpot_ms - a.tpot_ms),
            );
        }
    }
    (last.ttft_ms, last.tpot_ms)
}

/// A standard normal draw (Box–Muller).
fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.r#gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The log-normal factor of mean 1 applied to TTFT.
fn tail_factor(rng: &mut impl Rng) -> f64 {
    let s = TTFT_TAIL_SIGMA;
    (standard_normal(rng) * s - s * s / 2.0).exp()
}

/// Output tokens of an answer.
pub fn tokens_of(content: &str) -> usize {
    content.len().div_ceil(CHARS_PER_TOKEN).max(1)
}

/// A sentence of about the length a model writes as a reason or a question.
const SENTENCE: &str = "From the objects listed, this is the most likely answer in a home.";

/// An instance of `schema` (the subset of JSON Schema the service's prompts use: objects,
/// arrays with min/max items, strings with or without `enum`, numbers, integers,
/// booleans), drawn with `rng`. `key` is the property it fills: a `confidence` is a
/// number in [0, 1], other numbers lie in [0.5, 6] (metres, the prompts' other numbers).
pub fn instance(schema: &Value, key: &str, rng: &mut impl Rng) -> Value {
    let kind = schema
        .get("type")
        .and_then(Value::as_str)
        .unwrap_or("object");
    match kind {
        "object" => {
            let mut out = Map::new();
            if let Some(props) = schema.get("properties").and_then(Value::as_object) {
                for (k, v) in props {
                    out.insert(k.clone(), instance(v, k, rng));
                }
            }
            Value::Object(out)
        }
        "array" => {
            let min = schema.get("minItems").and_then(Value::as_u64).unwrap_or(1);
            let max = schema
                .get("maxItems")
                .and_then(Value::as_u64)
                .unwrap_or(min);
            let n = if min > 0 { min } else { max.min(1) };
            let items = schema.get("items").cloned().unwrap_or(json!({}));
            Value::Array((0..n).map(|_| instance(&items, key, rng)).collect())
        }
        "string" => match schema.get("enum").and_then(Value::as_array) {
            Some(choices) if !choices.is_empty() => {
                choices[rng.gen_range(0..choices.len())].clone()
            }
            _ => Value::String(SENTENCE.to_string()),
        },
        "integer" => json!(rng.gen_range(0..=6)),
        "boolean" => json!(rng.gen_bool(0.5)),
        _ if key == "confidence" => json!((rng.gen_range(0.0..1.0_f64) * 100.0).round() / 100.0),
        _ => json!((rng.gen_range(0.5..6.0_f64) * 10.0).round() / 10.0),
    }
}

/// The schema a request asked for, in either structured-output dialect.
fn requested_schema(body: &Value) -> Option<&Value> {
    let f = body.get("response_format")?;
    f.pointer("/json_schema/schema").or_else(|| f.get("schema"))
}

/// What the host has seen so far.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HostStats {
    pub requests: u64,
    pub output_tokens: u64,
    /// Requests that arrived while more than [`KNEE_CONCURRENCY`] were in flight.
    pub requests_past_knee: u64,
    pub max_in_flight: usize,
    /// Time-weighted mean of the requests in flight since the first arrival.
    pub mean_in_flight: f64,
    /// Mean service time (arrival to reply) in milliseconds.
    pub mean_service_ms: f64,
}

struct Counters {
    rng: ChaCha8Rng,
    in_flight: usize,
    first_arrival: Option<Instant>,
    last_change: Option<Instant>,
    in_flight_ms_integral: f64,
    service_ms_sum: f64,
    stats: HostStats,
}

impl Counters {
    /// Accumulates the in-flight integral up to `now`, then applies `delta`.
    fn change(&mut self, now: Instant, delta: isize) {
        if let Some(last) = self.last_change {
            self.in_flight_ms_integral +=
                self.in_flight as f64 * now.duration_since(last).as_secs_f64() * 1e3;
        }
        self.last_change = Some(now);
        self.first_arrival.get_or_insert(now);
        self.in_flight = self.in_flight.saturating_add_signed(delta);
        self.stats.max_in_flight = self.stats.max_in_flight.max(self.in_flight);
    }
}

/// The simulated host's shared state.
#[derive(Clone)]
pub struct StandInHost {
    counters: Arc<Mutex<Counters>>,
}

impl StandInHost {
    /// A host whose latency draws come from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            counters: Arc::new(Mutex::new(Counters {
                rng: ChaCha8Rng::seed_from_u64(seed),
                in_flight: 0,
                first_arrival: None,
                last_change: None,
                in_flight_ms_integral: 0.0,
                service_ms_sum: 0.0,
                stats: HostStats::default(),
            })),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Counters> {
        self.counters.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The counters so far.
    pub fn stats(&self) -> HostStats {
        let c = self.lock();
        let mut s = c.stats.clone();
        if let (Some(first), Some(last)) = (c.first_arrival, c.last_change) {
            let span_ms = last.duration_since(first).as_secs_f64() * 1e3;
            if span_ms > 0.0 {
                s.mean_in_flight = c.in_flight_ms_integral / span_ms;
            }
        }
        if s.requests > 0 {
            s.mean_service_ms = c.service_ms_sum / s.requests as f64;
        }
        s
    }

    /// The answer to one request body and how long the host takes for it.
    fn answer(&self, body: &Value) -> (String, Duration) {
        let schema = requested_schema(body).cloned().unwrap_or(json!({}));
        // The same prompt gets the same answer (like temperature 0).
        let mut h = std::collections::hash_map::DefaultHasher::new();
        body.get("messages").map(Value::to_string).hash(&mut h);
        let content = instance(&schema, "", &mut ChaCha8Rng::seed_from_u64(h.finish())).to_string();
        let tokens = tokens_of(&content);
        let now = Instant::now();
        let mut c = self.lock();
        c.change(now, 1);
        let (ttft_ms, tpot_ms) = mean_latency_ms(c.in_flight);
        let factor = tail_factor(&mut c.rng);
        c.stats.requests += 1;
        c.stats.output_tokens += tokens as u64;
        if c.in_flight > KNEE_CONCURRENCY {
            c.stats.requests_past_knee += 1;
        }
        let ms = ttft_ms * factor + tokens as f64 * tpot_ms;
        c.service_ms_sum += ms;
        (content, Duration::from_secs_f64(ms / 1e3))
    }

    fn done(&self) {
        self.lock().change(Instant::now(), -1);
    }

    /// The OpenAI-compatible routes.
    pub fn router(&self) -> Router {
        Router::new()
            .route("/v1/chat/completions", post(completions))
            .route(
                "/v1/models",
                get(|| async { Json(json!({"object": "list", "data": [{"id": "stand-in"}]})) }),
            )
            .with_state(self.clone())
    }
}

/// Ends a request's time in flight when its handler ends, also when the client gave up and
/// the handler was dropped mid-wait (a server aborts a request whose client went away).
struct InFlight(StandInHost);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.done();
    }
}

async fn completions(State(host): State<StandInHost>, Json(body): Json<Value>) -> Json<Value> {
    let (content, wait) = host.answer(&body);
    let in_flight = InFlight(host);
    tokio::time::sleep(wait).await;
    drop(in_flight);
    let tokens = tokens_of(&content);
    Json(json!({
        "id": "stand-in",
        "object": "chat.completion",
        "model": body.get("model").cloned().unwrap_or(json!("stand-in")),
        "choices": [{
            "index": 0,
            "message": {"role": "assistant", "content": content},
            "finish_reason": "stop",
        }],
        "usage": {"prompt_tokens": 0, "completion_tokens": tokens, "total_tokens": tokens},
    }))
}

/// A running stand-in host on a loopback port.
pub struct RunningHost {
    pub host: StandInHost,
    /// For example `http://127.0.0.1:40123/v1`.
    pub base_url: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

impl RunningHost {
    pub async fn start(seed: u64) -> anyhow::Result<Self> {
        let host = StandInHost::new(seed);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let app = host.router();
        let task = tokio::spawn(async move {
            let served = axum::serve(listener, app)
                .with_graceful_shutdown(async move {
                    let _ = rx.await;
                })
                .await;
            if let Err(e) = served {
                tracing::warn!(error = %e, "the stand-in LLM host stopped");
            }
        });
        Ok(Self {
            host,
            base_url: format!("http://{addr}/v1"),
            stop: Some(stop),
            task,
        })
    }

    pub async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let _ = (&mut self.task).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::llm::prompts::{edge_prompt, parse_edge_reply, parse_reply, prompt_for};
    use crate::llm::{Dialect, EndpointConfig};

    #[test]
    fn latency_follows_the_sweep_at_its_points_and_between_them() {
        for p in VLLM_H100_LLAMA31_8B {
            assert_eq!(
                mean_latency_ms(p.concurrency as usize),
                (p.ttft_ms, p.tpot_ms)
            );
        }
        let (ttft, tpot) = mean_latency_ms(40);
        assert!((ttft - 64.5).abs() < 1e-9 && (tpot - 28.9).abs() < 1e-9);
        // Past the last point throughput stays put: twice the requests, twice the time.
        assert_eq!(mean_latency_ms(128), (174.0, 93.8));
        assert_eq!(mean_latency_ms(0), mean_latency_ms(1));
    }

    #[test]
    fn the_tail_factor_has_mean_one_and_the_sweeps_p99() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut draws: Vec<f64> = (0..200_000).map(|_| tail_factor(&mut rng)).collect();
        let mean = draws.iter().sum::<f64>() / draws.len() as f64;
        draws.sort_by(f64::total_cmp);
        let p99 = draws[draws.len() * 99 / 100];
        assert!((mean - 1.0).abs() < 0.02, "mean {mean}");
        assert!((p99 - 465.0 / 87.0).abs() < 0.25, "p99 {p99}");
    }

    fn endpoint(base_url: &str, dialect: Dialect) -> EndpointConfig {
        EndpointConfig {
            name: None,
            base_url: base_url.into(),
            model: "stand-in".into(),
            api_key: None,
            dialect,
            max_concurrent: 1,
        }
    }

    #[test]
    fn every_answer_parses_as_the_service_expects() {
        let host = StandInHost::new(1);
        for dialect in [Dialect::JsonSchema, Dialect::JsonObject] {
            let ep = endpoint("http://127.0.0.1:1/v1", dialect);
            for q in crate::fuzzing::fuzz_queries() {
                let body = crate::llm::client::request_body(&ep, &prompt_for(&q), 96);
                let (content, _) = host.answer(&body);
                host.done();
                assert!(parse_reply(&q, &content).is_ok(), "{q:?}: {content}");
            }
            let pairs: Vec<(String, String)> =
                (0..5).map(|i| (format!("a{i}"), format!("b{i}"))).collect();
            let body = crate::llm::client::request_body(&ep, &edge_prompt(&pairs), 96);
            let (content, _) = host.answer(&body);
            host.done();
            let rels = parse_edge_reply(&content, 5).expect("edge reply");
            assert_eq!(rels.len(), 5);
        }
        let s = host.stats();
        assert_eq!((s.requests, s.max_in_flight), (14, 1));
    }

    #[tokio::test(start_paused = true)]
    async fn a_request_abandoned_mid_wait_leaves_the_host() {
        let host = StandInHost::new(5);
        let body = json!({"messages": [{"role": "user", "content": "q"}]});
        let handler = tokio::spawn(completions(State(host.clone()), Json(body)));
        // Let the handler start its wait, then drop it as a disconnect would.
        tokio::task::yield_now().await;
        assert_eq!(host.lock().in_flight, 1);
        handler.abort();
        let _ = handler.await;
        assert_eq!(host.lock().in_flight, 0);
        assert_eq!(host.stats().max_in_flight, 1);
    }

    #[tokio::test]
    async fn answers_come_over_http_after_the_drawn_latency() {
        let running = RunningHost::start(3).await.expect("start");
        let ep = endpoint(&running.base_url, Dialect::JsonSchema);
        let q = crate::fuzzing::fuzz_queries().remove(1);
        let got = crate::llm::client::complete(
            &reqwest::Client::new(),
            &ep,
            &prompt_for(&q),
            96,
            Duration::from_secs(10),
        )
        .await
        .expect("completion");
        assert!(parse_reply(&q, &got.content).is_ok());
        assert_eq!(got.completion_tokens, tokens_of(&got.content) as u64);
        let s = running.host.stats();
        assert_eq!(s.requests, 1);
        assert!(s.mean_service_ms > 0.0);
        running.stop().await;
    }
}

//! Prometheus metrics shared by the API and the session actors.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct OutcomeLabels {
    pub outcome: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct DecisionLabels {
    pub action: &'static str,
    pub mode: &'static str,
    pub policy: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RejectLabels {
    pub problem: &'static str,
    pub transport: &'static str,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct StageLabels {
    pub stage: &'static str,
}

pub struct Metrics {
    registry: Registry,
    pub frames: Family<OutcomeLabels, Counter>,
    pub decisions: Family<DecisionLabels, Counter>,
    pub rejected: Family<RejectLabels, Counter>,
    pub stage_seconds: Family<StageLabels, Histogram>,
    pub active_sessions: Gauge,
    pub sessions_created: Counter,
    pub sessions_closed: Family<OutcomeLabels, Counter>,
    pub actor_panics: Counter,
    /// Sessions rebuilt from the store.
    pub restored_sessions: Counter,
    /// Replayed decisions that differed (timings aside) from the stored ones.
    pub restore_divergences: Counter,
    /// Restores that started from a stored snapshot instead of the first frame.
    pub restored_from_snapshots: Counter,
    pub closed_sessions_rebuilt: Counter,
    /// Stored snapshots a restore could not use (another format or configuration): the
    /// session was replayed from its first frame instead.
    pub snapshot_fallbacks: Counter,
    /// The session store's writer (`sgnav_storage_*`).
    pub storage: crate::storage::StorageStats,
    /// The shared LLM pool's families (`sgnav_llm_*`).
    pub llm: crate::llm::LlmMetrics,
    /// The compute pool's families (`sgnav_compute_*`).
    pub compute: crate::compute::ComputeStats,
}

fn stage_histogram() -> Histogram {
    // 50 µs .. ~1.6 s: frame stages live in the sub-millisecond to tens-of-ms range.
    Histogram::new(exponential_buckets(5e-5, 2.0, 16))
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

impl Metrics {
    pub fn new() -> Self {
        let mut registry = Registry::with_prefix("sgnav");
        let frames = Family::<OutcomeLabels, Counter>::default();
        let decisions = Family::<DecisionLabels, Counter>::default();
        let rejected = Family::<RejectLabels, Counter>::default();
        let stage_seconds = Family::<StageLabels, Histogram>::new_with_constructor(
            stage_histogram as fn() -> Histogram,
        );
        let active_sessions = Gauge::default();
        let sessions_created = Counter::default();
        let sessions_closed = Family::<OutcomeLabels, Counter>::default();
        let actor_panics = Counter::default();
        let restored_sessions = Counter::default();
        let restore_divergences = Counter::default();
        let restored_from_snapshots = Counter::default();
        let closed_sessions_rebuilt = Counter::default();
        let snapshot_fallbacks = Counter::default();
        registry.register("frames", "Frames received, by outcome", frames.clone());
        registry.register("decisions", "Decisions returned", decisions.clone());
        registry.register(
            "rejected_inputs",
            "Requests rejected with a problem response, by problem type",
            rejected.clone(),
        );
        registry.register(
            "stage_duration_seconds",
            "Per-frame processing time by stage (decode, map, reason, plan, commit, total)",
            stage_seconds.clone(),
        );
        registry.register(
            "active_sessions",
            "Live session actors",
            active_sessions.clone(),
        );
        registry.register(
            "sessions_created",
            "Sessions opened",
            sessions_created.clone(),
        );
        registry.register(
            "sessions_closed",
            "Sessions closed, by reason",
            sessions_closed.clone(),
        );
        registry.register(
            "actor_panics",
            "Session actors that panicked",
            actor_panics.clone(),
        );
        registry.register(
            "restored_sessions",
            "Sessions rebuilt from the store (from a snapshot and the frames after it, or by replaying every frame)",
            restored_sessions.clone(),
        );
        registry.register(
            "restore_divergences",
            "Replayed decisions that differed from the stored ones (timings aside)",
            restore_divergences.clone(),
        );
        registry.register(
            "restored_from_snapshots",
            "Restores that started from a stored snapshot and replayed only the frames after it",
            restored_from_snapshots.clone(),
        );
        registry.register(
            "closed_sessions_rebuilt",
            "Closed sessions read back from the store into the history (their stored frames replayed, never the LLM asked), once per session until the history drops them",
            closed_sessions_rebuilt.clone(),
        );
        registry.register(
            "snapshot_fallbacks",
            "Stored snapshots a restore could not use (replayed from the first frame instead)",
            snapshot_fallbacks.clone(),
        );
        let storage = crate::storage::StorageStats::default();
        storage.register(&mut registry);
        let llm = crate::llm::LlmMetrics::register(&mut registry);
        let compute = crate::compute::ComputeStats::default();
        compute.register(&mut registry);
        Self {
            registry,
            llm,
            compute,
            frames,
            decisions,
            rejected,
            stage_seconds,
            active_sessions,
            sessions_created,
            sessions_closed,
            actor_panics,
            restored_sessions,
            restore_divergences,
            restored_from_snapshots,
            closed_sessions_rebuilt,
            snapshot_fallbacks,
            storage,
        }
    }

    pub fn observe_stage(&self, stage: &'static str, ms: f64) {
        self.stage_seconds
            .get_or_create(&StageLabels { stage })
            .observe(ms / 1000.0);
    }

    /// Prometheus text exposition format.
    pub fn encode(&self) -> String {
        let mut out = String::new();
        if prometheus_client::encoding::text::encode(&mut out, &self.registry).is_err() {
            out.clear();
        }
        out
    }
}

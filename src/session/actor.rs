//! One tokio task per session, owning all of that session's state; frames reach it only
//! through its bounded mailbox. Reads do not go through the mailbox: the actor publishes
//! snapshots for them ([`super::reads`]).
//!
//! The task itself does no heavy work: each frame's step (mapping, the scene graph,
//! reasoning, planning, the views it leaves) runs as a job on the shared compute pool
//! ([`crate::compute`]) while the task awaits it, so the async workers stay free for I/O,
//! reads and health checks. The navigator sits behind a mutex only so that a job on a
//! compute thread can borrow it; the actor runs one job at a time and reads the
//! navigator's counters only between jobs, so the lock is never contended.

mod durable;
#[cfg(feature = "fault-injection")]
pub mod fault;
mod replay;

pub(crate) use replay::{Restore, Stored};
mod step;
mod views;

use super::error::SessionError;
use super::history::{AgentPlace, HistoryStore};
use super::reads::Reads;
use super::spec::SessionSpec;
use crate::compute::ComputePool;
use crate::metrics::{DecisionLabels, Metrics, OutcomeLabels};
use crate::storage::{FrameRecord, Storage, StorageError};
use sgnav_client::wire::{Decision, DecisionRecord, Mode, SceneGraph, SessionOutcome, TargetKind};
use sgnav_core::navigation::Navigator;
use sgnav_core::perception::{Frame, Limits};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use step::ms_since;
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio_util::sync::CancellationToken;
use views::Views;

pub(crate) enum Command {
    Frame {
        frame: Box<Frame>,
        /// The frame as the wire protobuf, for the store (`None` without storage).
        frame_pb: Option<Vec<u8>>,
        decode_ms: f64,
        reply: oneshot::Sender<Result<Arc<Decision>, SessionError>>,
    },
}

pub use sgnav_client::wire::{ReasoningStats, SessionInfo, SessionState};

/// Pushed to `GET /v1/sessions/{id}/events` subscribers.
#[derive(Debug, Clone)]
pub enum SessionEvent {
    Decision(Arc<Decision>),
    Graph {
        version: u64,
        nodes: usize,
        edges: usize,
    },
    Closed {
        reason: &'static str,
    },
}

pub(crate) struct Actor {
    pub id: Arc<str>,
    pub spec: Arc<SessionSpec>,
    pub nav: Arc<Mutex<Navigator>>,
    /// Where the navigator's steps run.
    pub compute: ComputePool,
    /// The navigator's reasoner when it is the LLM one: the actor waits on it.
    pub llm: Option<Arc<crate::llm::LlmReasoner>>,
    /// Between the navigator and the LLM reasoner: records what each frame's step took
    /// from it, and answers a restored frame's step from its record.
    pub tape: Option<Arc<crate::session::tape::TapeReasoner>>,
    pub sync_timeout: Duration,
    pub decision_deadline: Duration,
    pub metrics: Arc<Metrics>,
    pub info: watch::Sender<SessionInfo>,
    pub events: broadcast::Sender<SessionEvent>,
    pub idle_timeout: Duration,
    #[cfg(feature = "fault-injection")]
    pub fault_injection: bool,
    pub last: Option<(u64, Arc<Decision>)>,
    pub failed: Option<String>,
    /// The graph version last recorded in the history and announced on the event stream.
    pub graph_version: u64,
    /// The wire graph last built, at its version: what the history and the readers get
    /// until the version changes.
    pub graph: Option<(u64, Arc<SceneGraph>)>,
    /// The snapshots readers answer from, published after every frame.
    pub reads: watch::Sender<Reads>,
    /// Where this session's decisions, graph snapshots and final state are kept.
    pub history: Arc<dyn HistoryStore>,
    /// The durable store; `None` with `storage.url = "none"`.
    pub storage: Option<Storage>,
    /// A decision computed but not yet durable (its commit failed): it is made durable,
    /// and only then sent, before any later frame is taken.
    pub pending: Option<Pending>,
    /// What to restore before the first command: a session restored from the store.
    pub restore: Option<replay::Restore>,
    /// A snapshot of the navigator is stored after this many acknowledged frames (0: not
    /// by count)...
    pub snapshot_every: u64,
    /// ... or after a frame once this long has passed since the last one (`None`: not by
    /// time).
    pub snapshot_interval: Option<Duration>,
    /// When the last snapshot was taken (the actor's start before the first).
    pub last_snapshot: tokio::time::Instant,
    /// Frames acknowledged since the last snapshot.
    pub since_snapshot: u64,
    /// Set once the restored frames are replayed (true from the start for a new session).
    pub ready: watch::Sender<bool>,
    /// Perception limits, for decoding restored frames as the registry decoded them.
    pub limits: Limits,
    /// The ownership epoch this node holds the session at; every record carries it.
    pub epoch: i64,
    /// Set when the store refuses a write because another node took the session over;
    /// the actor then ends without closing the session (it lives on over there).
    pub moved: Arc<std::sync::atomic::AtomicBool>,
}

/// A decision and its record, waiting for a successful commit.
pub(crate) struct Pending {
    record: FrameRecord,
    decision: Arc<Decision>,
    place: AgentPlace,
}

/// How the search ended, judged at the first decision in mode `done`: at a goal object it
/// was found; past the step budget it ran out; otherwise it gave up (nothing left to
/// explore or verify). `None` for any other decision.
pub(crate) fn outcome_of(d: &Decision, max_steps: u32) -> Option<SessionOutcome> {
    if d.mode != Mode::Done {
        return None;
    }
    Some(if d.target.kind == TargetKind::Object {
        SessionOutcome::Found
    } else if d.step > u64::from(max_steps) {
        SessionOutcome::Budget
    } else {
        SessionOutcome::GaveUp
    })
}

/// Wall-clock now, Unix seconds (0 before 1970).
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// The value of a navigator call run under `catch_unwind`; `None`, logged as a warning
/// naming `what`, if it panicked.
fn caught<T>(session_id: &str, what: &str, result: std::thread::Result<T>) -> Option<T> {
    match result {
        Ok(v) => Some(v),
        Err(payload) => {
            tracing::warn!(
                session_id,
                panic = %panic_message(payload.as_ref()),
                "{what} failed"
            );
            None
        }
    }
}

pub(crate) fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

impl Actor {
    /// Runs until deleted, idle, shut down, or every handle is dropped. Returns why it
    /// ended so the registry can count it.
    pub async fn run(
        mut self,
        mut rx: mpsc::Receiver<Command>,
        cancel: CancellationToken,
        shutdown: CancellationToken,
    ) -> &'static str {
        // The graph as it starts (built by the registry), in the history; a restored
        // session's later versions are recorded as its frames are replayed below.
        if let Some((_, g)) = &self.graph {
            self.history.record_graph(&self.id, g.clone());
        }
        if self.restore.is_some() {
            self.replay_restored(&cancel, &shutdown).await;
        }
        self.publish_failure();
        self.ready.send_replace(true);
        let mut deadline = tokio::time::Instant::now() + self.idle_timeout;
        let reason = loop {
            tokio::select! {
                biased;
                _ = cancel.cancelled() => break "deleted",
                _ = shutdown.cancelled() => break "shutdown",
                _ = tokio::time::sleep_until(deadline) => break "idle",
                cmd = rx.recv() => match cmd {
                    None => break "dropped",
                    Some(cmd) => {
                        self.handle(cmd, &cancel, &shutdown).await;
                        if self.is_moved() {
                            break "moved";
                        }
                        deadline = tokio::time::Instant::now() + self.idle_timeout;
                    }
                },
            }
        };
        if reason == "moved" {
            // The session lives on at its new owner: nothing here is closed, and frames
            // already queued are answered with where to retry.
            rx.close();
            while let Ok(Command::Frame { reply, .. }) = rx.try_recv() {
                let _ = reply.send(Err(self.moved_error()));
            }
            tracing::info!(session_id = %self.id, epoch = self.epoch, "session moved to another node");
            let _ = self.events.send(SessionEvent::Closed { reason });
            return reason;
        }
        // Before the lease is ended or the session closed in the store: written under
        // this node's epoch, which nobody else holds until then.
        self.final_snapshot().await;
        let now = unix_now_s();
        self.info.send_modify(|i| {
            if i.state != SessionState::Failed {
                i.state = SessionState::Closed;
            }
            i.close_reason = Some(reason.to_string());
            i.closed_at_s = Some(now);
        });
        // The last map, for the recent-sessions window (a failed navigator is not asked).
        let map = match self.failed {
            Some(_) => None,
            None => {
                let map = self.on_pool(|nav| nav.map_image()).await;
                self.logged(map, "final map")
            }
        };
        self.history
            .close(&self.id, self.info.borrow().clone(), map);
        // A shutdown leaves the session open in the store: the next start (or another node,
        // which may take it over at once: the lease is ended here) restores it.
        if let Some(storage) = &self.storage
            && reason == "shutdown"
            && self.failed.is_none()
            && let Err(e) = storage.release(&self.id, self.epoch, now).await
        {
            tracing::warn!(session_id = %self.id, error = %e, "ending the session's lease failed");
        }
        if let Some(storage) = &self.storage
            && (reason != "shutdown" || self.failed.is_some())
        {
            let info = self.info.borrow().clone();
            match serde_json::to_string(&info) {
                Ok(json) => {
                    if let Err(e) = storage
                        .close_session(&self.id, self.epoch, json, now, reason)
                        .await
                    {
                        tracing::warn!(session_id = %self.id, error = %e, "closing the session in the store failed");
                    }
                }
                Err(e) => {
                    tracing::warn!(session_id = %self.id, error = %e, "session info to JSON failed")
                }
            }
        }
        // Nobody listening is fine: the session is going away either way.
        let _ = self.events.send(SessionEvent::Closed { reason });
        reason
    }

    async fn handle(
        &mut self,
        cmd: Command,
        cancel: &CancellationToken,
        shutdown: &CancellationToken,
    ) {
        match cmd {
            Command::Frame {
                frame,
                frame_pb,
                decode_ms,
                reply,
            } => {
                // An accepted decision's graph and map are published before the reply
                // (in `publish`): a client that has its decision reads them.
                let result = self
                    .on_frame(frame, frame_pb, decode_ms, cancel, shutdown)
                    .await;
                self.publish_failure();
                // The client may have gone away; the decision is kept for a replay.
                let _ = reply.send(result);
                self.maybe_snapshot().await;
            }
        }
    }

    fn failed_error(&self, reason: &str) -> SessionError {
        SessionError::Failed {
            id: self.id.to_string(),
            reason: reason.to_string(),
        }
    }

    /// Marks the session failed after a panic in its navigator. The panic's text goes to
    /// the log only, under an incident id; clients (the error, the session's `error`
    /// field) get that id and nothing of the internals.
    fn fail(&mut self, seq: u64, payload: &(dyn std::any::Any + Send)) -> SessionError {
        let incident = crate::incident::new_id();
        let reason = format!("internal error while processing seq {seq} (incident {incident})");
        tracing::error!(
            session_id = %self.id,
            %incident,
            seq,
            panic = %panic_message(payload),
            "session actor panicked"
        );
        self.metrics.actor_panics.inc();
        self.metrics
            .frames
            .get_or_create(&OutcomeLabels { outcome: "failed" })
            .inc();
        self.failed = Some(reason.clone());
        self.info.send_modify(|i| {
            i.state = SessionState::Failed;
            i.error = Some(reason.clone());
        });
        self.failed_error(&reason)
    }

    async fn on_frame(
        &mut self,
        frame: Box<Frame>,
        frame_pb: Option<Vec<u8>>,
        decode_ms: f64,
        cancel: &CancellationToken,
        shutdown: &CancellationToken,
    ) -> Result<Arc<Decision>, SessionError> {
        if let Some(reason) = &self.failed {
            return Err(self.failed_error(reason));
        }
        if self.is_moved() {
            return Err(self.moved_error());
        }
        if let Some(flushed) = self.flush_pending().await?
            && flushed.seq == frame.seq
        {
            return Ok(flushed);
        }
        if let Some((last_seq, last)) = &self.last {
            if frame.seq == *last_seq {
                self.metrics
                    .frames
                    .get_or_create(&OutcomeLabels {
                        outcome: "replayed",
                    })
                    .inc();
                return Ok(last.clone());
            }
            if frame.seq < *last_seq {
                return Err(SessionError::StaleSequence {
                    seq: frame.seq,
                    last: *last_seq,
                });
            }
        }
        let started = Instant::now();
        let step::Computed {
            mut decision,
            place,
            views,
            reasons,
        } = self.compute(frame, cancel, shutdown).await?;
        // What the step took from the reasoner, for an exact restore (LLM sessions).
        let tape = self.tape.as_ref().map(|t| t.take(reasons));
        decision.timings_ms.decode = decode_ms;
        decision.timings_ms.total = decode_ms + ms_since(started);
        self.metrics.observe_stage("map", decision.timings_ms.map);
        self.metrics
            .observe_stage("reason", decision.timings_ms.reason);
        self.metrics.observe_stage("plan", decision.timings_ms.plan);
        self.metrics
            .observe_stage("total", decision.timings_ms.total);
        let decision = Arc::new(decision);
        if let (Some(storage), Some(frame_pb)) = (&self.storage, frame_pb) {
            let now = unix_now_s();
            let kept = DecisionRecord {
                decided_at_s: now,
                graph_version: views.version,
                position: place.position,
                heading_rad: place.heading_rad,
                decision: decision.as_ref().clone(),
            };
            let record =
                FrameRecord::new(&self.id, self.epoch, &frame_pb, &kept, tape.as_ref(), now)
                    .map_err(|e| SessionError::Storage(e.to_string()))?;
            let commit_started = Instant::now();
            let written = storage.append_frame(record.clone()).await;
            self.metrics
                .observe_stage("commit", commit_started.elapsed().as_secs_f64() * 1000.0);
            if let Err(e) = written {
                if !matches!(e, StorageError::Fenced { .. }) {
                    // Not acknowledged: the robot re-sends this seq (or sends the next
                    // one) and the commit is retried first, so the store never skips a
                    // frame the navigator has taken in.
                    self.pending = Some(Pending {
                        record,
                        decision,
                        place,
                    });
                }
                return Err(self.store_refused(e));
            }
        }
        self.publish(decision.clone(), place, true, Some(views));
        self.since_snapshot += 1;
        Ok(decision)
    }

    /// Makes an acknowledged decision visible: `last`, the session info, metrics, the
    /// history, the snapshots readers answer from (from `views`, the navigator's views
    /// right after this decision; `None` when they could not be built), and (when `live`)
    /// the event stream.
    fn publish(
        &mut self,
        decision: Arc<Decision>,
        place: AgentPlace,
        live: bool,
        views: Option<Views>,
    ) {
        if live {
            self.metrics
                .frames
                .get_or_create(&OutcomeLabels {
                    outcome: "accepted",
                })
                .inc();
            self.metrics
                .decisions
                .get_or_create(&DecisionLabels {
                    action: decision.action.as_str(),
                    mode: decision.mode.as_str(),
                    policy: self.spec.options.policy.as_str(),
                })
                .inc();
        }
        self.last = Some((decision.seq, decision.clone()));
        let now = unix_now_s();
        let (step, mode, seq) = (decision.step, decision.mode, decision.seq);
        let outcome = outcome_of(&decision, self.spec.options.max_steps);
        let (chains_run, cache_hits, uncached, provisional, version, (nodes, edges)) = {
            let nav = self.nav();
            let (chains_run, cache_hits) = nav.reasoning_counts();
            (
                chains_run,
                cache_hits,
                nav.uncached_protocol_requests(),
                nav.provisional_scores_in_use(),
                nav.graph_version(),
                nav.graph_size(),
            )
        };
        if let Some(r) = &self.llm {
            r.count_deadline_stand_ins(provisional);
        }
        let llm = self
            .llm
            .as_ref()
            .map(|r| (r.traffic(), r.pool().session_stats(&self.id)));
        self.info.send_modify(|i| {
            if let Some((traffic, pool)) = &llm {
                i.reasoning.llm_calls = pool.dispatched;
                i.reasoning.llm_questions = traffic.questions;
                i.reasoning.llm_answered = traffic.answered;
                i.reasoning.llm_cache_hits = pool.cache_hits;
                i.reasoning.llm_failed = traffic.failed;
                i.reasoning.llm_fallbacks = traffic.fallbacks;
                i.reasoning.llm_stand_in_scores = traffic.deadline_stand_ins;
            }
            i.reasoning.uncached_protocol_requests = uncached;
            i.reasoning.chains_run = chains_run;
            i.reasoning.cache_hits = cache_hits;
            let asked = chains_run + cache_hits;
            i.reasoning.cache_hit_rate = (asked > 0).then(|| cache_hits as f64 / asked as f64);
            i.step = step;
            i.frames += 1;
            i.mode = mode;
            i.last_seq = Some(seq);
            i.last_decision_at_s = Some(now);
            if let Some(o) = outcome
                && i.outcome == SessionOutcome::Unfinished
            {
                i.outcome = o;
            }
        });
        // The snapshot first: a client that reads this decision's graph version finds it.
        let (graph, sketch) = match views {
            Some(Views {
                version: built_at,
                graph,
                sketch,
                map,
            }) => {
                if let Some((at, image)) = map {
                    self.history.record_map(&self.id, at, image);
                }
                (self.cache_graph(built_at, graph), sketch)
            }
            None => (None, None),
        };
        let graph_changed = version != self.graph_version;
        if graph_changed {
            self.graph_version = version;
            if let Some(g) = &graph {
                self.history.record_graph(&self.id, g.clone());
            }
        }
        self.history
            .record_decision(&self.id, now, version, place, decision.clone());
        self.publish_reads(graph, sketch);
        if !live {
            return;
        }
        let _ = self.events.send(SessionEvent::Decision(decision.clone()));
        if graph_changed {
            let _ = self.events.send(SessionEvent::Graph {
                version,
                nodes,
                edges,
            });
        }
    }
}

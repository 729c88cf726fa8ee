//! The session registry: creates actors, routes requests to them by id, and decodes
//! frames before they reach an actor so a bad frame never costs a session its turn. It
//! also answers from the [`HistoryStore`] for what outlives an actor: decision pages,
//! graph snapshots, and the final state and map of recently closed sessions. The live
//! graph and map come from the snapshots each actor publishes ([`super::reads`]), never
//! through its mailbox.

mod build;
mod closed;
mod decode;
mod frames;
mod lookups;
mod restore;
mod seats;

use super::actor::{Command, SessionEvent, SessionInfo, SessionState, Stored, unix_now_s};
use super::error::SessionError;
use super::history::{GraphLookupError, HistoryStore, MapSnapshot, MemoryHistory};
use super::reads::Reads;
use super::spec::{CreateSessionRequest, SessionSpec, SpecError};
use crate::compute::ComputePool;
use crate::config::Config;
use crate::llm::LlmPool;
use crate::metrics::{Metrics, OutcomeLabels};
use crate::storage::{SessionRecord, Storage};
use dashmap::DashMap;
use seats::{Seat, SeatLimits, Seats};
use sgnav_core::perception::{Limits, PerceptionError};
use sgnav_core::reasoning::{EmbeddedReasoner, Reasoner};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tokio::sync::{broadcast, mpsc, watch};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// Cheap to clone; what API handlers hold while they talk to one session.
#[derive(Clone)]
pub struct SessionHandle {
    pub id: Arc<str>,
    pub spec: Arc<SessionSpec>,
    tx: mpsc::Sender<Command>,
    info: watch::Receiver<SessionInfo>,
    /// The graph and map as the actor last published them.
    reads: watch::Receiver<Reads>,
    events: broadcast::Sender<SessionEvent>,
    cancel: CancellationToken,
    /// False while the actor replays a restored session's stored frames: requests wait
    /// for it ([`Registry::load`]) so none sees a half-restored session.
    ready: watch::Receiver<bool>,
    /// Frames admitted and not yet answered: one being processed plus a full mailbox.
    /// Taken before decoding, so overload is refused at once instead of queueing work.
    admitted: Arc<tokio::sync::Semaphore>,
    /// The ownership epoch this node holds the session at (see `storage::lease`).
    epoch: i64,
    /// Set by the actor when the store refused its write because another node took the
    /// session over: the handle is stale, and the next request restores or redirects.
    moved: Arc<AtomicBool>,
}

impl SessionHandle {
    /// Another node has taken the session over from this one.
    pub fn is_moved(&self) -> bool {
        self.moved.load(Ordering::SeqCst)
    }

    fn same_actor(&self, other: &SessionHandle) -> bool {
        Arc::ptr_eq(&self.moved, &other.moved)
    }

    pub fn info(&self) -> SessionInfo {
        self.info.borrow().clone()
    }

    pub fn subscribe(&self) -> broadcast::Receiver<SessionEvent> {
        self.events.subscribe()
    }

    /// Resolves once the session is fully restored (at once for a session that was not),
    /// or its actor has ended.
    pub async fn ready(&self) {
        let mut ready = self.ready.clone();
        // An error means the actor is gone: the request that follows gets `closed`.
        let _ = ready.wait_for(|r| *r).await;
    }

    /// Resolves when the session's actor has ended for any reason.
    pub async fn closed(&self) {
        self.tx.closed().await
    }
}

/// A reserved place in one session's queue; dropping it frees the place.
pub struct Admission {
    handle: SessionHandle,
    _permit: tokio::sync::OwnedSemaphorePermit,
}

impl Admission {
    /// The admitted session's id: the key its compute jobs take turns under.
    pub fn session_id(&self) -> Arc<str> {
        self.handle.id.clone()
    }
}

/// Why a frame was not turned into a decision.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error(transparent)]
    Input(#[from] PerceptionError),
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The store keeps `seq` as a signed 64-bit integer.
    #[error("seq {0} is above the largest the store keeps (2^63 - 1)")]
    SeqOutOfRange(u64),
    /// Decoding panicked or the compute pool stopped: a bug, not the client's input.
    #[error("{0}")]
    Internal(String),
}

/// Why a frame given to [`Registry::submit_parsed`] was not turned into a decision: its
/// parser's own error, or the frame's.
#[derive(Debug)]
pub enum SubmitError<E> {
    Parse(E),
    Frame(FrameError),
}

/// Who creates a session, and their key's limits (all `None` with authentication off).
#[derive(Debug, Clone, Copy, Default)]
pub struct Creator<'a> {
    /// The creating key's name, recorded as the session's owner.
    pub owner: Option<&'a str>,
    /// Live sessions the key may hold at once.
    pub max_sessions: Option<usize>,
    /// LLM questions the session may ask; past it the embedded reasoner answers.
    pub llm_question_budget: Option<u64>,
}

/// Why a session was not created.
#[derive(Debug, thiserror::Error)]
pub enum CreateError {
    #[error(transparent)]
    Spec(#[from] SpecError),
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error("{0}")]
    Internal(String),
}

use build::{Answers, Built, Seed};

/// What a live session starts with besides its spec.
struct Started<'a> {
    seed: Seed<'a>,
    /// Its place among the live sessions, given back when the actor ends.
    seat: Seat,
}

pub struct Registry {
    sessions: DashMap<Arc<str>, SessionHandle>,
    cfg: Arc<Config>,
    metrics: Arc<Metrics>,
    limits: Limits,
    /// Shared by every session: the embedded commonsense reasoner is read-only.
    reasoner: Arc<dyn Reasoner>,
    embedded: EmbeddedReasoner,
    /// The LLM pool every `reasoner: llm` session shares; `None` without endpoints.
    llm: Option<LlmPool>,
    draining: AtomicBool,
    /// Ends SSE and gRPC streams when draining starts.
    streams: CancellationToken,
    /// Stops the actors once the API has drained.
    shutdown: CancellationToken,
    tasks: TaskTracker,
    /// Decisions, graph snapshots and closed sessions, in memory (bounded).
    history: Arc<dyn HistoryStore>,
    /// The durable store (`None`: `storage.url = "none"`).
    storage: Option<Storage>,
    /// Held while a session is restored from the store, so two first requests for it
    /// restore it once.
    restoring: tokio::sync::Mutex<()>,
    /// Closed sessions being read back from the store, so concurrent first reads of one
    /// rebuild it once.
    rebuilding: DashMap<Arc<str>, Arc<tokio::sync::OnceCell<()>>>,
    /// Places held by live sessions, in all and per owner (exact limits).
    seats: Arc<Seats>,
    /// Where every session's per-frame work runs, off the async workers.
    compute: ComputePool,
}

impl Registry {
    pub fn new(
        cfg: Arc<Config>,
        metrics: Arc<Metrics>,
        storage: Option<Storage>,
    ) -> anyhow::Result<Arc<Self>> {
        let embedded = EmbeddedReasoner::builtin()?;
        let reasoner: Arc<dyn Reasoner> = Arc::new(embedded.clone());
        let shutdown = CancellationToken::new();
        let llm = (!cfg.llm.endpoints.is_empty())
            .then(|| LlmPool::start(cfg.llm.clone(), metrics.llm.clone(), shutdown.child_token()));
        let limits = Limits {
            max_detections: cfg.perception.max_detections,
            max_label_len: cfg.perception.max_label_len,
            min_detection_score: 0.0,
            max_image_pixels: cfg.perception.max_image_pixels,
        };
        let history: Arc<dyn HistoryStore> = Arc::new(MemoryHistory::new(cfg.history.clone()));
        let compute = ComputePool::start(
            cfg.compute.threads,
            cfg.compute.background,
            metrics.compute.clone(),
        )
        .map_err(|e| anyhow::anyhow!("starting the compute threads: {e}"))?;
        Ok(Arc::new(Self {
            compute,
            history,
            storage,
            restoring: tokio::sync::Mutex::new(()),
            rebuilding: DashMap::new(),
            seats: Arc::new(Seats::default()),
            sessions: DashMap::new(),
            reasoner,
            embedded,
            llm,
            cfg,
            metrics,
            limits,
            draining: AtomicBool::new(false),
            streams: CancellationToken::new(),
            shutdown,
            tasks: TaskTracker::new(),
        }))
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The shared LLM pool, when endpoints are configured.
    pub fn llm(&self) -> Option<&LlmPool> {
        self.llm.as_ref()
    }

    pub fn metrics(&self) -> &Arc<Metrics> {
        &self.metrics
    }

    /// The durable store, when one is configured.
    pub fn storage(&self) -> Option<&Storage> {
        self.storage.as_ref()
    }

    pub fn is_draining(&self) -> bool {
        self.draining.load(Ordering::SeqCst)
    }

    /// New sessions and frames are refused with 503 from now on; in-flight work finishes.
    pub fn begin_drain(&self) {
        self.draining.store(true, Ordering::SeqCst);
        self.streams.cancel();
    }

    /// Cancelled when draining starts; long-lived streams end on it.
    pub fn streams_token(&self) -> CancellationToken {
        self.streams.clone()
    }

    /// Stops every actor and waits for them, after the API has drained.
    pub async fn close_all(&self, grace: Duration) {
        self.begin_drain();
        self.shutdown.cancel();
        self.tasks.close();
        if tokio::time::timeout(grace, self.tasks.wait())
            .await
            .is_err()
        {
            tracing::warn!("some session actors did not stop within the grace period");
        }
    }

    pub fn len(&self) -> usize {
        self.sessions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sessions.is_empty()
    }

    /// Opens a session for `creator` (its owner and its key's limits); with a store, its
    /// row is durable before this returns. The session's place is taken first, so the
    /// server's and the key's session limits are exact under concurrent creates.
    pub async fn create(
        self: &Arc<Self>,
        req: &CreateSessionRequest,
        creator: Creator<'_>,
    ) -> Result<SessionInfo, CreateError> {
        if self.is_draining() {
            return Err(SessionError::Draining.into());
        }
        let owner = creator.owner;
        let seat = self.seats.take(
            owner,
            SeatLimits {
                all: Some(self.cfg.session.max_sessions),
                owner: creator.max_sessions,
            },
        )?;
        let spec = Arc::new(SessionSpec::resolve(req, &self.cfg)?);
        let id: Arc<str> = Arc::from(uuid::Uuid::new_v4().simple().to_string());
        let created_at_s = unix_now_s();
        if let Some(storage) = &self.storage {
            let request_json = serde_json::to_string(req)
                .map_err(|e| CreateError::Internal(format!("request to JSON: {e}")))?;
            storage
                .create_session(SessionRecord {
                    id: id.to_string(),
                    request_json,
                    created_at_s,
                    owner: owner.map(str::to_string),
                    llm_question_budget: creator.llm_question_budget,
                })
                .await
                .map_err(|e| SessionError::Storage(e.to_string()))?;
        }
        let info = self.spawn(
            id,
            spec,
            Started {
                seed: Seed {
                    created_at_s,
                    owner,
                    llm_question_budget: creator.llm_question_budget,
                    epoch: 1,
                },
                seat,
            },
            None,
        )?;
        self.metrics.sessions_created.inc();
        tracing::info!(session_id = %info.session_id, goal = %info.goal, "session created");
        Ok(info)
    }

    /// Starts the actor of a live session (new, or restored with the frames to replay).
    fn spawn(
        self: &Arc<Self>,
        id: Arc<str>,
        spec: Arc<SessionSpec>,
        started: Started<'_>,
        restore: Option<Stored>,
    ) -> Result<SessionInfo, CreateError> {
        let Started { seed, seat } = started;
        let Built {
            actor,
            handle,
            rx,
            info,
        } = self.build(id.clone(), spec, seed, restore, Answers::Live)?;
        let cancel = handle.cancel.clone();
        let moved = handle.moved.clone();
        self.sessions.insert(id.clone(), handle);
        self.metrics.active_sessions.inc();
        let registry = Arc::downgrade(self);
        let shutdown = self.shutdown.clone();
        let metrics = self.metrics.clone();
        self.tasks.spawn(async move {
            // The session's place is held until its actor ends.
            let _seat = seat;
            let reason = actor.run(rx, cancel, shutdown).await;
            if let Some(registry) = registry.upgrade() {
                // Only this actor's own handle: a session that moved may already have a
                // newer actor here under the same id.
                let removed = registry
                    .sessions
                    .remove_if(&id, |_, h| Arc::ptr_eq(&h.moved, &moved))
                    .is_some();
                if removed && let Some(pool) = &registry.llm {
                    pool.forget_session(&id);
                }
            }
            metrics.active_sessions.dec();
            metrics
                .sessions_closed
                .get_or_create(&OutcomeLabels { outcome: reason })
                .inc();
            tracing::info!(session_id = %id, reason, "session closed");
        });
        Ok(info)
    }

    pub fn get(&self, id: &str) -> Result<SessionHandle, SessionError> {
        let handle = self
            .sessions
            .get(id)
            .map(|h| h.value().clone())
            .ok_or_else(|| SessionError::NotFound(id.to_string()))?;
        if handle.is_moved() {
            return Err(SessionError::OwnedElsewhere {
                id: id.to_string(),
                node: "another node".to_string(),
                retry_after_s: 1,
            });
        }
        Ok(handle)
    }

    /// Closes a session. With a store, the session is closed there before this returns
    /// (under the restore lock), so no later request can restore it.
    pub async fn delete(&self, id: &str) -> Result<(), SessionError> {
        let _guard = self.restoring.lock().await;
        let (_, handle) = self
            .sessions
            .remove(id)
            .ok_or_else(|| SessionError::NotFound(id.to_string()))?;
        // Readable as closed from now on, before its actor has wound down and recorded
        // its final state and map.
        let mut info = handle.info();
        if info.state != SessionState::Failed {
            info.state = SessionState::Closed;
        }
        info.close_reason = Some("deleted".to_string());
        let now = unix_now_s();
        info.closed_at_s = Some(now);
        self.history.closing(id, info.clone());
        handle.cancel.cancel();
        if let Some(storage) = &self.storage {
            let json = serde_json::to_string(&info)
                .map_err(|e| SessionError::Storage(format!("session info to JSON: {e}")))?;
            storage
                .close_session(id, handle.epoch, json, now, "deleted")
                .await
                .map_err(|e| SessionError::Storage(e.to_string()))?;
        }
        Ok(())
    }

    /// Reserves a place for one frame of session `id`: at most mailbox + 1 frames are
    /// admitted at once, so overload is refused (429) before the body is even read.
    pub fn admit(&self, id: &str) -> Result<Admission, SessionError> {
        if self.is_draining() {
            return Err(SessionError::Draining);
        }
        let handle = self.get(id)?;
        let permit =
            handle
                .admitted
                .clone()
                .try_acquire_owned()
                .map_err(|_| SessionError::Busy {
                    id: id.to_string(),
                    capacity: self.cfg.session.mailbox_capacity,
                })?;
        Ok(Admission {
            handle,
            _permit: permit,
        })
    }
}

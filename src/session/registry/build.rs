//! Building a session's actor and the handle that routes to it, for every way a session
//! starts: new, restored from the store to go on, or closed and read back from the store
//! for its history ([`Answers`] says where its reasoner's answers come from).

use super::{CreateError, Registry, SessionHandle};
use crate::llm::LlmReasoner;
use crate::session::actor::{Actor, Command, Restore, SessionInfo, SessionState, Stored};
use crate::session::reads::{PublishedMap, Reads};
use crate::session::spec::SessionSpec;
use crate::session::tape::TapeReasoner;
use sgnav_core::navigation::Navigator;
use sgnav_core::reasoning::Reasoner;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;
use tokio::sync::{broadcast, mpsc, watch};
use tokio_util::sync::CancellationToken;

/// What any session's actor is built with besides its spec.
pub(super) struct Seed<'a> {
    pub(super) created_at_s: f64,
    pub(super) owner: Option<&'a str>,
    pub(super) llm_question_budget: Option<u64>,
    /// The ownership epoch this node holds it at (1 for a new session).
    pub(super) epoch: i64,
}

/// Where a built actor's reasoner gets its answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Answers {
    /// A live session: an `llm` session asks the shared LLM pool.
    Live,
    /// A closed session read back from the store: an `llm` session's answers come only
    /// from its frames' tapes (a call missing from them is answered by the embedded
    /// reasoner), so reading it back never asks the LLM and needs none configured.
    Taped,
}

/// An actor, and the handle that routes to it, not yet started.
pub(super) struct Built {
    pub(super) actor: Actor,
    pub(super) handle: SessionHandle,
    pub(super) rx: mpsc::Receiver<Command>,
    pub(super) info: SessionInfo,
}

impl Registry {
    /// Builds the actor of a session (new, restored with the frames to replay, or closed
    /// and read back from the store) and the handle that routes to it; its history log
    /// is opened. Nothing runs yet.
    pub(super) fn build(
        &self,
        id: Arc<str>,
        spec: Arc<SessionSpec>,
        seed: Seed<'_>,
        restore: Option<Stored>,
        answers: Answers,
    ) -> Result<Built, CreateError> {
        let Seed {
            created_at_s,
            owner,
            llm_question_budget,
            epoch,
        } = seed;
        let params = spec.nav_params(&self.cfg);
        let info = SessionInfo {
            session_id: id.to_string(),
            goal: spec.goal.clone(),
            goal_label: spec.goal_label.clone(),
            camera: spec.camera,
            agent: spec.agent,
            options: spec.wire_options(),
            state: SessionState::Active,
            step: 0,
            frames: 0,
            mode: sgnav_client::wire::Mode::LookAround,
            last_seq: None,
            created_at_s,
            last_decision_at_s: None,
            error: None,
            reasoning: Default::default(),
            outcome: Default::default(),
            close_reason: None,
            closed_at_s: None,
            owner: owner.map(str::to_string),
        };
        let (tx, rx) = mpsc::channel(self.cfg.session.mailbox_capacity);
        let (info_tx, info_rx) = watch::channel(info.clone());
        let (ready_tx, ready_rx) = watch::channel(restore.is_none());
        let (events, _) = broadcast::channel(64);
        let cancel = CancellationToken::new();
        let moved = Arc::new(AtomicBool::new(false));
        let llm = match (spec.options.reasoner, &self.llm) {
            (sgnav_core::navigation::Reasoner::Llm, _) if answers == Answers::Taped => None,
            (sgnav_core::navigation::Reasoner::Llm, Some(pool)) => {
                Some(Arc::new(LlmReasoner::new(
                    pool.clone(),
                    &id,
                    self.embedded.clone(),
                    spec.options.sync_llm,
                    llm_question_budget,
                )))
            }
            (sgnav_core::navigation::Reasoner::Llm, None) => {
                return Err(CreateError::Internal(
                    "reasoner llm without an LLM pool".to_string(),
                ));
            }
            _ => None,
        };
        let tape = match (&llm, spec.options.reasoner) {
            (Some(r), _) => {
                let live: Arc<dyn Reasoner> = r.clone();
                Some(Arc::new(TapeReasoner::new(live)))
            }
            (None, sgnav_core::navigation::Reasoner::Llm) => {
                let embedded: Arc<dyn Reasoner> = Arc::new(self.embedded.clone());
                Some(Arc::new(TapeReasoner::with_provenance(
                    embedded,
                    sgnav_core::graph::Provenance::Llm,
                )))
            }
            (None, _) => None,
        };
        let reasoner: Arc<dyn Reasoner> = match &tape {
            Some(t) => t.clone(),
            None => self.reasoner.clone(),
        };
        let restore = restore.map(|stored| Restore {
            stored,
            params: params.clone(),
            reasoner: reasoner.clone(),
            reading: answers == Answers::Taped,
        });
        let nav = Navigator::new(params, reasoner)
            .map_err(|e| CreateError::Internal(format!("cannot start the navigator: {e}")))?;
        // What readers see until the actor publishes: the navigator as it starts. The
        // actor starts with this graph as its built one, at its version.
        let initial_graph = Arc::new(crate::contract::graph(nav.graph(&id)));
        let initial_version = nav.graph_version();
        let (reads_tx, reads_rx) = watch::channel(Reads {
            graph: initial_graph.clone(),
            map: Arc::new(PublishedMap::new(nav.map_sketch())),
            failed: None,
        });
        let actor = Actor {
            id: id.clone(),
            spec: spec.clone(),
            nav: Arc::new(std::sync::Mutex::new(nav)),
            compute: self.compute.clone(),
            llm,
            tape,
            sync_timeout: Duration::from_millis(self.cfg.llm.sync_timeout_ms),
            decision_deadline: Duration::from_millis(self.cfg.llm.decision_deadline_ms),
            metrics: self.metrics.clone(),
            info: info_tx,
            events: events.clone(),
            idle_timeout: Duration::from_secs_f64(self.cfg.session.idle_timeout_s),
            #[cfg(feature = "fault-injection")]
            fault_injection: self.cfg.session.fault_injection,
            last: None,
            failed: None,
            graph_version: initial_version,
            graph: Some((initial_version, initial_graph)),
            reads: reads_tx,
            history: self.history.clone(),
            storage: self.storage.clone(),
            pending: None,
            restore,
            snapshot_every: self.cfg.storage.snapshot_every_frames,
            snapshot_interval: (self.cfg.storage.snapshot_every_s > 0.0)
                .then(|| Duration::from_secs_f64(self.cfg.storage.snapshot_every_s)),
            last_snapshot: tokio::time::Instant::now(),
            since_snapshot: 0,
            ready: ready_tx,
            limits: self.limits,
            epoch,
            moved: moved.clone(),
        };
        self.history.open(&id);
        let handle = SessionHandle {
            id: id.clone(),
            spec,
            tx,
            info: info_rx,
            reads: reads_rx,
            events,
            cancel: cancel.clone(),
            ready: ready_rx,
            admitted: Arc::new(tokio::sync::Semaphore::new(
                self.cfg.session.mailbox_capacity + 1,
            )),
            epoch,
            moved,
        };
        Ok(Built {
            actor,
            handle,
            rx,
            info,
        })
    }
}

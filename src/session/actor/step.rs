//! A frame's step on the compute pool: the navigator's work (mapping, the scene graph,
//! reasoning, planning, and the views the step leaves) runs as jobs on
//! [`crate::compute::ComputePool`] while the actor's task awaits them. With the embedded
//! reasoner, or when no LLM answer is pending after reasoning, a frame is one job; with
//! answers pending the actor waits for them between jobs, holding no thread.

#[cfg(feature = "fault-injection")]
use super::fault;
use super::views::Views;
use super::{Actor, AgentPlace, SessionError, caught};
use crate::compute::ComputeError;
use sgnav_client::wire::Decision;
use sgnav_core::navigation::{Ingested, Navigator};
use sgnav_core::perception::Frame;
use std::sync::{MutexGuard, PoisonError};
use std::time::Instant;
use tokio_util::sync::CancellationToken;

/// A frame's first job: done with its decision, or waiting for LLM answers.
enum Step {
    Decided(Box<(Decision, Views)>),
    Waiting {
        ingested: Ingested,
        reason_started: Instant,
    },
}

/// Milliseconds since `t`.
pub(super) fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

/// Lands the LLM answers that arrived and tells whether the step must still wait: for
/// decision-path questions, or with `sync` for every question.
fn still_waiting(nav: &mut Navigator, llm: &crate::llm::LlmReasoner, sync: bool) -> bool {
    loop {
        let o = llm.outstanding();
        if o.landed > 0 {
            nav.reason();
            llm.prune_landed();
            continue;
        }
        return (if sync { o.all } else { o.decision_path }) > 0;
    }
}

impl Actor {
    /// The navigator, for the quick reads between jobs (the actor awaits each job, so no
    /// job holds it then). A job that panicked poisoned the lock; the session is failed
    /// then and its navigator asked only for counters.
    pub(super) fn nav(&self) -> MutexGuard<'_, Navigator> {
        self.nav.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Runs `f` on the navigator on a compute thread, in this session's turn.
    pub(super) async fn on_pool<R, F>(&self, f: F) -> Result<R, ComputeError>
    where
        R: Send + 'static,
        F: FnOnce(&mut Navigator) -> R + Send + 'static,
    {
        let nav = self.nav.clone();
        self.compute
            .run(&self.id, move || {
                let mut nav = nav.lock().unwrap_or_else(PoisonError::into_inner);
                f(&mut nav)
            })
            .await
    }

    /// A job's value, or `None` with the failure logged as a warning naming `what`.
    pub(super) fn logged<T>(&self, result: Result<T, ComputeError>, what: &str) -> Option<T> {
        match result {
            Ok(v) => Some(v),
            Err(ComputeError::Panicked(payload)) => caught(&self.id, what, Err(payload)),
            Err(e) => {
                tracing::warn!(session_id = %self.id, error = %e, "{what} failed");
                None
            }
        }
    }

    /// Marks the session failed after a navigator job gave no value.
    pub(super) fn fail_compute(&mut self, seq: u64, e: ComputeError) -> SessionError {
        match e {
            ComputeError::Panicked(payload) => self.fail(seq, payload.as_ref()),
            ComputeError::Stopped => self.fail(seq, &"the compute pool stopped"),
        }
    }

    /// Runs one frame through the navigator on the compute pool: map, graph, reasoning,
    /// plan, and the views the step leaves. One job when no LLM answer is pending after
    /// reasoning; otherwise the actor waits for answers between jobs. Deterministic for a
    /// given session and frame sequence with the embedded reasoner, which is what
    /// restoring a session from the store relies on.
    pub(super) async fn compute(
        &mut self,
        frame: Box<Frame>,
        cancel: &CancellationToken,
        shutdown: &CancellationToken,
    ) -> Result<(Decision, AgentPlace, Views), SessionError> {
        let started = Instant::now();
        let seq = frame.seq;
        let position = frame.pose.position();
        let place = AgentPlace {
            position: [position.x, position.y, position.z].map(f64::from),
            heading_rad: f64::from(frame.pose.yaw_rad()),
        };
        let llm = self.llm.clone();
        let sync = self.spec.options.sync_llm;
        let request = self.view_request();
        #[cfg(feature = "fault-injection")]
        let inject = self.fault_injection;
        let step = self
            .on_pool(move |nav| {
                #[cfg(feature = "fault-injection")]
                if inject && fault::apply(&frame) {
                    fault::panic_now();
                }
                let mut ingested = nav.ingest(&frame);
                let reason_started = Instant::now();
                nav.reason();
                if llm.as_deref().is_some_and(|l| still_waiting(nav, l, sync)) {
                    return Step::Waiting {
                        ingested,
                        reason_started,
                    };
                }
                ingested.reason_ms = ms_since(reason_started);
                Step::Decided(Box::new(request.conclude(nav, ingested)))
            })
            .await;
        let (decision, views) = match step {
            Ok(Step::Decided(done)) => *done,
            Ok(Step::Waiting {
                mut ingested,
                reason_started,
            }) => {
                self.await_reasoning(seq, started, cancel, shutdown).await?;
                ingested.reason_ms = ms_since(reason_started);
                let request = self.view_request();
                match self
                    .on_pool(move |nav| request.conclude(nav, ingested))
                    .await
                {
                    Ok(done) => done,
                    Err(e) => return Err(self.fail_compute(seq, e)),
                }
            }
            Err(e) => return Err(self.fail_compute(seq, e)),
        };
        Ok((decision, place, views))
    }

    /// Lets LLM answers land until none is pending, the decision deadline passes (or, with
    /// `sync_llm`, the sync timeout), or the session stops. The frame's first job found
    /// some pending.
    async fn await_reasoning(
        &mut self,
        seq: u64,
        started: Instant,
        cancel: &CancellationToken,
        shutdown: &CancellationToken,
    ) -> Result<(), SessionError> {
        let Some(llm) = self.llm.clone() else {
            return Ok(());
        };
        let sync = self.spec.options.sync_llm;
        let budget = if sync {
            self.sync_timeout
        } else {
            self.decision_deadline
        };
        let deadline = tokio::time::Instant::from_std(started + budget);
        loop {
            let progressed = tokio::select! {
                p = llm.wait_progress(deadline) => p,
                _ = cancel.cancelled() => false,
                _ = shutdown.cancelled() => false,
            };
            if !progressed {
                return Ok(());
            }
            let l = llm.clone();
            let waiting = self.on_pool(move |nav| still_waiting(nav, &l, sync)).await;
            match waiting {
                Ok(true) => {}
                Ok(false) => return Ok(()),
                Err(e) => return Err(self.fail_compute(seq, e)),
            }
        }
    }
}

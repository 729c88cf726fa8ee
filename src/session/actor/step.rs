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
use crate::session::tape::{FrameTape, TapeReasoner};
use sgnav_client::wire::Decision;
use sgnav_core::navigation::{Ingested, Navigator};
use sgnav_core::perception::Frame;
use std::sync::{Arc, MutexGuard, PoisonError};
use std::time::Instant;
use tokio_util::sync::CancellationToken;

/// A frame's first job: done with its decision, or waiting for LLM answers; either way
/// with the reasoning passes it ran.
enum Step {
    Decided(Box<(Decision, Views)>, u32),
    Waiting {
        ingested: Ingested,
        reason_started: Instant,
        reasons: u32,
    },
}

/// A frame's step done: the decision, where the agent was, the views it leaves, and how
/// many reasoning passes the navigator ran (what a taped replay repeats).
pub(super) struct Computed {
    pub decision: Decision,
    pub place: AgentPlace,
    pub views: Views,
    pub reasons: u32,
}

/// Where the agent was for `frame`, as the history keeps it.
fn place_of(frame: &Frame) -> AgentPlace {
    let position = frame.pose.position();
    AgentPlace {
        position: [position.x, position.y, position.z].map(f64::from),
        heading_rad: f64::from(frame.pose.yaw_rad()),
    }
}

/// Milliseconds since `t`.
pub(super) fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

/// Lands the LLM answers that arrived (one reasoning pass per batch; their number is
/// returned) and tells whether the step must still wait: for decision-path questions, or
/// with `sync` for every question.
fn still_waiting(nav: &mut Navigator, llm: &crate::llm::LlmReasoner, sync: bool) -> (bool, u32) {
    let mut passes = 0;
    loop {
        let o = llm.outstanding();
        if o.landed > 0 {
            nav.reason();
            passes += 1;
            llm.prune_landed();
            continue;
        }
        return ((if sync { o.all } else { o.decision_path }) > 0, passes);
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
    ) -> Result<Computed, SessionError> {
        let started = Instant::now();
        let seq = frame.seq;
        let place = place_of(&frame);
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
                let mut reasons = 1;
                if let Some(l) = llm.as_deref() {
                    let (waiting, passes) = still_waiting(nav, l, sync);
                    reasons += passes;
                    if waiting {
                        return Step::Waiting {
                            ingested,
                            reason_started,
                            reasons,
                        };
                    }
                }
                ingested.reason_ms = ms_since(reason_started);
                Step::Decided(Box::new(request.conclude(nav, ingested)), reasons)
            })
            .await;
        let ((decision, views), reasons) = match step {
            Ok(Step::Decided(done, reasons)) => (*done, reasons),
            Ok(Step::Waiting {
                mut ingested,
                reason_started,
                reasons,
            }) => {
                let more = self.await_reasoning(seq, started, cancel, shutdown).await?;
                ingested.reason_ms = ms_since(reason_started);
                let request = self.view_request();
                match self
                    .on_pool(move |nav| request.conclude(nav, ingested))
                    .await
                {
                    Ok(done) => (done, reasons + more),
                    Err(e) => return Err(self.fail_compute(seq, e)),
                }
            }
            Err(e) => return Err(self.fail_compute(seq, e)),
        };
        Ok(Computed {
            decision,
            place,
            views,
            reasons,
        })
    }

    /// A frame's step answered from its tape: the same reasoning passes as when it was
    /// live, every reasoner call answered from `tape`, and no waiting. Returns the step and
    /// the calls that missed the tape.
    pub(super) async fn compute_taped(
        &mut self,
        frame: Box<Frame>,
        tape: FrameTape,
        taped: Arc<TapeReasoner>,
    ) -> Result<(Computed, u64), SessionError> {
        let seq = frame.seq;
        let place = place_of(&frame);
        let reasons = tape.reasons;
        let request = self.view_request();
        taped.replay(tape);
        let step = self
            .on_pool(move |nav| {
                let mut ingested = nav.ingest(&frame);
                let reason_started = Instant::now();
                for _ in 0..reasons {
                    nav.reason();
                }
                ingested.reason_ms = ms_since(reason_started);
                request.conclude(nav, ingested)
            })
            .await;
        let misses = taped.record();
        match step {
            Ok((decision, views)) => Ok((
                Computed {
                    decision,
                    place,
                    views,
                    reasons,
                },
                misses,
            )),
            Err(e) => Err(self.fail_compute(seq, e)),
        }
    }

    /// Lets LLM answers land until none is pending, the decision deadline passes (or, with
    /// `sync_llm`, the sync timeout), or the session stops. The frame's first job found
    /// some pending. Returns the reasoning passes run meanwhile.
    async fn await_reasoning(
        &mut self,
        seq: u64,
        started: Instant,
        cancel: &CancellationToken,
        shutdown: &CancellationToken,
    ) -> Result<u32, SessionError> {
        let Some(llm) = self.llm.clone() else {
            return Ok(0);
        };
        let mut reasons = 0;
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
                return Ok(reasons);
            }
            let l = llm.clone();
            let waiting = self.on_pool(move |nav| still_waiting(nav, &l, sync)).await;
            match waiting {
                Ok((true, passes)) => reasons += passes,
                Ok((false, passes)) => return Ok(reasons + passes),
                Err(e) => return Err(self.fail_compute(seq, e)),
            }
        }
    }
}

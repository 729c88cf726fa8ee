//! Restoring a session from the store: its stored frames run through the actor's own
//! pipeline (decoded and stepped on the compute pool), in order, before it takes any
//! request.

use super::{Actor, SessionState};
use crate::session::bag::same_decision;
use std::sync::Arc;
use std::time::Instant;
use tokio_util::sync::CancellationToken;

impl Actor {
    /// Rebuilds a restored session: every stored frame goes through the same pipeline as
    /// live, and the stored decision (the one acknowledged) is what is kept, so a robot
    /// re-sending its last frame gets the same bytes. A replayed decision that differs
    /// from the stored one is counted and logged: it means the configuration or the build
    /// changed under the session.
    pub(super) async fn replay_restored(
        &mut self,
        cancel: &CancellationToken,
        shutdown: &CancellationToken,
    ) {
        let frames = std::mem::take(&mut self.restore);
        let started = Instant::now();
        let intrinsics = self.spec.intrinsics();
        let mut diverged = 0u64;
        let count = frames.len();
        for stored in frames {
            let seq = stored.seq;
            let limits = self.limits;
            let decoded = self
                .compute
                .run(&self.id, move || {
                    let frame = stored
                        .raw_frame()
                        .map_err(|e| e.to_string())
                        .and_then(|raw| {
                            sgnav_core::perception::decode_frame(&raw, &intrinsics, &limits)
                                .map_err(|e| e.to_string())
                        })?;
                    let decision = stored.decision().map_err(|e| e.to_string())?;
                    Ok::<_, String>((Box::new(frame), decision))
                })
                .await;
            let (frame, stored_decision) = match decoded {
                Ok(Ok(decoded)) => decoded,
                Ok(Err(e)) => {
                    self.fail_restore(seq, &e);
                    return;
                }
                Err(e) => {
                    self.fail_compute(seq, e);
                    return;
                }
            };
            let Ok((computed, place, views)) = self.compute(frame, cancel, shutdown).await else {
                // `compute` marked the session failed.
                return;
            };
            if !same_decision(&computed, &stored_decision.decision) {
                diverged += 1;
                if diverged == 1 {
                    tracing::warn!(
                        session_id = %self.id,
                        seq,
                        "restored session: the replayed decision differs from the stored one"
                    );
                }
            }
            self.publish(
                Arc::new(stored_decision.decision),
                place,
                false,
                Some(views),
            );
            tokio::task::yield_now().await;
        }
        self.metrics.restored_sessions.inc();
        self.metrics.restore_divergences.inc_by(diverged);
        tracing::info!(
            session_id = %self.id,
            frames = count,
            diverged,
            restore_ms = started.elapsed().as_secs_f64() * 1000.0,
            "session restored from the store"
        );
    }

    fn fail_restore(&mut self, seq: u64, error: &str) {
        let reason = format!("cannot restore from the store at seq {seq}: {error}");
        tracing::error!(session_id = %self.id, %reason, "restore failed");
        self.failed = Some(reason.clone());
        self.info.send_modify(|i| {
            i.state = SessionState::Failed;
            i.error = Some(reason.clone());
        });
    }
}

//! Restoring a session from the store: from its latest snapshot when it has one (the
//! navigator's state after that frame; the decisions up to it are published as stored),
//! then its frames after that run through the actor's own pipeline (decoded and stepped
//! on the compute pool), in order, before it takes any request. A snapshot that cannot be
//! used (another format, or the session's parameters changed with the configuration) is
//! counted, and the session is replayed from its first frame instead.

use super::{Actor, AgentPlace, SessionState};
use crate::session::bag::same_decision;
use crate::storage::{StoredDecision, StoredFrame, StoredSnapshot};
use sgnav_core::navigation::{NavParams, Navigator};
use sgnav_core::reasoning::Reasoner;
use std::sync::{Arc, PoisonError};
use std::time::Instant;
use tokio_util::sync::CancellationToken;

/// What the store holds of a session to restore.
pub(crate) struct Stored {
    pub snapshot: Option<StoredSnapshot>,
    /// The decisions of the frames the snapshot holds (`seq` up to its own), in order.
    pub decided: Vec<StoredDecision>,
    /// The frames after the snapshot (every frame without one), in order.
    pub frames: Vec<StoredFrame>,
}

/// A session to restore, and what a navigator is restored with.
pub(crate) struct Restore {
    pub stored: Stored,
    pub params: NavParams,
    pub reasoner: Arc<dyn Reasoner>,
    /// A closed session read back into the history, not a live one restored: counted
    /// apart ([`Actor::rebuild_closed`]).
    pub reading: bool,
}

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
        let Some(restore) = self.restore.take() else {
            return;
        };
        let started = Instant::now();
        let Restore {
            stored:
                Stored {
                    snapshot,
                    decided,
                    mut frames,
                },
            params,
            reasoner,
            reading,
        } = restore;
        let mut from_snapshot = None;
        if let Some(snapshot) = snapshot {
            let at = snapshot.seq;
            match self.restore_snapshot(snapshot, params, reasoner).await {
                Ok(()) => from_snapshot = Some(at),
                Err(reason) => {
                    tracing::warn!(
                        session_id = %self.id,
                        seq = at,
                        %reason,
                        "the stored snapshot cannot be used; replaying every frame"
                    );
                    self.metrics.snapshot_fallbacks.inc();
                    let all = match &self.storage {
                        Some(storage) => storage.all_frames(&self.id).await,
                        None => Ok(Vec::new()),
                    };
                    match all {
                        Ok(all) => frames = all,
                        Err(e) => {
                            self.fail_restore(at, &e.to_string());
                            return;
                        }
                    }
                }
            }
        }
        if let Some(at) = from_snapshot
            && let Err(e) = self.publish_decided(decided).await
        {
            self.fail_restore(at, &e);
            return;
        }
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
                    let tape = stored.tape().map_err(|e| e.to_string())?;
                    Ok::<_, String>((Box::new(frame), decision, tape))
                })
                .await;
            let (frame, stored_decision, tape) = match decoded {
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
            // A taped frame is answered from its tape; the LLM is not asked again.
            let step = match (tape, self.tape.clone()) {
                (Some(tape), Some(taped)) => self.compute_taped(frame, tape, taped).await,
                _ => self.compute(frame, cancel, shutdown).await.map(|c| (c, 0)),
            };
            let Ok((computed, misses)) = step else {
                // The step marked the session failed.
                return;
            };
            if misses > 0 || !same_decision(&computed.decision, &stored_decision.decision) {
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
                computed.place,
                false,
                Some(computed.views),
            );
            tokio::task::yield_now().await;
        }
        self.since_snapshot = count as u64;
        if reading {
            self.metrics.closed_sessions_rebuilt.inc();
        } else {
            self.metrics.restored_sessions.inc();
            if from_snapshot.is_some() {
                self.metrics.restored_from_snapshots.inc();
            }
        }
        self.metrics.restore_divergences.inc_by(diverged);
        tracing::info!(
            session_id = %self.id,
            closed = reading,
            from_snapshot_seq = ?from_snapshot,
            frames = count,
            diverged,
            restore_ms = started.elapsed().as_secs_f64() * 1000.0,
            "session restored from the store"
        );
    }

    /// Reads a closed session back from the store into the history: its stored frames
    /// replayed as a restore replays them (recording its decisions, graph versions and
    /// map snapshots), then closed there with `info`, the final state the store kept, and
    /// its last map. Writes nothing to the store. `false` when the replay failed: the
    /// history then has no closed entry for it, so no half-rebuilt state is served as
    /// its last.
    pub(crate) async fn rebuild_closed(
        mut self,
        info: super::SessionInfo,
        shutdown: CancellationToken,
    ) -> bool {
        if let Some((_, g)) = &self.graph {
            self.history.record_graph(&self.id, g.clone());
        }
        self.replay_restored(&CancellationToken::new(), &shutdown)
            .await;
        if let Some(reason) = &self.failed {
            tracing::warn!(session_id = %self.id, %reason, "a closed session could not be read back from the store");
            return false;
        }
        let map = self.on_pool(|nav| nav.map_image()).await;
        let map = self.logged(map, "final map");
        self.history.close(&self.id, info, map);
        true
    }

    /// Replaces the (fresh) navigator with the one the snapshot holds; on any error the
    /// fresh one stays.
    async fn restore_snapshot(
        &self,
        snapshot: StoredSnapshot,
        params: NavParams,
        reasoner: Arc<dyn Reasoner>,
    ) -> Result<(), String> {
        let nav = self.nav.clone();
        let job = self
            .compute
            .run(&self.id, move || {
                let state = snapshot.state().map_err(|e| e.to_string())?;
                let restored =
                    Navigator::restore(params, reasoner, &state).map_err(|e| e.to_string())?;
                *nav.lock().unwrap_or_else(PoisonError::into_inner) = restored;
                Ok::<_, String>(())
            })
            .await;
        match job {
            Ok(result) => result,
            Err(e) => Err(e.to_string()),
        }
    }

    /// Publishes the stored decisions of the frames a snapshot holds, as they were sent
    /// (the navigator is at the snapshot's state throughout, so the views are built once,
    /// with the first, and with no map image for the history: that step's map is gone).
    async fn publish_decided(&mut self, decided: Vec<StoredDecision>) -> Result<(), String> {
        for (k, stored) in decided.into_iter().enumerate() {
            let record = stored.decision().map_err(|e| e.to_string())?;
            let place = AgentPlace {
                position: record.position,
                heading_rad: record.heading_rad,
            };
            let views = if k == 0 { self.views(None).await } else { None };
            self.publish(Arc::new(record.decision), place, false, views);
        }
        Ok(())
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

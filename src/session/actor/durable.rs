//! What the actor writes to the store besides a frame's own record: a decision whose
//! commit failed (made durable before any later frame), the periodic and final snapshots
//! of the navigator, and what a write refused for a stale epoch means (the session moved to
//! another node).

use super::{Actor, unix_now_s};
use crate::session::SessionError;
use crate::storage::{SnapshotRecord, StorageError};
use sgnav_client::wire::Decision;
use std::sync::Arc;

impl Actor {
    pub(super) fn is_moved(&self) -> bool {
        self.moved.load(std::sync::atomic::Ordering::SeqCst)
    }

    pub(super) fn moved_error(&self) -> SessionError {
        SessionError::OwnedElsewhere {
            id: self.id.to_string(),
            node: "another node".to_string(),
            retry_after_s: 1,
        }
    }

    /// The error for a write the store refused: a fenced one marks the session moved.
    pub(super) fn store_refused(&self, e: StorageError) -> SessionError {
        if let StorageError::Fenced { .. } = e {
            self.moved.store(true, std::sync::atomic::Ordering::SeqCst);
            self.moved_error()
        } else {
            SessionError::Storage(e.to_string())
        }
    }

    /// Makes a pending decision durable; on success it is published and becomes `last`.
    pub(super) async fn flush_pending(&mut self) -> Result<Option<Arc<Decision>>, SessionError> {
        let Some(p) = self.pending.take() else {
            return Ok(None);
        };
        let Some(storage) = &self.storage else {
            return Ok(None);
        };
        match storage.append_frame(p.record.clone()).await {
            Ok(()) => {
                // The navigator has not moved since this decision (a pending one blocks
                // every later frame), so the views built now are its views.
                let views = self.views(Some(p.decision.step)).await;
                self.publish(p.decision.clone(), p.place, true, views);
                Ok(Some(p.decision))
            }
            Err(e @ StorageError::Fenced { .. }) => Err(self.store_refused(e)),
            Err(e) => {
                self.pending = Some(p);
                Err(self.store_refused(e))
            }
        }
    }

    /// Stores the navigator's state once `snapshot_every` frames were acknowledged since
    /// the last snapshot, or `snapshot_interval` has passed since it with a frame
    /// acknowledged meanwhile, after the reply is sent (the next frame waits for it). Only when
    /// every decision the navigator has taken in is durable, so the snapshot is the state
    /// after the last stored frame. A failure is logged: the frames are stored, so a
    /// restore then replays more of them.
    pub(super) async fn maybe_snapshot(&mut self) {
        let by_count = self.snapshot_every > 0 && self.since_snapshot >= self.snapshot_every;
        let by_time = self.since_snapshot > 0
            && self
                .snapshot_interval
                .is_some_and(|every| self.last_snapshot.elapsed() >= every);
        if by_count || by_time {
            self.snapshot().await;
        }
    }

    /// Stores the navigator's last state as a session ends and stays in the store (closed,
    /// or left open by a shutdown) when frames came since the last snapshot: a restore
    /// after a shutdown, or reading a long closed session back, then replays none. Not
    /// with snapshots off.
    pub(super) async fn final_snapshot(&mut self) {
        if self.since_snapshot > 0 {
            self.snapshot().await;
        }
    }

    async fn snapshot(&mut self) {
        let Some(storage) = self.storage.clone() else {
            return;
        };
        if (self.snapshot_every == 0 && self.snapshot_interval.is_none())
            || self.pending.is_some()
            || self.failed.is_some()
            || self.is_moved()
        {
            return;
        }
        let Some((seq, _)) = self.last else {
            return;
        };
        self.since_snapshot = 0;
        self.last_snapshot = tokio::time::Instant::now();
        let (id, epoch) = (self.id.clone(), self.epoch);
        let record = self
            .on_pool(move |nav| {
                let state = nav.snapshot().map_err(|e| e.to_string())?;
                SnapshotRecord::new(&id, epoch, seq, &state, unix_now_s())
                    .map_err(|e| e.to_string())
            })
            .await;
        let written = match record {
            Ok(Ok(record)) => storage
                .put_snapshot(record)
                .await
                .map_err(|e| e.to_string()),
            Ok(Err(e)) => Err(e),
            Err(e) => Err(e.to_string()),
        };
        if let Err(e) = written {
            tracing::warn!(session_id = %self.id, seq, error = %e, "storing a snapshot failed");
        }
    }
}

//! Closed sessions read back from the store. The history keeps a closed session's
//! decisions, graph versions and maps only for the recent-sessions window and only in
//! this process; after a restart, or on another node, the first read of a closed session
//! rebuilds them from its stored frames, through the same pipeline a restore runs
//! ([`crate::session::actor::Actor::rebuild_closed`]), never asking the LLM. A session of
//! at most `history.decisions` frames is replayed from its first frame, so every graph
//! version and map snapshot the history would have kept is there again; a longer one
//! from its latest snapshot (a session's last state is snapshotted as it closes), so
//! only its decisions and its final graph and map come back.

use super::{Answers, Built, Registry, Seed, SessionError};
use crate::session::actor::Stored;
use crate::session::spec::SessionSpec;
use crate::storage::{Storage, StorageError};
use std::sync::Arc;

impl Registry {
    /// Rebuilds session `id` into the history when the store has it closed and the
    /// history does not (any more). Concurrent first reads wait for one rebuild. A no-op
    /// for live sessions, unknown ids and without a store.
    pub async fn load_closed(self: &Arc<Self>, id: &str) -> Result<(), SessionError> {
        if self.storage.is_none()
            || self.sessions.contains_key(id)
            || self.history.closed_info(id).is_some()
        {
            return Ok(());
        }
        let once = self
            .rebuilding
            .entry(Arc::from(id))
            .or_default()
            .value()
            .clone();
        let rebuilt = once.get_or_try_init(|| self.rebuild_closed(id)).await;
        self.rebuilding.remove_if(id, |_, o| Arc::ptr_eq(o, &once));
        rebuilt.map(|_| ())
    }

    async fn rebuild_closed(self: &Arc<Self>, id: &str) -> Result<(), SessionError> {
        let Some(storage) = &self.storage else {
            return Ok(());
        };
        let storage_err = |e: StorageError| SessionError::Storage(e.to_string());
        let Some(stored) = storage.session(id).await.map_err(storage_err)? else {
            return Ok(());
        };
        // Still open (a live restore's business), or rebuilt meanwhile.
        let Some(info) = stored.final_info else {
            return Ok(());
        };
        if self.history.closed_info(id).is_some() {
            return Ok(());
        }
        // Its reasoner is never asked (`Answers::Taped`): no LLM endpoint is needed.
        let spec = self.stored_spec(id, &stored.request_json, SessionSpec::resolve_for_replay)?;
        let frames = storage.frame_count(id).await.map_err(storage_err)?;
        let kept = if frames <= self.cfg.history.decisions as u64 {
            Stored {
                snapshot: None,
                decided: Vec::new(),
                frames: storage.all_frames(id).await.map_err(storage_err)?,
            }
        } else {
            stored_from_snapshot(storage, id)
                .await
                .map_err(storage_err)?
        };
        let Built { actor, .. } = self
            .build(
                Arc::from(id),
                Arc::new(spec),
                Seed {
                    created_at_s: stored.created_at_s,
                    owner: stored.owner.as_deref(),
                    llm_question_budget: stored.llm_question_budget,
                    // It writes nothing, so it holds no epoch.
                    epoch: 0,
                },
                Some(kept),
                Answers::Taped,
            )
            .map_err(|e| SessionError::Storage(format!("reading {id} back: {e}")))?;
        if actor
            .rebuild_closed(info, self.shutdown.child_token())
            .await
        {
            Ok(())
        } else {
            Err(SessionError::Storage(format!(
                "closed session {id} could not be read back from the store"
            )))
        }
    }
}

/// What a restore starts from: the latest snapshot, the decisions it holds and the frames
/// after it; every frame when the session has no snapshot.
pub(super) async fn stored_from_snapshot(
    storage: &Storage,
    id: &str,
) -> Result<Stored, StorageError> {
    Ok(match storage.latest_snapshot(id).await? {
        Some(snap) => Stored {
            decided: storage.decisions_through(id, snap.seq).await?,
            frames: storage.frames_after(id, Some(snap.seq)).await?,
            snapshot: Some(snap),
        },
        None => Stored {
            snapshot: None,
            decided: Vec::new(),
            frames: storage.all_frames(id).await?,
        },
    })
}

//! The registry's side of durable sessions: restoring a session this process does not
//! have from the store, and paging a closed session's decisions from it.

use super::{Registry, SeatLimits, SessionError, Started};
use crate::session::spec::{CreateSessionRequest, SessionSpec};
use sgnav_client::wire::DecisionPage;
use std::sync::Arc;

impl Registry {
    /// Brings a session the store has but this process does not back to life (after a
    /// restart): its actor replays the stored frames before it takes any request. A no-op
    /// for live sessions, for unknown ids (the caller's lookup then answers 404) and for
    /// closed ones (read from the store as history).
    pub async fn load(self: &Arc<Self>, id: &str) -> Result<(), SessionError> {
        if let Some(handle) = self.sessions.get(id).map(|h| h.value().clone()) {
            handle.ready().await;
            return Ok(());
        }
        let Some(storage) = &self.storage else {
            return Ok(());
        };
        if self.is_draining() {
            return Ok(());
        }
        let handle = {
            let _guard = self.restoring.lock().await;
            match self.sessions.get(id).map(|h| h.value().clone()) {
                Some(handle) => handle,
                None => {
                    let storage_err =
                        |e: crate::storage::StorageError| SessionError::Storage(e.to_string());
                    let Some(stored) = storage.session(id).await.map_err(storage_err)? else {
                        return Ok(());
                    };
                    if stored.closed_at_s.is_some() {
                        return Ok(());
                    }
                    let req: CreateSessionRequest = serde_json::from_str(&stored.request_json)
                        .map_err(|e| {
                            SessionError::Storage(format!("stored request of {id}: {e}"))
                        })?;
                    let spec = SessionSpec::resolve(&req, &self.cfg).map_err(|e| {
                        SessionError::Storage(format!(
                            "stored session {id} is not valid under this configuration: {e}"
                        ))
                    })?;
                    let frames = storage.all_frames(id).await.map_err(storage_err)?;
                    // Counted, never refused: the session was acknowledged before.
                    let seat = self
                        .seats
                        .take(stored.owner.as_deref(), SeatLimits::default())?;
                    self.spawn(
                        Arc::from(id),
                        Arc::new(spec),
                        Started {
                            created_at_s: stored.created_at_s,
                            owner: stored.owner.as_deref(),
                            llm_question_budget: stored.llm_question_budget,
                            seat,
                        },
                        frames,
                    )
                    .map_err(|e| SessionError::Storage(format!("restoring {id}: {e}")))?;
                    self.get(id)?
                }
            }
        };
        // The lock is released: other sessions restore meanwhile, in their own actors.
        handle.ready().await;
        Ok(())
    }

    /// A closed session's decisions from the store, when memory no longer has it (after a
    /// restart, or past the recent-sessions window).
    pub(super) async fn stored_decisions(
        &self,
        id: &str,
        after_seq: Option<u64>,
        limit: usize,
    ) -> Result<DecisionPage, SessionError> {
        let not_found = || SessionError::NotFound(id.to_string());
        let storage = self.storage.as_ref().ok_or_else(not_found)?;
        let storage_err = |e: crate::storage::StorageError| SessionError::Storage(e.to_string());
        let stored = storage
            .session(id)
            .await
            .map_err(storage_err)?
            .ok_or_else(not_found)?;
        let info = stored.final_info.ok_or_else(not_found)?;
        let frames = storage
            .frames(id, after_seq, limit.saturating_add(1))
            .await
            .map_err(storage_err)?;
        let more = frames.len() > limit;
        let decisions = frames
            .iter()
            .take(limit)
            .map(|f| f.decision())
            .collect::<Result<Vec<_>, _>>()
            .map_err(storage_err)?;
        let next_after_seq = if more {
            decisions.last().map(|d| d.decision.seq)
        } else {
            None
        };
        Ok(DecisionPage {
            session: info,
            decisions,
            next_after_seq,
            dropped: 0,
        })
    }
}

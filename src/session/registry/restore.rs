//! The registry's side of durable sessions: restoring a session this process does not
//! have from the store, and paging a closed session's decisions from it.

use super::{Registry, SeatLimits, Seed, SessionError, SessionHandle, Started};
use crate::session::bag::{self, BagFrame, BagHeader};
use crate::session::spec::{CreateSessionRequest, SessionSpec, SpecError};
use crate::storage::{Acquired, StorageError};
use futures::Stream;

/// Frames read from the store per page of an export.
const EXPORT_PAGE: usize = 32;
use sgnav_client::wire::DecisionPage;
use std::sync::Arc;

impl Registry {
    /// Brings a session the store has but this process does not back to life (after a
    /// restart): its actor replays the stored frames before it takes any request. A no-op
    /// for live sessions, for unknown ids (the caller's lookup then answers 404) and for
    /// closed ones (read from the store as history).
    ///
    /// With several nodes on one store the session is restored only once this node owns
    /// it ([`crate::storage::Storage::acquire`]): while another node's lease runs, the
    /// answer is [`SessionError::OwnedElsewhere`]. A handle whose actor learnt that
    /// another node took the session over is dropped here and the session acquired anew.
    pub async fn load(self: &Arc<Self>, id: &str) -> Result<(), SessionError> {
        if let Some(handle) = self.live(id) {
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
            match self.live(id) {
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
                    let spec = self.stored_spec(id, &stored.request_json, SessionSpec::resolve)?;
                    let epoch = match storage
                        .acquire(id, crate::session::unix_now_s())
                        .await
                        .map_err(storage_err)?
                    {
                        Acquired::Owned { epoch, .. } => epoch,
                        Acquired::Gone => return Ok(()),
                        Acquired::Held {
                            node,
                            retry_after_s,
                        } => {
                            return Err(SessionError::OwnedElsewhere {
                                id: id.to_string(),
                                node,
                                retry_after_s: retry_after(retry_after_s),
                            });
                        }
                    };
                    // Owned from here: the old owner's writes are refused, so the frames
                    // read now are all the session will ever have had before this node.
                    let kept = super::closed::stored_from_snapshot(storage, id)
                        .await
                        .map_err(storage_err)?;
                    // Counted, never refused: the session was acknowledged before.
                    let seat = self
                        .seats
                        .take(stored.owner.as_deref(), SeatLimits::default())?;
                    self.spawn(
                        Arc::from(id),
                        Arc::new(spec),
                        Started {
                            seed: Seed {
                                created_at_s: stored.created_at_s,
                                owner: stored.owner.as_deref(),
                                llm_question_budget: stored.llm_question_budget,
                                epoch,
                            },
                            seat,
                        },
                        Some(kept),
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

    /// The session as a bag ([`crate::session::bag`]), from the store: the header, then
    /// its frames read a page at a time as the stream is polled. The frames are those
    /// stored when the export began (the header counts them), so a live session's bag is
    /// consistent.
    pub async fn export(
        &self,
        id: &str,
    ) -> Result<impl Stream<Item = Result<Vec<u8>, StorageError>> + Send + 'static, SessionError>
    {
        let storage = self.storage.clone().ok_or(SessionError::NotRecorded)?;
        let storage_err = |e: StorageError| SessionError::Storage(e.to_string());
        let stored = storage
            .session(id)
            .await
            .map_err(storage_err)?
            .ok_or_else(|| SessionError::NotFound(id.to_string()))?;
        let count = storage.frame_count(id).await.map_err(storage_err)?;
        let header = bag::line(&BagHeader::new(&stored, count).map_err(storage_err)?)
            .map_err(storage_err)?;
        let id = id.to_string();
        Ok(async_stream::try_stream! {
            yield header;
            let mut after = None;
            let mut left = usize::try_from(count).unwrap_or(usize::MAX);
            while left > 0 {
                let page = storage.frames(&id, after, left.min(EXPORT_PAGE)).await?;
                let Some(last) = page.last() else {
                    break;
                };
                after = Some(last.seq);
                left = left.saturating_sub(page.len());
                for f in &page {
                    yield bag::line(&BagFrame::new(f)?)?;
                }
            }
        })
    }

    /// A stored session's spec: its creation request, resolved by `resolve` under this
    /// configuration (what was valid when it was created may not be now).
    pub(super) fn stored_spec(
        &self,
        id: &str,
        request_json: &str,
        resolve: impl FnOnce(
            &CreateSessionRequest,
            &crate::config::Config,
        ) -> Result<SessionSpec, SpecError>,
    ) -> Result<SessionSpec, SessionError> {
        let req: CreateSessionRequest = serde_json::from_str(request_json)
            .map_err(|e| SessionError::Storage(format!("stored request of {id}: {e}")))?;
        resolve(&req, &self.cfg).map_err(|e| {
            SessionError::Storage(format!(
                "stored session {id} is not valid under this configuration: {e}"
            ))
        })
    }

    /// The session's handle, unless there is none or its actor found the session moved to
    /// another node (that handle is removed).
    fn live(&self, id: &str) -> Option<SessionHandle> {
        let handle = self.sessions.get(id).map(|h| h.value().clone())?;
        if !handle.is_moved() {
            return Some(handle);
        }
        self.sessions.remove_if(id, |_, h| h.same_actor(&handle));
        None
    }

    /// A closed session's decisions from the store (`NotFound` until its close is
    /// stored).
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

/// Whole seconds for `Retry-After`: at least 1, so a client never spins.
fn retry_after(seconds: f64) -> u32 {
    if seconds.is_finite() && seconds > 1.0 {
        seconds.ceil().min(f64::from(u32::MAX)) as u32
    } else {
        1
    }
}

//! The registry's read side: who owns a session, listings, decision pages, and the graph
//! and map of live and recently closed sessions. Live sessions answer from the snapshots
//! their actors publish (never through the mailbox); closed ones from the history.

use super::{GraphLookupError, MapSnapshot, Registry, SessionError, SessionInfo};
use sgnav_client::wire::{DecisionPage, SceneGraph};
use sgnav_core::navigation::MapImage;
use std::sync::Arc;

impl Registry {
    /// Who owns session `id` (live, recently closed, or in the store, restoring it if
    /// open there): the name of the key that created it, `None` if it was created with
    /// authentication off. Unknown ids are `NotFound`.
    pub async fn owner_of(self: &Arc<Self>, id: &str) -> Result<Option<String>, SessionError> {
        self.load(id).await?;
        if let Some(handle) = self.sessions.get(id) {
            return Ok(handle.value().info.borrow().owner.clone());
        }
        if let Some(info) = self.history.closed_info(id) {
            return Ok(info.owner);
        }
        if let Some(storage) = &self.storage
            && let Some(stored) = storage
                .session(id)
                .await
                .map_err(|e| SessionError::Storage(e.to_string()))?
        {
            return Ok(stored.owner);
        }
        Err(SessionError::NotFound(id.to_string()))
    }

    /// Live sessions ordered by creation time, so listings are stable; with
    /// `include_recent`, then the closed sessions still kept, the latest closed first. With
    /// a store, those are the sessions closed within `history.recent_ttl_s` (at most
    /// `history.recent_sessions`) by any node and before any restart, not only what this
    /// process's history holds.
    pub async fn list(&self, include_recent: bool) -> Result<Vec<SessionInfo>, SessionError> {
        let mut all: Vec<SessionInfo> = self.sessions.iter().map(|h| h.value().info()).collect();
        all.sort_by(|a, b| {
            a.created_at_s
                .total_cmp(&b.created_at_s)
                .then(a.session_id.cmp(&b.session_id))
        });
        if !include_recent {
            return Ok(all);
        }
        let live: std::collections::HashSet<String> =
            all.iter().map(|i| i.session_id.clone()).collect();
        // A session closing right now can be in both; the live entry wins.
        let mut recent: Vec<SessionInfo> = self
            .history
            .recent()
            .into_iter()
            .filter(|i| !live.contains(&i.session_id))
            .collect();
        if let Some(storage) = &self.storage {
            let since_s = super::unix_now_s() - self.cfg.history.recent_ttl_s;
            let stored = storage
                .recently_closed(since_s, self.cfg.history.recent_sessions)
                .await
                .map_err(|e| SessionError::Storage(e.to_string()))?;
            // The history's entry wins: it can be newer than the store's (a close being
            // written); one read back from the store long after its close is not recent.
            recent.retain(|i| i.closed_at_s.is_none_or(|t| t >= since_s));
            let known: std::collections::HashSet<String> = recent
                .iter()
                .map(|i| i.session_id.clone())
                .chain(live)
                .collect();
            recent.extend(
                stored
                    .into_iter()
                    .filter(|i| !known.contains(&i.session_id)),
            );
            recent.sort_by(|a, b| {
                let at = |i: &SessionInfo| i.closed_at_s.unwrap_or(f64::INFINITY);
                at(b)
                    .total_cmp(&at(a))
                    .then(a.session_id.cmp(&b.session_id))
            });
            recent.truncate(self.cfg.history.recent_sessions);
        }
        all.extend(recent);
        Ok(all)
    }

    /// One page of a session's decisions, with the session as it is (live) or as it
    /// ended (closed). A closed session's come from the store when it has one (all of
    /// them, not only the history's ring), else from the history.
    pub async fn decisions(
        &self,
        id: &str,
        after_seq: Option<u64>,
        limit: usize,
    ) -> Result<DecisionPage, SessionError> {
        let live = self.sessions.get(id).map(|h| h.value().info());
        if live.is_none() && self.storage.is_some() {
            match self.stored_decisions(id, after_seq, limit).await {
                // Not closed in the store yet (its close is being written): the history
                // has it.
                Err(SessionError::NotFound(_)) => {}
                page => return page,
            }
        }
        let info = live
            .or_else(|| self.history.closed_info(id))
            .ok_or_else(|| SessionError::NotFound(id.to_string()))?;
        let page = self
            .history
            .decisions(id, after_seq, limit)
            .ok_or_else(|| SessionError::NotFound(id.to_string()))?;
        Ok(DecisionPage {
            session: info,
            decisions: page.decisions,
            next_after_seq: page.next_after_seq,
            dropped: page.dropped,
        })
    }

    /// The graph as it was at `version` (the newest snapshot kept at or before it), for
    /// live and recently closed sessions.
    pub fn graph_at(&self, id: &str, version: u64) -> Result<Arc<SceneGraph>, SessionError> {
        if !self.sessions.contains_key(id) && self.history.closed_info(id).is_none() {
            return Err(SessionError::NotFound(id.to_string()));
        }
        self.history
            .graph_at(id, Some(version))
            .map_err(|e| match e {
                GraphLookupError::UnknownSession(_) => SessionError::NotFound(id.to_string()),
                GraphLookupError::VersionGone { .. } => {
                    SessionError::SnapshotGone(format!("session {id}: {e}"))
                }
            })
    }

    /// The map as it was after the decision at `step` (the newest snapshot kept at or
    /// before it), for live and recently closed sessions.
    pub fn map_at(&self, id: &str, step: u64) -> Result<MapSnapshot, SessionError> {
        if !self.sessions.contains_key(id) && self.history.closed_info(id).is_none() {
            return Err(SessionError::NotFound(id.to_string()));
        }
        self.history.map_at(id, step).ok_or_else(|| {
            SessionError::SnapshotGone(format!(
                "session {id}: no map snapshot at or before step {step} is kept"
            ))
        })
    }

    /// The live map, rendered from the sketch the actor published after its last frame
    /// (on the blocking pool, once per sketch); `failed` for a failed session; for a
    /// recently closed session, its map when it ended. Never waits on the actor. A render
    /// that does not finish (it panicked, or the runtime is shutting down) is `closed`.
    pub async fn map_image(&self, id: &str) -> Result<MapImage, SessionError> {
        let handle = match self.get(id) {
            Ok(h) => h,
            Err(e) => return self.history.closed_map(id).ok_or(e),
        };
        let map = {
            let reads = handle.reads.borrow();
            if let Some(reason) = &reads.failed {
                return Err(SessionError::Failed {
                    id: id.to_string(),
                    reason: reason.to_string(),
                });
            }
            reads.map.clone()
        };
        tokio::task::spawn_blocking(move || map.image())
            .await
            .map_err(|_| SessionError::Closed(id.to_string()))
    }

    /// The live graph as the actor last published it; for a recently closed session, its
    /// last snapshot. Never waits on the actor.
    pub fn graph(&self, id: &str) -> Result<Arc<SceneGraph>, SessionError> {
        let handle = match self.get(id) {
            Ok(h) => h,
            Err(e) => {
                if self.history.closed_info(id).is_none() {
                    return Err(e);
                }
                return self.history.graph_at(id, None).map_err(|_| e);
            }
        };
        let graph = handle.reads.borrow().graph.clone();
        Ok(graph)
    }
}

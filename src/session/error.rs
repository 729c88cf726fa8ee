//! What can go wrong between the API and a session actor.

#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum SessionError {
    #[error("session {0} does not exist")]
    NotFound(String),
    #[error("session {id} is busy: {capacity} frames already queued")]
    Busy { id: String, capacity: usize },
    #[error("frame seq {seq} is older than the last accepted seq {last}")]
    StaleSequence { seq: u64, last: u64 },
    #[error("session {id} failed and accepts no more frames: {reason}")]
    Failed { id: String, reason: String },
    #[error("session limit of {0} reached")]
    TooManySessions(usize),
    /// The creating key already holds its quota of live sessions.
    #[error("key {owner:?} already holds its quota of {max} live sessions")]
    OwnerQuota { owner: String, max: usize },
    #[error("the server is shutting down")]
    Draining,
    #[error("session {0} closed while the request was in flight")]
    Closed(String),
    /// The store did not take the record; nothing was acknowledged, so retrying is safe.
    #[error("{0}; retry the request")]
    Storage(String),
    /// Another node owns the session (its lease is running, or it took the session over
    /// from this one); nothing of the request was done here, so retrying is safe.
    #[error("session {id} is served by another node ({node}); retry in {retry_after_s} s")]
    OwnedElsewhere {
        id: String,
        node: String,
        retry_after_s: u32,
    },
    /// The server keeps no store (`storage.url = "none"`), so it has no recorded frames.
    #[error(
        "this server records no frames (storage.url is \"none\"), so there is nothing to export"
    )]
    NotRecorded,
    /// A graph version or map step older than any snapshot the history still keeps.
    #[error("{0}")]
    SnapshotGone(String),
}

//! Session ownership when several nodes share one database: each open session's row names
//! its owner node, a fencing epoch and a lease expiry. Only the owner at the current epoch
//! may write the session's records (the writer checks the epoch in the same transaction
//! as the write, with the row locked), and each committed frame extends the owner's lease.
//! A node that is asked for a session it does not have takes it over once the lease has
//! run out, raising the epoch, so anything the old owner still sends is refused. A new
//! session's lease starts ended, so the node its requests are routed to takes it from the
//! node that created it on the first request.
//!
//! Leases compare wall-clock times written by different nodes, so node clocks are assumed
//! to agree to well within `storage.lease_s` (NTP). A clock that is off can only make a
//! takeover early or late; it cannot let two nodes write one session, because the epoch,
//! not the clock, decides which writes are taken.

use super::{Backend, Storage, StorageError};
use sqlx::Row;

/// What [`Storage::acquire`] found.
#[derive(Debug, Clone, PartialEq)]
pub enum Acquired {
    /// This node owns the session now, at `epoch`; `previous` names the node it was taken
    /// from (`None`: nobody, or this node before a restart).
    Owned {
        epoch: i64,
        previous: Option<String>,
    },
    /// Another node's lease is still running: ask again after `retry_after_s`.
    Held { node: String, retry_after_s: f64 },
    /// The store has no open session with that id (unknown, or closed).
    Gone,
}

impl Storage {
    /// Makes this node the session's owner, unless another node's lease on it is still
    /// running. Ownership is taken with one conditional update that raises the epoch, so
    /// two nodes racing for the same session cannot both win.
    pub async fn acquire(&self, id: &str, now_s: f64) -> Result<Acquired, StorageError> {
        let node = self.node_id();
        let before = sqlx::query(
            "SELECT owner_node, lease_until_s FROM sessions WHERE id = $1 AND closed_at_s IS NULL",
        )
        .bind(id)
        .fetch_optional(&self.inner.pool)
        .await?;
        let Some(before) = before else {
            return Ok(Acquired::Gone);
        };
        let previous: Option<String> = before.try_get("owner_node")?;
        let taken = sqlx::query(
            "UPDATE sessions SET owner_node = $1, epoch = epoch + 1, lease_until_s = $2 \
             WHERE id = $3 AND closed_at_s IS NULL AND (owner_node IS NULL OR owner_node = $1 \
             OR lease_until_s IS NULL OR lease_until_s <= $4) RETURNING epoch",
        )
        .bind(node)
        .bind(now_s + self.inner.lease_s)
        .bind(id)
        .bind(now_s)
        .fetch_optional(&self.inner.pool)
        .await?;
        if let Some(row) = taken {
            let epoch: i64 = row.try_get("epoch")?;
            let previous = previous.filter(|p| p != node);
            if let Some(from) = &previous {
                self.inner.stats.takeovers.inc();
                tracing::info!(session_id = id, from = %from, epoch, "session taken over");
            }
            return Ok(Acquired::Owned { epoch, previous });
        }
        // Lost: someone holds a running lease (or the session closed meanwhile).
        let now_held = sqlx::query(
            "SELECT owner_node, lease_until_s FROM sessions WHERE id = $1 AND closed_at_s IS NULL",
        )
        .bind(id)
        .fetch_optional(&self.inner.pool)
        .await?;
        let Some(row) = now_held else {
            return Ok(Acquired::Gone);
        };
        let holder: Option<String> = row.try_get("owner_node")?;
        let until: Option<f64> = row.try_get("lease_until_s")?;
        Ok(Acquired::Held {
            node: holder.unwrap_or_default(),
            retry_after_s: until.map_or(0.0, |u| (u - now_s).max(0.0)),
        })
    }

    /// Ends this node's lease on the session at once (a graceful shutdown: another node
    /// may take it over without waiting the lease out). A no-op when the epoch is no
    /// longer this node's.
    pub async fn release(&self, id: &str, epoch: i64, now_s: f64) -> Result<(), StorageError> {
        sqlx::query(
            "UPDATE sessions SET lease_until_s = $1 WHERE id = $2 AND epoch = $3 \
             AND owner_node = $4 AND closed_at_s IS NULL",
        )
        .bind(now_s)
        .bind(id)
        .bind(epoch)
        .bind(self.node_id())
        .execute(&self.inner.pool)
        .await?;
        Ok(())
    }

    /// How long another node's lease lasts after its last frame.
    pub fn lease_s(&self) -> f64 {
        self.inner.lease_s
    }
}

/// The statement that reads a session's epoch and whether it is closed inside the writer's
/// transaction, locking the row in PostgreSQL until the commit so that a takeover waits for
/// the writes in flight (SQLite runs one write transaction at a time, so it needs no lock).
pub(super) fn epoch_query(backend: Backend) -> &'static str {
    match backend {
        Backend::Sqlite => "SELECT epoch, closed_at_s FROM sessions WHERE id = $1",
        Backend::Postgres => "SELECT epoch, closed_at_s FROM sessions WHERE id = $1 FOR UPDATE",
    }
}

//! Group commit: the one task that writes. Every actor's write waits in one queue; the
//! writer takes the first, gathers what else arrives within `commit_window_ms` (up to
//! `max_batch`), commits them in one transaction (one fsync) and only then answers each
//! caller. A failed commit fails every write in it, and each caller retries its own.
//! Within a commit each frame and close is checked against its session's epoch (the row
//! locked first, in id order, so two nodes' writers cannot deadlock on each other): a
//! write from a node that lost the session is refused alone, the others still commit.

use super::records::{FrameRecord, SessionRecord, SnapshotRecord};
use super::{Backend, StorageError, StorageStats, lease};
use sqlx::{AnyPool, Row};
use std::collections::BTreeMap;
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};

pub(super) enum Op {
    CreateSession(SessionRecord),
    AppendFrame(FrameRecord),
    PutSnapshot(SnapshotRecord),
    CloseSession {
        id: String,
        epoch: i64,
        final_info_json: String,
        closed_at_s: f64,
        reason: String,
    },
    Sweep {
        cutoff_s: f64,
    },
}

pub(super) struct Write {
    pub op: Op,
    pub reply: oneshot::Sender<Result<(), StorageError>>,
}

pub(super) struct Params {
    pub window: Duration,
    pub max_batch: usize,
    /// Written as the owner of every session this node creates (with a lease that has
    /// already ended, see [`commit`]).
    pub node_id: String,
    /// A committed frame extends its session's lease to its time plus this.
    pub lease_s: f64,
}

/// Queue depth in front of the writer; a full queue makes writers wait (backpressure).
const QUEUE: usize = 4096;

pub(super) fn start(
    pool: AnyPool,
    backend: Backend,
    params: Params,
    stats: StorageStats,
) -> mpsc::Sender<Write> {
    let (tx, rx) = mpsc::channel(QUEUE);
    tokio::spawn(run(pool, backend, params, stats, rx));
    tx
}

/// Ends when every sender is gone, after committing what they queued.
async fn run(
    pool: AnyPool,
    backend: Backend,
    params: Params,
    stats: StorageStats,
    mut rx: mpsc::Receiver<Write>,
) {
    while let Some(first) = rx.recv().await {
        let mut batch = vec![first];
        if !params.window.is_zero() {
            let until = tokio::time::Instant::now() + params.window;
            while batch.len() < params.max_batch {
                match tokio::time::timeout_at(until, rx.recv()).await {
                    Ok(Some(w)) => batch.push(w),
                    Ok(None) | Err(_) => break,
                }
            }
        }
        while batch.len() < params.max_batch {
            match rx.try_recv() {
                Ok(w) => batch.push(w),
                Err(_) => break,
            }
        }
        let results = match commit(&pool, backend, &params, &batch).await {
            Ok(results) => {
                stats.commits.inc();
                for (w, r) in batch.iter().zip(&results) {
                    match r {
                        Ok(()) => {
                            stats.records.inc();
                            match &w.op {
                                Op::AppendFrame(f) => {
                                    stats.frames.inc();
                                    stats.frame_bytes.inc_by(f.bytes() as u64);
                                }
                                Op::PutSnapshot(s) => {
                                    stats.snapshots.inc();
                                    stats.snapshot_bytes.inc_by(s.state_zstd.len() as u64);
                                }
                                _ => {}
                            }
                        }
                        Err(e) => {
                            stats.fenced_writes.inc();
                            tracing::warn!(error = %e, "write refused");
                        }
                    }
                }
                results
            }
            Err(e) => {
                stats.commit_failures.inc();
                tracing::error!(error = %e, records = batch.len(), "storage commit failed");
                vec![Err(e); batch.len()]
            }
        };
        for (w, result) in batch.into_iter().zip(results) {
            // A caller that gave up waiting is fine: its record is committed or not, and
            // it will retry or re-read either way.
            let _ = w.reply.send(result);
        }
    }
}

/// The session ids whose epoch the batch's frames and closes are checked against, sorted.
fn fenced_ids(batch: &[Write]) -> Vec<&str> {
    let mut ids: Vec<&str> = batch
        .iter()
        .filter_map(|w| match &w.op {
            Op::AppendFrame(f) => Some(f.session_id.as_str()),
            Op::PutSnapshot(s) => Some(s.session_id.as_str()),
            Op::CloseSession { id, .. } => Some(id.as_str()),
            Op::CreateSession(_) | Op::Sweep { .. } => None,
        })
        .collect();
    ids.sort_unstable();
    ids.dedup();
    ids
}

/// A session's row as the transaction sees it: its epoch, and whether it is closed.
#[derive(Clone, Copy)]
struct Owned {
    epoch: i64,
    closed: bool,
}

/// One transaction for the batch. `Err`: nothing was committed. `Ok`: one result per
/// write, in order; a refused write (stale epoch) left nothing behind.
async fn commit(
    pool: &AnyPool,
    backend: Backend,
    params: &Params,
    batch: &[Write],
) -> Result<Vec<Result<(), StorageError>>, StorageError> {
    let mut tx = pool.begin().await?;
    let mut rows: BTreeMap<&str, Option<Owned>> = BTreeMap::new();
    for id in fenced_ids(batch) {
        let row = sqlx::query(lease::epoch_query(backend))
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        let owned = match row {
            Some(r) => Some(Owned {
                epoch: r.try_get("epoch")?,
                closed: r.try_get::<Option<f64>, _>("closed_at_s")?.is_some(),
            }),
            None => None,
        };
        rows.insert(id, owned);
    }
    let fenced = |id: &str, epoch: i64| StorageError::Fenced {
        id: id.to_string(),
        epoch,
    };
    // The latest frame time per session, for its lease.
    let mut leases: BTreeMap<&str, f64> = BTreeMap::new();
    let mut results = Vec::with_capacity(batch.len());
    for w in batch {
        match &w.op {
            Op::CreateSession(s) => {
                sqlx::query(
                    "INSERT INTO sessions (id, request, created_at_s, owner, llm_question_budget, \
                     owner_node, epoch, lease_until_s) VALUES ($1, $2, $3, $4, $5, $6, 1, $7) \
                     ON CONFLICT (id) DO NOTHING",
                )
                .bind(&s.id)
                .bind(&s.request_json)
                .bind(s.created_at_s)
                .bind(&s.owner)
                .bind(
                    s.llm_question_budget
                        .map(|n| i64::try_from(n).unwrap_or(i64::MAX)),
                )
                .bind(&params.node_id)
                // Its lease starts ended: the node its first request reaches (the
                // proxy's node for its id, not always the one that created it) takes it
                // over at once, and holds it from its first frame on.
                .bind(s.created_at_s)
                .execute(&mut *tx)
                .await?;
                results.push(Ok(()));
            }
            Op::AppendFrame(f) => {
                let current = rows.get(f.session_id.as_str()).copied().flatten();
                if !current.is_some_and(|o| o.epoch == f.epoch && !o.closed) {
                    results.push(Err(fenced(&f.session_id, f.epoch)));
                    continue;
                }
                sqlx::query(
                    "INSERT INTO frames (session_id, seq, step, stored_at_s, frame, decision, \
                     reasoner_tape) VALUES ($1, $2, $3, $4, $5, $6, $7) \
                     ON CONFLICT (session_id, seq) DO NOTHING",
                )
                .bind(&f.session_id)
                .bind(f.seq)
                .bind(f.step)
                .bind(f.stored_at_s)
                .bind(&f.frame_zstd)
                .bind(&f.decision_zstd)
                .bind(&f.tape_zstd)
                .execute(&mut *tx)
                .await?;
                let at = leases.entry(f.session_id.as_str()).or_insert(f.stored_at_s);
                *at = at.max(f.stored_at_s);
                results.push(Ok(()));
            }
            Op::PutSnapshot(snap) => {
                // Only the epoch is checked: a session's last snapshot may follow its close
                // (a delete closes it before its actor stops), and is what a closed
                // session is read back from.
                let current = rows.get(snap.session_id.as_str()).copied().flatten();
                if current.is_none_or(|o| o.epoch != snap.epoch) {
                    results.push(Err(fenced(&snap.session_id, snap.epoch)));
                    continue;
                }
                sqlx::query(
                    "INSERT INTO snapshots (session_id, seq, stored_at_s, state) \
                     VALUES ($1, $2, $3, $4) ON CONFLICT (session_id, seq) DO NOTHING",
                )
                .bind(&snap.session_id)
                .bind(snap.seq)
                .bind(snap.stored_at_s)
                .bind(&snap.state_zstd)
                .execute(&mut *tx)
                .await?;
                sqlx::query("DELETE FROM snapshots WHERE session_id = $1 AND seq < $2")
                    .bind(&snap.session_id)
                    .bind(snap.seq)
                    .execute(&mut *tx)
                    .await?;
                results.push(Ok(()));
            }
            Op::CloseSession {
                id,
                epoch,
                final_info_json,
                closed_at_s,
                reason,
            } => {
                // A close may follow another close (a delete, then the actor's own close
                // with its final state): only the epoch is checked.
                let current = rows.get(id.as_str()).copied().flatten();
                if current.is_none_or(|o| o.epoch != *epoch) {
                    results.push(Err(fenced(id, *epoch)));
                    continue;
                }
                sqlx::query(
                    "UPDATE sessions SET closed_at_s = $1, close_reason = $2, final_info = $3 \
                     WHERE id = $4",
                )
                .bind(*closed_at_s)
                .bind(reason)
                .bind(final_info_json)
                .bind(id)
                .execute(&mut *tx)
                .await?;
                rows.insert(
                    id.as_str(),
                    Some(Owned {
                        epoch: *epoch,
                        closed: true,
                    }),
                );
                results.push(Ok(()));
            }
            Op::Sweep { cutoff_s } => {
                // Frames go with their session (ON DELETE CASCADE); SQLite enforces it
                // only with foreign_keys on, so they are deleted explicitly too.
                if backend == Backend::Sqlite {
                    for table in ["frames", "snapshots"] {
                        sqlx::query(&format!(
                            "DELETE FROM {table} WHERE session_id IN (SELECT id FROM sessions \
                             WHERE closed_at_s IS NOT NULL AND closed_at_s <= $1)"
                        ))
                        .bind(*cutoff_s)
                        .execute(&mut *tx)
                        .await?;
                    }
                }
                sqlx::query(
                    "DELETE FROM sessions WHERE closed_at_s IS NOT NULL AND closed_at_s <= $1",
                )
                .bind(*cutoff_s)
                .execute(&mut *tx)
                .await?;
                results.push(Ok(()));
            }
        }
    }
    for (id, at_s) in leases {
        sqlx::query("UPDATE sessions SET lease_until_s = $1 WHERE id = $2")
            .bind(at_s + params.lease_s)
            .bind(id)
            .execute(&mut *tx)
            .await?;
    }
    tx.commit().await?;
    Ok(results)
}

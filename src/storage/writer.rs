//! Group commit: the one task that writes. Every actor's write waits in one queue; the
//! writer takes the first, gathers what else arrives within `commit_window_ms` (up to
//! `max_batch`), commits them in one transaction (one fsync) and only then answers each
//! caller. A failed commit fails every write in it, and each caller retries its own.

use super::records::{FrameRecord, SessionRecord};
use super::{Backend, StorageError, StorageStats};
use sqlx::AnyPool;
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};

pub(super) enum Op {
    CreateSession(SessionRecord),
    AppendFrame(FrameRecord),
    CloseSession {
        id: String,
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
        let result = commit(&pool, backend, &batch).await;
        match &result {
            Ok(()) => {
                stats.commits.inc();
                stats.records.inc_by(batch.len() as u64);
                for w in &batch {
                    if let Op::AppendFrame(f) = &w.op {
                        stats.frames.inc();
                        stats.frame_bytes.inc_by(f.bytes() as u64);
                    }
                }
            }
            Err(e) => {
                stats.commit_failures.inc();
                tracing::error!(error = %e, records = batch.len(), "storage commit failed");
            }
        }
        for w in batch {
            // A caller that gave up waiting is fine: its record is committed or not, and
            // it will retry or re-read either way.
            let _ = w.reply.send(result.clone());
        }
    }
}

async fn commit(pool: &AnyPool, backend: Backend, batch: &[Write]) -> Result<(), StorageError> {
    let mut tx = pool.begin().await?;
    for w in batch {
        match &w.op {
            Op::CreateSession(s) => {
                sqlx::query(
                    "INSERT INTO sessions (id, request, created_at_s, owner, llm_question_budget) \
                     VALUES ($1, $2, $3, $4, $5) ON CONFLICT (id) DO NOTHING",
                )
                .bind(&s.id)
                .bind(&s.request_json)
                .bind(s.created_at_s)
                .bind(&s.owner)
                .bind(
                    s.llm_question_budget
                        .map(|n| i64::try_from(n).unwrap_or(i64::MAX)),
                )
                .execute(&mut *tx)
                .await?;
            }
            Op::AppendFrame(f) => {
                sqlx::query(
                    "INSERT INTO frames (session_id, seq, step, stored_at_s, frame, decision) \
                     VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (session_id, seq) DO NOTHING",
                )
                .bind(&f.session_id)
                .bind(f.seq)
                .bind(f.step)
                .bind(f.stored_at_s)
                .bind(&f.frame_zstd)
                .bind(&f.decision_zstd)
                .execute(&mut *tx)
                .await?;
            }
            Op::CloseSession {
                id,
                final_info_json,
                closed_at_s,
                reason,
            } => {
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
            }
            Op::Sweep { cutoff_s } => {
                // Frames go with their session (ON DELETE CASCADE); SQLite enforces it
                // only with foreign_keys on, so they are deleted explicitly too.
                if backend == Backend::Sqlite {
                    sqlx::query(
                        "DELETE FROM frames WHERE session_id IN \
                         (SELECT id FROM sessions WHERE closed_at_s IS NOT NULL AND closed_at_s <= $1)",
                    )
                    .bind(*cutoff_s)
                    .execute(&mut *tx)
                    .await?;
                }
                sqlx::query(
                    "DELETE FROM sessions WHERE closed_at_s IS NOT NULL AND closed_at_s <= $1",
                )
                .bind(*cutoff_s)
                .execute(&mut *tx)
                .await?;
            }
        }
    }
    tx.commit().await?;
    Ok(())
}

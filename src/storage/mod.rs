//! Durable sessions: every acknowledged frame, with the decision it got, in SQLite (the
//! embedded default) or PostgreSQL (clusters), behind one interface.
//!
//! The contract the rest of the service relies on:
//! - a session's row is durable before `POST /v1/sessions` answers 201;
//! - a frame's record (the frame as the wire protobuf, and its decision) is durable before
//!   the decision is sent; writes from every session go through one writer task that
//!   commits whatever has queued in one transaction, so one fsync covers many frames
//!   ([`writer`]);
//! - a session is rebuilt by replaying its frames through the same deterministic pipeline
//!   (`session::actor`), so the store holds inputs and outputs, never the navigator's
//!   internal state.
//!
//! Both backends run through sqlx's `Any` driver with plain SQL (no compile-time query
//! checks, so building needs no database). The schema is versioned ([`schema`]) and
//! migrated at start-up.

mod lease;
mod records;
mod schema;
mod writer;

pub use lease::Acquired;
pub use records::{
    FrameRecord, SessionRecord, SnapshotRecord, StoredDecision, StoredFrame, StoredSession,
    StoredSnapshot, decompress, encode_frame,
};

use prometheus_client::metrics::counter::Counter;
use serde::{Deserialize, Serialize};
use sgnav_client::wire::SessionInfo;
use sqlx::any::{AnyPoolOptions, install_default_drivers};
use sqlx::{AnyPool, Row};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};

/// `[storage]` in the configuration.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct StorageConfig {
    /// `sqlite://PATH` (the file and its directory are created), `postgres://...`, or
    /// `none`: sessions live in memory only and are lost on restart.
    pub url: String,
    /// After the first write of a group arrives, how long the writer waits for more before
    /// it commits (0: commit whatever has queued, at once).
    pub commit_window_ms: u64,
    /// Most records in one commit.
    pub max_batch: usize,
    /// How long a closed session's records are kept, seconds (0: deleted when it closes).
    pub retention_closed_s: f64,
    /// Connections in the read and write pool.
    pub max_connections: u32,
    /// This node's name in the sessions' ownership records (several nodes share one
    /// PostgreSQL). Empty: the `HOSTNAME` environment variable, else the machine's host
    /// name, else `sgnav`. A node that
    /// restarts under the same name takes its sessions back at once; under a new name it
    /// waits for their leases to run out.
    pub node_id: String,
    /// How long a session stays its owner's after the owner's last committed frame,
    /// seconds: another node takes it over only once this has run out.
    pub lease_s: f64,
    /// A session's state is stored after every this many acknowledged frames, so a
    /// restore replays at most this many (0: not by count).
    pub snapshot_every_frames: u64,
    /// ... or once this many seconds have passed since its last snapshot, checked after
    /// each acknowledged frame, so a slow robot's restore does not replay long (0: not by
    /// time). Both 0: no snapshots; a restore replays every frame.
    pub snapshot_every_s: f64,
}

impl Default for StorageConfig {
    fn default() -> Self {
        Self {
            url: "sqlite://./sgnav-data/sgnav.db".to_string(),
            commit_window_ms: 2,
            max_batch: 512,
            retention_closed_s: 7.0 * 24.0 * 3600.0,
            max_connections: 4,
            node_id: String::new(),
            lease_s: 5.0,
            snapshot_every_frames: 50,
            snapshot_every_s: 60.0,
        }
    }
}

impl StorageConfig {
    pub fn enabled(&self) -> bool {
        self.url != "none"
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.enabled()
            && !(self.url.starts_with("sqlite:")
                || self.url.starts_with("postgres://")
                || self.url.starts_with("postgresql://"))
        {
            return Err(format!(
                "storage.url must be `none`, `sqlite://PATH` or `postgres://...`, not `{}`",
                self.url
            ));
        }
        if self.max_batch == 0 || self.max_connections == 0 {
            return Err("storage.max_batch and storage.max_connections must be at least 1".into());
        }
        if !self.retention_closed_s.is_finite() || self.retention_closed_s < 0.0 {
            return Err("storage.retention_closed_s must be 0 or more".into());
        }
        if !(self.snapshot_every_s.is_finite() && self.snapshot_every_s >= 0.0) {
            return Err("storage.snapshot_every_s must be 0 or more".into());
        }
        if !(self.lease_s.is_finite() && self.lease_s > 0.0) {
            return Err("storage.lease_s must be a positive number".into());
        }
        if self.node_id.len() > 253 || self.node_id.chars().any(char::is_control) {
            return Err("storage.node_id must be at most 253 printable characters".into());
        }
        Ok(())
    }

    /// The node name written into ownership records (see [`StorageConfig::node_id`]).
    /// Nodes that share a store must resolve to distinct names.
    pub fn resolved_node_id(&self) -> String {
        if !self.node_id.is_empty() {
            return self.node_id.clone();
        }
        let usable = |h: &String| !h.is_empty() && h.len() <= 253;
        std::env::var("HOSTNAME")
            .ok()
            .filter(usable)
            .or_else(|| gethostname::gethostname().into_string().ok().filter(usable))
            .unwrap_or_else(|| "sgnav".to_string())
    }
}

/// What the storage layer can fail with; the API answers 503 `storage-unavailable` with
/// `Retry-After` for every one of them (the frame was not acknowledged, so re-sending it
/// is safe).
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum StorageError {
    #[error("storage: {0}")]
    Database(String),
    #[error("storage: the writer has stopped")]
    WriterGone,
    #[error("storage: a stored record is corrupt: {0}")]
    Corrupt(String),
    #[error("storage: {0}")]
    Config(String),
    /// The write came from a node that no longer owns the session (another node took it
    /// over and raised its epoch); it was refused, and nothing of it is stored.
    #[error("session {id} is now served by another node (epoch {epoch} is stale)")]
    Fenced { id: String, epoch: i64 },
}

impl From<sqlx::Error> for StorageError {
    fn from(e: sqlx::Error) -> Self {
        Self::Database(e.to_string())
    }
}

/// Which engine is behind the URL; the few statements that differ are chosen by it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

impl Backend {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Sqlite => "sqlite",
            Self::Postgres => "postgres",
        }
    }
}

/// The writer's counts, as the `sgnav_storage_*` families of `/metrics` (cheap to clone:
/// each counter is shared).
#[derive(Debug, Clone, Default)]
pub struct StorageStats {
    pub commits: Counter,
    pub records: Counter,
    pub frame_bytes: Counter,
    pub frames: Counter,
    pub commit_failures: Counter,
    pub fenced_writes: Counter,
    pub takeovers: Counter,
    pub snapshots: Counter,
    pub snapshot_bytes: Counter,
}

impl StorageStats {
    pub fn register(&self, registry: &mut prometheus_client::registry::Registry) {
        registry.register(
            "storage_commits",
            "Store transactions committed (one fsync each)",
            self.commits.clone(),
        );
        registry.register(
            "storage_records",
            "Records committed (sessions, frames, closes)",
            self.records.clone(),
        );
        registry.register(
            "storage_frames",
            "Frame records committed",
            self.frames.clone(),
        );
        registry.register(
            "storage_frame_bytes",
            "Bytes of frame records committed (compressed frame and decision)",
            self.frame_bytes.clone(),
        );
        registry.register(
            "storage_commit_failures",
            "Store transactions that failed (every write in them was refused)",
            self.commit_failures.clone(),
        );
        registry.register(
            "storage_fenced_writes",
            "Writes refused because another node had taken the session over (stale epoch)",
            self.fenced_writes.clone(),
        );
        registry.register(
            "storage_snapshots",
            "Session snapshots committed",
            self.snapshots.clone(),
        );
        registry.register(
            "storage_snapshot_bytes",
            "Bytes of session snapshots committed (compressed)",
            self.snapshot_bytes.clone(),
        );
        registry.register(
            "storage_takeovers",
            "Sessions this node took over from another node whose lease had run out",
            self.takeovers.clone(),
        );
    }
}

/// Cheap to clone; one per service, shared by every actor.
#[derive(Clone)]
pub struct Storage {
    inner: Arc<Inner>,
}

struct Inner {
    pool: AnyPool,
    backend: Backend,
    writes: mpsc::Sender<writer::Write>,
    retention_closed_s: f64,
    node_id: String,
    lease_s: f64,
    stats: StorageStats,
}

/// The SQLite file a `sqlite://` URL names (none for in-memory databases).
fn sqlite_path(url: &str) -> Option<std::path::PathBuf> {
    let rest = url
        .strip_prefix("sqlite://")
        .or_else(|| url.strip_prefix("sqlite:"))?;
    let path = rest.split('?').next().unwrap_or(rest);
    if path.is_empty() || path.starts_with(":memory:") {
        return None;
    }
    Some(std::path::PathBuf::from(path))
}

impl Storage {
    /// Connects, migrates the schema and starts the writer, which counts into `stats`;
    /// `None` when `storage.url` is `none`.
    pub async fn open(
        cfg: &StorageConfig,
        stats: StorageStats,
    ) -> Result<Option<Self>, StorageError> {
        if !cfg.enabled() {
            return Ok(None);
        }
        cfg.validate().map_err(StorageError::Config)?;
        install_default_drivers();
        let backend = if cfg.url.starts_with("sqlite:") {
            Backend::Sqlite
        } else {
            Backend::Postgres
        };
        let mut url = cfg.url.clone();
        if backend == Backend::Sqlite {
            if let Some(path) = sqlite_path(&url)
                && let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
            {
                std::fs::create_dir_all(dir).map_err(|e| {
                    StorageError::Config(format!("cannot create {}: {e}", dir.display()))
                })?;
            }
            if !url.contains("mode=") {
                url.push_str(if url.contains('?') {
                    "&mode=rwc"
                } else {
                    "?mode=rwc"
                });
            }
        }
        // PostgreSQL: a node that stops mid-transaction (paused, cut off) must not hold a
        // session's row lock for longer than a lease, or no other node could take the
        // session over; and nothing here waits on a lock for longer than that either (it
        // fails, and the request is retried).
        let lease_ms = (cfg.lease_s * 1000.0).round().clamp(100.0, 86_400_000.0) as u64;
        let pool = AnyPoolOptions::new()
            .max_connections(cfg.max_connections)
            .acquire_timeout(Duration::from_secs(10))
            .after_connect(move |conn, _meta| {
                Box::pin(async move {
                    if backend == Backend::Postgres {
                        for setting in [
                            format!("SET idle_in_transaction_session_timeout = {lease_ms}"),
                            format!("SET lock_timeout = {lease_ms}"),
                        ] {
                            sqlx::query(&setting).execute(&mut *conn).await?;
                        }
                    }
                    if backend == Backend::Sqlite {
                        // WAL: readers never block the writer. FULL: a commit is on disk
                        // (the WAL is fsynced) before it returns, which the ack relies on.
                        for pragma in [
                            "PRAGMA journal_mode = WAL",
                            "PRAGMA synchronous = FULL",
                            "PRAGMA busy_timeout = 5000",
                            "PRAGMA foreign_keys = ON",
                        ] {
                            sqlx::query(pragma).execute(&mut *conn).await?;
                        }
                    }
                    Ok(())
                })
            })
            .connect(&url)
            .await?;
        schema::migrate(&pool, backend).await?;
        let node_id = cfg.resolved_node_id();
        let writes = writer::start(
            pool.clone(),
            backend,
            writer::Params {
                window: Duration::from_millis(cfg.commit_window_ms),
                max_batch: cfg.max_batch,
                node_id: node_id.clone(),
                lease_s: cfg.lease_s,
            },
            stats.clone(),
        );
        tracing::info!(
            backend = backend.as_str(),
            node_id = %node_id,
            "storage ready: sessions are durable"
        );
        Ok(Some(Self {
            inner: Arc::new(Inner {
                pool,
                backend,
                writes,
                retention_closed_s: cfg.retention_closed_s,
                node_id,
                lease_s: cfg.lease_s,
                stats,
            }),
        }))
    }

    pub fn backend(&self) -> Backend {
        self.inner.backend
    }

    /// The name this node writes into ownership records.
    pub fn node_id(&self) -> &str {
        &self.inner.node_id
    }

    async fn write(&self, op: writer::Op) -> Result<(), StorageError> {
        let (reply, done) = oneshot::channel();
        self.inner
            .writes
            .send(writer::Write { op, reply })
            .await
            .map_err(|_| StorageError::WriterGone)?;
        done.await.map_err(|_| StorageError::WriterGone)?
    }

    /// Durable when it returns `Ok`.
    pub async fn create_session(&self, rec: SessionRecord) -> Result<(), StorageError> {
        self.write(writer::Op::CreateSession(rec)).await
    }

    /// Durable when it returns `Ok`; writing the same `(session, seq)` again is a no-op.
    /// Refused with [`StorageError::Fenced`] when the record's epoch is no longer the
    /// session's (another node took it over); committed, it extends this node's lease.
    pub async fn append_frame(&self, rec: FrameRecord) -> Result<(), StorageError> {
        self.write(writer::Op::AppendFrame(rec)).await
    }

    /// Keeps `rec` as the session's latest snapshot (older ones are deleted in the same
    /// transaction); refused with [`StorageError::Fenced`] like a frame.
    pub async fn put_snapshot(&self, rec: SnapshotRecord) -> Result<(), StorageError> {
        self.write(writer::Op::PutSnapshot(rec)).await
    }

    /// The session's latest snapshot, if it has one.
    pub async fn latest_snapshot(&self, id: &str) -> Result<Option<StoredSnapshot>, StorageError> {
        let row = sqlx::query(
            "SELECT seq, state FROM snapshots WHERE session_id = $1 ORDER BY seq DESC LIMIT 1",
        )
        .bind(id)
        .fetch_optional(&self.inner.pool)
        .await?;
        row.map(|r| {
            Ok(StoredSnapshot {
                seq: u64::try_from(r.try_get::<i64, _>("seq")?)
                    .map_err(|_| StorageError::Corrupt("negative snapshot seq".into()))?,
                state_zstd: r.try_get("state")?,
            })
        })
        .transpose()
    }

    /// The decisions (without their frames) with `seq <= up_to_seq`, in order.
    pub async fn decisions_through(
        &self,
        id: &str,
        up_to_seq: u64,
    ) -> Result<Vec<StoredDecision>, StorageError> {
        let rows = sqlx::query(
            "SELECT seq, decision FROM frames WHERE session_id = $1 AND seq <= $2 ORDER BY seq",
        )
        .bind(id)
        .bind(i64::try_from(up_to_seq).unwrap_or(i64::MAX))
        .fetch_all(&self.inner.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(StoredDecision {
                    seq: u64::try_from(r.try_get::<i64, _>("seq")?)
                        .map_err(|_| StorageError::Corrupt("negative seq".into()))?,
                    decision_zstd: r.try_get("decision")?,
                })
            })
            .collect()
    }

    /// Every frame with `seq > after_seq` (all of them for `None`), in order.
    pub async fn frames_after(
        &self,
        id: &str,
        after_seq: Option<u64>,
    ) -> Result<Vec<StoredFrame>, StorageError> {
        const PAGE: usize = 1000;
        let mut out: Vec<StoredFrame> = Vec::new();
        loop {
            let after = out.last().map(|f| f.seq).or(after_seq);
            let page = self.frames(id, after, PAGE).await?;
            let done = page.len() < PAGE;
            out.extend(page);
            if done {
                return Ok(out);
            }
        }
    }

    /// Marks the session closed (it is not restored again) and keeps its final state;
    /// refused with [`StorageError::Fenced`] unless this node still owns it at `epoch`.
    pub async fn close_session(
        &self,
        id: &str,
        epoch: i64,
        final_info_json: String,
        closed_at_s: f64,
        reason: &str,
    ) -> Result<(), StorageError> {
        self.write(writer::Op::CloseSession {
            id: id.to_string(),
            epoch,
            final_info_json,
            closed_at_s,
            reason: reason.to_string(),
        })
        .await
    }

    /// The session's row, if the store has it.
    pub async fn session(&self, id: &str) -> Result<Option<StoredSession>, StorageError> {
        let row = sqlx::query(
            "SELECT id, request, created_at_s, closed_at_s, close_reason, final_info, owner, \
             llm_question_budget, owner_node, epoch, lease_until_s FROM sessions WHERE id = $1",
        )
        .bind(id)
        .fetch_optional(&self.inner.pool)
        .await?;
        row.map(|r| records::session_from_row(&r)).transpose()
    }

    /// The final states of the sessions closed at or after `since_s`, the latest closed
    /// first, at most `limit`.
    pub async fn recently_closed(
        &self,
        since_s: f64,
        limit: usize,
    ) -> Result<Vec<SessionInfo>, StorageError> {
        let rows = sqlx::query(
            "SELECT final_info FROM sessions WHERE closed_at_s IS NOT NULL \
             AND closed_at_s >= $1 AND final_info IS NOT NULL \
             ORDER BY closed_at_s DESC, id LIMIT $2",
        )
        .bind(since_s)
        .bind(i64::try_from(limit).unwrap_or(i64::MAX))
        .fetch_all(&self.inner.pool)
        .await?;
        rows.iter()
            .map(|r| records::final_info_of(&r.try_get::<String, _>("final_info")?))
            .collect()
    }

    /// Frames with `seq > after_seq`, in order, at most `limit`.
    pub async fn frames(
        &self,
        id: &str,
        after_seq: Option<u64>,
        limit: usize,
    ) -> Result<Vec<StoredFrame>, StorageError> {
        let after = match after_seq {
            Some(s) => i64::try_from(s).unwrap_or(i64::MAX),
            None => -1,
        };
        let limit = i64::try_from(limit).unwrap_or(i64::MAX);
        let rows = sqlx::query(
            "SELECT seq, step, stored_at_s, frame, decision, reasoner_tape FROM frames \
             WHERE session_id = $1 AND seq > $2 ORDER BY seq LIMIT $3",
        )
        .bind(id)
        .bind(after)
        .bind(limit)
        .fetch_all(&self.inner.pool)
        .await?;
        rows.iter().map(records::frame_from_row).collect()
    }

    /// How many frames the store has for the session.
    pub async fn frame_count(&self, id: &str) -> Result<u64, StorageError> {
        let row = sqlx::query("SELECT COUNT(*) AS n FROM frames WHERE session_id = $1")
            .bind(id)
            .fetch_one(&self.inner.pool)
            .await?;
        let n: i64 = row.try_get("n")?;
        Ok(u64::try_from(n).unwrap_or(0))
    }

    /// Every frame of the session, in order.
    pub async fn all_frames(&self, id: &str) -> Result<Vec<StoredFrame>, StorageError> {
        self.frames_after(id, None).await
    }

    /// `/readyz`: the database answers.
    pub async fn health(&self) -> Result<(), StorageError> {
        sqlx::query("SELECT 1").execute(&self.inner.pool).await?;
        Ok(())
    }

    /// Deletes the sessions (and their frames) closed longer ago than the retention.
    pub async fn sweep(&self, now_s: f64) -> Result<(), StorageError> {
        let cutoff = now_s - self.inner.retention_closed_s;
        self.write(writer::Op::Sweep { cutoff_s: cutoff }).await
    }
}

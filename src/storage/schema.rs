//! The store's schema, as numbered migrations applied in order at start-up and recorded
//! in `schema_migrations`, so an older database is brought forward and a newer one (from
//! a later release) is refused instead of misread.

use super::{Backend, StorageError};
use sqlx::{AnyConnection, AnyPool, Connection, Row};

/// One schema step. The statements are the same in both engines except for the binary
/// column type, written `BLOB_TYPE` here: `BLOB` in SQLite, `BYTEA` in PostgreSQL.
struct Migration {
    version: i64,
    description: &'static str,
    statements: &'static [&'static str],
}

const MIGRATIONS: &[Migration] = &[
    Migration {
        version: 1,
        description: "sessions and their frames",
        statements: &[
            "CREATE TABLE sessions (
            id TEXT PRIMARY KEY,
            request TEXT NOT NULL,
            created_at_s DOUBLE PRECISION NOT NULL,
            closed_at_s DOUBLE PRECISION,
            close_reason TEXT,
            final_info TEXT
        )",
            "CREATE TABLE frames (
            session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
            seq BIGINT NOT NULL,
            step BIGINT NOT NULL,
            stored_at_s DOUBLE PRECISION NOT NULL,
            frame BLOB_TYPE NOT NULL,
            decision BLOB_TYPE NOT NULL,
            PRIMARY KEY (session_id, seq)
        )",
            "CREATE INDEX sessions_open ON sessions (closed_at_s)",
        ],
    },
    Migration {
        version: 2,
        description: "the API key that owns each session, and its LLM question budget",
        statements: &[
            "ALTER TABLE sessions ADD COLUMN owner TEXT",
            "ALTER TABLE sessions ADD COLUMN llm_question_budget BIGINT",
        ],
    },
    Migration {
        version: 3,
        description: "session ownership: owner node, fencing epoch, lease expiry",
        statements: &[
            "ALTER TABLE sessions ADD COLUMN owner_node TEXT",
            "ALTER TABLE sessions ADD COLUMN epoch BIGINT NOT NULL DEFAULT 0",
            "ALTER TABLE sessions ADD COLUMN lease_until_s DOUBLE PRECISION",
        ],
    },
    Migration {
        version: 4,
        description: "session snapshots: the navigator's state after a frame",
        statements: &["CREATE TABLE snapshots (
            session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
            seq BIGINT NOT NULL,
            stored_at_s DOUBLE PRECISION NOT NULL,
            state BLOB_TYPE NOT NULL,
            PRIMARY KEY (session_id, seq)
        )"],
    },
    Migration {
        version: 5,
        description: "the reasoner's answers each frame consumed (LLM sessions)",
        statements: &["ALTER TABLE frames ADD COLUMN reasoner_tape BLOB_TYPE"],
    },
];

/// The newest schema this build knows.
pub fn latest_version() -> i64 {
    MIGRATIONS.last().map(|m| m.version).unwrap_or(0)
}

/// A fixed key for PostgreSQL's session-level advisory lock: nodes starting together on
/// one database migrate one at a time, and each later one finds the schema current.
const MIGRATION_LOCK_KEY: i64 = 0x5367_6e61_7601;

/// Applies every migration newer than the database's, one node at a time: in PostgreSQL
/// on one connection that holds the migration lock for the whole run, each migration in
/// its own transaction; in SQLite in one `BEGIN IMMEDIATE` transaction (its DDL is
/// transactional, and the immediate lock keeps a second process out until it commits).
pub async fn migrate(pool: &AnyPool, backend: Backend) -> Result<(), StorageError> {
    // Detached: it leaves the pool and closes when done, so the lock settings changed on
    // it below never reach another statement.
    let mut conn = pool.acquire().await?.detach();
    match backend {
        Backend::Postgres => {
            // Waiting for another node's migration is not bounded by the pool's lock
            // timeout.
            sqlx::query("SET lock_timeout = 0")
                .execute(&mut conn)
                .await?;
            // Wrapped so the row holds an integer: the Any driver has no type for `void`.
            sqlx::query("SELECT 1 AS locked FROM (SELECT pg_advisory_lock($1)) AS l")
                .bind(MIGRATION_LOCK_KEY)
                .execute(&mut conn)
                .await?;
            let result = migrate_on(&mut conn, backend).await;
            // Released with the connection too; unlocking here lets the next node go on
            // at once.
            if let Err(e) = sqlx::query("SELECT pg_advisory_unlock($1)")
                .bind(MIGRATION_LOCK_KEY)
                .execute(&mut conn)
                .await
            {
                tracing::warn!(error = %e, "releasing the migration lock failed");
            }
            result
        }
        Backend::Sqlite => {
            sqlx::query("BEGIN IMMEDIATE").execute(&mut conn).await?;
            match migrate_on(&mut conn, backend).await {
                Ok(()) => {
                    sqlx::query("COMMIT").execute(&mut conn).await?;
                    Ok(())
                }
                Err(e) => {
                    if let Err(rollback) = sqlx::query("ROLLBACK").execute(&mut conn).await {
                        tracing::warn!(error = %rollback, "rolling the migration back failed");
                    }
                    Err(e)
                }
            }
        }
    }
}

async fn migrate_on(conn: &mut AnyConnection, backend: Backend) -> Result<(), StorageError> {
    sqlx::query(
        "CREATE TABLE IF NOT EXISTS schema_migrations (
            version BIGINT PRIMARY KEY,
            description TEXT NOT NULL,
            applied_at_s DOUBLE PRECISION NOT NULL
        )",
    )
    .execute(&mut *conn)
    .await?;
    let row = sqlx::query("SELECT COALESCE(MAX(version), 0) FROM schema_migrations")
        .fetch_one(&mut *conn)
        .await?;
    let current: i64 = row.try_get(0)?;
    if current > latest_version() {
        return Err(StorageError::Config(format!(
            "the database's schema is version {current}, newer than this build's {}; \
             run a newer sgnav or point storage.url elsewhere",
            latest_version()
        )));
    }
    for m in MIGRATIONS.iter().filter(|m| m.version > current) {
        match backend {
            Backend::Postgres => {
                let mut tx = conn.begin().await?;
                apply(&mut tx, m, "BYTEA").await?;
                tx.commit().await?;
            }
            // Already inside the caller's one transaction.
            Backend::Sqlite => apply(&mut *conn, m, "BLOB").await?,
        }
        tracing::info!(
            version = m.version,
            description = m.description,
            "storage schema migrated"
        );
    }
    Ok(())
}

/// One migration's statements and its row in `schema_migrations`.
async fn apply(conn: &mut AnyConnection, m: &Migration, blob: &str) -> Result<(), StorageError> {
    for sql in m.statements {
        sqlx::query(&sql.replace("BLOB_TYPE", blob))
            .execute(&mut *conn)
            .await?;
    }
    sqlx::query(
        "INSERT INTO schema_migrations (version, description, applied_at_s) VALUES ($1, $2, $3)",
    )
    .bind(m.version)
    .bind(m.description)
    .bind(crate::session::unix_now_s())
    .execute(&mut *conn)
    .await?;
    Ok(())
}

//! The store's schema, as numbered migrations applied in order at start-up and recorded
//! in `schema_migrations`, so an older database is brought forward and a newer one (from
//! a later release) is refused instead of misread.

use super::{Backend, StorageError};
use sqlx::{AnyPool, Row};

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
];

/// The newest schema this build knows.
pub fn latest_version() -> i64 {
    MIGRATIONS.last().map(|m| m.version).unwrap_or(0)
}

/// Applies every migration newer than the database's, each in its own transaction.
pub async fn migrate(pool: &AnyPool, backend: Backend) -> Result<(), StorageError> {
    sqlx::query(
        "CREATE TABLE IF NOT EXISTS schema_migrations (
            version BIGINT PRIMARY KEY,
            description TEXT NOT NULL,
            applied_at_s DOUBLE PRECISION NOT NULL
        )",
    )
    .execute(pool)
    .await?;
    let row = sqlx::query("SELECT COALESCE(MAX(version), 0) FROM schema_migrations")
        .fetch_one(pool)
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
        let mut tx = pool.begin().await?;
        let blob = match backend {
            Backend::Sqlite => "BLOB",
            Backend::Postgres => "BYTEA",
        };
        for sql in m.statements {
            sqlx::query(&sql.replace("BLOB_TYPE", blob))
                .execute(&mut *tx)
                .await?;
        }
        sqlx::query(
            "INSERT INTO schema_migrations (version, description, applied_at_s) VALUES ($1, $2, $3)",
        )
        .bind(m.version)
        .bind(m.description)
        .bind(crate::session::unix_now_s())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        tracing::info!(
            version = m.version,
            description = m.description,
            "storage schema migrated"
        );
    }
    Ok(())
}

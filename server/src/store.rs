//! The SQLite database: opening it with the settings crash safety needs, and running the
//! migrations in `migrations/` at start-up.
//!
//! WAL with `synchronous = NORMAL` survives the process being killed at any moment (a
//! committed transaction is in the WAL before the commit returns); only a power cut can lose
//! the last commits, never corrupt the file. Queries use sqlx's runtime-checked functions, not
//! its compile-time macros, so building needs no `DATABASE_URL`.

use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};

/// Opens (creating if needed) the database at `path` and brings its schema up to date.
pub async fn open(path: &Path) -> Result<SqlitePool, sqlx::Error> {
    let options = SqliteConnectOptions::from_str("sqlite:")?
        .filename(path)
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Normal)
        .busy_timeout(Duration::from_secs(10))
        .foreign_keys(true);
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        .connect_with(options)
        .await?;
    sqlx::migrate!("../migrations").run(&pool).await?;
    Ok(pool)
}

/// Tables of the schema, for [`count_rows`].
pub const TABLES: &[&str] = &[
    "fleets",
    "tokens",
    "vehicles",
    "blobs",
    "logs",
    "jobs",
    "models",
    "model_parameters",
    "model_metrics",
    "drift",
];

/// Rows in `table` (one of [`TABLES`]; anything else is refused, never interpolated).
pub async fn count_rows(pool: &SqlitePool, table: &str) -> Result<i64, sqlx::Error> {
    let Some(table) = TABLES.iter().find(|t| **t == table) else {
        return Err(sqlx::Error::Protocol(format!("unknown table `{table}`")));
    };
    sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT COUNT(*) FROM {table}")))
        .fetch_one(pool)
        .await
}

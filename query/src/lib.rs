//! # query
//!
//! SQL over the lake. [`open`] builds a DataFusion session in which every lake table is
//! registered under its name as its *visible* rows (the rows of files the `files` registry counts,
//! `schema::tables::VISIBLE_FILES_SQL`), plus the views `outcomes`, `skill_outcomes`, `transitions`, `bricks`
//! and `arms`, and the statistical functions of [`udf`]. The views and the named analyses
//! ([`ANALYSES`], behind `skillbase stats`) are `.sql` files in `query/sql/`, loaded as they are.
//!
//! Filters (`--design`, `--since`) restrict the `runs` view through the DataFrame API (no SQL is
//! built from user input), and everything else joins to it. Time travel (`--as-of`) loads every
//! table as of a Delta version of the `files` registry (the lake's commit point) or a timestamp.

pub mod bench;
pub mod display;
pub mod udf;

use deltalake::datafusion::arrow::array::RecordBatch;
use deltalake::datafusion::error::DataFusionError;
use deltalake::datafusion::prelude::{col, lit, SessionConfig, SessionContext};
use deltalake::DeltaTable;
use ingest::lake::Lake;
use schema::tables;

/// The views, in dependency order: (name, SQL).
pub const VIEWS: &[(&str, &str)] = &[
    ("outcomes", include_str!("../sql/outcomes.sql")),
    ("skill_outcomes", include_str!("../sql/skill_outcomes.sql")),
    ("transitions", include_str!("../sql/transitions.sql")),
    ("bricks", include_str!("../sql/bricks.sql")),
    ("arms", include_str!("../sql/arms.sql")),
];

/// The named analyses of `skillbase stats`: (name, SQL).
pub const ANALYSES: &[(&str, &str)] = &[
    ("transitions", include_str!("../sql/stats_transitions.sql")),
    ("skills", include_str!("../sql/stats_skills.sql")),
    ("bricks", include_str!("../sql/stats_bricks.sql")),
    ("bandit", include_str!("../sql/stats_bandit.sql")),
    ("runs", include_str!("../sql/stats_runs.sql")),
];

/// The evaluators' training queries (`evaluators` reads the lake only through these): (name, SQL).
pub const TRAINING: &[(&str, &str)] = &[
    ("invocations", include_str!("../sql/train_invocations.sql")),
    ("offsets", include_str!("../sql/train_offsets.sql")),
    ("runs", include_str!("../sql/train_runs.sql")),
    ("watermark", include_str!("../sql/train_watermark.sql")),
];

/// The SQL of `skillbase export segments` (one labeled row per invocation).
pub const EXPORT_SEGMENTS_SQL: &str = include_str!("../sql/export_segments.sql");

/// The candidate episodes of `skillbase export lerobot` (runs, meta and atomic invocations).
pub const EXPORT_EPISODES_SQL: &str = include_str!("../sql/export_episodes.sql");

pub use deltalake::arrow;
pub use deltalake::arrow::error::ArrowError;
pub use deltalake::datafusion::prelude::SessionContext as Session;
pub use ingest::lake::string_rows;

/// Which state of the lake to read.
#[derive(Debug, Clone, PartialEq)]
pub enum AsOf {
    /// The latest.
    Latest,
    /// The lake as of this Delta version of the `files` registry (each ingest batch is one).
    Version(u64),
    /// The lake as of this time (RFC 3339, e.g. `2026-12-14T10:00:00Z`).
    Timestamp(String),
}

/// Options of a session.
#[derive(Debug, Clone)]
pub struct SessionOptions {
    /// Lake state.
    pub as_of: AsOf,
    /// Only runs of this design.
    pub design: Option<String>,
    /// Only runs that started at or after this time (RFC 3339 or `YYYY-MM-DD`).
    pub since: Option<String>,
}

impl Default for SessionOptions {
    fn default() -> Self {
        SessionOptions { as_of: AsOf::Latest, design: None, since: None }
    }
}

/// Errors of the query layer.
#[derive(Debug, thiserror::Error)]
pub enum QueryError {
    /// The lake could not be opened or read.
    #[error(transparent)]
    Lake(#[from] ingest::lake::LakeError),
    /// A Delta table could not be loaded (as of the requested state).
    #[error("table {table}: {message}")]
    Table {
        /// The table.
        table: String,
        /// What went wrong.
        message: String,
    },
    /// SQL failed (planning or execution); the message carries DataFusion's position if any.
    #[error("{0}")]
    Sql(String),
    /// A statement that writes, refused in a read-only session.
    #[error("{0}")]
    ReadOnly(String),
    /// A bad option value.
    #[error("{0}")]
    Option(String),
}

fn sql_err(e: DataFusionError) -> QueryError {
    QueryError::Sql(e.to_string())
}

fn parse_time(s: &str) -> Result<chrono::DateTime<chrono::Utc>, QueryError> {
    if let Ok(t) = chrono::DateTime::parse_from_rfc3339(s) {
        return Ok(t.with_timezone(&chrono::Utc));
    }
    if let Ok(d) = chrono::NaiveDate::parse_from_str(s, "%Y-%m-%d") {
        return Ok(d.and_hms_opt(0, 0, 0).expect("midnight").and_utc());
    }
    Err(QueryError::Option(format!("{s:?}: not a time (use RFC 3339 like 2026-12-14T10:00:00Z, or 2026-12-14)")))
}

async fn load(
    lake: &Lake,
    t: &tables::Table,
    at: &Option<chrono::DateTime<chrono::Utc>>,
    version: Option<u64>,
) -> Result<DeltaTable, QueryError> {
    let mut table = lake.table(t).await?;
    let err = |e: deltalake::DeltaTableError| QueryError::Table { table: t.name.into(), message: e.to_string() };
    if let Some(v) = version {
        table.load_version(v).await.map_err(err)?;
    } else if let Some(at) = at {
        // a table created after `at` is empty then: its first version stands in
        if let Err(e) = table.load_with_datetime(*at).await {
            if table.version().is_none() {
                return Err(err(e));
            }
        }
    }
    Ok(table)
}

/// Engine settings of every session, each overridable through its `DATAFUSION_*` environment
/// variable (e.g. `DATAFUSION_EXECUTION_BATCH_SIZE=4096`); measured with `skillbase bench query`.
const TUNED: &[(&str, &str)] = &[
    // the joins here rarely prune anything (every visible row has its run), so the filters the
    // hash joins push into the scans are pure cost: 20–30% of the analyses' time
    ("datafusion.optimizer.enable_dynamic_filter_pushdown", "false"),
    // a build side of up to a few million rows is collected once instead of both sides being
    // hash-repartitioned: the signal join stops shuffling its 50 M probe rows (~20%)
    ("datafusion.optimizer.hash_join_single_partition_threshold_rows", "4000000"),
    ("datafusion.optimizer.hash_join_single_partition_threshold", "268435456"),
];

/// The session configuration: DataFusion's defaults, then [`TUNED`], then `DATAFUSION_*` variables.
pub fn session_config() -> Result<SessionConfig, QueryError> {
    let env = |e: DataFusionError| QueryError::Option(format!("DATAFUSION_* environment: {e}"));
    let mut config = SessionConfig::from_env().map_err(env)?;
    for (key, value) in TUNED {
        if std::env::var_os(key.to_uppercase().replace('.', "_")).is_none() {
            config.options_mut().set(key, value).map_err(env)?;
        }
    }
    Ok(config)
}

/// Opens a session over the lake at `location` (see the crate docs).
pub async fn open(location: &str, opts: &SessionOptions) -> Result<SessionContext, QueryError> {
    // reading never creates a lake: a mistyped path is an error, not an empty lake
    let local = if location.contains("://") {
        location.strip_prefix("file://").map(std::path::PathBuf::from)
    } else {
        Some(std::path::PathBuf::from(location))
    };
    if let Some(p) = local.filter(|p| !p.exists()) {
        return Err(QueryError::Option(format!("{}: no lake here (nothing ingested into it yet?)", p.display())));
    }
    let lake = Lake::open(location)?;
    let ctx = SessionContext::new_with_config(session_config()?);
    udf::register(&ctx);
    // the commit point decides the state: a version of `files` maps to its commit time
    let (files_version, at) = match &opts.as_of {
        AsOf::Latest => (None, None),
        AsOf::Timestamp(s) => (None, Some(parse_time(s)?)),
        AsOf::Version(v) => {
            let files = load(&lake, &tables::FILES, &None, Some(*v)).await?;
            let ts = files
                .snapshot()
                .ok()
                .and_then(|s| s.version_timestamp(*v))
                .and_then(chrono::DateTime::from_timestamp_millis);
            (Some(*v), ts)
        }
    };
    for t in tables::TABLES {
        let version = if t.name == "files" { files_version } else { None };
        let at = if t.name == "files" && files_version.is_some() { None } else { at };
        let table = load(&lake, t, &at, version).await?;
        table
            .update_datafusion_session(&ctx.state())
            .map_err(|e| QueryError::Table { table: t.name.into(), message: e.to_string() })?;
        // the scan settings follow the session's: filters skip files by Delta statistics but
        // are not pushed into the Parquet reader (pushdown_filters off) — its row-level late
        // materialization cost ~half the time of these scans
        let provider = table
            .table_provider()
            .with_session(std::sync::Arc::new(ctx.state()))
            .await
            .map_err(|e| QueryError::Table { table: t.name.into(), message: e.to_string() })?;
        let raw = if t.name == "files" { "files".to_string() } else { format!("lake_{}", t.name) };
        ctx.register_table(raw.as_str(), provider).map_err(sql_err)?;
    }
    let clean = fully_visible(&ctx).await?;
    for t in tables::TABLES.iter().filter(|t| t.name != "files") {
        let sql = if clean.contains(t.name) {
            format!("SELECT * FROM lake_{}", t.name)
        } else {
            format!("SELECT * FROM lake_{} WHERE file_sha256 IN ({})", t.name, tables::VISIBLE_FILES_SQL)
        };
        let mut df = ctx.sql(&sql).await.map_err(sql_err)?;
        if t.name == "runs" {
            if let Some(d) = &opts.design {
                df = df.filter(col("design").eq(lit(d.as_str()))).map_err(sql_err)?;
            }
            if let Some(s) = &opts.since {
                let ns = parse_time(s)?.timestamp_nanos_opt().unwrap_or(i64::MAX);
                df = df.filter(col("start_ns").gt_eq(lit(ns))).map_err(sql_err)?;
            }
        }
        ctx.register_table(t.name, df.into_view()).map_err(sql_err)?;
    }
    if opts.design.is_some() || opts.since.is_some() {
        // every run-keyed table follows the filtered runs
        for t in tables::TABLES.iter().filter(|t| t.name != "files" && t.name != "runs") {
            let df = ctx.table(t.name).await.map_err(sql_err)?;
            let runs = ctx.table("runs").await.map_err(sql_err)?.select_columns(&["run_id"]).map_err(sql_err)?;
            let runs = runs.with_column_renamed("run_id", "_run").map_err(sql_err)?;
            let joined = df
                .join(runs, deltalake::datafusion::common::JoinType::LeftSemi, &["run_id"], &["_run"], None)
                .map_err(sql_err)?;
            ctx.deregister_table(t.name).map_err(sql_err)?;
            ctx.register_table(t.name, joined.into_view()).map_err(sql_err)?;
        }
    }
    for (name, sql) in VIEWS {
        let df = ctx.sql(sql).await.map_err(|e| QueryError::Sql(format!("view {name} (query/sql/{name}.sql): {e}")))?;
        ctx.register_table(*name, df.into_view()).map_err(sql_err)?;
    }
    Ok(ctx)
}

/// The tables whose every row is visible, so their views need no per-row registry filter.
///
/// Exact, from counts alone: the visible files' `rows` (what ingest wrote per table for each file)
/// add up to the rows of the table's visible files; when that sum equals the table's row count
/// (Delta statistics, no scan), no row of an unregistered, failed or superseded file is left. An
/// interrupted batch's orphans, a replaced truncated copy not yet deleted or another ingest's
/// uncommitted rows make the counts differ, and that table keeps the filter.
async fn fully_visible(ctx: &SessionContext) -> Result<std::collections::BTreeSet<&'static str>, QueryError> {
    let sql = format!("SELECT rows FROM files WHERE sha256 IN ({})", tables::VISIBLE_FILES_SQL);
    let mut expected: std::collections::BTreeMap<String, u64> = Default::default();
    let batches = ctx.sql(&sql).await.map_err(sql_err)?.collect().await.map_err(sql_err)?;
    for row in string_rows(&batches).map_err(ingest::lake::results(&sql))? {
        let counts: std::collections::BTreeMap<String, u64> =
            row[0].as_deref().and_then(|j| serde_json::from_str(j).ok()).unwrap_or_default();
        for (t, n) in counts {
            *expected.entry(t).or_default() += n;
        }
    }
    let mut clean = std::collections::BTreeSet::new();
    for t in tables::TABLES.iter().filter(|t| t.name != "files") {
        let sql = format!("SELECT COUNT(*) FROM lake_{}", t.name);
        let batches = ctx.sql(&sql).await.map_err(sql_err)?.collect().await.map_err(sql_err)?;
        let rows = string_rows(&batches).map_err(ingest::lake::results(&sql))?;
        let total = rows.first().and_then(|r| r.first()).and_then(|n| n.as_deref()).and_then(|n| n.parse::<u64>().ok());
        if total == Some(expected.get(t.name).copied().unwrap_or(0)) {
            clean.insert(t.name);
        }
    }
    Ok(clean)
}

/// True when `sql` only reads: one or more SELECT / WITH / SHOW / DESCRIBE / VALUES statements,
/// or an EXPLAIN of one (checked on DataFusion's parse, not on the text; `EXPLAIN ANALYZE` runs
/// its statement, so the statement explained is checked too).
pub fn is_read_only(ctx: &SessionContext, sql: &str) -> Result<bool, QueryError> {
    use deltalake::datafusion::sql::parser::DFParser;
    let dialect = ctx.state().config().options().sql_parser.dialect;
    let stmts = DFParser::parse_sql_with_dialect(
        sql,
        &*deltalake::datafusion::sql::sqlparser::dialect::dialect_from_str(dialect)
            .ok_or_else(|| QueryError::Sql(format!("unknown SQL dialect {dialect}")))?,
    )
    .map_err(|e| QueryError::Sql(e.to_string()))?;
    Ok(stmts.iter().all(reads_only))
}

/// Whether one parsed statement only reads (an EXPLAIN: whether the statement it explains does).
fn reads_only(s: &deltalake::datafusion::sql::parser::Statement) -> bool {
    use deltalake::datafusion::sql::parser::Statement as DfStatement;
    use deltalake::datafusion::sql::sqlparser::ast::Statement;
    match s {
        DfStatement::Statement(s) => match &**s {
            Statement::Explain { statement, .. } => reads_only(&DfStatement::Statement(statement.clone())),
            Statement::Query(_)
            | Statement::ShowTables { .. }
            | Statement::ShowColumns { .. }
            | Statement::ExplainTable { .. }
            | Statement::ShowVariable { .. } => true,
            _ => false,
        },
        DfStatement::Explain(e) => reads_only(&e.statement),
        _ => false,
    }
}

/// DataFusion's own guard of a read-only session: no DDL, no DML (COPY included), no
/// statements such as SET, anywhere in the plan (so also under EXPLAIN ANALYZE).
pub fn read_only_options() -> deltalake::datafusion::execution::context::SQLOptions {
    deltalake::datafusion::execution::context::SQLOptions::new()
        .with_allow_ddl(false)
        .with_allow_dml(false)
        .with_allow_statements(false)
}

/// Runs one SQL text (refusing writes unless `allow_write`) and collects its batches.
///
/// A read-only run is checked twice: on the parsed statement ([`is_read_only`]) and on the
/// logical plan with [`read_only_options`].
pub async fn run_sql(ctx: &SessionContext, sql: &str, allow_write: bool) -> Result<Vec<RecordBatch>, QueryError> {
    let refused = || {
        QueryError::ReadOnly(
            "refused: the statement writes (COPY, INSERT, CREATE …) and the session is read-only".into(),
        )
    };
    if !allow_write && !is_read_only(ctx, sql)? {
        return Err(refused());
    }
    let df = if allow_write {
        ctx.sql(sql).await.map_err(sql_err)?
    } else {
        ctx.sql_with_options(sql, read_only_options()).await.map_err(|e| match e.find_root() {
            deltalake::datafusion::error::DataFusionError::Plan(m) if m.contains("not supported") => refused(),
            _ => sql_err(e),
        })?
    };
    df.collect().await.map_err(sql_err)
}

/// What a session offers, for `\d`: (name, kind, one-line doc) of every table and view.
pub fn catalog() -> Vec<(&'static str, &'static str, String)> {
    let mut out: Vec<(&'static str, &'static str, String)> =
        tables::TABLES.iter().map(|t| (t.name, "table", t.doc.to_string())).collect();
    for (name, sql) in VIEWS {
        // the header comment's first sentence, after "name: "
        let header: Vec<&str> =
            sql.lines().take_while(|l| l.starts_with("--")).map(|l| l.trim_start_matches("--").trim()).collect();
        let header = header.join(" ");
        let doc = header.split_once(": ").map(|(_, d)| d).unwrap_or(&header);
        let doc = doc.split_once(". ").map(|(d, _)| d).unwrap_or(doc).trim_end_matches('.');
        out.push((name, "view", doc.to_string()));
    }
    out
}

/// Columns of a table or view, for `\d NAME`: (column, type, nullable).
pub async fn describe(ctx: &SessionContext, name: &str) -> Result<Vec<(String, String, bool)>, QueryError> {
    if !catalog().iter().any(|(n, _, _)| *n == name) {
        return Err(QueryError::Option(format!("no table or view {name:?} (\\d lists them)")));
    }
    let df = ctx.table(name).await.map_err(sql_err)?;
    Ok(df.schema().fields().iter().map(|f| (f.name().clone(), f.data_type().to_string(), f.is_nullable())).collect())
}

/// Runs a named analysis.
pub async fn analysis(ctx: &SessionContext, name: &str) -> Result<Vec<RecordBatch>, QueryError> {
    named(ctx, ANALYSES, "analysis", name).await
}

/// Runs a named training query of [`TRAINING`].
pub async fn training(ctx: &SessionContext, name: &str) -> Result<Vec<RecordBatch>, QueryError> {
    named(ctx, TRAINING, "training query", name).await
}

async fn named(
    ctx: &SessionContext,
    list: &[(&str, &str)],
    what: &str,
    name: &str,
) -> Result<Vec<RecordBatch>, QueryError> {
    let (_, sql) = list.iter().find(|(n, _)| *n == name).ok_or_else(|| {
        QueryError::Option(format!(
            "no {what} {name:?} (known: {})",
            list.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
        ))
    })?;
    run_sql(ctx, sql, false).await
}

/// The Delta version of the lake's `files` registry (its commit point), if the lake has one.
pub async fn lake_version(location: &str) -> Result<Option<u64>, QueryError> {
    let lake = Lake::open(location)?;
    Ok(lake.versions().await?.into_iter().find(|(t, _)| *t == tables::FILES.name).and_then(|(_, v)| v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sessions_carry_the_tuned_engine_settings() {
        let config = session_config().unwrap();
        let o = config.options();
        // unless the environment says otherwise (it does not in the test runs)
        assert!(!o.optimizer.enable_join_dynamic_filter_pushdown);
        assert_eq!(o.optimizer.hash_join_single_partition_threshold_rows, 4_000_000);
        assert_eq!(o.optimizer.hash_join_single_partition_threshold, 256 << 20);
    }
}

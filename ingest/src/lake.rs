//! The lake: one Delta table per `schema::tables` table under a root directory or URL.

use crate::crash::{self, Step};
use deltalake::arrow::array::RecordBatch;
use deltalake::arrow::error::ArrowError;
use deltalake::datafusion::prelude::SessionContext;
use deltalake::kernel::engine::arrow_conversion::TryIntoKernel;
use deltalake::kernel::StructType;
use deltalake::parquet::basic::{Compression, ZstdLevel};
use deltalake::parquet::file::properties::{EnabledStatistics, WriterProperties};
use deltalake::protocol::SaveMode;
use deltalake::writer::{DeltaWriter, RecordBatchWriter};
use deltalake::DeltaTable;
use schema::tables::{self, Table};
use std::path::PathBuf;
use std::sync::Arc;

/// Errors of lake operations, naming the table.
#[derive(Debug, thiserror::Error)]
pub enum LakeError {
    /// A Delta operation failed.
    #[error("table {table}: {source}")]
    Delta {
        /// The table.
        table: String,
        /// The error.
        source: Box<deltalake::DeltaTableError>,
    },
    /// A query failed.
    #[error("query on {table}: {message}")]
    Query {
        /// The table(s).
        table: String,
        /// The error.
        message: String,
    },
    /// The lake location is unusable.
    #[error("lake {0}")]
    Location(String),
    /// A query's results could not be read back.
    #[error("results of {query}: {source}")]
    Results {
        /// The query (or the table it read).
        query: String,
        /// The error.
        source: ArrowError,
    },
}

/// `map_err` helper: reading back the results of `query` failed.
pub fn results(query: &str) -> impl FnOnce(ArrowError) -> LakeError + '_ {
    move |source| LakeError::Results { query: query.to_string(), source }
}

/// Parquet settings of every file the lake writes for `t`: zstd, page statistics, row groups of
/// 64 Ki rows (big enough for scans; the writer holds one row group per file in memory,
/// unbounded it held the whole write), data pages of 256 KiB instead of parquet's 1 MiB (each
/// page's encode and compress buffers grow from empty, and at 1 MiB much of ingest's page-fault
/// time, ~13% of its CPU, was under their growth: 256 KiB ingests the benchmark set ~8% faster
/// with 1.5 s less kernel time and the same lake size; 128 KiB was no faster), and dictionary
/// encoding only for top-level string and binary columns (ids, names, outcomes, foreign schemas
/// repeat; signal floats and timestamps almost never do, and trying a dictionary on them cost ~5%
/// of ingest time in the interner).
fn writer_properties(t: &Table) -> WriterProperties {
    use deltalake::arrow::datatypes::DataType;
    use deltalake::parquet::schema::types::ColumnPath;
    let mut b = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::default()))
        .set_statistics_enabled(EnabledStatistics::Page)
        .set_max_row_group_row_count(Some(64 * 1024))
        .set_data_page_size_limit(256 * 1024)
        .set_dictionary_enabled(false);
    for f in t.arrow_schema().fields() {
        if matches!(
            f.data_type(),
            DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View | DataType::Binary | DataType::LargeBinary
        ) {
            b = b.set_column_dictionary_enabled(ColumnPath::from(f.name().as_str()), true);
        }
    }
    b.build()
}

/// The partition values shared by every row of `b`, if it has one string value per partition
/// column (None for a batch spanning partitions, or a null, which `write` handles).
fn single_partition(
    t: &Table,
    b: &RecordBatch,
) -> Option<indexmap::IndexMap<String, delta_kernel::expressions::Scalar>> {
    use deltalake::arrow::array::{Array, AsArray};
    let mut values = indexmap::IndexMap::new();
    for name in t.partition_by {
        let col = b.column_by_name(name)?;
        let col = col.as_string_opt::<i32>()?;
        if col.null_count() > 0 {
            return None;
        }
        let first = col.value(0);
        if col.iter().any(|v| v != Some(first)) {
            return None;
        }
        values.insert(name.to_string(), delta_kernel::expressions::Scalar::String(first.to_string()));
    }
    Some(values)
}

/// Fails when an existing table's columns are not the ones `schema::tables` defines (a lake
/// written by another skillbase version), naming the columns that differ.
fn check_columns(t: &Table, table: &DeltaTable) -> Result<(), LakeError> {
    let Ok(state) = table.snapshot() else { return Ok(()) };
    let have: Vec<String> = state.schema().fields().map(|f| f.name().to_string()).collect();
    let want: Vec<&str> = t.columns.iter().map(|c| c.name).collect();
    if have.iter().map(String::as_str).eq(want.iter().copied()) {
        return Ok(());
    }
    let missing: Vec<&str> = want.iter().copied().filter(|w| !have.iter().any(|h| h == w)).collect();
    let extra: Vec<&str> = have.iter().map(String::as_str).filter(|h| !want.contains(h)).collect();
    Err(LakeError::Location(format!(
        "table {}: its columns are not this skillbase's (missing: [{}], unknown: [{}]); the lake was \
         written by another version: ingest the logs into a new lake",
        t.name,
        missing.join(", "),
        extra.join(", ")
    )))
}

/// Parquet files of one append roll over at this size (bytes).
pub const TARGET_FILE_BYTES: u64 = 128 * 1024 * 1024;

/// Commits between two checkpoints that ingest writes. Opening a table replays every JSON
/// commit since its last checkpoint, and delta-rs reads them all at once, each with its own
/// JSON decoder: at Delta's default of 100, an ingest with many small writes spent its time and
/// its peak memory there (ten tables opened for each write, tens of commits each).
pub const CHECKPOINT_EVERY: u64 = 10;

/// Held while a checkpoint is written (see [`Lake::append`]).
static CHECKPOINTS: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Size of one table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableStats {
    /// Delta version (None before the first commit).
    pub version: Option<u64>,
    /// Active Parquet files.
    pub files: u64,
    /// Their bytes.
    pub bytes: u64,
}

/// A lake root.
#[derive(Debug, Clone)]
pub struct Lake {
    /// The root URL (`file:///…/` for local lakes).
    pub url: url::Url,
    /// The local directory, for local lakes.
    pub local: Option<PathBuf>,
}

fn delta(table: &str) -> impl FnOnce(deltalake::DeltaTableError) -> LakeError + '_ {
    move |source| LakeError::Delta { table: table.to_string(), source: Box::new(source) }
}

impl Lake {
    /// Opens (creating the directory of) a lake: a local path, or a URL (`s3://…`, `file://…`)
    /// whose object store is configured from the environment.
    pub fn open(location: &str) -> Result<Lake, LakeError> {
        if location.contains("://") {
            let mut s = location.to_string();
            if !s.ends_with('/') {
                s.push('/');
            }
            let url = url::Url::parse(&s).map_err(|e| LakeError::Location(format!("{location}: {e}")))?;
            let local = (url.scheme() == "file").then(|| url.to_file_path().ok()).flatten();
            if let Some(p) = &local {
                std::fs::create_dir_all(p).map_err(|e| LakeError::Location(format!("{}: {e}", p.display())))?;
            }
            return Ok(Lake { url, local });
        }
        let p = PathBuf::from(location);
        std::fs::create_dir_all(&p).map_err(|e| LakeError::Location(format!("{location}: {e}")))?;
        let abs = p.canonicalize().map_err(|e| LakeError::Location(format!("{location}: {e}")))?;
        let url = url::Url::from_directory_path(&abs)
            .map_err(|_| LakeError::Location(format!("{location}: not a directory path")))?;
        Ok(Lake { url, local: Some(abs) })
    }

    /// URL of a table.
    pub fn table_url(&self, name: &str) -> url::Url {
        self.url.join(&format!("{name}/")).expect("table names are URL-safe")
    }

    /// Opens a table, creating it (empty, with its schema and partitioning) if absent.
    pub async fn table(&self, t: &Table) -> Result<DeltaTable, LakeError> {
        if let Some(root) = &self.local {
            let dir = root.join(t.name);
            std::fs::create_dir_all(&dir).map_err(|e| LakeError::Location(format!("{}: {e}", dir.display())))?;
        }
        let mut table = DeltaTable::try_from_url(self.table_url(t.name)).await.map_err(delta(t.name))?;
        if table.version().is_none() {
            let schema: StructType = (&t.arrow_schema())
                .try_into_kernel()
                .map_err(|e| LakeError::Delta { table: t.name.into(), source: Box::new(e.into()) })?;
            let created = table
                .create()
                .with_table_name(t.name)
                .with_comment(t.doc)
                .with_columns(schema.fields().cloned())
                .with_partition_columns(t.partition_by.iter().copied())
                .with_save_mode(SaveMode::Ignore)
                .await;
            match created {
                Ok(tb) => table = tb,
                // another process created it first
                Err(_) => table = deltalake::open_table(self.table_url(t.name)).await.map_err(delta(t.name))?,
            }
            if table.version().is_none() {
                table.load().await.map_err(delta(t.name))?;
            }
        }
        check_columns(t, &table)?;
        Ok(table)
    }

    /// Appends batches to a table in one Delta commit (zstd Parquet with page statistics); see
    /// [`Appender`], which this is a shorthand for.
    pub async fn append(&self, t: &Table, batches: Vec<RecordBatch>) -> Result<(), LakeError> {
        if batches.iter().all(|b| b.num_rows() == 0) {
            return Ok(());
        }
        let mut a = self.appender(t).await?;
        for b in batches {
            a.write(b).await?;
        }
        a.commit().await
    }

    /// Starts an append to `t`: batches written to the [`Appender`] stream into Parquet files
    /// at once, and [`Appender::commit`] makes them part of the table in one Delta commit.
    pub async fn appender<'t>(&self, t: &'t Table) -> Result<Appender<'t>, LakeError> {
        let table = self.table(t).await?;
        let writer = RecordBatchWriter::for_table(&table)
            .map_err(delta(t.name))?
            .with_writer_properties(writer_properties(t))
            .with_target_file_size(TARGET_FILE_BYTES);
        Ok(Appender { lake: self.clone(), t, table, writer, open: vec![], closed: vec![], rows: 0 })
    }

    /// A DataFusion session with the named tables registered under their names.
    pub async fn session(&self, names: &[&str]) -> Result<SessionContext, LakeError> {
        let ctx = SessionContext::new();
        for name in names {
            let t = tables::table(name).ok_or_else(|| LakeError::Location(format!("no table {name}")))?;
            let table = self.table(t).await?;
            table.update_datafusion_session(&ctx.state()).map_err(delta(name))?;
            let provider = table
                .table_provider()
                .await
                .map_err(|e| LakeError::Query { table: name.to_string(), message: e.to_string() })?;
            ctx.register_table(*name, provider)
                .map_err(|e| LakeError::Query { table: name.to_string(), message: e.to_string() })?;
        }
        Ok(ctx)
    }

    /// Runs a query over the named tables and returns its batches.
    pub async fn query(&self, names: &[&str], sql: &str) -> Result<Vec<RecordBatch>, LakeError> {
        let ctx = self.session(names).await?;
        let err = |e: deltalake::datafusion::error::DataFusionError| LakeError::Query {
            table: names.join(", "),
            message: e.to_string(),
        };
        ctx.sql(sql).await.map_err(err)?.collect().await.map_err(err)
    }

    /// Runs a query and returns its rows with every value cast to a string (for tools and tests).
    pub async fn query_strings(&self, names: &[&str], sql: &str) -> Result<Vec<Vec<Option<String>>>, LakeError> {
        string_rows(&self.query(names, sql).await?).map_err(results(sql))
    }

    /// Deletes rows of a table whose `file_sha256` is one of `shas` (orphans of an interrupted batch).
    pub async fn delete_files(&self, t: &Table, shas: &[String]) -> Result<(), LakeError> {
        if shas.is_empty() {
            return Ok(());
        }
        let table = self.table(t).await?;
        let list = shas
            .iter()
            .filter(|s| s.chars().all(|c| c.is_ascii_hexdigit()))
            .map(|s| format!("'{s}'"))
            .collect::<Vec<_>>()
            .join(", ");
        table.delete().with_predicate(format!("file_sha256 IN ({list})")).await.map_err(delta(t.name))?;
        Ok(())
    }

    /// Version, active Parquet files and their bytes of a table.
    pub async fn stats(&self, t: &Table) -> Result<TableStats, LakeError> {
        let table = self.table(t).await?;
        let snap = table.snapshot().map_err(delta(t.name))?;
        let (mut files, mut bytes) = (0u64, 0u64);
        for f in snap.log_data().iter() {
            files += 1;
            bytes += f.size().max(0) as u64;
        }
        Ok(TableStats { version: table.version(), files, bytes })
    }

    /// Rewrites a table's small Parquet files into files of about `target_bytes` (one commit;
    /// readers see the same rows before and after). Returns (files removed, files added).
    pub async fn compact(&self, t: &Table, target_bytes: u64) -> Result<(u64, u64), LakeError> {
        let table = self.table(t).await?;
        let (_, m) = table
            .optimize()
            .with_target_size(std::num::NonZeroU64::new(target_bytes.max(1)).expect("positive"))
            .with_writer_properties(writer_properties(t))
            .await
            .map_err(delta(t.name))?;
        Ok((m.num_files_removed, m.num_files_added))
    }

    /// Deletes Parquet files that no version newer than `retain` references any more (files
    /// removed by compaction, deletes or replaced runs). Time travel to versions older than
    /// `retain` stops working for those files. Returns the deleted (or, dry, deletable) paths.
    pub async fn vacuum(
        &self,
        t: &Table,
        retain: std::time::Duration,
        dry_run: bool,
    ) -> Result<Vec<String>, LakeError> {
        let table = self.table(t).await?;
        let retain = chrono::Duration::from_std(retain)
            .map_err(|e| LakeError::Location(format!("retention {retain:?}: {e}")))?;
        let (_, m) = table
            .vacuum()
            .with_retention_period(retain)
            .with_enforce_retention_duration(false)
            .with_dry_run(dry_run)
            .await
            .map_err(delta(t.name))?;
        Ok(m.files_deleted)
    }

    /// Current version of every table (None when not created yet).
    pub async fn versions(&self) -> Result<Vec<(&'static str, Option<u64>)>, LakeError> {
        let mut out = vec![];
        for t in tables::TABLES {
            if self.local.as_ref().is_some_and(|r| !r.join(t.name).exists()) {
                out.push((t.name, None));
                continue;
            }
            let table = DeltaTable::try_from_url(self.table_url(t.name)).await.map_err(delta(t.name))?;
            out.push((t.name, table.version()));
        }
        Ok(out)
    }
}

/// An append to one table in progress (see [`Lake::appender`]).
///
/// Each batch is encoded into Parquet as it is written (delta-rs' `RecordBatchWriter`: one file
/// per date partition, rolled at [`TARGET_FILE_BYTES`]), so an append holds a row group per
/// open file, not its batches. At most [`OPEN_PARTITIONS`] files are open at once: rows of a
/// further date close the open files first. Nothing is visible before [`Appender::commit`];
/// the files of an append that is never committed are unreferenced (vacuum deletes them).
pub struct Appender<'t> {
    lake: Lake,
    t: &'t Table,
    table: DeltaTable,
    writer: RecordBatchWriter,
    /// The partitions with an open file (`None`: rows spanning partitions).
    open: Vec<Option<String>>,
    /// The files closed so far.
    closed: Vec<deltalake::kernel::Add>,
    rows: u64,
}

/// Files an [`Appender`] keeps open at once. Every open file holds a row group being encoded
/// and two zstd contexts per column (parquet makes a decompression context for writing too;
/// ~0.2 MB a column even when the file is small), and a batch of logs often spans many dates:
/// with all of them open, those buffers were most of ingest's memory. Logs in date order close
/// each date's file once, when they are past it.
pub const OPEN_PARTITIONS: usize = 1;

impl Appender<'_> {
    /// Encodes `b` into the append's Parquet files.
    pub async fn write(&mut self, b: RecordBatch) -> Result<(), LakeError> {
        if b.num_rows() == 0 {
            return Ok(());
        }
        self.rows += b.num_rows() as u64;
        let name = self.t.name;
        let values = single_partition(self.t, &b);
        let key = values.as_ref().map(|v| v.values().map(|x| x.to_string()).collect::<Vec<_>>().join("/"));
        if !self.open.contains(&key) {
            if self.open.len() >= OPEN_PARTITIONS {
                self.closed.extend(self.writer.flush().await.map_err(delta(name))?);
                self.open.clear();
            }
            self.open.push(key);
        }
        match values {
            // the usual case (a batch of one run's rows): written as it is, where `write`
            // would sort it by partition and copy every column (`take`) to split it
            Some(values) => {
                self.writer
                    .write_partition(b, &values, deltalake::writer::WriteMode::Default)
                    .await
                    .map_err(delta(name))?;
            }
            None => self.writer.write(b).await.map_err(delta(name))?,
        }
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Finishes the files and commits them in one Delta commit (nothing to do for an append
    /// of no rows); every [`CHECKPOINT_EVERY`] versions, writes a checkpoint.
    pub async fn commit(mut self) -> Result<(), LakeError> {
        use deltalake::kernel::transaction::CommitBuilder;
        use deltalake::protocol::DeltaOperation;
        let name = self.t.name;
        if self.rows == 0 {
            return Ok(());
        }
        let mut adds = std::mem::take(&mut self.closed);
        adds.extend(self.writer.flush().await.map_err(delta(name))?);
        if crash::fires(Step::Written, name) {
            if let (Some(root), Some(first)) = (&self.lake.local, adds.first()) {
                crash::tear(&root.join(name).join(&first.path));
            }
            crash::abort(Step::Written, name);
        }
        // the table as it is now: other appends may have committed since this one started
        let table = &mut self.table;
        table.update_state().await.map_err(delta(name))?;
        let partition_by =
            (!self.t.partition_by.is_empty()).then(|| self.t.partition_by.iter().map(|c| c.to_string()).collect());
        let operation = DeltaOperation::Write { mode: SaveMode::Append, partition_by, predicate: None };
        let actions = adds.into_iter().map(deltalake::kernel::Action::Add).collect();
        let snapshot = table.snapshot().map_err(delta(name))?;
        let done = CommitBuilder::default()
            .with_actions(actions)
            .build(Some(snapshot), table.log_store(), operation)
            .await
            .map_err(delta(name))?;
        let version = done.version();
        table.state = Some(done.snapshot());
        if version % CHECKPOINT_EVERY == 0 {
            // one at a time: the tables commit in step, and each checkpoint holds a snapshot
            // of its table in memory while it is written
            let _one = CHECKPOINTS.lock().await;
            deltalake::checkpoints::create_checkpoint(table, None).await.map_err(delta(name))?;
        }
        if crash::fires(Step::Committed, name) {
            crash::abort(Step::Committed, name);
        }
        Ok(())
    }
}

/// One column of query results as strings (every type cast to Utf8; null stays None). A column
/// whose type has no string form (a struct, a map) is an error naming the column: skipping it
/// would shift the rows of every other column.
pub fn strings(batches: &[RecordBatch], col: usize) -> Result<Vec<Option<String>>, ArrowError> {
    use deltalake::arrow::array::{Array, AsArray};
    let mut out = vec![];
    for b in batches {
        let c = deltalake::arrow::compute::cast(b.column(col), &deltalake::arrow::datatypes::DataType::Utf8)
            .map_err(|e| ArrowError::CastError(format!("column {}: {e}", b.schema().field(col).name())))?;
        let a = c.as_string::<i32>();
        for i in 0..a.len() {
            out.push(a.is_valid(i).then(|| a.value(i).to_string()));
        }
    }
    Ok(out)
}

/// Query results as rows of strings (every value cast to Utf8; null stays None); fails on a
/// column that cannot be cast ([`strings`]).
pub fn string_rows(batches: &[RecordBatch]) -> Result<Vec<Vec<Option<String>>>, ArrowError> {
    let ncol = batches.first().map(|b| b.num_columns()).unwrap_or(0);
    let cols: Vec<Vec<Option<String>>> = (0..ncol).map(|c| strings(batches, c)).collect::<Result<_, _>>()?;
    let n = cols.first().map(|c| c.len()).unwrap_or(0);
    Ok((0..n).map(|i| cols.iter().map(|c| c[i].clone()).collect()).collect())
}

/// Shared handle.
pub type LakeRef = Arc<Lake>;

#[cfg(test)]
mod tests {
    use super::string_rows;
    use deltalake::arrow::array::{ArrayRef, Int64Array, RecordBatch, StringArray, StructArray};
    use deltalake::arrow::datatypes::{DataType, Field};
    use std::sync::Arc;

    /// A log line of `date` in the `logs` table's columns.
    fn log_line(date: &str, k: i64) -> RecordBatch {
        let mut rows = crate::rows::Rows::new(&schema::tables::LOGS);
        use crate::rows::Val;
        let msg = format!("line {k}");
        rows.push(&[
            Val::Str(Some("r")),
            Val::Int(Some(k)),
            Val::Int(Some(2)),
            Val::Str(Some("n")),
            Val::Str(Some(&msg)),
            Val::Str(Some("sha")),
            Val::Str(Some(date)),
        ]);
        rows.finish().unwrap()
    }

    /// An append is one commit however many dates its rows span, and it keeps one date's file
    /// open at a time: rows in date order make one file per date, and a date seen again after
    /// another opens a new file (the memory bound) without losing or repeating a row.
    #[test]
    fn an_append_is_one_commit_with_one_open_file_per_date_run() {
        let dir = tempfile::tempdir().unwrap();
        let lake = super::Lake::open(&dir.path().display().to_string()).unwrap();
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        let t = &schema::tables::LOGS;
        let dates = ["2026-01-01", "2026-01-01", "2026-01-02", "2026-01-02", "2026-01-03", "2026-01-01"];
        rt.block_on(async {
            let before = lake.table(t).await.unwrap().version();
            let mut a = lake.appender(t).await.unwrap();
            for (k, d) in dates.iter().enumerate() {
                a.write(log_line(d, k as i64)).await.unwrap();
            }
            assert_eq!(a.rows(), 6);
            a.commit().await.unwrap();
            assert_eq!(lake.table(t).await.unwrap().version(), before.map(|v| v + 1));
            let stats = lake.stats(t).await.unwrap();
            assert_eq!(stats.files, 4, "one file per run of a date: 01, 02, 03, 01 again");
            let rows = lake.query_strings(&["logs"], "SELECT date, log_ns FROM logs ORDER BY log_ns").await.unwrap();
            let got: Vec<(String, String)> =
                rows.into_iter().map(|r| (r[0].clone().unwrap(), r[1].clone().unwrap())).collect();
            let want: Vec<(String, String)> =
                dates.iter().enumerate().map(|(k, d)| (d.to_string(), k.to_string())).collect();
            assert_eq!(got, want);
        });
    }

    /// A column with no string form used to be skipped: with it first, every row vanished; with
    /// it later, reading the rows indexed past its end. Now it is an error naming the column.
    #[test]
    fn a_column_that_cannot_be_cast_is_an_error_naming_it() {
        let ids: ArrayRef = Arc::new(Int64Array::from(vec![1, 2, 3]));
        let inner: ArrayRef = Arc::new(StringArray::from(vec!["a", "b", "c"]));
        let nested: ArrayRef =
            Arc::new(StructArray::from(vec![(Arc::new(Field::new("x", DataType::Utf8, false)), inner)]));
        let b = RecordBatch::try_from_iter([("nested", nested.clone()), ("id", ids.clone())]).unwrap();
        let e = string_rows(&[b]).unwrap_err().to_string();
        assert!(e.contains("column nested"), "{e}");
        let b = RecordBatch::try_from_iter([("id", ids), ("nested", nested)]).unwrap();
        assert!(string_rows(&[b]).unwrap_err().to_string().contains("column nested"));
        let ok = RecordBatch::try_from_iter([("id", Arc::new(Int64Array::from(vec![7])) as ArrayRef)]).unwrap();
        assert_eq!(string_rows(&[ok]).unwrap(), vec![vec![Some("7".to_string())]]);
    }
}

//! `export segments`: every ended invocation of the lake as one labeled row (the SQL is
//! `query/sql/export_segments.sql`), written as zstd Parquet to a temporary file beside the
//! target and renamed at the end, so an interrupted export never leaves a file that looks complete.

use deltalake::arrow::array::RecordBatch;
use deltalake::parquet::arrow::ArrowWriter;
use deltalake::parquet::basic::{Compression, ZstdLevel};
use deltalake::parquet::file::properties::WriterProperties;
use std::path::{Path, PathBuf};

/// Errors of an export, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The lake could not be read.
    #[error(transparent)]
    Query(#[from] query::QueryError),
    /// The output exists and `force` was not given.
    #[error("{0}: exists (overwriting it needs `force`)")]
    Exists(String),
    /// A video export found no usable ffmpeg.
    #[error("ffmpeg: {0}")]
    Ffmpeg(String),
    /// Writing failed.
    #[error("{path}: {message}")]
    Write {
        /// The file.
        path: String,
        /// What failed.
        message: String,
    },
}

/// Options of a segments export.
#[derive(Debug, Clone, Default)]
pub struct SegmentsOptions {
    /// Lake state and run filters (design, since, as-of).
    pub session: query::SessionOptions,
    /// Overwrite an existing output file.
    pub force: bool,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentsReport {
    /// The file written.
    pub path: PathBuf,
    /// Rows (invocations).
    pub rows: u64,
    /// Rows labeled success.
    pub successes: u64,
    /// Bytes written.
    pub bytes: u64,
}

fn werr(p: &Path) -> impl Fn(String) -> ExportError + '_ {
    move |message| ExportError::Write { path: p.display().to_string(), message }
}

/// Exports the labeled segments of the lake at `lake` to `out`.
pub async fn export_segments(lake: &str, out: &Path, opts: &SegmentsOptions) -> Result<SegmentsReport, ExportError> {
    if out.exists() && !opts.force {
        return Err(ExportError::Exists(out.display().to_string()));
    }
    let ctx = query::open(lake, &opts.session).await?;
    let batches = query::run_sql(&ctx, query::EXPORT_SEGMENTS_SQL, false).await?;
    let schema = match batches.first() {
        Some(b) => b.schema(),
        None => {
            let df = ctx.sql(query::EXPORT_SEGMENTS_SQL).await.map_err(|e| query::QueryError::Sql(e.to_string()))?;
            std::sync::Arc::new(df.schema().as_arrow().clone())
        }
    };
    let rows: u64 = batches.iter().map(|b| b.num_rows() as u64).sum();
    let successes = count_true(&batches, "success");
    let name = out.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_else(|| "segments".into());
    let tmp = out.with_file_name(format!(".{name}.partial-{}", std::process::id()));
    schema::durable::remove_stale_partials(out);
    let write = || -> Result<u64, ExportError> {
        let f = std::fs::File::create(&tmp).map_err(|e| werr(&tmp)(e.to_string()))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).expect("valid level")))
            .build();
        let mut w = ArrowWriter::try_new(f, schema.clone(), Some(props)).map_err(|e| werr(&tmp)(e.to_string()))?;
        for b in &batches {
            w.write(b).map_err(|e| werr(&tmp)(e.to_string()))?;
        }
        w.into_inner().and_then(|f| Ok(f.sync_all()?)).map_err(|e| werr(&tmp)(e.to_string()))?;
        Ok(std::fs::metadata(&tmp).map(|m| m.len()).unwrap_or(0))
    };
    let bytes = match write() {
        Ok(b) => b,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    schema::durable::publish(&tmp, out).map_err(|e| werr(out)(e.to_string()))?;
    Ok(SegmentsReport { path: out.to_path_buf(), rows, successes, bytes })
}

fn count_true(batches: &[RecordBatch], col: &str) -> u64 {
    use deltalake::arrow::array::{Array, AsArray};
    batches
        .iter()
        .filter_map(|b| b.column_by_name(col))
        .map(|c| {
            let a = c.as_boolean();
            (0..a.len()).filter(|&i| a.is_valid(i) && a.value(i)).count() as u64
        })
        .sum()
}

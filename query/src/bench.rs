//! The lake of `skillbase bench query`: simulated runs replicated into a large lake.
//!
//! Every replica copies the template runs' `runs`, `invocations` and `files` rows (and, until the
//! signal target is reached, their `wrenches` rows) with the run id and the file sha256 suffixed
//! by the replica number, so replicas are distinct runs with their own registered files. The
//! rows keep their real distributions (skills, outcomes, durations, forces). A replica's `files`
//! row counts the rows the replica really has, as ingest's would.

use deltalake::datafusion::arrow::array::{Array, ArrayRef, AsArray, RecordBatch, StringArray};
use deltalake::datafusion::arrow::compute::cast;
use ingest::lake::{Lake, LakeError};
use schema::tables::{self, Table};
use std::sync::Arc;

/// What the replicated lake holds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BenchLake {
    /// Runs.
    pub runs: u64,
    /// Invocations.
    pub invocations: u64,
    /// Signal rows (`wrenches`).
    pub signal_rows: u64,
}

fn err(t: &str, m: impl ToString) -> LakeError {
    LakeError::Query { table: t.to_string(), message: m.to_string() }
}

/// Casts a query result to the table's own column order and types.
fn conform(t: &Table, b: &RecordBatch) -> Result<RecordBatch, LakeError> {
    let schema = Arc::new(t.arrow_schema());
    let cols = schema
        .fields()
        .iter()
        .map(|f| {
            let c = b.column_by_name(f.name()).ok_or_else(|| err(t.name, format!("no column {}", f.name())))?;
            cast(c, f.data_type()).map_err(|e| err(t.name, e))
        })
        .collect::<Result<Vec<ArrayRef>, _>>()?;
    RecordBatch::try_new(schema, cols).map_err(|e| err(t.name, e))
}

/// The batch with every non-null value of the named string columns replaced by `f(value)`.
fn map_strings(b: &RecordBatch, columns: &[&str], f: impl Fn(&str) -> String) -> RecordBatch {
    let schema = b.schema();
    let cols: Vec<ArrayRef> = schema
        .fields()
        .iter()
        .zip(b.columns())
        .map(|(field, c)| {
            if !columns.contains(&field.name().as_str()) {
                return c.clone();
            }
            let s = c.as_string::<i32>();
            let out: StringArray = (0..s.len()).map(|i| s.is_valid(i).then(|| f(s.value(i)))).collect();
            Arc::new(out) as ArrayRef
        })
        .collect();
    RecordBatch::try_new(schema, cols).expect("same schema")
}

/// The batch with `suffix` appended to every value of the named string columns.
fn suffixed(b: &RecordBatch, columns: &[&str], suffix: &str) -> RecordBatch {
    map_strings(b, columns, |v| format!("{v}{suffix}"))
}

async fn template(lake: &Lake, t: &Table) -> Result<Vec<RecordBatch>, LakeError> {
    let b = lake.query(&[t.name], &format!("SELECT * FROM {}", t.name)).await?;
    b.iter().filter(|b| b.num_rows() > 0).map(|b| conform(t, b)).collect()
}

/// The `files` batch with each `rows` JSON cut to the tables a replica copies (`copied`).
fn replica_rows(b: &RecordBatch, copied: &[&str]) -> RecordBatch {
    map_strings(b, &["rows"], |v| {
        let all: serde_json::Map<String, serde_json::Value> = serde_json::from_str(v).unwrap_or_default();
        let kept: serde_json::Map<_, _> = all.into_iter().filter(|(t, _)| copied.contains(&t.as_str())).collect();
        serde_json::Value::Object(kept).to_string()
    })
}

/// Replicates the lake's runs until it holds at least `invocations` invocations and
/// `signal_rows` wrench rows; `progress` gets the invocations written so far.
pub async fn replicate(
    location: &str,
    invocations: u64,
    signal_rows: u64,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<BenchLake, LakeError> {
    let lake = Lake::open(location)?;
    let t = |n: &str| tables::table(n).expect("known table");
    let (runs_t, inv_t, wr_t, files_t) = (t("runs"), t("invocations"), t("wrenches"), t("files"));
    let runs = template(&lake, runs_t).await?;
    let inv = template(&lake, inv_t).await?;
    let wr = template(&lake, wr_t).await?;
    let files = template(&lake, files_t).await?;
    let rows = |b: &[RecordBatch]| b.iter().map(|b| b.num_rows() as u64).sum::<u64>();
    let (n_runs, n_inv, n_wr) = (rows(&runs), rows(&inv), rows(&wr));
    if n_inv == 0 {
        return Err(err("invocations", "the template lake has no invocations"));
    }
    let mut have = BenchLake { runs: n_runs, invocations: n_inv, signal_rows: n_wr };
    let mut k = 0u64;
    let flush_rows = 2_000_000u64;
    let (mut p_runs, mut p_inv, mut p_wr, mut p_files) = (vec![], vec![], vec![], vec![]);
    let mut pending = 0u64;
    while have.invocations < invocations || have.signal_rows < signal_rows {
        k += 1;
        let suffix = format!("~{k:06}");
        let key = ["run_id", "file_sha256"];
        let mut copied = vec![];
        if have.invocations < invocations {
            p_runs.extend(runs.iter().map(|b| suffixed(b, &key, &suffix)));
            p_inv.extend(inv.iter().map(|b| suffixed(b, &key, &suffix)));
            copied.extend(["runs", "invocations"]);
            have.runs += n_runs;
            have.invocations += n_inv;
            pending += n_inv;
        }
        if have.signal_rows < signal_rows {
            p_wr.extend(wr.iter().map(|b| suffixed(b, &key, &suffix)));
            copied.push("wrenches");
            have.signal_rows += n_wr;
            pending += n_wr;
        }
        p_files
            .extend(files.iter().map(|b| replica_rows(&suffixed(b, &["sha256", "run_id", "path"], &suffix), &copied)));
        if pending >= flush_rows {
            write(&lake, runs_t, inv_t, wr_t, files_t, &mut p_runs, &mut p_inv, &mut p_wr, &mut p_files).await?;
            pending = 0;
            progress(have.invocations);
        }
    }
    write(&lake, runs_t, inv_t, wr_t, files_t, &mut p_runs, &mut p_inv, &mut p_wr, &mut p_files).await?;
    progress(have.invocations);
    Ok(have)
}

#[allow(clippy::too_many_arguments)]
async fn write(
    lake: &Lake,
    runs_t: &Table,
    inv_t: &Table,
    wr_t: &Table,
    files_t: &Table,
    runs: &mut Vec<RecordBatch>,
    inv: &mut Vec<RecordBatch>,
    wr: &mut Vec<RecordBatch>,
    files: &mut Vec<RecordBatch>,
) -> Result<(), LakeError> {
    // data first, the registry last (the commit point), as ingest does
    for (t, b) in [(runs_t, runs), (inv_t, inv), (wr_t, wr), (files_t, files)] {
        let batches = std::mem::take(b);
        if !batches.is_empty() {
            lake.append(t, batches).await?;
        }
    }
    Ok(())
}

//! `export segments` against the MCAP sources: every ended invocation is one row, with the
//! outcome label, failure mode and failed conditions the log recorded.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

mod common;

use deltalake::arrow::array::{Array, AsArray};
use deltalake::arrow::datatypes::Int64Type;
use deltalake::parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use schema::log::{ChannelKind, InvocationEnd, Outcome};
use std::collections::BTreeMap;

/// What a log says of one invocation: (success, failure mode, failed conditions).
type Logged = (bool, Option<String>, Vec<String>);

#[test]
fn segments_match_the_logged_invocations() {
    let tmp = tempfile::tempdir().unwrap();
    let files = common::simulate_runs(tmp.path(), &["tower", "hanger"], 6, 5, 40);
    // what the logs say: (run, invocation) → (success, failure mode, failed conditions)
    let mut logged: BTreeMap<(String, i64), Logged> = BTreeMap::new();
    for p in &files {
        let mut run = String::new();
        schema::logread::read_log(std::fs::File::open(p).unwrap(), |item| {
            if let schema::logread::LogItem::Message { channel, data, .. } = item {
                if channel.kind == Some(ChannelKind::InvocationEnd) {
                    let e: InvocationEnd = serde_json::from_slice(data).unwrap();
                    run = e.info.run_id.clone();
                    let mut failed: Vec<String> = e
                        .pre
                        .iter()
                        .map(|c| ("pre", c))
                        .chain(e.post.iter().map(|c| ("post", c)))
                        .filter(|(_, c)| !c.passed)
                        .map(|(ph, c)| format!("{ph}:{}", c.name))
                        .collect();
                    failed.sort();
                    logged.insert(
                        (run.clone(), e.info.invocation_id as i64),
                        (e.outcome == Outcome::Success, e.failure_mode.clone(), failed),
                    );
                }
            }
        });
    }
    assert!(logged.len() > 100, "{}", logged.len());
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let lake = tmp.path().join("lake").display().to_string();
    rt.block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
    let out = tmp.path().join("segments.parquet");
    let opts = datasets::segments::SegmentsOptions::default();
    let r = rt.block_on(datasets::segments::export_segments(&lake, &out, &opts)).unwrap();
    assert_eq!(r.rows as usize, logged.len());
    assert_eq!(r.successes as usize, logged.values().filter(|v| v.0).count());
    // read the file back with the Parquet reader and compare row by row
    let reader = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(&out).unwrap()).unwrap().build().unwrap();
    let mut seen = 0;
    for b in reader {
        let b = b.unwrap();
        let col = |n: &str| b.column_by_name(n).unwrap_or_else(|| panic!("column {n}")).clone();
        let (runs, ids, success, mode, failed) =
            (col("run_id"), col("invocation_id"), col("success"), col("failure_mode"), col("failed_conditions"));
        let runs = deltalake::arrow::compute::cast(&runs, &deltalake::arrow::datatypes::DataType::Utf8).unwrap();
        let mode = deltalake::arrow::compute::cast(&mode, &deltalake::arrow::datatypes::DataType::Utf8).unwrap();
        for i in 0..b.num_rows() {
            let key = (runs.as_string::<i32>().value(i).to_string(), ids.as_primitive::<Int64Type>().value(i));
            let (ok, m, f) = logged.get(&key).unwrap_or_else(|| panic!("{key:?} not in the logs"));
            assert_eq!(success.as_boolean().value(i), *ok, "{key:?}");
            let mode_i = mode.as_string::<i32>();
            assert_eq!(mode_i.is_valid(i).then(|| mode_i.value(i).to_string()), *m, "{key:?}");
            let list = failed.as_list::<i32>();
            let got: Vec<String> = if list.is_valid(i) {
                let v = deltalake::arrow::compute::cast(&list.value(i), &deltalake::arrow::datatypes::DataType::Utf8)
                    .unwrap();
                let s = v.as_string::<i32>();
                (0..s.len()).map(|k| s.value(k).to_string()).collect()
            } else {
                vec![]
            };
            assert_eq!(&got, f, "{key:?}");
            seen += 1;
        }
    }
    assert_eq!(seen, logged.len());
    // an existing file is not overwritten without force, and no partial file is left behind
    let err = rt.block_on(datasets::segments::export_segments(&lake, &out, &opts)).unwrap_err();
    assert!(matches!(err, datasets::segments::ExportError::Exists(_)), "{err}");
    let forced = datasets::segments::SegmentsOptions { force: true, ..Default::default() };
    rt.block_on(datasets::segments::export_segments(&lake, &out, &forced)).unwrap();
    let names: Vec<String> =
        std::fs::read_dir(tmp.path()).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into()).collect();
    assert!(!names.iter().any(|n| n.contains("partial")), "{names:?}");
}

//! Every recording of the fuzz corpora (MCAP and bag inputs) through a whole ingest.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

/// Every MCAP and bag input, through a whole ingest (decode into rows, lake commit): the run
/// finishes and reports each file, whatever it holds.
#[test]
fn every_recording_in_the_corpus_goes_through_ingest_and_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let mut files = vec![];
    for (target, ext) in [("mcap_log", "mcap"), ("ros_bag", "bag")] {
        for (k, p) in skillbase_fuzz::committed_inputs(target).into_iter().enumerate() {
            let to = dir.path().join(format!("{target}-{k}.{ext}"));
            std::fs::copy(&p, &to).unwrap();
            files.push(to);
        }
    }
    let lake = dir.path().join("lake");
    let rt = tokio::runtime::Runtime::new().unwrap();
    let reports = rt
        .block_on(ingest::ingest(lake.to_str().unwrap(), &files, &ingest::IngestOptions::default(), &|_| {}))
        .unwrap();
    assert_eq!(reports.len(), files.len());
    let ingested = reports.iter().filter(|r| matches!(r.status, ingest::FileStatus::Ingested)).count();
    assert!(ingested > 0, "no corpus file ingested whole: {reports:#?}");
}

//! Ingest into a real Delta lake: exactly once, damage, foreign files, interrupted batches.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use deltalake::arrow::array::Array;
use ingest::{ingest, row_counts, FileStatus, IngestOptions};
use schema::example::{write_example, ExampleOptions};
use schema::format::{bundled_design, bundled_graph};
use schema::recorder::RecorderOptions;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap()
}

fn example(dir: &Path, design: &str, seed: u64, fail_at: Option<u32>) -> PathBuf {
    write(dir.join(format!("{design}-{seed}.mcap")), design, seed, fail_at, 32 * 1024)
}

fn example_with(dir: &Path, design: &str, seed: u64, chunk_size: u64) -> PathBuf {
    write(dir.join(format!("{design}-{seed}-{chunk_size}.mcap")), design, seed, None, chunk_size)
}

fn write(path: PathBuf, design: &str, seed: u64, fail_at: Option<u32>, chunk_size: u64) -> PathBuf {
    let (g, cell) = bundled_graph();
    let d = bundled_design(design, &cell.library).unwrap();
    let f = std::fs::File::create(&path).unwrap();
    let opts = ExampleOptions {
        seed,
        rate_hz: 20,
        fail_at,
        recorder: RecorderOptions { chunk_size, ..Default::default() },
        ..Default::default()
    };
    write_example(std::io::BufWriter::new(f), &g, &d, &opts).unwrap();
    path
}

fn counts(lake: &str) -> BTreeMap<&'static str, u64> {
    rt().block_on(row_counts(lake)).unwrap().into_iter().collect()
}

fn summary(path: &Path) -> schema::logread::RunSummary {
    schema::logread::summarize(path).unwrap()
}

#[test]
fn ingest_twice_gives_identical_rows_and_counts_match_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let files = vec![example(dir.path(), "tower", 1, None), example(dir.path(), "hanger", 2, Some(3))];
    let lake = dir.path().join("lake").display().to_string();
    let r = rt().block_on(ingest(&lake, &files, &IngestOptions::default(), &|_| {})).unwrap();
    assert!(r.iter().all(|f| f.status == FileStatus::Ingested), "{r:?}");
    let first = counts(&lake);
    let mut inv = 0u64;
    let mut joints = 0u64;
    for f in &files {
        let s = summary(f);
        inv += s.ended.values().sum::<u64>();
        joints +=
            s.channels.iter().filter(|c| c.schema_name == "foxglove.JointStates").map(|c| c.messages).sum::<u64>();
    }
    assert_eq!(first["runs"], 2);
    assert_eq!(first["invocations"], inv);
    assert_eq!(first["joint_states"], joints);
    assert_eq!(first["files"], 2);
    let again = rt().block_on(ingest(&lake, &files, &IngestOptions::default(), &|_| {})).unwrap();
    assert!(again.iter().all(|f| f.status == FileStatus::Skipped), "{again:?}");
    assert_eq!(counts(&lake), first, "nothing duplicated");
}

#[test]
fn truncated_corrupt_and_duplicate_files_are_handled_and_the_rest_goes_in() {
    let dir = tempfile::tempdir().unwrap();
    let good = example(dir.path(), "tower", 3, None);
    let full = example(dir.path(), "hanger", 4, None);
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let other = example(dir.path(), "overhang", 5, None);
    let mut b = std::fs::read(&other).unwrap();
    let summary_mcap = mcap::Summary::read(&b).unwrap().unwrap();
    let victim = summary_mcap.chunk_indexes[2].clone();
    b[(victim.chunk_start_offset + victim.chunk_length - 20) as usize] ^= 0xff;
    let flipped = dir.path().join("flipped.mcap");
    std::fs::write(&flipped, &b).unwrap();
    let garbage = dir.path().join("garbage.mcap");
    std::fs::write(&garbage, b"definitely not an mcap file").unwrap();
    let lake = dir.path().join("lake").display().to_string();
    let r = rt()
        .block_on(ingest(
            &lake,
            &[cut.clone(), good.clone(), flipped.clone(), garbage.clone()],
            &IngestOptions::default(),
            &|_| {},
        ))
        .unwrap();
    let by: BTreeMap<String, FileStatus> = r
        .iter()
        .map(|f| (Path::new(&f.path).file_name().unwrap().to_string_lossy().to_string(), f.status.clone()))
        .collect();
    assert!(matches!(by["cut.mcap"], FileStatus::Truncated(_)), "{by:?}");
    assert_eq!(by["tower-3.mcap"], FileStatus::Ingested);
    match &by["flipped.mcap"] {
        FileStatus::Failed(m) => {
            assert!(m.contains(&format!("byte {}", victim.chunk_start_offset)) && m.contains("flipped.mcap"), "{m}")
        }
        s => panic!("flipped: {s:?}"),
    }
    match &by["garbage.mcap"] {
        FileStatus::Failed(m) => assert!(m.contains("byte 0"), "{m}"),
        s => panic!("garbage: {s:?}"),
    }
    let c = counts(&lake);
    assert_eq!(c["runs"], 2, "the cut run and the good run");
    let expect = summary(&cut).ended.values().sum::<u64>() + summary(&good).ended.values().sum::<u64>();
    assert_eq!(c["invocations"], expect);
    // the complete copy of the cut run replaces it; a second complete copy is a duplicate
    let r = rt().block_on(ingest(&lake, std::slice::from_ref(&full), &IngestOptions::default(), &|_| {})).unwrap();
    assert_eq!(r[0].status, FileStatus::Ingested, "{r:?}");
    assert_eq!(r[0].supersedes.as_deref(), Some(ingest::sha256_file(&cut).unwrap().0.as_str()));
    let c = counts(&lake);
    assert_eq!(c["runs"], 2);
    let expect = summary(&full).ended.values().sum::<u64>() + summary(&good).ended.values().sum::<u64>();
    assert_eq!(c["invocations"], expect, "the full run's invocations, the cut copy's gone");
    let l = ingest::lake::Lake::open(&lake).unwrap();
    let raw = rt().block_on(l.query(&["invocations"], "SELECT COUNT(*) FROM invocations")).unwrap();
    let raw = deltalake::arrow::compute::cast(raw[0].column(0), &deltalake::arrow::datatypes::DataType::Int64).unwrap();
    let raw = deltalake::arrow::array::AsArray::as_primitive::<deltalake::arrow::datatypes::Int64Type>(&raw).value(0);
    assert_eq!(raw as u64, expect, "the replaced rows are deleted, not just hidden");
    let copy = example_with(dir.path(), "hanger", 4, 8 * 1024); // other chunking: other sha, same run
    let r = rt().block_on(ingest(&lake, &[copy], &IngestOptions::default(), &|_| {})).unwrap();
    assert!(matches!(r[0].status, FileStatus::DuplicateRun(_)), "{r:?}");
    assert_eq!(counts(&lake)["runs"], 2);
}

/// A chunk record whose length field is damaged: set to 2^50 the reader used to try to allocate
/// it and abort the process; set just past the end of the file it used to read as a cut (the
/// later chunks silently dropped). With the file's size as the limit and its summary intact,
/// both are corruption at the chunk's offset, and the other files still go in.
#[test]
fn a_damaged_chunk_length_is_corruption_at_its_offset_not_an_abort_or_a_cut() {
    let dir = tempfile::tempdir().unwrap();
    let good = example(dir.path(), "tower", 6, None);
    let damaged = |name: &str, length: &dyn Fn(u64, u64) -> u64| {
        let mut b = std::fs::read(example(dir.path(), "hanger", 7, None)).unwrap();
        let chunk = mcap::Summary::read(&b).unwrap().unwrap().chunk_indexes[1].clone();
        let at = chunk.chunk_start_offset as usize + 1; // the u64 after the opcode
        let len = length(chunk.chunk_start_offset, b.len() as u64);
        b[at..at + 8].copy_from_slice(&len.to_le_bytes());
        let path = dir.path().join(name);
        std::fs::write(&path, &b).unwrap();
        (path, chunk.chunk_start_offset)
    };
    let (huge, huge_at) = damaged("huge.mcap", &|_, _| 1 << 50);
    let (past, past_at) = damaged("past-end.mcap", &|start, size| size - start + 100);
    let lake = dir.path().join("lake").display().to_string();
    let r = rt().block_on(ingest(&lake, &[huge, good, past], &IngestOptions::default(), &|_| {})).unwrap();
    let by: BTreeMap<String, FileStatus> = r
        .iter()
        .map(|f| (Path::new(&f.path).file_name().unwrap().to_string_lossy().to_string(), f.status.clone()))
        .collect();
    assert_eq!(by["tower-6.mcap"], FileStatus::Ingested, "{by:?}");
    for (name, at) in [("huge.mcap", huge_at), ("past-end.mcap", past_at)] {
        match &by[name] {
            FileStatus::Failed(m) => assert!(m.contains(name) && m.contains(&format!("byte {at}")), "{m}"),
            s => panic!("{name}: {s:?}"),
        }
    }
    assert_eq!(counts(&lake)["runs"], 1);
}

/// A run whose metadata has no usable start time goes to the partition its rows went to (the
/// first message's date), counted as malformed; the `runs` row used to land in 1970-01-01 while
/// the rest of the run went to the message date.
#[test]
fn a_run_without_a_start_time_starts_at_its_first_message() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(example(dir.path(), "tower", 8, None)).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let path = dir.path().join("no-start.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
    for index in &summary.metadata_indexes {
        let mut md = mcap::read::metadata(&bytes, index).unwrap();
        if md.name == schema::log::RUN_METADATA {
            md.metadata.insert("start_time_ns".into(), "soon".into());
        }
        w.write_metadata(&md).unwrap();
    }
    let mut first = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        first.get_or_insert(m.log_time);
        w.write(&m).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let lake = dir.path().join("lake").display().to_string();
    let r = rt().block_on(ingest(&lake, &[path], &IngestOptions::default(), &|_| {})).unwrap();
    assert_eq!(r[0].status, FileStatus::Ingested, "{r:?}");
    assert!(r[0].malformed.iter().any(|m| m.contains("start_time_ns \"soon\"")), "{:?}", r[0].malformed);
    let l = ingest::lake::Lake::open(&lake).unwrap();
    let dates = rt()
        .block_on(l.query_strings(
            &["runs", "joint_states"],
            "SELECT CAST(r.start_ns AS VARCHAR), r.date, MIN(j.date), MAX(j.date) FROM runs r, joint_states j \
             GROUP BY r.start_ns, r.date",
        ))
        .unwrap();
    let first = first.unwrap().to_string();
    assert_eq!(dates[0][0].as_deref(), Some(first.as_str()), "{dates:?}");
    assert_ne!(dates[0][1].as_deref(), Some("1970-01-01"), "{dates:?}");
    assert_eq!(dates[0][1], dates[0][2], "{dates:?}");
    assert_eq!(dates[0][2], dates[0][3], "{dates:?}");
}

/// A rejected file (corrupt, or a run already ingested) is reported on every rerun but
/// registered once; each rerun used to add a `files` row for it.
#[test]
fn a_rejected_file_is_registered_once_however_often_it_is_given() {
    let dir = tempfile::tempdir().unwrap();
    let good = example(dir.path(), "tower", 9, None);
    let copy = example_with(dir.path(), "tower", 9, 8 * 1024); // same run, other bytes
    let garbage = dir.path().join("garbage.mcap");
    std::fs::write(&garbage, b"definitely not an mcap file").unwrap();
    let lake = dir.path().join("lake").display().to_string();
    for round in 0..3 {
        let r = rt()
            .block_on(ingest(&lake, &[good.clone(), copy.clone(), garbage.clone()], &IngestOptions::default(), &|_| {}))
            .unwrap();
        assert!(matches!(r[1].status, FileStatus::DuplicateRun(_)), "round {round}: {r:?}");
        assert!(matches!(r[2].status, FileStatus::Failed(_)), "round {round}: {r:?}");
        assert_eq!(counts(&lake)["files"], 3, "round {round}: one row per file");
    }
}

#[test]
fn foreign_channels_land_in_messages_without_loss() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("foreign.mcap");
    let mut w =
        mcap::WriteOptions::new().create(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
    let sid = w.add_schema("acme.Thing", "jsonschema", br#"{"type":"object"}"#).unwrap();
    let cid = w.add_channel(sid, "/acme/things", "json", &Default::default()).unwrap();
    let raw = w.add_channel(0, "/acme/raw", "cbor", &Default::default()).unwrap();
    let mut payloads = vec![];
    for i in 0..50u32 {
        let p = format!(r#"{{"i":{i},"nested":{{"x":[1,2,{i}]}}}}"#).into_bytes();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: i,
                log_time: 1_700_000_000_000_000_000 + u64::from(i),
                publish_time: 0,
            },
            &p,
        )
        .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: raw,
                sequence: i,
                log_time: 1_700_000_000_000_000_000 + u64::from(i),
                publish_time: 0,
            },
            &[0xa1, i as u8],
        )
        .unwrap();
        payloads.push(p);
    }
    w.finish().unwrap();
    drop(w);
    let lake = dir.path().join("lake").display().to_string();
    let r = rt().block_on(ingest(&lake, std::slice::from_ref(&path), &IngestOptions::default(), &|_| {})).unwrap();
    assert_eq!(r[0].status, FileStatus::Ingested, "{r:?}");
    assert_eq!(counts(&lake)["messages"], 100);
    let l = ingest::lake::Lake::open(&lake).unwrap();
    let b = rt()
        .block_on(l.query(&["messages"], "SELECT payload FROM messages WHERE topic = '/acme/things' ORDER BY log_ns"))
        .unwrap();
    let mut got = vec![];
    for batch in &b {
        let a =
            deltalake::arrow::compute::cast(batch.column(0), &deltalake::arrow::datatypes::DataType::Binary).unwrap();
        let a = deltalake::arrow::array::AsArray::as_binary::<i32>(&a);
        for i in 0..a.len() {
            got.push(a.value(i).to_vec());
        }
    }
    assert_eq!(got, payloads, "payloads byte for byte");
}

#[test]
fn rows_of_an_interrupted_batch_are_invisible_and_removed_by_the_next_ingest() {
    let dir = tempfile::tempdir().unwrap();
    let lake = dir.path().join("lake").display().to_string();
    let a = example(dir.path(), "tower", 6, None);
    rt().block_on(ingest(&lake, std::slice::from_ref(&a), &IngestOptions::default(), &|_| {})).unwrap();
    let before = counts(&lake);
    // a crash after the data commits but before the registry commit leaves rows with an
    // unregistered sha256: write such rows directly
    let b = example(dir.path(), "hanger", 7, None);
    let l = ingest::lake::Lake::open(&lake).unwrap();
    let f = std::fs::File::open(&b).unwrap();
    let mut batches = vec![];
    let cell = schema::cellmap::CellMap::default_cell();
    let opts = ingest::decode::DecodeOptions {
        path: "crashed.mcap",
        sha256: "deadbeef",
        max_rows: 1_000_000,
        cell: &cell,
        sidecar: vec![],
    };
    let mut d = ingest::decode::decode(f, opts, &mut |_| {});
    for (t, r) in d.rows.iter_mut() {
        if let Some(batch) = r.finish() {
            batches.push((*t, batch));
        }
    }
    rt().block_on(async {
        for (t, batch) in batches {
            l.append(schema::tables::table(t).unwrap(), vec![batch]).await.unwrap();
        }
    });
    assert_eq!(counts(&lake), before, "unregistered rows are not counted");
    let raw = rt()
        .block_on(l.query(&["invocations"], "SELECT file_sha256 FROM invocations WHERE file_sha256 = 'deadbeef'"))
        .unwrap();
    assert!(raw.iter().map(|b| b.num_rows()).sum::<usize>() > 0);
    rt().block_on(ingest(&lake, std::slice::from_ref(&b), &IngestOptions::default(), &|_| {})).unwrap();
    let raw = rt()
        .block_on(l.query(&["invocations"], "SELECT file_sha256 FROM invocations WHERE file_sha256 = 'deadbeef'"))
        .unwrap();
    assert_eq!(raw.iter().map(|b| b.num_rows()).sum::<usize>(), 0, "orphans deleted");
    assert_eq!(counts(&lake)["runs"], 2);
}

#[test]
fn compact_and_vacuum_keep_every_row_and_shrink_the_file_count() {
    let dir = tempfile::tempdir().unwrap();
    let lake = dir.path().join("lake").display().to_string();
    let files: Vec<PathBuf> = (0..4).map(|s| example(dir.path(), "tower", 20 + s, None)).collect();
    let opts = IngestOptions { batch_files: 1, ..Default::default() };
    rt().block_on(ingest(&lake, &files, &opts, &|_| {})).unwrap();
    let before = counts(&lake);
    let l = ingest::lake::Lake::open(&lake).unwrap();
    let inv = schema::tables::table("invocations").unwrap();
    let files_before = rt().block_on(l.stats(inv)).unwrap().files;
    assert!(files_before >= 4, "one file per batch: {files_before}");
    let r = rt().block_on(ingest::compact(&lake, 64 << 20)).unwrap();
    let (_, removed, added) = r.iter().find(|(t, _, _)| *t == "invocations").copied().unwrap();
    assert_eq!(removed, files_before);
    assert!(added < removed, "{removed} → {added}");
    assert_eq!(counts(&lake), before, "same rows after compaction");
    let on_disk = |t: &str| {
        std::fs::read_dir(dir.path().join("lake").join(t))
            .unwrap()
            .flatten()
            .flat_map(|e| {
                if e.path().is_dir() {
                    std::fs::read_dir(e.path()).unwrap().flatten().collect()
                } else {
                    vec![e]
                }
            })
            .filter(|e| e.path().extension().is_some_and(|x| x == "parquet"))
            .count() as u64
    };
    assert_eq!(on_disk("invocations"), files_before + added, "compaction only tombstones");
    let dry = rt().block_on(ingest::vacuum(&lake, std::time::Duration::ZERO, true)).unwrap();
    assert_eq!(on_disk("invocations"), files_before + added, "a dry run deletes nothing");
    let gone = rt().block_on(ingest::vacuum(&lake, std::time::Duration::ZERO, false)).unwrap();
    let count = |v: &Vec<(&str, Vec<String>)>| v.iter().find(|(t, _)| *t == "invocations").unwrap().1.len() as u64;
    assert_eq!(count(&dry), files_before);
    assert_eq!(count(&gone), files_before);
    assert_eq!(on_disk("invocations"), added);
    assert_eq!(counts(&lake), before, "same rows after vacuum");
}

/// `parse_payload` (sonic-rs) reads every payload of a recorded run exactly as serde_json does:
/// floats bit for bit, maps in order, optional fields defaulted.
#[test]
fn every_recorded_payload_parses_exactly_as_serde_json_reads_it() {
    use schema::log::{
        CameraCalibration, ChannelKind, CompressedImage, FrameTransform, InvocationEnd, InvocationStart, JointCommand,
        JointStates, Log, Perception, RunEvent, Wrench,
    };
    use schema::logread::{read_log_with, LogItem};
    fn same<T: serde::de::DeserializeOwned + PartialEq + std::fmt::Debug + serde::Serialize>(data: &[u8]) {
        let ours: T = ingest::decode::parse_payload(data).unwrap();
        let reference: T = serde_json::from_slice(data).unwrap();
        assert_eq!(ours, reference);
        // and bit for bit, floats included (PartialEq has 0.0 == -0.0)
        assert_eq!(serde_json::to_vec(&ours).unwrap(), serde_json::to_vec(&reference).unwrap());
    }
    let dir = tempfile::tempdir().unwrap();
    let path = example(dir.path(), "hanger", 11, Some(3));
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    read_log_with(std::fs::File::open(&path).unwrap(), Default::default(), |item| {
        if let LogItem::Message { channel, data, .. } = item {
            let Some(kind) = channel.kind else { return };
            match kind {
                ChannelKind::Run => same::<RunEvent>(data),
                ChannelKind::InvocationStart => same::<InvocationStart>(data),
                ChannelKind::InvocationEnd => same::<InvocationEnd>(data),
                ChannelKind::JointStates => same::<JointStates>(data),
                ChannelKind::Wrench => same::<Wrench>(data),
                ChannelKind::Command => same::<JointCommand>(data),
                ChannelKind::Perception => same::<Perception>(data),
                ChannelKind::Log => same::<Log>(data),
                ChannelKind::Image => same::<CompressedImage>(data),
                ChannelKind::CameraCalibration => same::<CameraCalibration>(data),
                ChannelKind::CameraPose => same::<FrameTransform>(data),
            }
            *seen.entry(format!("{kind:?}")).or_default() += 1;
        }
    });
    // every kind the recorder writes was compared, the signals many times
    for kind in ["Run", "InvocationStart", "InvocationEnd", "JointStates", "Wrench", "Command", "Log"] {
        assert!(seen.get(kind).copied().unwrap_or(0) > 0, "no {kind} payloads in {seen:?}");
    }
    assert!(seen["JointStates"] > 100, "{seen:?}");
}

/// Every visible row of every table as sorted strings (`files` without its batch id and commit
/// time, which differ between any two ingests).
fn table_rows(lake: &str) -> BTreeMap<&'static str, Vec<String>> {
    let l = ingest::lake::Lake::open(lake).unwrap();
    let mut out = BTreeMap::new();
    for t in schema::tables::TABLES {
        let cols: Vec<String> = t
            .columns
            .iter()
            .filter(|c| !(t.name == "files" && matches!(c.name, "batch_id" | "ingested_at")))
            .map(|c| format!("CAST({} AS VARCHAR)", c.name))
            .collect();
        let (names, filter): (&[&str], String) = if t.name == "files" {
            (&["files"], String::new())
        } else {
            (&[t.name, "files"], format!(" WHERE file_sha256 IN ({})", schema::tables::VISIBLE_FILES_SQL))
        };
        let sql = format!("SELECT {} FROM {}{filter}", cols.join(", "), t.name);
        let mut rows: Vec<String> =
            rt().block_on(l.query_strings(names, &sql)).unwrap().into_iter().map(|r| format!("{r:?}")).collect();
        rows.sort();
        out.insert(t.name, rows);
    }
    out
}

/// The environment variable that makes this test's binary the crashing ingest: `LAKE|FILE|FILE…`.
const CHILD_VAR: &str = "SKILLBASE_TEST_CRASHING_INGEST";

#[test]
fn a_crash_at_each_commit_step_is_finished_by_the_next_ingest() {
    let opts = IngestOptions { batch_files: 1, ..Default::default() };
    if let Ok(spec) = std::env::var(CHILD_VAR) {
        // the child: ingest until the armed crash point aborts the process
        let mut parts = spec.split('|');
        let lake = parts.next().unwrap().to_string();
        let files: Vec<PathBuf> = parts.map(PathBuf::from).collect();
        rt().block_on(ingest(&lake, &files, &opts, &|_| {})).unwrap();
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<PathBuf> = [("tower", 61), ("hanger", 62), ("overhang", 63)]
        .iter()
        .map(|(d, s)| example(dir.path(), d, *s, None))
        .collect();
    let clean = dir.path().join("clean").display().to_string();
    rt().block_on(ingest(&clean, &files, &opts, &|_| {})).unwrap();
    let want = table_rows(&clean);
    assert!(want["invocations"].len() > 10 && want["files"].len() == 3);
    let points = [
        "written:invocations",
        "committed:invocations",
        "written:joint_states#2",
        "committed:runs#3",
        "written:files",
        "committed:files#2",
    ];
    for (k, point) in points.iter().enumerate() {
        let lake = dir.path().join(format!("lake{k}")).display().to_string();
        let spec =
            std::iter::once(lake.clone()).chain(files.iter().map(|f| f.display().to_string())).collect::<Vec<_>>();
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "a_crash_at_each_commit_step_is_finished_by_the_next_ingest", "--nocapture"])
            .env(CHILD_VAR, spec.join("|"))
            .env(ingest::crash::CRASH_AT_VAR, point)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.code().is_none() && stderr.contains("aborting"),
            "{point}: the ingest did not crash there: {:?}\n{stderr}",
            out.status
        );
        rt().block_on(ingest(&lake, &files, &opts, &|_| {})).unwrap();
        assert_eq!(table_rows(&lake), want, "{point}: after the rerun");
    }
}

/// A tmpfs of a given size mounted on a directory, unmounted on drop; `None` (with a notice)
/// where this process may not mount (not root, or no mount namespace rights).
struct SmallFs(PathBuf);

impl SmallFs {
    fn mount(dir: PathBuf, bytes: u64) -> Option<SmallFs> {
        std::fs::create_dir_all(&dir).unwrap();
        let size = format!("size={bytes}");
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &size, "tmpfs"])
            .arg(&dir)
            .output()
            .is_ok_and(|o| o.status.success());
        if !ok {
            eprintln!("NOTICE: cannot mount a tmpfs on {} (needs root); full-disk test skipped", dir.display());
            return None;
        }
        Some(SmallFs(dir))
    }

    fn resize(&self, bytes: u64) {
        let opts = format!("remount,size={bytes}");
        let out = std::process::Command::new("mount").args(["-o", &opts]).arg(&self.0).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
}

impl Drop for SmallFs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).output();
    }
}

/// Bytes under `dir`, recursively.
fn du(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| {
            let m = e.metadata().unwrap();
            if m.is_dir() {
                du(&e.path())
            } else {
                m.len()
            }
        })
        .sum()
}

#[test]
fn a_full_disk_fails_the_ingest_clearly_and_the_lake_stays_consistent() {
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<PathBuf> = (0..6).map(|s| example(dir.path(), "tower", 70 + s, None)).collect();
    let opts = IngestOptions { batch_files: 1, ..Default::default() };
    let clean = dir.path().join("clean");
    rt().block_on(ingest(clean.to_str().unwrap(), &files, &opts, &|_| {})).unwrap();
    let want = table_rows(clean.to_str().unwrap());
    // room for about half of the lake
    let Some(fs) = SmallFs::mount(dir.path().join("small"), du(&clean) / 2) else { return };
    let lake = fs.0.join("lake").display().to_string();
    let err = rt().block_on(ingest(&lake, &files, &opts, &|_| {})).unwrap_err().to_string();
    eprintln!("the full disk's error: {err}");
    assert!(err.contains("table ") && err.contains("No space left on device"), "{err}");
    // what is visible is whole files only: each registered file's runs and invocations are all there
    let partial = table_rows(&lake);
    let registered = partial["files"].len();
    assert!(registered < files.len(), "the disk filled before the end: {registered} files registered");
    assert_eq!(partial["runs"].len(), registered, "one run per registered file");
    for (t, rows) in &partial {
        let clean_rows: std::collections::HashSet<&String> = want[t].iter().collect();
        assert!(rows.iter().all(|r| clean_rows.contains(r)), "{t}: a visible row a clean ingest does not have");
    }
    // with room again, a rerun finishes the job
    fs.resize(du(&clean) * 4);
    rt().block_on(ingest(&lake, &files, &opts, &|_| {})).unwrap();
    assert_eq!(table_rows(&lake), want);
}

/// The newest commit file of a table's Delta log.
fn newest_commit(lake: &Path, table: &str) -> PathBuf {
    let mut logs: Vec<PathBuf> = std::fs::read_dir(lake.join(table).join("_delta_log"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    logs.sort();
    logs.pop().unwrap()
}

#[test]
fn a_damaged_delta_log_or_foreign_columns_are_errors_naming_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<PathBuf> = (0..3).map(|s| example(dir.path(), "tower", 80 + s, None)).collect();
    let opts = IngestOptions { batch_files: 1, ..Default::default() };
    // a commit file cut to garbage
    let lake = dir.path().join("cut");
    rt().block_on(ingest(lake.to_str().unwrap(), &files[..2], &opts, &|_| {})).unwrap();
    std::fs::write(newest_commit(&lake, "runs"), b"{\"add\": {\"path\": ").unwrap();
    let err = rt().block_on(ingest(lake.to_str().unwrap(), &files, &opts, &|_| {})).unwrap_err().to_string();
    assert!(err.contains("table runs"), "{err}");
    let err = rt().block_on(row_counts(lake.to_str().unwrap())).unwrap_err().to_string();
    assert!(err.contains("runs"), "{err}");
    // a table whose columns are not ours
    let lake = dir.path().join("foreign");
    rt().block_on(ingest(lake.to_str().unwrap(), &files[..1], &opts, &|_| {})).unwrap();
    let first = lake.join("runs/_delta_log/00000000000000000000.json");
    let text = std::fs::read_to_string(&first).unwrap().replace(r#"\"name\":\"run_id\""#, r#"\"name\":\"run_key\""#);
    std::fs::write(&first, text).unwrap();
    let err = rt().block_on(ingest(lake.to_str().unwrap(), &files, &opts, &|_| {})).unwrap_err().to_string();
    assert!(
        err.contains("table runs") && err.contains("missing: [run_id]") && err.contains("unknown: [run_key]"),
        "{err}"
    );
}

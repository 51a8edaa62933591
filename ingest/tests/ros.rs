//! Real-cell recordings, written by independent tools (`rosbags`, `mcap-ros1-support`,
//! `mcap-ros2-support`; see `ros/make_bags.py`), ingest to the same rows whatever the container.
//! Skipped when `SKILLBASE_PYTHON` lacks those packages (a failure with SKILLBASE_REQUIRE_PYTHON=1).
#![allow(clippy::unwrap_used)]

use deltalake::arrow::array::{Array, AsArray, RecordBatch};
use deltalake::arrow::datatypes::{Float64Type, Int64Type};
use ingest::{ingest, lake::Lake, FileReport, FileStatus, IngestOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap()
}

/// The bags `make_bags.py` writes (1 s of recording), or None when the Python tools are missing.
fn fixtures() -> Option<(tempfile::TempDir, PathBuf)> {
    let python = testkit::python("SKILLBASE_PYTHON", "rosbags, mcap_ros1, mcap_ros2")?;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bags");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros/make_bags.py");
    let o = Command::new(&python).arg(script).arg(&out).args(["--seconds", "1"]).output().unwrap();
    assert!(o.status.success(), "make_bags.py failed: {}", String::from_utf8_lossy(&o.stderr));
    Some((dir, out))
}

fn ingest_into(lake: &Path, files: &[PathBuf]) -> Vec<FileReport> {
    ingest_with(lake, files, IngestOptions::default().max_buffered_rows)
}

/// Ingests with at most `max_rows` rows buffered: small values make every table flush many times
/// before a file's end.
fn ingest_with(lake: &Path, files: &[PathBuf], max_rows: usize) -> Vec<FileReport> {
    let files = ingest::collect_files(files);
    let opts = IngestOptions { max_buffered_rows: max_rows, ..Default::default() };
    rt().block_on(ingest(&lake.display().to_string(), &files, &opts, &|_| {})).unwrap()
}

fn query(lake: &Path, tables: &[&str], sql: &str) -> Vec<RecordBatch> {
    let l = Lake::open(&lake.display().to_string()).unwrap();
    rt().block_on(l.query(tables, sql)).unwrap()
}

/// What every container must agree on: the rows of each table, without the file's hash and path.
const VIEWS: &[(&str, &str)] = &[
    ("runs", "SELECT run_id, design, robots, start_ns, end_ns, outcome, survival_length, steps_total, reason FROM runs"),
    (
        "invocations",
        "SELECT run_id, invocation_id, next_invocation_id, skill, verb, robot, robots, brick, start_ns, end_ns, \
         outcome, failure_mode, detected, predicted_p_fail, context FROM invocations ORDER BY invocation_id",
    ),
    ("conditions", "SELECT invocation_id, phase, name, passed, value FROM conditions ORDER BY invocation_id, phase, name"),
    (
        "joint_states",
        "SELECT run_id, robot, invocation_id, log_ns, stamp_ns, names, position, velocity, effort \
         FROM joint_states ORDER BY robot, log_ns",
    ),
    ("wrenches", "SELECT run_id, robot, invocation_id, log_ns, stamp_ns, fx, fy, fz, tx, ty, tz FROM wrenches ORDER BY robot, log_ns"),
    ("commands", "SELECT run_id, robot, invocation_id, log_ns, stamp_ns, mode, positions FROM commands ORDER BY robot, log_ns"),
    (
        "perception",
        "SELECT run_id, robot, invocation_id, log_ns, sensor, kind, offset_x, offset_y, offset_z, score, label \
         FROM perception ORDER BY robot, log_ns, sensor",
    ),
    ("images", "SELECT run_id, camera, log_ns, stamp_ns, format, width, height, encode(data, 'hex') FROM images ORDER BY camera, log_ns"),
    // logger names differ by convention (ROS 1 `/node`, ROS 2 `node.sub`), so they are not compared
    ("logs", "SELECT run_id, log_ns, level, message FROM logs ORDER BY log_ns"),
    ("messages", "SELECT topic, log_ns, decoded IS NOT NULL AS decoded FROM messages ORDER BY topic, log_ns"),
];

fn rows(lake: &Path) -> BTreeMap<&'static str, Vec<Vec<Option<String>>>> {
    let l = Lake::open(&lake.display().to_string()).unwrap();
    VIEWS.iter().map(|(t, sql)| (*t, rt().block_on(l.query_strings(&[t], sql)).unwrap())).collect()
}

#[test]
fn every_container_ingests_to_the_same_rows_and_reingesting_adds_nothing() {
    let Some((dir, bags)) = fixtures() else { return };
    let reference = dir.path().join("lake-none");
    let r = ingest_into(&reference, &[bags.join("cell_none.bag")]);
    assert_eq!(r[0].status, FileStatus::Ingested, "{r:?}");
    assert!(r[0].malformed.is_empty(), "{:?}", r[0].malformed);
    let want = rows(&reference);
    for (t, n) in [
        ("joint_states", 200),
        ("wrenches", 1000),
        ("invocations", 6),
        ("perception", 20),
        ("commands", 6),
        ("logs", 5),
    ] {
        assert_eq!(want[t].len(), n, "{t}");
    }
    assert!(want["messages"].iter().all(|r| r[2].as_deref() == Some("true")), "every foreign message decodes");
    // the one failed invocation of the recording (make_bags.py): yk_destroyer's Place slipped
    let failed: Vec<_> = want["invocations"].iter().filter(|r| r[10].as_deref() == Some("failure")).collect();
    assert_eq!(failed.len(), 1, "{failed:?}");
    let f = failed[0];
    assert_eq!(
        (f[3].as_deref(), f[5].as_deref(), f[11].as_deref(), f[12].as_deref()),
        (Some("Place"), Some("yk_destroyer"), Some("slip"), Some("true"))
    );
    assert_eq!(want["conditions"].len(), 12, "one pre- and one post-condition per invocation");
    for name in [
        "cell_bz2.bag",
        "cell_lz4.bag",
        "cell_ros1.mcap",
        "cell_ros2.mcap",
        "cell_ros2_lz4.mcap",
        "cell_rosbag2",
        "cell_nosk.bag",
        "cell.bag.active",
    ] {
        let lake = dir.path().join(format!("lake-{name}"));
        let r = ingest_into(&lake, &[bags.join(name)]);
        assert_eq!(r.len(), 1, "{name}: one recording ({r:?})");
        let ok = if name.ends_with(".active") {
            matches!(r[0].status, FileStatus::Truncated(_))
        } else {
            r[0].status == FileStatus::Ingested
        };
        assert!(ok, "{name}: {:?}", r[0].status);
        let got = rows(&lake);
        for (t, _) in VIEWS {
            // the sidecar's events are not messages of the bag
            let (g, w) = if *t == "messages" && name == "cell_nosk.bag" { continue } else { (&got[t], &want[t]) };
            assert_eq!(g, w, "{name}: table {t} differs from cell_none.bag's");
        }
    }
    // flushed many times before the file's end: rows stream out, already final
    for name in ["cell_none.bag", "cell_ros2.mcap", "cell_nosk.bag"] {
        let lake = dir.path().join(format!("lake-small-{name}"));
        let r = ingest_with(&lake, &[bags.join(name)], 64);
        assert_eq!(r[0].status, FileStatus::Ingested, "{name}: {r:?}");
        let got = rows(&lake);
        for (t, _) in VIEWS {
            let (g, w) = if *t == "messages" && name == "cell_nosk.bag" { continue } else { (&got[t], &want[t]) };
            assert_eq!(g, w, "{name} with 64 rows buffered: table {t} differs from cell_none.bag's");
        }
    }
    let again = ingest_into(&reference, &[bags.join("cell_none.bag")]);
    assert_eq!(again[0].status, FileStatus::Skipped, "{again:?}");
    assert_eq!(rows(&reference), want, "re-ingesting adds nothing");
}

/// Float values of a column of list<float64> or float64, as bits.
fn bits(b: &[RecordBatch], col: usize) -> Vec<Vec<u64>> {
    b.iter()
        .flat_map(|b| {
            let c = b.column(col);
            (0..c.len())
                .map(|r| match c.as_list_opt::<i32>() {
                    Some(l) => l.value(r).as_primitive::<Float64Type>().values().iter().map(|x| x.to_bits()).collect(),
                    None => vec![c.as_primitive::<Float64Type>().value(r).to_bits()],
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// A string column (Utf8 or Utf8View) as owned strings.
fn strs(c: &dyn Array) -> Vec<String> {
    let c = deltalake::arrow::compute::cast(c, &deltalake::arrow::datatypes::DataType::Utf8).unwrap();
    c.as_string::<i32>().iter().map(|s| s.unwrap_or_default().to_string()).collect()
}

fn json_bits(v: &serde_json::Value) -> Vec<u64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap().to_bits()).collect()
}

#[test]
fn signal_values_are_bit_exact_against_what_rosbags_deserializes() {
    let Some((dir, bags)) = fixtures() else { return };
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(bags.join("expected.json")).unwrap()).unwrap();
    for (source, file) in [("cell_none.bag", "cell_none.bag"), ("cell_rosbag2", "cell_rosbag2")] {
        let lake = dir.path().join(format!("lake-{file}"));
        ingest_into(&lake, &[bags.join(file)]);
        for robot in ["yk_architect", "yk_destroyer"] {
            let want = &expected["sources"][source][format!("/{robot}/joint_states")];
            let b = query(
                &lake,
                &["joint_states"],
                &format!("SELECT log_ns, stamp_ns, position, velocity, effort FROM joint_states WHERE robot = '{robot}' ORDER BY log_ns"),
            );
            let n: usize = b.iter().map(RecordBatch::num_rows).sum();
            assert_eq!(n, want.as_array().unwrap().len(), "{source} {robot}");
            let (pos, vel, eff) = (bits(&b, 2), bits(&b, 3), bits(&b, 4));
            let times: Vec<(i64, i64)> = b
                .iter()
                .flat_map(|b| {
                    let (l, s) = (b.column(0).as_primitive::<Int64Type>(), b.column(1).as_primitive::<Int64Type>());
                    (0..b.num_rows()).map(|r| (l.value(r), s.value(r))).collect::<Vec<_>>()
                })
                .collect();
            for (i, w) in want.as_array().unwrap().iter().enumerate() {
                assert_eq!(times[i], (w["log_time_ns"].as_i64().unwrap(), w["header_stamp_ns"].as_i64().unwrap()));
                assert_eq!(pos[i], json_bits(&w["position"]), "{source} {robot} #{i} position");
                assert_eq!(vel[i], json_bits(&w["velocity"]), "{source} {robot} #{i} velocity");
                assert_eq!(eff[i], json_bits(&w["effort"]), "{source} {robot} #{i} effort");
            }
            let want = &expected["sources"][source][format!("/{robot}/tool_offset")];
            let b = query(
                &lake,
                &["perception"],
                &format!("SELECT offset_x, offset_y FROM perception WHERE robot = '{robot}' AND kind = 'tool_offset' ORDER BY log_ns"),
            );
            let (x, y) = (bits(&b, 0), bits(&b, 1));
            for (i, w) in want.as_array().unwrap().iter().enumerate() {
                assert_eq!(vec![x[i][0], y[i][0]], json_bits(&w["data"]), "{source} {robot} tool offset #{i}");
            }
            let want = &expected["sources"][source][format!("/{robot}/fts")];
            let b = query(
                &lake,
                &["wrenches"],
                &format!("SELECT fx, fy, fz, tx, ty, tz FROM wrenches WHERE robot = '{robot}' ORDER BY log_ns"),
            );
            let cols: Vec<Vec<Vec<u64>>> = (0..6).map(|c| bits(&b, c)).collect();
            for (i, w) in want.as_array().unwrap().iter().enumerate() {
                let got: Vec<u64> = cols.iter().map(|c| c[i][0]).collect();
                let mut exp = json_bits(&w["force"]);
                exp.extend(json_bits(&w["torque"]));
                assert_eq!(got, exp, "{source} {robot} wrench #{i}");
            }
        }
    }
}

#[test]
fn camera_frames_are_byte_exact_against_what_rosbags_deserializes() {
    let Some((dir, bags)) = fixtures() else { return };
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(bags.join("expected.json")).unwrap()).unwrap();
    for source in ["cell_none.bag", "cell_rosbag2"] {
        let lake = dir.path().join(format!("lake-img-{source}"));
        ingest_into(&lake, &[bags.join(source)]);
        let l = Lake::open(&lake.display().to_string()).unwrap();
        let sql = "SELECT camera, log_ns, stamp_ns, format, width, height, encode(data, 'hex') FROM images ORDER BY camera, log_ns";
        let got = rt().block_on(l.query_strings(&["images"], sql)).unwrap();
        let mut want: Vec<Vec<Option<String>>> = vec![];
        for (topic, entries) in expected["sources"][source].as_object().unwrap() {
            for e in entries.as_array().unwrap().iter().filter(|e| e.get("data_hex").is_some()) {
                let s = |k: &str| e.get(k).map(|v| v.as_str().map(String::from).unwrap_or_else(|| v.to_string()));
                // a PNG's size is read from its header: the fixture's are all 8 × 6
                let (w, h) = if e.get("format").is_some() {
                    (Some("8".into()), Some("6".into()))
                } else {
                    (s("width"), s("height"))
                };
                want.push(vec![
                    Some(topic.clone()),
                    s("log_time_ns"),
                    s("header_stamp_ns"),
                    s("encoding").or(s("format")),
                    w,
                    h,
                    s("data_hex"),
                ]);
            }
        }
        want.sort();
        assert_eq!(want.len(), 8, "four cameras at 2 Hz for 1 s");
        assert_eq!(got, want, "{source}");
    }
}

#[test]
fn every_signal_row_carries_the_invocation_active_on_its_robot() {
    let Some((dir, bags)) = fixtures() else { return };
    let lake = dir.path().join("lake");
    ingest_into(&lake, &[bags.join("cell_lz4.bag")]);
    let inv = query(
        &lake,
        &["invocations"],
        "SELECT robot, start_ns, end_ns, invocation_id FROM invocations WHERE kind = 'atomic'",
    );
    let mut lanes: Vec<(String, i64, i64, i64)> = vec![];
    for b in &inv {
        let r = strs(b.column(0));
        let (s, e, id) = (
            b.column(1).as_primitive::<Int64Type>(),
            b.column(2).as_primitive::<Int64Type>(),
            b.column(3).as_primitive::<Int64Type>(),
        );
        lanes.extend((0..b.num_rows()).map(|i| (r[i].clone(), s.value(i), e.value(i), id.value(i))));
    }
    for table in ["joint_states", "wrenches", "perception", "commands"] {
        let b = query(&lake, &[table], &format!("SELECT robot, log_ns, invocation_id FROM {table}"));
        let (mut inside, mut outside) = (0, 0);
        for b in &b {
            let (r, t, id) =
                (strs(b.column(0)), b.column(1).as_primitive::<Int64Type>(), b.column(2).as_primitive::<Int64Type>());
            for (i, robot) in r.iter().enumerate() {
                let want = lanes.iter().find(|l| &l.0 == robot && l.1 <= t.value(i) && t.value(i) < l.2).map(|l| l.3);
                let got = id.is_valid(i).then(|| id.value(i));
                assert_eq!(got, want, "{table} row {i}: robot {robot} at {}", t.value(i));
                if want.is_some() {
                    inside += 1
                } else {
                    outside += 1
                }
            }
        }
        assert!(
            inside > 0 && (table == "commands" || outside > 0),
            "{table}: {inside} rows inside invocations, {outside} outside"
        );
    }
}

#[test]
fn damaged_recordings_ingest_what_they_hold_and_a_short_payload_is_counted() {
    let Some((dir, bags)) = fixtures() else { return };
    let full = dir.path().join("lake-full");
    ingest_into(&full, &[bags.join("cell_lz4.bag"), bags.join("cell_ros2.mcap")]);
    for name in ["cell_lz4.bag", "cell_ros2.mcap"] {
        let bytes = std::fs::read(bags.join(name)).unwrap();
        let mut last = 0;
        for k in 1..=8 {
            let cut = bytes.len() * k / 9;
            let path = dir.path().join(format!("cut{k}-{name}"));
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let lake = dir.path().join(format!("lake-cut{k}-{name}"));
            let r = ingest_into(&lake, &[path]);
            assert!(matches!(r[0].status, FileStatus::Truncated(_)), "{name} cut at {cut}: {:?}", r[0].status);
            let n = r[0].rows.get("joint_states").copied().unwrap_or(0);
            assert!(n >= last && n <= 200, "{name} cut at {cut}: {n} joint-state rows after {last}");
            last = n;
        }
        assert!(last > 0, "{name}: the longest cut holds signals");
    }
    let lake = dir.path().join("lake-short");
    let r = ingest_into(&lake, &[bags.join("cell_short.bag")]);
    assert_eq!(r[0].status, FileStatus::Ingested, "{r:?}");
    assert_eq!(r[0].malformed.len(), 1, "{:?}", r[0].malformed);
    assert!(r[0].malformed[0].contains("/yk_architect/joint_states"), "{:?}", r[0].malformed);
    assert_eq!(r[0].rows["joint_states"], 199);
    let kept = query(&lake, &["messages"], "SELECT payload FROM messages WHERE topic = '/yk_architect/joint_states'");
    assert_eq!(kept.iter().map(RecordBatch::num_rows).sum::<usize>(), 1, "the short payload is kept raw");
}

#[test]
fn a_type_that_cannot_be_decoded_keeps_its_raw_bytes_and_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wide.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
    let schema = w.add_schema("t/msg/Wide", "ros2msg", b"wstring label\nint32 x").unwrap();
    let ch = w.add_channel(schema, "/wide", "cdr", &Default::default()).unwrap();
    for i in 0..3u64 {
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: i as u32,
            log_time: 1_000 + i,
            publish_time: 1_000 + i,
        };
        w.write_to_known_channel(&header, &[0, 1, 0, 0, 0, 0, 0, 0, 7, 0, 0, 0]).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let lake = dir.path().join("lake");
    let r = ingest_into(&lake, &[path]);
    assert_eq!(r[0].status, FileStatus::Ingested, "{r:?}");
    assert_eq!(r[0].rows["messages"], 3);
    assert_eq!(r[0].malformed.len(), 1, "{:?}", r[0].malformed);
    assert!(
        r[0].malformed[0].contains("/wide: 3 messages kept raw") && r[0].malformed[0].contains("wstring"),
        "{:?}",
        r[0].malformed
    );
}

#[test]
fn skillbase_logs_with_lz4_chunks_ingest_like_the_zstd_original() {
    let Some(python) = testkit::python("SKILLBASE_PYTHON", "mcap") else { return };
    let dir = tempfile::tempdir().unwrap();
    let (g, cell) = schema::format::bundled_graph();
    let design = schema::format::bundled_design("tower", &cell.library).unwrap();
    let zstd = dir.path().join("tower.mcap");
    let opts = schema::example::ExampleOptions { seed: 3, rate_hz: 20, ..Default::default() };
    let f = std::io::BufWriter::new(std::fs::File::create(&zstd).unwrap());
    schema::example::write_example(f, &g, &design, &opts).unwrap();
    let lz4 = dir.path().join("tower-lz4.mcap");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros/rechunk_lz4.py");
    let o = Command::new(&python).arg(script).arg(&zstd).arg(&lz4).output().unwrap();
    assert!(o.status.success(), "rechunk_lz4.py: {}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&lz4).unwrap().windows(3).any(|w| w == b"lz4"), "the copy has lz4 chunks");
    let a = ingest_into(&dir.path().join("a"), &[zstd]);
    let b = ingest_into(&dir.path().join("b"), &[lz4]);
    assert_eq!(b[0].status, FileStatus::Ingested, "{b:?}");
    assert_eq!(a[0].rows, b[0].rows);
    let (ra, rb) = (rows(&dir.path().join("a")), rows(&dir.path().join("b")));
    for t in ["invocations", "conditions", "joint_states", "wrenches"] {
        assert_eq!(ra[t], rb[t], "table {t}");
    }
}

/// Skill events are read before the signals, so the rows a recording flushes before its end are
/// final: the run event's id (not the one derived from the file) and each signal's invocation.
#[test]
fn rows_flushed_before_a_recordings_end_carry_their_run_and_invocation() {
    let Some((_dir, bags)) = fixtures() else { return };
    let cell = schema::cellmap::CellMap::default_cell();
    for name in ["cell_none.bag", "cell_ros2.mcap", "cell.bag.active"] {
        let f = std::fs::File::open(bags.join(name)).unwrap();
        let sha256 = "0123456789abcdef";
        let opts = ingest::decode::DecodeOptions { path: name, sha256, max_rows: 32, cell: &cell, sidecar: vec![] };
        let mut early: Vec<RecordBatch> = vec![];
        let d = ingest::decode::decode(f, opts, &mut |rows| {
            early.extend(rows.get_mut("joint_states").and_then(|r| r.finish()));
        });
        let run = d.run_id.clone().unwrap();
        assert!(!run.ends_with("-0123456789ab"), "{name}: the run event names the run, got {run}");
        assert!(early.len() > 2, "{name}: joint states flushed {} times before the end", early.len());
        let (mut assigned, mut rows) = (0, 0);
        for b in &early {
            let ids = b.column(b.schema().index_of("invocation_id").unwrap()).clone();
            assert!(strs(b.column(b.schema().index_of("run_id").unwrap())).iter().all(|r| *r == run), "{name}");
            assigned += ids.len() - ids.null_count();
            rows += ids.len();
        }
        assert!(assigned > 0 && assigned < rows, "{name}: {assigned} of {rows} early rows inside an invocation");
    }
}

/// A recording with no skill events at all (no `/skillbase/*` topic in its index, no sidecar):
/// its rows are final as they are made and go out before the file's end, with the same result.
#[test]
fn a_recording_without_skill_events_streams_to_the_same_rows() {
    let Some((dir, bags)) = fixtures() else { return };
    let plain = dir.path().join("plain");
    std::fs::create_dir_all(&plain).unwrap();
    for name in ["cell_nosk.bag", "cell_ros2.mcap"] {
        std::fs::copy(bags.join(name), plain.join(name)).unwrap(); // without the sidecar
    }
    let (whole, small) = (dir.path().join("lake-whole"), dir.path().join("lake-small"));
    let a = ingest_into(&whole, std::slice::from_ref(&plain));
    let b = ingest_with(&small, std::slice::from_ref(&plain), 64);
    assert!(a.iter().chain(&b).all(|r| r.status == FileStatus::Ingested), "{a:?} {b:?}");
    // the two recordings share one timeline: rows of equal time come in either file's order
    let sorted = |lake: &Path| {
        let mut r = rows(lake);
        r.values_mut().for_each(|t| t.sort());
        r
    };
    let (a, b) = (sorted(&whole), sorted(&small));
    assert!(a["joint_states"].len() >= 400 && a["runs"].len() == 2, "{:?}", a["runs"]);
    assert_eq!(a, b, "streamed rows equal rows held to the file's end");
}

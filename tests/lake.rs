//! The lake through the `skillbase` binary: kill -9 mid-ingest, two ingests at once, and
//! independent readers (Python `deltalake`/pyarrow, DuckDB) and writers (Python `mcap`).

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap()
}

/// `n` small scripted example runs of alternating designs.
fn runs(dir: &Path, n: u64) -> Vec<PathBuf> {
    let (g, cell) = schema::format::bundled_graph();
    (0..n)
        .map(|i| {
            let design = ["tower", "hanger", "overhang"][i as usize % 3];
            let d = schema::format::bundled_design(design, &cell.library).unwrap();
            let path = dir.join(format!("run-{i:03}.mcap"));
            let opts = schema::example::ExampleOptions {
                seed: 100 + i,
                rate_hz: 20,
                fail_at: (i % 4 == 3).then_some(2),
                ..Default::default()
            };
            let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
            schema::example::write_example(f, &g, &d, &opts).unwrap();
            path
        })
        .collect()
}

fn counts(lake: &Path) -> BTreeMap<&'static str, u64> {
    rt().block_on(ingest::row_counts(&lake.display().to_string())).unwrap().into_iter().collect()
}

fn query(lake: &Path, tables: &[&str], sql: &str) -> Vec<Vec<Option<String>>> {
    let l = ingest::lake::Lake::open(&lake.display().to_string()).unwrap();
    rt().block_on(l.query_strings(tables, sql)).unwrap()
}

fn ingest_cmd(lake: &Path, files: &[PathBuf], batch: usize) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_skillbase"));
    c.arg("ingest").args(files).arg("--lake").arg(lake).arg("--batch-files").arg(batch.to_string());
    c.stdout(Stdio::piped()).stderr(Stdio::piped());
    c
}

/// Visible runs are distinct, each registered file's rows are all there, no file is registered twice.
fn assert_consistent(lake: &Path, reference: &BTreeMap<String, BTreeMap<&'static str, u64>>) {
    let vis = schema::tables::VISIBLE_FILES_SQL;
    let files = query(lake, &["files"], "SELECT sha256, COUNT(*) FROM files GROUP BY sha256");
    for r in &files {
        assert_eq!(r[1].as_deref(), Some("1"), "file registered twice: {r:?}");
    }
    let runs = query(
        lake,
        &["runs", "files"],
        &format!("SELECT run_id, COUNT(*) FROM runs WHERE file_sha256 IN ({vis}) GROUP BY run_id"),
    );
    for r in &runs {
        assert_eq!(r[1].as_deref(), Some("1"), "run visible twice: {r:?}");
    }
    // every visible run has exactly its reference rows in every table
    for t in ["invocations", "conditions", "joint_states", "logs"] {
        let got = query(
            lake,
            &[t, "files"],
            &format!("SELECT run_id, COUNT(*) FROM {t} WHERE file_sha256 IN ({vis}) GROUP BY run_id"),
        );
        for r in &got {
            let run = r[0].clone().unwrap();
            let want = reference[&run][t];
            assert_eq!(r[1].as_deref(), Some(want.to_string().as_str()), "{t} rows of {run}");
        }
    }
}

/// Per run, per table row counts of a clean ingest.
fn reference(lake: &Path) -> BTreeMap<String, BTreeMap<&'static str, u64>> {
    let mut out: BTreeMap<String, BTreeMap<&'static str, u64>> = BTreeMap::new();
    for t in ["invocations", "conditions", "joint_states", "logs"] {
        for r in query(lake, &[t], &format!("SELECT run_id, COUNT(*) FROM {t} GROUP BY run_id")) {
            out.entry(r[0].clone().unwrap()).or_default().insert(t, r[1].as_ref().unwrap().parse().unwrap());
        }
    }
    out
}

#[test]
fn kill_9_at_any_moment_leaves_a_consistent_lake_and_a_rerun_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let files = runs(dir.path(), 18);
    let clean = dir.path().join("clean");
    let o = ingest_cmd(&clean, &files, 3).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want = counts(&clean);
    let per_run = reference(&clean);
    assert_eq!(want["runs"], 18);

    let lake = dir.path().join("victim");
    let mut partial = 0;
    for delay_ms in [30u64, 120, 250, 400, 600, 900, 1300, 1800, 2500] {
        let mut child = ingest_cmd(&lake, &files, 2).spawn().unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        let finished = child.try_wait().unwrap().is_some();
        let _ = child.kill(); // SIGKILL
        child.wait().unwrap(); // reaped: the lock's holder is gone
        let c = counts(&lake); // readable after every kill
        assert!(c["runs"] <= 18, "{c:?}");
        assert_consistent(&lake, &per_run);
        if !finished && c["runs"] > 0 && c["runs"] < 18 {
            partial += 1;
        }
    }
    let o = ingest_cmd(&lake, &files, 2).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(counts(&lake), want, "the rerun finishes the job");
    assert_consistent(&lake, &per_run);
    let raw = query(&lake, &["invocations"], "SELECT COUNT(*) FROM invocations");
    assert_eq!(raw[0][0].as_deref(), Some(want["invocations"].to_string().as_str()), "orphans cleaned up");
    if partial == 0 {
        eprintln!("NOTICE: no kill landed mid-ingest on this machine (all too early or too late)");
    }
}

#[test]
fn two_ingests_at_once_on_overlapping_files_never_duplicate() {
    let dir = tempfile::tempdir().unwrap();
    let files = runs(dir.path(), 12);
    let lake = dir.path().join("lake");
    let a = ingest_cmd(&lake, &files[..8], 2).spawn().unwrap();
    let b = ingest_cmd(&lake, &files[4..], 3).spawn().unwrap();
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    let c = counts(&lake);
    assert_eq!(c["runs"], 12);
    assert_eq!(c["files"], 12, "each file registered once");
    let clean = dir.path().join("clean");
    assert!(ingest_cmd(&clean, &files, 64).output().unwrap().status.success());
    assert_eq!(c, counts(&clean));
    assert_consistent(&lake, &reference(&clean));
}

/// A Python with the packages `import`ed by `modules`, or None with a notice
/// (SKILLBASE_REQUIRE_PYTHON=1 turns a missing one into a failure).
fn python(modules: &str) -> Option<String> {
    testkit::python("SKILLBASE_PYTHON", modules)
}

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py").join(name)
}

#[test]
fn python_deltalake_pyarrow_and_duckdb_read_every_table_with_the_documented_columns() {
    let Some(py) = python("deltalake, pyarrow, duckdb") else { return };
    let dir = tempfile::tempdir().unwrap();
    let files = runs(dir.path(), 4);
    let lake = dir.path().join("lake");
    let o = ingest_cmd(&lake, &files, 64).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ours = counts(&lake);
    let names: Vec<&str> = schema::tables::TABLES.iter().map(|t| t.name).collect();
    let o = Command::new(&py).arg(script("read_lake.py")).arg(&lake).args(&names).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for t in schema::tables::TABLES {
        let e = &v[t.name];
        let documented: BTreeSet<String> = t.columns.iter().map(|c| c.name.to_string()).collect();
        let cols = |k: &str| -> BTreeSet<String> {
            e[k].as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect()
        };
        assert_eq!(cols("columns"), documented, "{}: deltalake columns", t.name);
        assert_eq!(e["rows"], ours[t.name], "{}: deltalake rows", t.name);
        assert_eq!(e["duckdb_rows"], ours[t.name], "{}: DuckDB rows", t.name);
        if ours[t.name] > 0 {
            assert_eq!(cols("duckdb_columns"), documented, "{}: DuckDB columns", t.name);
        }
        let parts: Vec<&str> = e["partition_columns"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
        assert_eq!(parts, t.partition_by, "{}", t.name);
    }
    assert!(ours["joint_states"] > 0 && ours["conditions"] > 0);
}

#[test]
fn a_foreign_file_from_the_python_mcap_writer_lands_in_messages_without_loss() {
    let Some(py) = python("mcap") else { return };
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("acme.mcap");
    let o = Command::new(&py).arg(script("write_foreign.py")).arg(&file).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let expected: BTreeMap<String, Vec<String>> = serde_json::from_slice(&o.stdout).unwrap();
    let lake = dir.path().join("lake");
    let o = ingest_cmd(&lake, std::slice::from_ref(&file), 64).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let total: usize = expected.values().map(|v| v.len()).sum();
    assert_eq!(counts(&lake)["messages"], total as u64);
    for (topic, payloads) in &expected {
        let payload = if topic == "/acme/blob" { "encode(payload, 'hex')" } else { "CAST(payload AS VARCHAR)" };
        let rows = query(
            &lake,
            &["messages"],
            &format!("SELECT {payload}, message_encoding, sequence, channel_metadata, length(schema_data) FROM messages WHERE topic = '{topic}' ORDER BY log_ns"),
        );
        let got: Vec<String> = rows.iter().map(|r| r[0].clone().unwrap()).collect();
        assert_eq!(&got, payloads, "{topic}: payloads byte for byte, in order");
        let seqs: Vec<String> = rows.iter().map(|r| r[2].clone().unwrap()).collect();
        assert!(seqs.windows(2).all(|w| w[0].parse::<u64>().unwrap() < w[1].parse::<u64>().unwrap()), "{topic}");
        match topic.as_str() {
            "/acme/pose" => {
                assert_eq!(rows[0][3].as_deref(), Some(r#"{"frame":"world"}"#));
                assert_eq!(rows[0][4].as_deref(), Some("18"), "schema bytes kept");
            }
            "/acme/blob" => assert_eq!(rows[0][1].as_deref(), Some("cbor")),
            _ => {}
        }
    }
}

#[test]
fn sql_and_stats_commands_print_formats_refuse_writes_and_exit_2_on_bad_sql() {
    let dir = tempfile::tempdir().unwrap();
    let files = runs(dir.path(), 3);
    let lake = dir.path().join("lake");
    assert!(ingest_cmd(&lake, &files, 64).output().unwrap().status.success());
    let sb = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_skillbase")).args(args).arg("--lake").arg(&lake).output().unwrap()
    };
    let o = sb(&["sql", "SELECT design, COUNT(*) AS n FROM runs GROUP BY design ORDER BY design", "--format", "csv"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout), "design,n\nhanger,1\noverhang,1\ntower,1\n");
    let o = sb(&["sql", "SELECT COUNT(*) AS n FROM invocations", "--format", "json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["n"], counts(&lake)["invocations"]);
    let out = dir.path().join("t.parquet");
    let o = sb(&["stats", "transitions", "--format", "parquet", "--out", out.to_str().unwrap()]);
    assert!(o.status.success() && out.is_file(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = sb(&["stats", "runs"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("3 row(s)"), "{}", String::from_utf8_lossy(&o.stdout));
    // the shell's \d works one-shot too
    let o = sb(&["sql", "\\d runs"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("file_sha256"), "{}", String::from_utf8_lossy(&o.stdout));
    let o = sb(&["sql", "\\d"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("transitions"), "{}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(sb(&["sql", "\\d no_such_table"]).status.code(), Some(2));
    let o = sb(&["sql", "SELECT * FROM runs WHERE WHERE 1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("Line: 1, Column: 32"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let target = dir.path().join("copy.csv");
    let o = sb(&["sql", &format!("COPY (SELECT * FROM runs) TO '{}'", target.display())]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("read-only"));
    assert!(!target.exists());
    let o = sb(&[
        "sql",
        &format!("COPY (SELECT run_id FROM runs) TO '{}' STORED AS CSV", target.display()),
        "--allow-write",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(target.exists());
}

#[test]
fn the_sql_shell_lists_describes_runs_statements_and_keeps_read_only() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let files = runs(dir.path(), 2);
    let lake = dir.path().join("lake");
    assert!(ingest_cmd(&lake, &files, 64).output().unwrap().status.success());
    let target = dir.path().join("x.csv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_skillbase"))
        .args(["sql", "--lake"])
        .arg(&lake)
        .env("HOME", dir.path())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let script = format!(
        "\\d\n\\d arms\nSELECT COUNT(*) AS n\n  FROM runs;\nSELECT nope FROM runs;\nCOPY (SELECT 1) TO '{}';\n\\q\n",
        target.display()
    );
    child.stdin.take().unwrap().write_all(script.as_bytes()).unwrap();
    let o = child.wait_with_output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{err}");
    assert!(out.contains("transitions      view"), "{out}");
    assert!(out.contains("pulls"), "\\d arms lists its columns: {out}");
    assert!(out.contains("| 2 |"), "the multi-line statement ran: {out}");
    assert!(err.contains("No field named nope"), "{err}");
    assert!(err.contains("read-only"), "{err}");
    assert!(!target.exists());
    let history = std::fs::read_to_string(dir.path().join(".skillbase_history")).unwrap();
    assert!(history.contains("FROM runs;"), "{history}");
}

/// `bench query` on a small lake: both engines run each job in turns, report the same row
/// counts and a ratio; a `--sql` file is timed beside the analyses; an unknown `--only` name is
/// refused with the job list.
#[test]
fn bench_query_times_both_engines_in_turns_and_extra_sql() {
    let Some(py) = python("duckdb, deltalake") else { return };
    let dir = tempfile::tempdir().unwrap();
    let mine = dir.path().join("mine.sql");
    std::fs::write(&mine, "SELECT skill, COUNT(*) AS n FROM outcomes WHERE success = 0 GROUP BY skill").unwrap();
    let bench = |extra: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_skillbase"));
        c.args(["bench", "query", "--invocations", "3000", "--signal-rows", "20000", "--repeat", "2"])
            .arg("--dir")
            .arg(dir.path().join("bench"))
            .arg("--python")
            .arg(&py)
            .arg("--sql")
            .arg(&mine)
            .args(extra);
        c.output().unwrap()
    };
    let o = bench(&["--only", "skills,mine"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<Vec<&str>> = out
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|w| w.len() == 6 && (w[0] == "skills" || w[0] == "mine"))
        .collect();
    assert_eq!(rows.iter().map(|w| w[0]).collect::<Vec<_>>(), ["skills", "mine"], "{out}");
    for w in &rows {
        assert_eq!(w[2], w[4], "both engines return the same rows: {out}");
        assert!(w[2].parse::<u64>().unwrap() > 0, "{out}");
        assert!(w[5].ends_with('x') && w[5].trim_end_matches('x').parse::<f64>().unwrap() > 0.0, "{out}");
    }
    assert!(!out.contains("bandit"), "--only leaves the other jobs out: {out}");
    // the default layout is compacted: one Parquet file per table partition, as `lake compact` leaves it
    let invocation_files = |layout: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_skillbase"))
            .args(["lake", "info", "--lake"])
            .arg(dir.path().join("bench/lake"))
            .output()
            .unwrap();
        let info = String::from_utf8_lossy(&o.stdout).into_owned();
        let w: Vec<String> = info
            .lines()
            .map(|l| l.split_whitespace().map(String::from).collect::<Vec<_>>())
            .find(|w| w.first().is_some_and(|t| t == "invocations"))
            .unwrap_or_else(|| panic!("{layout}: {info}"));
        w[3].parse::<u64>().unwrap()
    };
    assert!(out.contains("(compacted layout)"), "{out}");
    assert_eq!(invocation_files("compacted"), 1);
    let o = bench(&["--only", "skills", "--layout", "appended"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && out.contains("(appended layout)"), "{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(invocation_files("appended") > 1, "the appended layout is rebuilt, not the compacted lake reused");
    let o = bench(&["--only", "skills,nope"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("\"nope\"") && err.contains("mine"), "{err}");
}

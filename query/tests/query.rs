//! The query layer on a simulated lake, checked against counts computed independently from the
//! recorded MCAP files (our reader + serde, no SQL).

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use query::{AsOf, QueryError, SessionOptions};
use schema::log::{ChannelKind, InvocationEnd, InvocationKind, Outcome};
use schema::logread::{read_log, LogItem};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap()
}

/// Simulated runs of the hanger design (TPG executor); returns (file, run id, outcome, survival).
fn simulate(dir: &Path, n: u32) -> Vec<(PathBuf, String, Outcome, u32)> {
    simulate_in(dir, n, &replay::WorldConfig::default_world())
}

/// Simulated hanger runs in a given world.
fn simulate_in(dir: &Path, n: u32, world: &replay::WorldConfig) -> Vec<(PathBuf, String, Outcome, u32)> {
    simulate_design(dir, "hanger", n, world)
}

/// Simulated runs of a bundled design in a given world (files `{design}-NN.mcap`).
fn simulate_design(
    dir: &Path,
    design: &str,
    n: u32,
    world: &replay::WorldConfig,
) -> Vec<(PathBuf, String, Outcome, u32)> {
    testkit::Simulation::new(&[design], n)
        .seed(500)
        .world(world.clone())
        .naming(|design, k, _| format!("{design}-{k:02}.mcap"))
        .write(dir)
        .into_iter()
        .map(|r| (r.path, r.result.run_id, r.result.outcome, r.result.survival_length))
        .collect()
}

/// `n` simulated hanger runs in `dir`, ingested into `dir/lake`; returns the runs and the lake.
fn ingested(dir: &Path, n: u32) -> (Vec<(PathBuf, String, Outcome, u32)>, String) {
    let runs = simulate(dir, n);
    let lake = dir.join("lake").display().to_string();
    let files: Vec<PathBuf> = runs.iter().map(|r| r.0.clone()).collect();
    rt().block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
    (runs, lake)
}

fn ends(path: &Path) -> Vec<InvocationEnd> {
    let mut out = vec![];
    read_log(std::fs::File::open(path).unwrap(), |item| {
        if let LogItem::Message { channel, data, .. } = item {
            if channel.kind == Some(ChannelKind::InvocationEnd) {
                out.push(serde_json::from_slice(data).unwrap());
            }
        }
    });
    out
}

type Ctx = deltalake::datafusion::prelude::SessionContext;

fn rows(ctx: &Ctx, sql: &str) -> Vec<Vec<Option<String>>> {
    ingest::lake::string_rows(&rt().block_on(query::run_sql(ctx, sql, false)).unwrap()).unwrap()
}

fn open(lake: &str, opts: &SessionOptions) -> Ctx {
    rt().block_on(query::open(lake, opts)).unwrap()
}

fn num(r: &[Option<String>], i: usize) -> f64 {
    r[i].as_ref().unwrap().parse().unwrap()
}

#[test]
fn analyses_match_counts_computed_from_the_recorded_runs() {
    let dir = tempfile::tempdir().unwrap();
    let runs = simulate(dir.path(), 12);
    let lake = dir.path().join("lake").display().to_string();
    let files: Vec<PathBuf> = runs.iter().map(|r| r.0.clone()).collect();
    let (first, second) = files.split_at(6);
    rt().block_on(ingest::ingest(&lake, first, &Default::default(), &|_| {})).unwrap();
    let versions = rt().block_on(ingest::lake::Lake::open(&lake).unwrap().versions()).unwrap();
    let v_half = versions.iter().find(|(t, _)| *t == "files").unwrap().1.unwrap();
    rt().block_on(ingest::ingest(&lake, second, &Default::default(), &|_| {})).unwrap();

    // independent: outcome counts and transitions from the InvocationEnd events
    let mut outcomes: BTreeMap<(String, String), u64> = BTreeMap::new();
    let mut transitions: BTreeMap<(String, String, String), (u64, u64)> = BTreeMap::new();
    for f in &files {
        let mut seqs: BTreeMap<(String, String), Vec<InvocationEnd>> = BTreeMap::new();
        for e in ends(f) {
            let kind = match e.info.kind {
                InvocationKind::Atomic => "atomic",
                InvocationKind::Meta => "meta",
            };
            *outcomes.entry((kind.to_string(), e.outcome.as_str().to_string())).or_default() += 1;
            let robot =
                if kind == "atomic" { e.info.robots.first().cloned().unwrap_or_default() } else { String::new() };
            seqs.entry((kind.to_string(), robot)).or_default().push(e);
        }
        for ((kind, _), mut seq) in seqs {
            seq.sort_by_key(|e| (e.start_ns, e.info.invocation_id));
            for w in seq.windows(2) {
                if w[0].outcome != Outcome::Success {
                    continue;
                }
                let key = (kind.clone(), w[0].info.skill.clone(), w[1].info.skill.clone());
                let t = transitions.entry(key).or_default();
                t.0 += 1;
                t.1 += u64::from(w[1].outcome != Outcome::Success);
            }
        }
    }

    let ctx = open(&lake, &SessionOptions::default());
    let got: BTreeMap<(String, String), u64> =
        rows(&ctx, "SELECT kind, outcome, COUNT(*) FROM skill_outcomes GROUP BY kind, outcome")
            .into_iter()
            .map(|r| ((r[0].clone().unwrap(), r[1].clone().unwrap()), num(&r, 2) as u64))
            .collect();
    assert_eq!(got, outcomes);

    let stats = rows(&ctx, query::ANALYSES[0].1);
    let mut got = BTreeMap::new();
    let mut last_lo = f64::INFINITY;
    for r in &stats {
        let (n, f, p, lo, hi) = (num(r, 3), num(r, 4), num(r, 5), num(r, 6), num(r, 7));
        assert!((p - (f + 1.0) / (n + 2.0)).abs() < 1e-12, "Beta(1,1) posterior mean");
        assert!(lo < p && p < hi, "{lo} < {p} < {hi}");
        assert!(lo <= last_lo, "sorted by the risk the data supports (the interval's lower bound)");
        last_lo = lo;
        got.insert((r[0].clone().unwrap(), r[1].clone().unwrap(), r[2].clone().unwrap()), (n as u64, f as u64));
    }
    assert_eq!(got, transitions);
    assert!(transitions.keys().any(|k| k.0 == "meta") && transitions.keys().any(|k| k.0 == "atomic"));

    // runs: outcome and survival as the simulator reported them
    let got: BTreeMap<String, (String, String)> = rows(&ctx, query::ANALYSES[4].1)
        .into_iter()
        .map(|r| (r[0].clone().unwrap(), (r[5].clone().unwrap(), r[6].clone().unwrap())))
        .collect();
    let want: BTreeMap<String, (String, String)> =
        runs.iter().map(|r| (r.1.clone(), (r.2.as_str().to_string(), r.3.to_string()))).collect();
    assert_eq!(got, want);

    // every analysis runs; bandit posterior parameters add up
    for (name, _) in query::ANALYSES {
        rt().block_on(query::analysis(&ctx, name)).unwrap();
    }
    for r in rows(&ctx, query::ANALYSES[3].1) {
        assert_eq!(num(&r, 9) + num(&r, 10), num(&r, 4) + 2.0, "alpha + beta = pulls + 2");
    }

    // time travel: the registry version after the first batch sees exactly its 6 runs
    let then = open(&lake, &SessionOptions { as_of: AsOf::Version(v_half), ..Default::default() });
    let mut then_runs: Vec<String> =
        rows(&then, "SELECT run_id FROM runs").into_iter().map(|r| r[0].clone().unwrap()).collect();
    then_runs.sort();
    let mut first_runs: Vec<String> = runs[..6].iter().map(|r| r.1.clone()).collect();
    first_runs.sort();
    assert_eq!(then_runs, first_runs);
    assert_eq!(rows(&ctx, "SELECT COUNT(*) FROM runs")[0][0].as_deref(), Some("12"));
    // filters: a design nobody ran leaves every view empty
    let none = open(&lake, &SessionOptions { design: Some("tower".into()), ..Default::default() });
    assert_eq!(rows(&none, "SELECT COUNT(*) FROM transitions")[0][0].as_deref(), Some("0"));
    assert_eq!(rows(&none, "SELECT COUNT(*) FROM joint_states")[0][0].as_deref(), Some("0"));
}

#[test]
fn stats_bricks_keeps_two_designs_bricks_of_one_name_apart() {
    // hanger and overhang both have storage bricks named b12_1..b12_4: different bricks
    let dir = tempfile::tempdir().unwrap();
    let world = replay::WorldConfig::default_world();
    let mut files = vec![];
    let mut want: BTreeMap<(String, String), (u64, u64)> = BTreeMap::new();
    for design in ["hanger", "overhang"] {
        for (f, ..) in simulate_design(dir.path(), design, 4, &world) {
            for e in ends(&f) {
                if let (InvocationKind::Atomic, Some(b)) = (&e.info.kind, &e.info.brick) {
                    let w = want.entry((design.to_string(), b.clone())).or_default();
                    w.0 += 1;
                    w.1 += u64::from(e.outcome != Outcome::Success);
                }
            }
            files.push(f);
        }
    }
    let lake = dir.path().join("lake").display().to_string();
    rt().block_on(ingest::ingest(&lake, &files, &Default::default(), &|_| {})).unwrap();
    let ctx = open(&lake, &SessionOptions::default());
    let got: BTreeMap<(String, String), (u64, u64)> = rows(&ctx, query::ANALYSES[2].1)
        .into_iter()
        .map(|r| ((r[0].clone().unwrap(), r[1].clone().unwrap()), (num(&r, 3) as u64, num(&r, 4) as u64)))
        .collect();
    assert_eq!(got, want);
    let shared = |d: &str| want.keys().filter(|k| k.0 == d && k.1.starts_with("b12_")).count();
    assert!(shared("hanger") > 0 && shared("overhang") > 0, "both designs handled b12 bricks: {want:?}");
}

#[test]
fn writes_are_refused_and_bad_sql_names_its_position() {
    let dir = tempfile::tempdir().unwrap();
    let lake = dir.path().join("lake").display().to_string();
    // reading never creates a lake: a missing one is an error naming it
    match rt().block_on(query::open(&lake, &SessionOptions::default())) {
        Err(e) => assert!(e.to_string().contains("no lake here"), "{e}"),
        Ok(_) => panic!("a missing lake opened"),
    }
    std::fs::create_dir_all(&lake).unwrap(); // an empty lake directory opens, with empty tables
    let ctx = open(&lake, &SessionOptions::default());
    let target = dir.path().join("out.csv");
    for sql in [
        format!("COPY (SELECT 1) TO '{}'", target.display()),
        "INSERT INTO runs SELECT * FROM runs".to_string(),
        format!("CREATE EXTERNAL TABLE x STORED AS CSV LOCATION '{}'", target.display()),
        "CREATE TABLE t AS SELECT 1".to_string(),
        "SELECT 1; DROP VIEW transitions".to_string(),
    ] {
        match rt().block_on(query::run_sql(&ctx, &sql, false)) {
            Err(QueryError::ReadOnly(m)) => assert!(m.contains("read-only"), "{m}"),
            r => panic!("{sql}: {r:?}"),
        }
    }
    assert!(!target.exists(), "nothing written");
    // EXPLAIN ANALYZE runs its statement: the statement explained is checked, on the parse and
    // on the plan (DataFusion's SQLOptions), each guard on its own
    let analyze_copy = format!("EXPLAIN ANALYZE COPY (SELECT 1 AS x) TO '{}'", target.display());
    for sql in [analyze_copy.clone(), "EXPLAIN ANALYZE INSERT INTO runs SELECT * FROM runs".to_string()] {
        match rt().block_on(query::run_sql(&ctx, &sql, false)) {
            Err(QueryError::ReadOnly(m)) => assert!(m.contains("read-only"), "{m}"),
            r => panic!("{sql}: {r:?}"),
        }
        assert!(!query::is_read_only(&ctx, &sql).unwrap(), "{sql}");
        let planned = rt().block_on(ctx.sql_with_options(&sql, query::read_only_options()));
        assert!(planned.is_err(), "{sql}: the plan guard lets it through");
    }
    assert!(!target.exists(), "nothing written by EXPLAIN ANALYZE");
    assert!(query::is_read_only(&ctx, "EXPLAIN ANALYZE SELECT COUNT(*) FROM runs").unwrap());
    let explained = rt().block_on(query::run_sql(&ctx, "EXPLAIN ANALYZE SELECT COUNT(*) FROM runs", false)).unwrap();
    assert!(!explained.is_empty(), "reading queries can still be explained");
    match rt().block_on(ctx.sql_with_options("SET datafusion.execution.batch_size = 1", query::read_only_options())) {
        Err(e) => assert!(e.to_string().contains("not supported"), "{e}"),
        Ok(_) => panic!("SET passed the plan guard"),
    }
    match rt().block_on(query::run_sql(&ctx, "SELECT run_id FROM runs WHERE WHERE 1", false)) {
        Err(QueryError::Sql(m)) => assert!(m.contains("Line: 1") || m.contains("line 1"), "{m}"),
        r => panic!("{r:?}"),
    }
    match rt().block_on(query::run_sql(&ctx, "SELECT no_such_column FROM runs", false)) {
        Err(QueryError::Sql(m)) => assert!(m.contains("no_such_column"), "{m}"),
        r => panic!("{r:?}"),
    }
    // the functions are there for users
    let r = rows(&ctx, "SELECT beta_mean(3, 7, 1, 1), wilson_lower(8, 10, 0.95) < 0.5");
    assert_eq!(r[0][1].as_deref(), Some("true"));
    assert!((num(&r[0], 0) - 1.0 / 3.0).abs() < 1e-12);
}

#[test]
fn stats_transitions_puts_the_hidden_riskiest_transition_on_top() {
    // a world whose handovers fail far more often than anything else (hidden from the planner,
    // which still predicts its static rates): Transit → Handover must top the atomic list and
    // the meta skill containing the handover the meta list
    let mut world = replay::WorldConfig::default_world();
    world.failure.handover.base = 0.45;
    let dir = tempfile::tempdir().unwrap();
    let runs = simulate_in(dir.path(), 24, &world);
    let lake = dir.path().join("lake").display().to_string();
    let files: Vec<PathBuf> = runs.iter().map(|r| r.0.clone()).collect();
    rt().block_on(ingest::ingest(&lake, &files, &Default::default(), &|_| {})).unwrap();
    let ctx = open(&lake, &SessionOptions::default());
    let stats = rows(&ctx, query::ANALYSES[0].1);
    let top = |level: &str| stats.iter().find(|r| r[0].as_deref() == Some(level)).unwrap().clone();
    let atomic = top("atomic");
    assert_eq!(atomic[2].as_deref(), Some("Handover"), "top atomic transition: {atomic:?}");
    let meta = top("meta");
    assert!(meta[2].as_deref().unwrap().contains("Handover"), "top meta transition: {meta:?}");
    assert!(num(&atomic, 5) > 0.25, "{atomic:?}");
}

/// Rows no visible file registered — an interrupted batch's — stay out of the views, and a clean
/// lake's views see every row (the count shortcut of `query::open` in both directions).
#[test]
fn rows_of_unregistered_files_stay_invisible() {
    let tmp = tempfile::tempdir().unwrap();
    let (runs, lake) = ingested(tmp.path(), 3);
    let recorded: usize = runs.iter().map(|r| ends(&r.0).len()).sum();
    let count = |ctx: &Ctx, t: &str| num(&rows(ctx, &format!("SELECT COUNT(*) FROM {t}"))[0], 0) as usize;
    let ctx = open(&lake, &SessionOptions::default());
    assert_eq!(count(&ctx, "invocations"), recorded);
    assert_eq!(count(&ctx, "lake_invocations"), recorded);
    // an interrupted batch: the first run's rows again under an unregistered file sha256
    let l = ingest::lake::Lake::open(&lake).unwrap();
    let t = schema::tables::table("invocations").unwrap();
    let sql = "SELECT * FROM invocations WHERE run_id = (SELECT MIN(run_id) FROM invocations)";
    let orphan: Vec<_> = rt()
        .block_on(l.query(&["invocations"], sql))
        .unwrap()
        .into_iter()
        .filter(|b| b.num_rows() > 0)
        .map(|b| {
            let i = b.schema().index_of("file_sha256").unwrap();
            let mut cols = b.columns().to_vec();
            let sha: deltalake::arrow::array::StringArray = (0..b.num_rows()).map(|_| Some("0".repeat(64))).collect();
            cols[i] = std::sync::Arc::new(sha);
            let schema = std::sync::Arc::new(t.arrow_schema());
            let cols = schema
                .fields()
                .iter()
                .map(|f| {
                    let c = &cols[b.schema().index_of(f.name()).unwrap()];
                    deltalake::arrow::compute::cast(c, f.data_type()).unwrap()
                })
                .collect();
            deltalake::arrow::array::RecordBatch::try_new(schema, cols).unwrap()
        })
        .collect();
    let n_orphans: usize = orphan.iter().map(|b| b.num_rows()).sum();
    assert!(n_orphans > 0);
    rt().block_on(l.append(t, orphan)).unwrap();
    let ctx = open(&lake, &SessionOptions::default());
    assert_eq!(count(&ctx, "lake_invocations"), recorded + n_orphans);
    assert_eq!(count(&ctx, "invocations"), recorded, "orphan rows must stay invisible");
    assert_eq!(count(&ctx, "skill_outcomes"), recorded);
    assert_eq!(count(&ctx, "outcomes"), recorded, "outcomes hides the orphans like invocations");
}

/// Opening a session reads no table data: which tables hold only visible rows is decided from
/// the `files` registry and the Delta log's row counts (DataFusion answers the check's
/// `COUNT(*)` from the log's per-file statistics). With every data file of the signal tables
/// gone, a session still opens, its views still skip the visibility join, and only a query that
/// reads those tables fails.
#[test]
fn opening_a_session_reads_the_delta_log_not_the_tables_data() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, lake) = ingested(tmp.path(), 2);
    let before = rows(&open(&lake, &SessionOptions::default()), "SELECT COUNT(*) FROM runs");
    let mut removed = 0;
    for t in ["joint_states", "wrenches"] {
        for e in walk(&tmp.path().join("lake").join(t)) {
            let in_log = e.components().any(|c| c.as_os_str() == "_delta_log");
            if !in_log && e.extension().is_some_and(|x| x == "parquet") {
                std::fs::remove_file(&e).unwrap();
                removed += 1;
            }
        }
    }
    assert!(removed >= 2, "the signal tables had data files");
    let ctx = open(&lake, &SessionOptions::default());
    assert_eq!(rows(&ctx, "SELECT COUNT(*) FROM runs"), before);
    let plan = rows(&ctx, "EXPLAIN SELECT * FROM joint_states");
    let text: String = plan.iter().flatten().flatten().map(String::as_str).collect();
    assert!(text.contains("TableScan: lake_joint_states"), "{text}");
    assert!(!text.contains("TableScan: files"), "a fully visible table needs no join with files: {text}");
    let scan = rt().block_on(query::run_sql(&ctx, "SELECT SUM(fx) FROM wrenches", false));
    assert!(scan.is_err(), "the data files are really gone");
}

/// Every file under `dir`.
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = vec![];
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

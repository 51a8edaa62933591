//! Writes the fuzzers' starting corpora (`cargo test -p skillbase-fuzz --test seeds -- --ignored`;
//! see fuzz/README.md). Ignored in normal runs: the committed corpora replace these seeds.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

/// `fuzz/corpus/<target>`, created.
fn corpus(target: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus").join(target);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Hand-written definitions covering the grammar: constants, defaults, fixed and bounded arrays,
/// `string<=N`, comments, the `Header` shorthand, `byte`/`char`, `time`/`duration`, `MSG:` and
/// `====` sections, names with and without `/msg/`.
const DEFINITIONS: &[(u8, &str)] = &[
    (0, "Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"),
    (0, "Header header\ngeometry_msgs/Wrench wrench\n================================================================================\nMSG: geometry_msgs/Wrench\ngeometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n================================================================================\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n================================================================================\nMSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n"),
    (0, "int8 DEBUG=1 # a comment\nstring NAME=\"x # not a comment\"\nbyte b\nchar c\ntime t\nduration d\nuint8[16] fixed\nbool flag\n"),
    (3, "std_msgs/msg/Header header\nfloat32[<=3] bounded\nstring<=8 short\nstring<=4[2] names\nint32 x 42\nfloat64[] v [1.0, 2.0]\n================================================================================\nMSG: std_msgs/msg/Header\nbuiltin_interfaces/msg/Time stamp\nstring frame_id\n================================================================================\nMSG: builtin_interfaces/msg/Time\nint32 sec\nuint32 nanosec\n"),
    (3, "wstring w\nuint64 big\nint16[3] s\n"),
    (1, "bool data\n"),
];

/// Little-endian ROS 1 / CDR bytes for the definitions above: a few plausible messages.
fn messages() -> Vec<(u8, &'static str, Vec<u8>)> {
    let cdr_le = |body: &[u8]| [&[0u8, 1, 0, 0][..], body].concat();
    vec![
        (1, "float64 data", 1.5f64.to_le_bytes().to_vec()),
        (
            0,
            "string s\nint32[] v",
            [&3u32.to_le_bytes()[..], b"abc", &2u32.to_le_bytes(), &7i32.to_le_bytes(), &8i32.to_le_bytes()].concat(),
        ),
        (
            3,
            "int32 sec\nuint32 nanosec\nstring frame_id",
            cdr_le(&[&5i32.to_le_bytes()[..], &6u32.to_le_bytes(), &2u32.to_le_bytes(), b"a\0\0\0"].concat()),
        ),
        (3, "float64[] v\nuint8 b", cdr_le(&[&1u32.to_le_bytes()[..], &[0; 4], &2.5f64.to_le_bytes(), &[9]].concat())),
        (2, "bool[2] f\nint16 x", [1u8, 0, 0, 0, 1, 0, 0, 0, 0xff, 0x7f].to_vec()),
    ]
}

#[test]
#[ignore = "writes the starting corpora"]
fn write_seeds() {
    for (k, (sel, text)) in DEFINITIONS.iter().enumerate() {
        std::fs::write(corpus("ros_schema").join(format!("seed-{k}")), [&[*sel][..], text.as_bytes()].concat())
            .unwrap();
    }
    for (k, (sel, text, msg)) in messages().into_iter().enumerate() {
        let input = [&[sel][..], text.as_bytes(), &[0], &msg].concat();
        std::fs::write(corpus("ros_message").join(format!("seed-{k}")), input).unwrap();
    }
    write_run_logs();
    write_configs();
    write_ros_recordings();
    write_ingest_rows_seeds();
    write_sql_seeds();
}

/// `ingest_rows` starts from the recordings the other two readers start from.
fn write_ingest_rows_seeds() {
    for target in ["mcap_log", "ros_bag"] {
        for e in std::fs::read_dir(corpus(target)).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if name.starts_with("seed-") {
                std::fs::copy(&p, corpus("ingest_rows").join(format!("{name}-{target}"))).unwrap();
            }
        }
    }
}

/// Hand-written statements that `skillbase sql` must refuse or plan, with the shipped views,
/// analyses and training queries.
const STATEMENTS: &[&str] = &[
    "EXPLAIN ANALYZE COPY (SELECT 1 AS x) TO '/tmp/skillbase-fuzz-leak.csv'",
    "EXPLAIN ANALYZE INSERT INTO runs SELECT * FROM runs",
    "EXPLAIN SELECT skill, count(*) FROM invocations GROUP BY skill",
    "SHOW TABLES",
    "DESCRIBE runs",
    "VALUES (1, 'a'), (2, NULL)",
    "SET datafusion.execution.batch_size = 1",
    "CREATE VIEW v AS SELECT 1",
    "WITH t AS (SELECT run_id, unnest(robots) AS r FROM invocations) SELECT r, count(*) FROM t GROUP BY r",
    "SELECT skill, wilson_lower(sum(CASE WHEN outcome = 'failure' THEN 1 ELSE 0 END), count(*), 1.96) FROM invocations GROUP BY skill",
    "SELECT beta_mean(1, 1, 3, 10), beta_lower(1, 1, 3, 10, 0.95), beta_upper(1, 1, 3, 10, 0.95), wilson_upper(3, 10, 1.96)",
    "SELECT j.robot, avg(j.position[1]) FROM joint_states j JOIN invocations i ON j.run_id = i.run_id AND j.invocation_id = i.invocation_id WHERE i.skill = 'Pick' GROUP BY 1",
    "SELECT * FROM runs r LEFT JOIN files f ON r.file_sha256 = f.sha256 ORDER BY r.start_ns DESC LIMIT 5 OFFSET 1",
    "SELECT date_trunc('hour', to_timestamp_nanos(log_ns)), max(fz) FROM wrenches GROUP BY 1 HAVING max(fz) > 10",
    "SELECT name, passed FROM conditions WHERE phase = 'post' UNION ALL SELECT 'x', true",
];

/// The SQL texts: the shipped queries, then [`STATEMENTS`].
fn write_sql_seeds() {
    let shipped = query::VIEWS.iter().chain(query::ANALYSES).chain(query::TRAINING).map(|(_, sql)| *sql);
    let texts =
        shipped.chain([query::EXPORT_SEGMENTS_SQL, query::EXPORT_EPISODES_SQL]).chain(STATEMENTS.iter().copied());
    for (k, text) in texts.enumerate() {
        std::fs::write(corpus("sql").join(format!("seed-{k}")), text).unwrap();
    }
}

/// Tiny ROS recordings in every container (`fuzz/tiny_recordings.py`, written by rosbags and
/// the mcap ROS writers), and one message of each ROS channel in them.
fn write_ros_recordings() {
    let Some(python) = testkit::python("SKILLBASE_PYTHON", "rosbags, mcap_ros1, mcap_ros2") else { return };
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tiny_recordings.py");
    let out = std::process::Command::new(python).arg(&script).arg(dir.path()).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for e in std::fs::read_dir(dir.path()).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let target = if name.ends_with(".mcap") {
            "mcap_log"
        } else if name.contains(".bag") {
            "ros_bag"
        } else {
            continue;
        };
        std::fs::copy(&p, corpus(target).join(format!("seed-{name}"))).unwrap();
        if target == "mcap_log" {
            write_ros_messages(&name, &std::fs::read(&p).unwrap());
        }
    }
}

/// One `ros_message` input per ROS channel of an MCAP file: selector, schema text, NUL, message.
fn write_ros_messages(name: &str, mcap: &[u8]) {
    let mut seen = std::collections::HashSet::new();
    schema::logread::read_log(mcap, |item| {
        let schema::logread::LogItem::Message { channel, data, .. } = item else { return };
        let ros2 = channel.schema_encoding == "ros2msg";
        if channel.kind.is_some() || !seen.insert(channel.id) || !(ros2 || channel.schema_encoding == "ros1msg") {
            return;
        }
        let selector = if ros2 { 3 } else { 0 };
        let input = [&[selector][..], &channel.schema_data, &[0], data].concat();
        std::fs::write(corpus("ros_message").join(format!("seed-{name}-{}", channel.id)), input).unwrap();
    });
}

/// Short run logs (the recorder's example runs, cut short by a failure at step 1 or 2, signals
/// at 2 Hz, chunks of 2 KiB, so that each has several chunks and a summary in a few kilobytes),
/// and the plan of the bundled `tower` design.
fn write_run_logs() {
    let (graph, cell) = schema::format::bundled_graph();
    let design = schema::format::bundled_design("tower", &cell.library).unwrap();
    let opts = planner::PlannerOptions::default();
    let (plan, _) = planner::plan(&graph, &cell, &design, &planner::StaticCostModel::default(), &opts).unwrap();
    std::fs::write(corpus("plan_json").join("seed-tower"), serde_json::to_vec(&plan).unwrap()).unwrap();
    for (seed, fail_at) in [(1, 1), (2, 2)] {
        let mut out = std::io::Cursor::new(Vec::new());
        let opts = schema::example::ExampleOptions {
            seed,
            rate_hz: 2,
            fail_at: Some(fail_at),
            recorder: schema::recorder::RecorderOptions { chunk_size: 2048, ..Default::default() },
            ..Default::default()
        };
        schema::example::write_example(&mut out, &graph, &design, &opts).unwrap();
        std::fs::write(corpus("mcap_log").join(format!("seed-tower-fail{fail_at}")), out.into_inner()).unwrap();
    }
}

/// The bundled skill graph, designs and default world and cell map, each with its selector.
fn write_configs() {
    let mut inputs: Vec<(u8, String)> = vec![(0, schema::format::BUNDLED_GRAPH.1.to_string())];
    for (_, text) in schema::format::BUNDLED_DESIGNS.iter().take(3) {
        inputs.push((1, text.to_string()));
    }
    inputs.push((2, replay::world::DEFAULT_WORLD.to_string()));
    inputs.push((3, include_str!("../../schema/src/cellmap.default.json").to_string()));
    for (k, (sel, text)) in inputs.iter().enumerate() {
        std::fs::write(corpus("config").join(format!("seed-{k}")), [&[*sel][..], text.as_bytes()].concat()).unwrap();
    }
}

//! # skillbase-fuzz — one entry point per parser of outside bytes
//!
//! Each function takes arbitrary bytes and feeds them to one parser the way skillbase does when
//! it reads a user's file. It must return, whatever the bytes: no panic, no abort, memory
//! bounded by the input. The libFuzzer targets in `fuzz_targets/` call these functions, and
//! `cargo test -p skillbase-fuzz` replays every committed corpus file through them on stable.
//!
//! ```
//! skillbase_fuzz::ros_message(b"\x00float64 data\x00\x01\x02");
//! skillbase_fuzz::config(b"\x02{\"format\":\"skillbase.world\"}");
//! ```
//!
//! | target | parser | input |
//! |---|---|---|
//! | [`mcap_log`] | `schema::logread` (MCAP records, chunks, summary) and the log payloads | an MCAP file |
//! | [`ros_schema`] | `rosmsg::grammar` and the decode plan | selector byte + `.msg` / schema text |
//! | [`ros_message`] | `rosmsg` ROS 1 and CDR readers | selector byte + schema text + `\0` + message |
//! | [`ros_bag`] | `rosmsg::bag` (records, chunks, index) | a `.bag` file |
//! | [`config`] | skill graph, design, world, cell map, AIDF files | selector byte + JSON |
//! | [`plan_json`] | a `--plan` file, then one simulated run of it | plan JSON |
//! | [`ingest_rows`] | ingest's decode of a recording into Arrow rows of every table | an MCAP file or a `.bag` |
//! | [`sql`] | the read-only SQL entry: both guards, then DataFusion's planning | SQL text |

use rosmsg::grammar::Dialect;
use rosmsg::{Encoding, Plan};
use schema::log::{
    CameraCalibration, ChannelKind, CompressedImage, FrameTransform, InvocationEnd, InvocationStart, JointCommand,
    JointStates, Log, Perception, RunEvent, Wrench,
};
use schema::logread::{read_declarations, read_log_with, LogItem};
use schema::Diagnostics;
use std::io::Cursor;

/// Reads `data` as an MCAP run log, as ingest does: declarations from the summary (record
/// lengths bounded by the file's size), then every record, every skillbase payload parsed.
pub fn mcap_log(data: &[u8]) {
    let mut src = Cursor::new(data);
    let declarations = read_declarations(&mut src);
    let _ = declarations.summary_topics();
    read_log_with(src, declarations, |item| {
        if let LogItem::Message { channel, data, .. } = item {
            match channel.kind {
                Some(kind) => skillbase_payload(kind, data),
                None => ros_payload(
                    &channel.schema_name,
                    &channel.schema_encoding,
                    &channel.schema_data,
                    &channel.message_encoding,
                    data,
                ),
            }
        }
    });
}

/// Parses a skillbase channel's JSON payload into its log type.
fn skillbase_payload(kind: ChannelKind, data: &[u8]) {
    let _ = match kind {
        ChannelKind::Run => serde_json::from_slice::<RunEvent>(data).is_ok(),
        ChannelKind::InvocationStart => serde_json::from_slice::<InvocationStart>(data).is_ok(),
        ChannelKind::InvocationEnd => serde_json::from_slice::<InvocationEnd>(data).is_ok(),
        ChannelKind::JointStates => serde_json::from_slice::<JointStates>(data).is_ok(),
        ChannelKind::Wrench => serde_json::from_slice::<Wrench>(data).is_ok(),
        ChannelKind::Command => serde_json::from_slice::<JointCommand>(data).is_ok(),
        ChannelKind::Perception => serde_json::from_slice::<Perception>(data).is_ok(),
        ChannelKind::Log => serde_json::from_slice::<Log>(data).is_ok(),
        ChannelKind::Image => {
            serde_json::from_slice::<CompressedImage>(data).map(|m| schema::image::dimensions(&m.data)).is_ok()
        }
        ChannelKind::CameraCalibration => serde_json::from_slice::<CameraCalibration>(data).is_ok(),
        ChannelKind::CameraPose => serde_json::from_slice::<FrameTransform>(data).is_ok(),
    };
}

/// Decodes a ROS channel's message with the schema the channel declares, as ingest does.
fn ros_payload(schema_name: &str, schema_encoding: &str, schema: &[u8], message_encoding: &str, data: &[u8]) {
    let (Some(dialect), Some(encoding)) = (Dialect::of_mcap(schema_encoding), Encoding::of_mcap(message_encoding))
    else {
        return;
    };
    let Ok(text) = std::str::from_utf8(schema) else { return };
    if let Ok(plan) = Plan::from_text(schema_name, text, dialect, encoding) {
        if let Ok(v) = plan.decode(data) {
            let _ = plan.to_json(&v);
        }
    }
}

/// The dialect and encoding a selector byte names (bit 0: ROS 2; bit 1: CDR).
fn selected(selector: u8) -> (Dialect, Encoding) {
    let dialect = if selector & 1 == 0 { Dialect::Ros1 } else { Dialect::Ros2 };
    let encoding = if selector & 2 == 0 { Encoding::Ros1 } else { Encoding::Cdr };
    (dialect, encoding)
}

/// The type name every fuzzed definition is parsed as.
const ROOT: &str = "fuzz_msgs/Root";

/// Parses `data[1..]` as message definition text (with `MSG:` sections) and resolves its plan;
/// `data[0]` selects dialect and encoding.
pub fn ros_schema(data: &[u8]) {
    let Some((&selector, text)) = data.split_first() else { return };
    let Ok(text) = std::str::from_utf8(text) else { return };
    let (dialect, encoding) = selected(selector);
    if let Ok(schema) = rosmsg::grammar::parse_schema(ROOT, text, dialect) {
        let _ = Plan::new(&schema, encoding);
    }
}

/// Decodes a message: `data[0]` selects dialect and encoding, then definition text up to the
/// first NUL byte, then the message bytes.
pub fn ros_message(data: &[u8]) {
    let Some((&selector, rest)) = data.split_first() else { return };
    let (text, message) = match rest.iter().position(|&b| b == 0) {
        Some(nul) => (&rest[..nul], &rest[nul + 1..]),
        None => (rest, &[][..]),
    };
    let Ok(text) = std::str::from_utf8(text) else { return };
    let (dialect, encoding) = selected(selector);
    if let Ok(plan) = Plan::from_text(ROOT, text, dialect, encoding) {
        if let Ok(v) = plan.decode(message) {
            let _ = plan.to_json(&v);
        }
    }
}

/// Reads `data` as a ROS 1 bag: its index (as ingest's topic pre-scan does), then front to back,
/// every message decoded with its connection's definition.
pub fn ros_bag(data: &[u8]) {
    let _ = rosmsg::bag::is_bag(data);
    let _ = rosmsg::bag::indexed_topics(&mut Cursor::new(data));
    let mut plans: std::collections::HashMap<u32, Option<Plan>> = std::collections::HashMap::new();
    rosmsg::bag::read_bag(Cursor::new(data), |item| {
        let rosmsg::bag::BagItem::Message { conn, data, .. } = item;
        let plan = plans
            .entry(conn.id)
            .or_insert_with(|| Plan::from_text(&conn.msg_type, &conn.definition, Dialect::Ros1, Encoding::Ros1).ok());
        if let Some(plan) = plan {
            if let Ok(v) = plan.decode(data) {
                let _ = plan.to_json(&v);
            }
        }
    });
}

/// Loads `data[1..]` as one kind of configuration file, `data[0] % 8` choosing which: skill
/// graph, design, world config, cell map, AIDF task, AIDF env setup, AIDF brick library, AIDF
/// skill plan.
pub fn config(data: &[u8]) {
    let Some((&selector, text)) = data.split_first() else { return };
    let Ok(text) = std::str::from_utf8(text) else { return };
    let (graph, cell) = schema::format::bundled_graph();
    let mut diags = Diagnostics::new();
    let file = "fuzz.json";
    match selector % 8 {
        0 => {
            let _ = schema::format::parse_skillgraph(file, text, &mut diags);
        }
        1 => {
            let _ = schema::format::parse_design(file, text, &cell.library, &mut diags);
        }
        2 => {
            let _ = replay::WorldConfig::parse(file, text);
        }
        3 => {
            let _ = schema::cellmap::CellMap::parse(file, text);
        }
        kind => aidf(kind, text, &graph, &cell.library, &mut diags),
    }
}

/// The AIDF kinds of [`config`].
fn aidf(
    kind: u8,
    text: &str,
    graph: &schema::SkillGraph,
    library: &schema::lego::LegoLibrary,
    diags: &mut Diagnostics,
) {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else { return };
    let file = "fuzz.json";
    match kind {
        4 => {
            let _ = schema::aidf::parse_task(file, "fuzz", &v, diags);
        }
        5 => {
            let _ = schema::aidf::parse_env(file, &v, library, diags);
        }
        6 => {
            let _ = schema::aidf::parse_lego_library(file, &v, diags);
        }
        _ => {
            let _ = replay::aidf_plan::convert(file, &v, graph);
        }
    }
}

/// Loads `data` as a `--plan` file for the bundled `tower` design and, when it loads, simulates
/// one run of it (signals at 1 Hz, to keep an execution short).
pub fn plan_json(data: &[u8]) {
    let Ok(plan) = serde_json::from_slice::<schema::plan::Plan>(data) else { return };
    let (graph, cell) = schema::format::bundled_graph();
    let Some(design) = schema::format::bundled_design("tower", &cell.library) else { return };
    let mut world = replay::WorldConfig::default_world();
    world.signal_rate_hz = 1;
    let spec = replay::RunSpec { seed: 1, run_index: 0, mode: replay::Mode::Tpg };
    let _ = replay::simulate(Cursor::new(Vec::new()), &graph, &design, &plan, &world, &spec);
}

/// Decodes `data` (an MCAP file or a ROS 1 bag) into rows of every table as ingest does: events
/// first for a ROS recording, rows flushed every 64 per table, then the file's invocations
/// linked to their successors. Nothing is written to a lake.
pub fn ingest_rows(data: &[u8]) {
    let cell = schema::cellmap::CellMap::default_cell();
    let opts =
        ingest::decode::DecodeOptions { path: "fuzz", sha256: "fuzz", max_rows: 64, cell: &cell, sidecar: vec![] };
    let mut held = vec![];
    let mut flush = |rows: &mut std::collections::BTreeMap<&'static str, ingest::rows::Rows>| {
        for (t, r) in rows.iter_mut() {
            held.extend(r.finish().map(|b| (*t, b)));
        }
    };
    let mut d = ingest::decode::decode(Cursor::new(data), opts, &mut flush);
    flush(&mut d.rows);
    held.retain(|(t, _)| *t == schema::tables::INVOCATIONS.name);
    let _ = ingest::decode::link_successors(&mut held);
}

/// A session over a small lake (one simulated run), made once per process.
struct SqlSession {
    rt: tokio::runtime::Runtime,
    ctx: deltalake::datafusion::prelude::SessionContext,
    _dir: tempfile::TempDir,
}

/// The session [`sql`] plans against.
fn sql_session() -> &'static SqlSession {
    static SESSION: std::sync::OnceLock<SqlSession> = std::sync::OnceLock::new();
    SESSION.get_or_init(|| {
        let dir = tempfile::tempdir().expect("a temporary directory");
        let log = dir.path().join("run.mcap");
        let (graph, cell) = schema::format::bundled_graph();
        let design = schema::format::bundled_design("tower", &cell.library).expect("the bundled tower design");
        let opts = schema::example::ExampleOptions { seed: 1, rate_hz: 2, ..Default::default() };
        let f = std::fs::File::create(&log).expect("the log file");
        schema::example::write_example(std::io::BufWriter::new(f), &graph, &design, &opts).expect("a simulated log");
        let lake = dir.path().join("lake").display().to_string();
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().expect("a runtime");
        let ctx = rt.block_on(async {
            ingest::ingest(&lake, &[log], &ingest::IngestOptions::default(), &|_| {}).await.expect("ingest");
            query::open(&lake, &query::SessionOptions::default()).await.expect("a session")
        });
        SqlSession { rt, ctx, _dir: dir }
    })
}

/// Whether a logical plan writes or changes the session anywhere (COPY, INSERT, DDL, SET …).
fn writes(plan: &deltalake::datafusion::logical_expr::LogicalPlan) -> bool {
    use deltalake::datafusion::common::tree_node::TreeNode;
    use deltalake::datafusion::logical_expr::LogicalPlan;
    plan.exists(|n| {
        Ok(matches!(n, LogicalPlan::Dml(_) | LogicalPlan::Copy(_) | LogicalPlan::Ddl(_) | LogicalPlan::Statement(_)))
    })
    .unwrap_or(true)
}

/// Takes `data` as SQL text given to `skillbase sql` without `--allow-write`: the statement
/// check, then DataFusion's read-only planning, then the physical plan (not run: a fuzzed query
/// may be unbounded). Panics if a statement both guards accept plans a write.
pub fn sql(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let s = sql_session();
    if !matches!(query::is_read_only(&s.ctx, text), Ok(true)) {
        return;
    }
    s.rt.block_on(async {
        if let Ok(df) = s.ctx.sql_with_options(text, query::read_only_options()).await {
            assert!(!writes(df.logical_plan()), "read-only SQL planned a write: {text:?}");
            let _ = df.create_physical_plan().await;
        }
    });
}

/// The committed inputs of `target`: `corpus/<target>/` and `regressions/<target>/`, sorted.
pub fn committed_inputs(target: &str) -> Vec<std::path::PathBuf> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<std::path::PathBuf> = ["corpus", "regressions"]
        .iter()
        .filter_map(|d| std::fs::read_dir(root.join(d).join(target)).ok())
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

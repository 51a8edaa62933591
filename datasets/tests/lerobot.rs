//! `export lerobot` against the MCAP sources (read with the log reader, not through the lake):
//! every frame reproduces the latest logged joint state, wrench and command of each arm at its
//! frame time, frames are spaced exactly 1/fps, the labels match the logged outcomes; and the real
//! `lerobot` package opens the result (SKILLBASE_LEROBOT_PYTHON; CI sets it, see .ci/run).

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

mod common;

use datasets::lerobot::{export_lerobot, EpisodeLevel, LerobotOptions, RobotSelection};
use deltalake::arrow::array::{Array, AsArray, RecordBatch};
use deltalake::arrow::datatypes::{Float32Type, Float64Type, Int64Type};
use deltalake::parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use schema::log::{ChannelKind, InvocationEnd, JointCommand, JointStates, Outcome, Wrench};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One robot's logged signals: (log time, values).
#[derive(Default)]
struct Signals {
    joints: Vec<(u64, Vec<f64>)>,
    wrench: Vec<(u64, Vec<f64>)>,
    command: Vec<(u64, Vec<f64>)>,
}

/// What the logs hold: per (run, robot) signals; per (run, invocation) (kind, start, end, success).
#[derive(Default)]
struct Logged {
    signals: BTreeMap<(String, String), Signals>,
    invocations: BTreeMap<(String, i64), (String, u64, u64, bool)>,
    /// Design of each run (from the file name the test gave it).
    design: BTreeMap<String, String>,
}

fn latest(v: &[(u64, Vec<f64>)], t: u64) -> Option<&Vec<f64>> {
    let k = v.partition_point(|s| s.0 <= t);
    (k > 0).then(|| &v[k - 1].1)
}

fn read_logs(files: &[PathBuf]) -> Logged {
    let mut out = Logged::default();
    for p in files {
        let mut run = String::new();
        let mut per_robot: BTreeMap<String, Signals> = BTreeMap::new();
        schema::logread::read_log(std::fs::File::open(p).unwrap(), |item| {
            if let schema::logread::LogItem::Message { channel, data, log_time, .. } = item {
                let robot = || channel.topic.split('/').nth(2).unwrap_or("").to_string();
                match channel.kind {
                    Some(ChannelKind::InvocationEnd) => {
                        let e: InvocationEnd = serde_json::from_slice(data).unwrap();
                        run = e.info.run_id.clone();
                        let kind = format!("{:?}", e.info.kind).to_lowercase();
                        out.invocations.insert(
                            (run.clone(), e.info.invocation_id as i64),
                            (kind, e.start_ns, e.end_ns, e.outcome == Outcome::Success),
                        );
                    }
                    Some(ChannelKind::JointStates) => {
                        let m: JointStates = serde_json::from_slice(data).unwrap();
                        let q = m.joints.iter().map(|j| j.position).collect();
                        per_robot.entry(robot()).or_default().joints.push((log_time, q));
                    }
                    Some(ChannelKind::Wrench) => {
                        let w: Wrench = serde_json::from_slice(data).unwrap();
                        let v = vec![w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z];
                        per_robot.entry(robot()).or_default().wrench.push((log_time, v));
                    }
                    Some(ChannelKind::Command) => {
                        let c: JointCommand = serde_json::from_slice(data).unwrap();
                        per_robot.entry(robot()).or_default().command.push((log_time, c.positions));
                    }
                    _ => {}
                }
            }
        });
        for (r, mut s) in per_robot {
            s.joints.sort_by_key(|x| x.0);
            s.wrench.sort_by_key(|x| x.0);
            s.command.sort_by_key(|x| x.0);
            out.signals.insert((run.clone(), r), s);
        }
        let stem = p.file_stem().unwrap().to_string_lossy().to_string();
        out.design.insert(run.clone(), stem.split('-').next().unwrap().to_string());
    }
    out
}

fn read_parquet(p: &Path) -> Vec<RecordBatch> {
    let r = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(p).unwrap()).unwrap().build().unwrap();
    r.map(|b| b.unwrap()).collect()
}

fn data_files(root: &Path) -> Vec<PathBuf> {
    let mut v = vec![];
    for c in std::fs::read_dir(root.join("data")).unwrap() {
        for f in std::fs::read_dir(c.unwrap().path()).unwrap() {
            v.push(f.unwrap().path());
        }
    }
    v.sort();
    v
}

fn strings(b: &RecordBatch, name: &str) -> Vec<Option<String>> {
    let a =
        deltalake::arrow::compute::cast(b.column_by_name(name).unwrap(), &deltalake::arrow::datatypes::DataType::Utf8)
            .unwrap();
    let s = a.as_string::<i32>();
    (0..s.len()).map(|i| s.is_valid(i).then(|| s.value(i).to_string())).collect()
}

fn ints(b: &RecordBatch, name: &str) -> Vec<Option<i64>> {
    let a = b.column_by_name(name).unwrap_or_else(|| panic!("column {name}")).as_primitive::<Int64Type>();
    (0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i))).collect()
}

fn bools(b: &RecordBatch, name: &str) -> Vec<bool> {
    let a = b.column_by_name(name).unwrap().as_boolean();
    (0..a.len()).map(|i| a.value(i)).collect()
}

fn vectors(b: &RecordBatch, name: &str) -> Vec<Vec<f32>> {
    let a = b.column_by_name(name).unwrap().as_fixed_size_list();
    (0..a.len()).map(|i| a.value(i).as_primitive::<Float32Type>().values().to_vec()).collect()
}

/// The Python with `lerobot` (SKILLBASE_LEROBOT_PYTHON), or None with a notice;
/// SKILLBASE_REQUIRE_PYTHON=1 turns a missing one into a failure.
fn lerobot_python() -> Option<String> {
    testkit::python("SKILLBASE_LEROBOT_PYTHON", "lerobot.datasets.lerobot_dataset")
}

/// Runs one of this crate's Python checks with lerobot offline; its JSON output.
fn run_script(python: &str, script: &str, args: &[&std::ffi::OsStr], tmp: &Path) -> serde_json::Value {
    let o = std::process::Command::new(python)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join(script))
        .args(args)
        .env("HF_HUB_OFFLINE", "1")
        .env("HF_DATASETS_OFFLINE", "1")
        .env("HF_HOME", tmp.join("hf"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)))
}

#[test]
fn lerobot_export_reproduces_the_logged_signals_and_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let files = common::simulate_runs(tmp.path(), &["tower", "hanger"], 3, 20, 70);
    let logged = read_logs(&files);
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let lake = tmp.path().join("lake").display().to_string();
    rt.block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();

    let out = tmp.path().join("ds");
    let fps = 10u32;
    let opts = LerobotOptions { fps, ..Default::default() };
    let r = rt.block_on(export_lerobot(&lake, &out, &opts, &|_, _| {})).unwrap();
    let atomic: Vec<_> = logged.invocations.iter().filter(|(_, v)| v.0 == "atomic").collect();
    assert_eq!(r.candidates as usize, atomic.len());
    // signals at 20 Hz, tolerance 100 ms: every frame is fresh, nothing is dropped
    assert_eq!((r.frames_dropped_stale, r.episodes_dropped_gap, r.episodes_dropped_empty), (0, 0, 0));
    assert_eq!(r.episodes as usize, atomic.len());
    assert_eq!(r.splits.iter().map(|s| s.1).sum::<u64>(), r.episodes);
    assert!(r.splits[1].1 > 0, "a 10 % validation split of {} episodes is empty", r.episodes);

    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(info["codebase_version"], "v3.0");
    assert_eq!(info["total_frames"].as_u64().unwrap(), r.frames);
    assert_eq!(info["total_episodes"].as_u64().unwrap(), r.episodes);
    let robots: Vec<String> = vec!["left_arm".into(), "right_arm".into()];
    let state_dim = info["features"]["observation.state"]["shape"][0].as_u64().unwrap() as usize;
    let action_dim = info["features"]["action"]["shape"][0].as_u64().unwrap() as usize;
    let joints = logged.signals.values().next().unwrap().joints[0].1.len();
    assert_eq!((state_dim, action_dim), (robots.len() * (joints + 6), robots.len() * joints));

    // episodes table: which invocation each episode is
    let eps = read_parquet(&out.join("meta/episodes/chunk-000/file-000.parquet"));
    let mut episode_of: BTreeMap<i64, (String, i64, i64)> = BTreeMap::new(); // index → (run, inv, length)
    for b in &eps {
        let (run, inv, idx, len) =
            (strings(b, "run_id"), ints(b, "source_invocation_id"), ints(b, "episode_index"), ints(b, "length"));
        for i in 0..b.num_rows() {
            episode_of.insert(idx[i].unwrap(), (run[i].clone().unwrap(), inv[i].unwrap(), len[i].unwrap()));
        }
    }
    assert_eq!(episode_of.len() as u64, r.episodes);

    // every frame against the logs
    let mut frames = 0u64;
    let mut first_time: BTreeMap<i64, i64> = BTreeMap::new();
    let mut last_of: BTreeMap<i64, (i64, bool, bool)> = BTreeMap::new();
    for f in data_files(&out) {
        for b in read_parquet(&f) {
            let (state, action) = (vectors(&b, "observation.state"), vectors(&b, "action"));
            let (ep, fi, ix, t) =
                (ints(&b, "episode_index"), ints(&b, "frame_index"), ints(&b, "index"), ints(&b, "frame_time_ns"));
            let ts = b.column_by_name("timestamp").unwrap().as_primitive::<Float32Type>().values().to_vec();
            let (done, success, ep_success) =
                (bools(&b, "next.done"), bools(&b, "next.success"), bools(&b, "episode_success"));
            for i in 0..b.num_rows() {
                let (e, k, t) = (ep[i].unwrap(), fi[i].unwrap(), t[i].unwrap());
                assert_eq!(ix[i].unwrap() as u64, frames, "index is the global frame number");
                frames += 1;
                let (run, inv, len) = &episode_of[&e];
                let (_, start, end, ok) = logged.invocations[&(run.clone(), *inv)];
                // the grid: exactly 1/fps apart, starting at the invocation's start
                let t0 = *first_time.entry(e).or_insert(t);
                assert_eq!(t0 as u64, start, "episode {e} starts at its invocation's start");
                assert_eq!(t - t0, (k as f64 * 1e9 / fps as f64).round() as i64);
                assert_eq!(ts[i], (k as f64 / fps as f64) as f32);
                assert!(t as u64 <= end);
                assert_eq!(*len, ((end - start) as f64 * fps as f64 / 1e9).floor() as i64 + 1);
                // the signals: the latest logged sample of each arm at or before the frame time
                let (mut s_off, mut a_off) = (0, 0);
                for robot in &robots {
                    let sig = &logged.signals[&(run.clone(), robot.clone())];
                    let q = latest(&sig.joints, t as u64).expect("a joint state before the frame");
                    let w = latest(&sig.wrench, t as u64).expect("a wrench before the frame");
                    let c = latest(&sig.command, t as u64).unwrap_or(q);
                    for (j, v) in q.iter().chain(w).enumerate() {
                        assert_eq!(state[i][s_off + j], *v as f32, "episode {e} frame {k} {robot} state {j}");
                    }
                    for (j, v) in c.iter().enumerate() {
                        assert_eq!(action[i][a_off + j], *v as f32, "episode {e} frame {k} {robot} action {j}");
                    }
                    s_off += q.len() + w.len();
                    a_off += q.len();
                }
                assert_eq!(ep_success[i], ok);
                assert_eq!(done[i], k + 1 == *len);
                assert_eq!(success[i], ok && k + 1 == *len);
                if done[i] {
                    last_of.insert(e, (k, success[i], ok));
                }
            }
        }
    }
    assert_eq!(frames, r.frames);
    assert_eq!(last_of.len() as u64, r.episodes, "every episode ends with next.done");
    assert!(last_of.values().any(|v| !v.2), "some atomic invocation failed in 6 runs");

    // stats.json covers the written frames
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap()).unwrap();
    assert_eq!(stats["observation.state"]["count"][0].as_u64().unwrap(), r.frames);
    assert_eq!(stats["observation.state"]["mean"].as_array().unwrap().len(), state_dim);
    assert_eq!(stats["index"]["max"][0].as_u64().unwrap(), r.frames - 1);

    // an existing dataset is not overwritten without --force; with it, it is replaced whole
    let again = rt.block_on(export_lerobot(&lake, &out, &opts, &|_, _| {}));
    assert!(matches!(again, Err(datasets::ExportError::Exists(_))), "{again:?}");
    let one = LerobotOptions {
        fps,
        robot: RobotSelection::Named("left_arm".into()),
        episode: EpisodeLevel::Meta,
        where_sql: Some("design = 'tower'".into()),
        force: true,
        ..Default::default()
    };
    let r1 = rt.block_on(export_lerobot(&lake, &out, &one, &|_, _| {})).unwrap();
    let metas =
        logged.invocations.iter().filter(|((run, _), v)| v.0 == "meta" && logged.design[run] == "tower").count();
    assert!(r1.episodes > 0 && r1.episodes as usize <= metas, "{} of {metas}", r1.episodes);
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(info["features"]["observation.state"]["shape"][0].as_u64().unwrap() as usize, joints + 6);
    assert_eq!(info["total_episodes"].as_u64().unwrap(), r1.episodes);
    let bad = LerobotOptions { where_sql: Some("no_such_column = 1".into()), force: true, ..Default::default() };
    let e = rt.block_on(export_lerobot(&lake, &out, &bad, &|_, _| {})).unwrap_err().to_string();
    assert!(e.contains("where filter") && e.contains("no_such_column"), "{e}");
    assert!(out.join("meta/info.json").exists(), "a failed export leaves the previous dataset in place");

    // a tolerance below the signal period: stale frames are trimmed or their episodes dropped,
    // and every candidate is accounted for
    let strict = LerobotOptions { fps, tolerance_ms: 20.0, force: true, ..Default::default() };
    let rs = rt.block_on(export_lerobot(&lake, &out, &strict, &|_, _| {})).unwrap();
    assert_eq!(rs.candidates, rs.episodes + rs.episodes_dropped_gap + rs.episodes_dropped_empty);
    assert!(rs.episodes_dropped_gap + rs.episodes_dropped_empty > 0, "{rs:?}");
    assert!(rs.frames_dropped_stale > 0 && rs.frames < r.frames, "{rs:?}");

    // the real lerobot package opens it offline and iterates every frame
    let Some(python) = lerobot_python() else { return };
    let r = rt
        .block_on(export_lerobot(&lake, &out, &LerobotOptions { fps, force: true, ..Default::default() }, &|_, _| {}))
        .unwrap();
    let v = run_script(&python, "tests/lerobot_open.py", &[out.as_os_str()], tmp.path());
    assert_eq!(v["frames"].as_u64().unwrap(), r.frames);
    assert_eq!(v["episodes"].as_u64().unwrap(), r.episodes);
    assert_eq!(v["state_shape"], serde_json::json!([state_dim]));
    assert_eq!(v["action_shape"], serde_json::json!([action_dim]));
    // next.success as lerobot reads it equals the invocation outcomes of the logs
    let last = v["last_success"].as_object().unwrap();
    assert_eq!(last.len() as u64, r.episodes);
    for (e, s) in last {
        let (run, inv, _) = &episode_of[&e.parse::<i64>().unwrap()];
        assert_eq!(s.as_bool().unwrap(), logged.invocations[&(run.clone(), *inv)].3, "episode {e}");
    }
    assert!(v["task0"].as_str().unwrap().contains("_arm"), "{}", v["task0"]);
}

/// A run cut off before its end has no end time and no label: `--episode run` counts and skips it
/// (the query used to drop it before the export could count it).
#[test]
fn runs_that_never_ended_are_counted_not_silently_dropped() {
    let tmp = tempfile::tempdir().unwrap();
    let files = common::simulate_runs(tmp.path(), &["tower"], 2, 20, 90);
    let bytes = std::fs::read(&files[1]).unwrap();
    std::fs::write(&files[1], &bytes[..bytes.len() / 2]).unwrap();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let lake = tmp.path().join("lake").display().to_string();
    let r = rt.block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
    assert!(matches!(r[1].status, ingest::FileStatus::Truncated(_)), "{r:?}");
    let opts = LerobotOptions { fps: 10, episode: EpisodeLevel::Run, ..Default::default() };
    // a killed export's leftover (its process is gone) is cleaned up by the next one
    let stale = tmp.path().join(".ds.partial-4000000000");
    std::fs::create_dir_all(stale.join("meta")).unwrap();
    let r = rt.block_on(export_lerobot(&lake, &tmp.path().join("ds"), &opts, &|_, _| {})).unwrap();
    assert_eq!((r.episodes, r.episodes_dropped_unended), (1, 1), "{r:?}");
    assert!(!stale.exists(), "the stale partial export is removed");
    let names: Vec<String> =
        std::fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(!names.iter().any(|n| n.starts_with(".ds.")), "nothing left beside the dataset: {names:?}");
}

/// Two simulated tower runs with the bundled third-view camera, ingested: the logs' directory,
/// a runtime and the lake.
struct CameraLake {
    tmp: tempfile::TempDir,
    runs: PathBuf,
    rt: tokio::runtime::Runtime,
    lake: String,
}

fn camera_lake() -> CameraLake {
    let tmp = tempfile::tempdir().unwrap();
    let runs = tmp.path().join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    let files = common::simulate_runs(&runs, &["tower"], 2, 20, 40);
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let lake = tmp.path().join("lake").display().to_string();
    rt.block_on(ingest::ingest(&lake, &files, &ingest::IngestOptions::default(), &|_| {})).unwrap();
    CameraLake { tmp, runs, rt, lake }
}

/// The simulated third-view camera goes into the dataset as a LeRobot image feature: the real
/// `lerobot` package decodes every frame to `3 × 128 × 128`, and sampled frames equal the PNG
/// frames read independently from the MCAP logs (the check is in `lerobot_cameras.py`).
#[test]
fn a_camera_exports_as_an_image_feature_with_the_logged_pixels() {
    let CameraLake { tmp, runs, rt, lake } = camera_lake();
    let out = tmp.path().join("ds");
    let opts = LerobotOptions {
        fps: 10,
        episode: EpisodeLevel::Run,
        cameras: vec!["third_view".into()],
        ..Default::default()
    };
    let r = rt.block_on(export_lerobot(&lake, &out, &opts, &|_, _| {})).unwrap();
    assert_eq!((r.episodes, r.episodes_dropped_gap, r.episodes_dropped_empty), (2, 0, 0), "{r:?}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    let feature = &info["features"]["observation.images.third_view"];
    assert_eq!(feature["dtype"], "image");
    assert_eq!(feature["shape"], serde_json::json!([128, 128, 3]));
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap()).unwrap();
    let s = &stats["observation.images.third_view"];
    assert_eq!(s["count"], serde_json::json!([r.frames]));
    for c in 0..3 {
        let (lo, mean, hi) = (
            s["min"][c][0][0].as_f64().unwrap(),
            s["mean"][c][0][0].as_f64().unwrap(),
            s["max"][c][0][0].as_f64().unwrap(),
        );
        assert!(0.0 <= lo && lo < mean && mean < hi && hi <= 1.0, "channel {c}: {lo} {mean} {hi}");
    }
    // per-episode image stats as lerobot writes them: [3, 1, 1] per stat, counts adding up
    let eps = read_parquet(&out.join("meta/episodes/chunk-000/file-000.parquet"));
    let count = eps[0].column_by_name("stats/observation.images.third_view/count").unwrap().as_list::<i32>();
    let per_episode: i64 = (0..count.len()).map(|i| count.value(i).as_primitive::<Int64Type>().value(0)).sum();
    assert_eq!(per_episode as u64, r.frames);
    let mean = eps[0].column_by_name("stats/observation.images.third_view/mean").unwrap().as_list::<i32>();
    assert_eq!(mean.value(0).len(), 3, "one [1, 1] per channel");
    let data = read_parquet(&data_files(&out)[0]);
    let col = data[0].column_by_name("observation.images.third_view").unwrap();
    let png = col.as_struct().column(0).as_binary::<i32>().value(0);
    assert_eq!(&png[1..4], b"PNG");

    // a camera the lake has no frames of is an error naming the cameras there are
    let bad = LerobotOptions { cameras: vec!["wrist".into()], force: true, ..opts.clone() };
    let e = rt.block_on(export_lerobot(&lake, &out, &bad, &|_, _| {})).unwrap_err().to_string();
    assert!(e.contains("\"wrist\"") && e.contains("third_view"), "{e}");

    let Some(python) = lerobot_python() else { return };
    let cam = std::ffi::OsStr::new("third_view");
    let v = run_script(&python, "tests/lerobot_cameras.py", &[out.as_os_str(), runs.as_os_str(), cam], tmp.path());
    assert_eq!(v["frames"].as_u64().unwrap(), r.frames);
    assert_eq!(v["shape"], serde_json::json!([3, 128, 128]));
    assert!(v["checked"].as_u64().unwrap() * 5 >= r.frames, "{v}");
}

/// Whether `ffmpeg` runs; without it a notice, or a panic where SKILLBASE_REQUIRE_PYTHON asks
/// for every independent tool (CI installs ffmpeg, see .ci/run).
fn ffmpeg_present() -> bool {
    let ok = std::process::Command::new("ffmpeg").arg("-version").output().is_ok_and(|o| o.status.success());
    assert!(
        ok || std::env::var("SKILLBASE_REQUIRE_PYTHON").is_err(),
        "SKILLBASE_REQUIRE_PYTHON is set but ffmpeg does not run"
    );
    if !ok {
        eprintln!("NOTICE: ffmpeg not found; video export test skipped");
    }
    ok
}

/// `video: true` stores the camera as an H.264 video feature: one MP4 per data file, episodes
/// placed in it by `from_timestamp`, no image column in the data. The real `lerobot` package
/// decodes every frame to `3 × 128 × 128`, and sampled frames are within a small mean difference
/// of the PNG frames logged at their times (and nearer to them than to their neighbours).
#[test]
fn a_camera_exports_as_a_video_feature_lerobot_decodes() {
    if !ffmpeg_present() {
        return;
    }
    let CameraLake { tmp, runs, rt, lake } = camera_lake();
    let out = tmp.path().join("ds");
    let opts = LerobotOptions {
        fps: 10,
        episode: EpisodeLevel::Run,
        cameras: vec!["third_view".into()],
        video: true,
        ..Default::default()
    };
    let r = rt.block_on(export_lerobot(&lake, &out, &opts, &|_, _| {})).unwrap();
    assert_eq!((r.episodes, r.data_files, r.video_files), (2, 1, 1), "{r:?}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    let key = "observation.images.third_view";
    assert_eq!(info["features"][key]["dtype"], "video");
    assert_eq!(info["features"][key]["info"]["video.codec"], "h264");
    let mp4 = out.join(format!("videos/{key}/chunk-000/file-000.mp4"));
    let head = std::fs::read(&mp4).unwrap();
    assert_eq!(&head[4..8], b"ftyp", "an MP4 file");
    let data = read_parquet(&data_files(&out)[0]);
    assert!(data[0].column_by_name(key).is_none(), "no image column beside a video");
    // the episodes follow each other in the file: [0, len0/fps), [len0/fps, (len0+len1)/fps)
    let eps = read_parquet(&out.join("meta/episodes/chunk-000/file-000.parquet"));
    let col =
        |n: &str| eps[0].column_by_name(&format!("videos/{key}/{n}")).unwrap().as_primitive::<Float64Type>().clone();
    let (from, to) = (col("from_timestamp"), col("to_timestamp"));
    let len = eps[0].column_by_name("length").unwrap().as_primitive::<Int64Type>().clone();
    assert_eq!((from.value(0), to.value(0)), (0.0, len.value(0) as f64 / 10.0));
    assert_eq!((from.value(1), to.value(1)), (to.value(0), to.value(0) + len.value(1) as f64 / 10.0));
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap()).unwrap();
    assert_eq!(stats[key]["count"], serde_json::json!([r.frames]));

    let Some(python) = lerobot_python() else { return };
    let args = [out.as_os_str(), runs.as_os_str(), std::ffi::OsStr::new("third_view"), std::ffi::OsStr::new("5.0")];
    let v = run_script(&python, "tests/lerobot_cameras.py", &args, tmp.path());
    assert_eq!(v["frames"].as_u64().unwrap(), r.frames);
    assert_eq!(v["shape"], serde_json::json!([3, 128, 128]));
    assert!(v["checked"].as_u64().unwrap() * 5 >= r.frames, "{v}");
    eprintln!("video frames: worst mean absolute difference {} of 255", v["worst_mean_abs_diff"]);
}

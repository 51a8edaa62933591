//! The whole loop on a lake filled only from ROS recordings (written by rosbags and the mcap ROS
//! writers, see `ingest/tests/ros/make_bags.py`): `sql`, `stats`, `retrain`, `export lerobot`, and
//! the real `lerobot` package opens the export. Skipped without the Python tools (a failure with
//! SKILLBASE_REQUIRE_PYTHON=1).

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn skillbase(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_skillbase")).args(args).output().expect("run skillbase")
}

fn ok(o: &Output) -> String {
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{text}");
    text
}

/// One run's recordings, with the given run id.
fn bags(python: &str, out: &Path, run_id: &str) -> PathBuf {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("ingest/tests/ros/make_bags.py");
    let o = Command::new(python).arg(script).arg(out).args(["--seconds", "1", "--run-id", run_id]).output().unwrap();
    assert!(o.status.success(), "make_bags.py: {}", String::from_utf8_lossy(&o.stderr));
    out.to_path_buf()
}

#[test]
fn sql_stats_retrain_and_lerobot_export_run_on_a_lake_made_only_from_ros_recordings() {
    let Some(py) = testkit::python("SKILLBASE_PYTHON", "rosbags, mcap_ros1, mcap_ros2") else { return };
    let dir = tempfile::tempdir().unwrap();
    // three runs, three containers: ROS 1 bag (lz4), ROS 2 MCAP, ROS 1 bag with a sidecar file
    let a = bags(&py, &dir.path().join("a"), "cell-run-1");
    let b = bags(&py, &dir.path().join("b"), "cell-run-2");
    let c = bags(&py, &dir.path().join("c"), "cell-run-3");
    let lake = dir.path().join("lake").display().to_string();
    let files = [a.join("cell_lz4.bag"), b.join("cell_ros2.mcap"), c.join("cell_nosk.bag")];
    let mut args = vec!["ingest", "--lake", &lake];
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    args.extend(names.iter().map(String::as_str));
    let text = ok(&skillbase(&args));
    assert!(text.contains("3 new"), "{text}");

    let runs = ok(&skillbase(&[
        "sql",
        "--lake",
        &lake,
        "--format",
        "csv",
        "SELECT run_id, outcome FROM runs ORDER BY run_id",
    ]));
    assert!(runs.contains("cell-run-1,success") && runs.contains("cell-run-3,success"), "{runs}");
    let t = ok(&skillbase(&["stats", "transitions", "--lake", &lake]));
    assert!(t.contains("Pick") && t.contains("Place"), "{t}");

    let registry = dir.path().join("registry").display().to_string();
    let r = ok(&skillbase(&["retrain", "--lake", &lake, "--registry", &registry, "--holdout", "0.34"]));
    assert!(r.contains("promoted v1"), "{r}");

    let out = dir.path().join("ds");
    let e = ok(&skillbase(&["export", "lerobot", "--lake", &lake, "--out", &out.display().to_string()]));
    assert!(e.contains("episodes"), "{e}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    // two arms: 6 joints + 6 wrench components each in the state, 6 joint targets each in the action
    assert_eq!(info["features"]["observation.state"]["shape"], serde_json::json!([24]));
    assert_eq!(info["features"]["action"]["shape"], serde_json::json!([12]));

    let Some(lerobot) = testkit::python("SKILLBASE_LEROBOT_PYTHON", "lerobot.datasets.lerobot_dataset") else { return };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/tests/lerobot_open.py");
    let o = Command::new(lerobot)
        .arg(script)
        .arg(&out)
        .env("HF_HUB_OFFLINE", "1")
        .env("HF_DATASETS_OFFLINE", "1")
        .env("HF_HOME", dir.path().join("hf"))
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", ok(&o)));
    assert_eq!(v["episodes"], info["total_episodes"], "{v}");
    assert_eq!(v["frames"], info["total_frames"], "{v}");
}

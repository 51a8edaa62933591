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

/// What `datasets/tests/lerobot_open.py` reports of the dataset `out`, opened offline by lerobot.
fn lerobot_open(python: &str, out: &Path, tmp: &Path) -> serde_json::Value {
    let o = Command::new(python)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/tests/lerobot_open.py"))
        .arg(out)
        .env("HF_HUB_OFFLINE", "1")
        .env("HF_DATASETS_OFFLINE", "1")
        .env("HF_HOME", tmp.join("hf"))
        .output()
        .unwrap();
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", ok(&o)))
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
    let v = lerobot_open(&lerobot, &out, dir.path());
    assert_eq!(v["episodes"], info["total_episodes"], "{v}");
    assert_eq!(v["frames"], info["total_frames"], "{v}");

    // the recordings' cameras, a raw rgb8 `sensor_msgs/Image` and a PNG `CompressedImage`
    // (2 Hz: frames up to 0.6 s old count), as two image features lerobot decodes
    let out = dir.path().join("ds-cameras");
    let cams = "/cell_camera/image_raw,/cell_camera/image_raw/compressed";
    let o = dir.path().join("ds-cameras").display().to_string();
    let args = ["export", "lerobot", "--lake", &lake, "--out", &o, "--episode", "run", "--fps", "10"];
    let e = ok(&skillbase(&[&args[..], &["--cameras", cams, "--image-tolerance-ms", "600"]].concat()));
    assert!(e.contains("3 episodes"), "{e}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    for cam in cams.split(',') {
        let f = &info["features"][format!("observation.images.{cam}")];
        assert_eq!((&f["dtype"], &f["shape"]), (&serde_json::json!("image"), &serde_json::json!([6, 8, 3])), "{cam}");
    }
    let v = lerobot_open(&lerobot, &out, dir.path());
    assert_eq!(v["frames"], info["total_frames"], "{v}");
    for cam in cams.split(',') {
        assert_eq!(v["image_shapes"][format!("observation.images.{cam}")], serde_json::json!([3, 6, 8]), "{v}");
    }
}

#[test]
fn the_executor_helper_writes_events_that_ingest_as_invocations() {
    let Some(py) = testkit::python("SKILLBASE_PYTHON", "rosbags, mcap_ros1, mcap_ros2") else { return };
    let dir = tempfile::tempdir().unwrap();
    let bags = bags(&py, &dir.path().join("bags"), "unused");
    let bag = dir.path().join("helper.bag");
    std::fs::copy(bags.join("cell_nosk.bag"), &bag).unwrap();
    // python/skillbase_events.py, as an executor would use it: a run with a Pick that succeeds and
    // a Place that fails, written to the bag's sidecar
    let helper = Path::new(env!("CARGO_MANIFEST_DIR")).join("python");
    let script = format!(
        r#"
import sys
sys.path.insert(0, {helper:?})
from skillbase_events import Run, Sidecar, TOPICS
t0 = 1_700_000_000 * 10**9
side = Sidecar({bag:?})
run = Run("helper-run", robots=["yk_architect", "yk_destroyer"], design="tower_4")
side.write(TOPICS["run"], t0, run.start(t0))
pick = run.invocation("Pick", "pick", robots=["yk_architect"], brick="b1", step_index=1, context={{"layer": 0}})
side.write(TOPICS["invocation_start"], t0 + 10**8, pick.start(t0 + 10**8, pre=[("Reachable(b1)", True, None)]))
side.write(TOPICS["invocation_end"], t0 + 4 * 10**8, pick.end(t0 + 4 * 10**8, "success", post=[("Holding(b1)", True, 0.93)]))
place = run.invocation("Place", "place", robots=["yk_architect"], brick="b1", step_index=1)
side.write(TOPICS["invocation_start"], t0 + 5 * 10**8, place.start(t0 + 5 * 10**8))
side.write(TOPICS["invocation_end"], t0 + 8 * 10**8, place.end(t0 + 8 * 10**8, "failure", failure_mode="slip", detected=True))
side.write(TOPICS["run"], t0 + 9 * 10**8, run.end(t0 + 9 * 10**8, "failure", survival_length=0, steps_total=1, reason="aborted_after_retries"))
side.close()
"#,
        helper = helper.display().to_string(),
        bag = bag.display().to_string()
    );
    let o = Command::new(&py).args(["-c", &script]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.path().join("helper.skillbase.jsonl").is_file());
    let lake = dir.path().join("lake").display().to_string();
    ok(&skillbase(&["ingest", "--lake", &lake, &bag.display().to_string()]));
    let inv = ok(&skillbase(&[
        "sql",
        "--lake",
        &lake,
        "--format",
        "csv",
        "SELECT run_id, invocation_id, skill, outcome, failure_mode, detected, layer FROM invocations ORDER BY invocation_id",
    ]));
    assert!(inv.contains("helper-run,1,Pick,success,,,0"), "{inv}");
    assert!(inv.contains("helper-run,2,Place,failure,slip,true,"), "{inv}");
    let sig = ok(&skillbase(&[
        "sql",
        "--lake",
        &lake,
        "--format",
        "csv",
        "SELECT invocation_id, count(*) AS n FROM joint_states WHERE robot = 'yk_architect' GROUP BY 1 ORDER BY 1",
    ]));
    // 100 Hz: 30 joint states in each 300 ms invocation, the other 40 of the second outside both
    assert!(sig.contains("1,30") && sig.contains("2,30") && sig.contains(",40"), "{sig}");
}

//! World configuration: the simulated cell's hidden ground truth (failure model, calibration
//! drift, brick wear, motion-planner behaviour, perception quality, signal settings).
//! Documented in `docs/world-config.md`; the bundled default is `replay/data/world.json`.

use schema::vocab::{failure, policy, skill};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `format` tag of a world file.
pub const WORLD_FORMAT: &str = "skillbase.world";

/// The bundled default world.
pub const DEFAULT_WORLD: &str = include_str!("../data/world.json");
/// Simulated time between the starts of two consecutive runs (one hour, ns).
pub const RUN_SPACING_NS: u64 = 3_600_000_000_000;

/// Pick failure model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PickModel {
    /// Base failure probability.
    pub base: f64,
    /// Added per previous use of the brick instance (wear).
    pub per_use: f64,
}

/// Place-Down failure model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaceDownModel {
    /// Base failure probability.
    pub base: f64,
    /// Added per mm of uncorrected calibration offset (misalignment).
    pub per_mm_offset: f64,
    /// Added per layer above `layer_free` when the step is not supported.
    pub per_layer_unsupported: f64,
    /// Layers up to which height adds nothing.
    pub layer_free: i64,
}

/// Place-Up failure model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaceUpModel {
    /// Base failure probability.
    pub base: f64,
    /// Added per mm of uncorrected calibration offset.
    pub per_mm_offset: f64,
}

/// A constant failure probability.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseModel {
    /// Failure probability.
    pub base: f64,
}

/// All failure probabilities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailureModel {
    /// Pick.
    pub pick: PickModel,
    /// Place-Down.
    pub place_down: PlaceDownModel,
    /// Place-Up.
    pub place_up: PlaceUpModel,
    /// Support-Top / Support-Bottom.
    pub support: BaseModel,
    /// Handover.
    pub handover: BaseModel,
    /// Probability per following step that a structure with an undetected defect collapses.
    pub collapse_per_step_after_defect: f64,
}

/// How failures are noticed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectionModel {
    /// Probability that the pick's force check notices a failed pick.
    pub pick_force_check: f64,
    /// Probability that the handover's force check notices a failed handover.
    pub handover_force_check: f64,
    /// Perception skills (DetectPick, DetectPlace) true positive rate.
    pub perception_tpr: f64,
    /// Perception skills false positive rate (a false alarm repeats the checked action).
    pub perception_fpr: f64,
    /// AnomalyCheck (third-view structure comparison): probability it finds a defect the
    /// structure holds.
    #[serde(default = "default_structure_tpr")]
    pub structure_tpr: f64,
    /// AnomalyCheck: probability of a false alarm on a structure without a defect.
    #[serde(default = "default_structure_fpr")]
    pub structure_fpr: f64,
    /// Pause for corrective intervention after an AnomalyCheck alarm (s): the defective bricks are
    /// re-seated (or, on a false alarm, the structure is looked over) before execution resumes.
    #[serde(default = "default_repair_s")]
    pub repair_s: f64,
}

fn default_structure_tpr() -> f64 {
    0.9
}

fn default_structure_fpr() -> f64 {
    0.02
}

fn default_repair_s() -> f64 {
    30.0
}

/// Calibration drift of each arm's tool offset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationModel {
    /// Standard deviation of the initial offset per axis (mm).
    pub initial_sigma_mm: f64,
    /// Random-walk standard deviation per √s of simulated time (mm).
    pub drift_mm_per_sqrt_s: f64,
    /// Random-walk standard deviation per run (mm), across runs of one world.
    pub drift_per_run_mm: f64,
}

/// Brick wear.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WearModel {
    /// Each storage brick starts with a use count drawn uniformly from 0..=this (world seed).
    pub max_initial_uses: u32,
    /// Storage bricks replaced by new ones: design name → brick → times replaced. A replaced brick
    /// starts at 0 previous uses (plus the run index, like every brick) instead of its drawn count,
    /// and its invocations log `brick_serial` (the times replaced), so the evaluators tell the new
    /// brick from the old. What `skillbase demo` does when the evaluators flag a brick as worn out;
    /// empty in a world file unless set.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub replaced: BTreeMap<String, BTreeMap<String, u32>>,
    /// The cell's maintenance rule, if it has one: before a run, every storage brick with this
    /// many previous uses is swapped for a new one (its `brick_serial` goes up by one), so no brick
    /// is picked with more. A rule the operator follows, not hidden truth: `skillbase demo` sets it
    /// from the fitted wear trend (`--replace-above`). None: bricks are never swapped mid-round.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replace_after_uses: Option<u32>,
}

/// One motion planner's behaviour in one context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionContext {
    /// Mean duration relative to the plan's expected duration.
    pub duration_factor: f64,
    /// Coefficient of variation of the duration (log-normal).
    pub cv: f64,
    /// Failure probability (always detected: the planner reports it; the transit is retried).
    pub p_fail: f64,
}

/// A motion planner in free and cluttered space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionPlanner {
    /// Away from the structure.
    pub free: MotionContext,
    /// Into or out of the region over the structure, at layer ≥ 3.
    pub cluttered: MotionContext,
}

/// Transit behaviour per algorithm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransitModel {
    /// RRT-Connect.
    pub rrt_connect: MotionPlanner,
    /// BIT*.
    pub bit_star: MotionPlanner,
}

/// Signal generation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalModel {
    /// Joint effort noise (N·m).
    pub effort_noise: f64,
    /// Force noise (N).
    pub force_noise_n: f64,
    /// Peak contact force of a successful press or pick (N).
    pub contact_peak_n: f64,
    /// Peak contact force of a failed one (N).
    pub failed_contact_peak_n: f64,
    /// Noise of the tool-offset estimate (mm).
    pub tool_offset_noise_mm: f64,
}

/// Where a camera is mounted.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraMount {
    /// Fixed in the cell, looking at the structure (a third view).
    Fixed,
    /// On the gripper of the robot with this name, looking down.
    Wrist(String),
}

/// One camera of the cell (`docs/world-config.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraModel {
    /// Name: the topic `/camera/{name}/image` and the LeRobot feature `observation.images.{name}`.
    pub name: String,
    /// Where it is mounted.
    pub mount: CameraMount,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Frames per second.
    pub rate_hz: f64,
    /// Horizontal field of view (degrees).
    pub hfov_deg: f64,
    /// A fixed camera's distance from the structure's centre (m); absent: near enough that the
    /// design's bricks fill most of the frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_m: Option<f64>,
    /// A fixed camera's direction from the structure's centre, about the plate's z axis from its
    /// x axis (degrees, 0–360).
    #[serde(default)]
    pub azimuth_deg: f64,
    /// A fixed camera's height angle above the plate (degrees, 0–90).
    #[serde(default = "default_camera_elevation")]
    pub elevation_deg: f64,
}

fn default_camera_elevation() -> f64 {
    35.0
}

impl CameraModel {
    /// Checks the values a renderer needs; the error names the camera and the field.
    fn check(&self, i: usize) -> Result<(), String> {
        let at = |f: &str| format!("cameras[{i}] ({:?}).{f}", self.name);
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            return Err(format!("{}: a camera name is letters, digits, '_' and '-'", at("name")));
        }
        if !(8..=2048).contains(&self.width) || !(8..=2048).contains(&self.height) {
            return Err(format!("{}: {}×{} px; each side must be 8–2048", at("width"), self.width, self.height));
        }
        if !(self.rate_hz > 0.0 && self.rate_hz <= 120.0) {
            return Err(format!("{} = {}: must be above 0 and at most 120", at("rate_hz"), self.rate_hz));
        }
        if !(10.0..=150.0).contains(&self.hfov_deg) {
            return Err(format!("{} = {}: must be 10–150", at("hfov_deg"), self.hfov_deg));
        }
        if let Some(d) = self.distance_m.filter(|d| !(*d > 0.0 && *d <= 10.0)) {
            return Err(format!("{} = {d}: must be above 0 and at most 10", at("distance_m")));
        }
        if self.azimuth_deg > 360.0 || self.elevation_deg > 90.0 {
            return Err(format!("{}: azimuth 0–360 and elevation 0–90 degrees", at("azimuth_deg")));
        }
        Ok(())
    }
}

/// The world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// Always [`WORLD_FORMAT`].
    pub format: String,
    /// Always 1.
    pub version: u32,
    /// Joint state / wrench rate (Hz).
    pub signal_rate_hz: u32,
    /// Retries of a detected failure before the run aborts.
    pub max_retries: u32,
    /// Simulated wall-clock start of run 0 (ns since the epoch); run k starts k hours later
    /// ([`WorldConfig::run_start_ns`]).
    pub epoch_ns: u64,
    /// Seed of the world's persistent state (initial wear, initial calibration).
    pub world_seed: u64,
    /// Failure model.
    pub failure: FailureModel,
    /// Detection model.
    pub detection: DetectionModel,
    /// Calibration drift.
    pub calibration: CalibrationModel,
    /// Brick wear.
    pub wear: WearModel,
    /// Transit algorithms.
    pub transit: TransitModel,
    /// Signals.
    pub signals: SignalModel,
    /// The cell's cameras (none when a world file leaves them out).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<CameraModel>,
    /// Time to reset the cell after a failed attempt (s): clear the plate and restock the
    /// storage. Throughput counts it once per failed run; the simulator itself never waits.
    #[serde(default = "default_reset_s")]
    pub reset_s: f64,
}

/// A world file without `reset_s` gets the assumed reset ([`schema::plan::DEFAULT_RESET_S`]).
fn default_reset_s() -> f64 {
    schema::plan::DEFAULT_RESET_S
}

impl WorldConfig {
    /// Simulated wall-clock start of run `run_index` (ns since the epoch): [`RUN_SPACING_NS`] apart.
    pub fn run_start_ns(&self, run_index: u64) -> u64 {
        self.epoch_ns.saturating_add(run_index.saturating_mul(RUN_SPACING_NS))
    }

    /// The bundled default.
    pub fn default_world() -> WorldConfig {
        WorldConfig::parse("world.json (bundled)", DEFAULT_WORLD).expect("bundled world parses")
    }

    /// This world with every skill's failure rate at 0 (detection, calibration, wear counts and
    /// timing unchanged): a cell where nothing fails unless a caller turns one source back on.
    pub fn without_failures(&self) -> WorldConfig {
        let mut w = self.clone();
        let f = &mut w.failure;
        f.pick = PickModel { base: 0.0, per_use: 0.0 };
        f.place_down = PlaceDownModel { base: 0.0, per_mm_offset: 0.0, per_layer_unsupported: 0.0, ..f.place_down };
        f.place_up = PlaceUpModel { base: 0.0, per_mm_offset: 0.0 };
        f.support.base = 0.0;
        f.handover.base = 0.0;
        for a in [&mut w.transit.rrt_connect, &mut w.transit.bit_star] {
            a.free.p_fail = 0.0;
            a.cluttered.p_fail = 0.0;
        }
        w
    }

    /// This world without cameras (`--no-cameras`).
    pub fn without_cameras(&self) -> WorldConfig {
        WorldConfig { cameras: vec![], ..self.clone() }
    }

    /// Reads the world file at `path`, or the bundled default when `None`.
    pub fn load(path: Option<&std::path::Path>) -> Result<WorldConfig, WorldError> {
        match path {
            Some(p) => {
                let file = p.display().to_string();
                let text =
                    std::fs::read_to_string(p).map_err(|source| WorldError::Read { file: file.clone(), source })?;
                WorldConfig::parse(&file, &text)
            }
            None => Ok(WorldConfig::default_world()),
        }
    }

    /// Parses a world file; errors name the file and JSON path.
    pub fn parse(file: &str, text: &str) -> Result<WorldConfig, WorldError> {
        let bad = |message: String| WorldError::Invalid { file: file.to_string(), message };
        let de = &mut serde_json::Deserializer::from_str(text);
        let w: WorldConfig =
            serde_path_to_error::deserialize(de).map_err(|e| bad(format!("{}: {}", e.path(), e.inner())))?;
        if w.format != WORLD_FORMAT {
            return Err(bad(format!("format = {:?}: expected {WORLD_FORMAT:?}", w.format)));
        }
        if w.version != 1 {
            return Err(bad(format!("version = {}: this skillbase reads version 1", w.version)));
        }
        if w.signal_rate_hz == 0 || w.signal_rate_hz > 10_000 {
            return Err(bad(format!("signal_rate_hz = {}: must be 1–10000", w.signal_rate_hz)));
        }
        if w.epoch_ns > MAX_EPOCH_NS {
            return Err(bad(format!("epoch_ns = {}: must be at most {MAX_EPOCH_NS} (year 2200)", w.epoch_ns)));
        }
        let v = serde_json::to_value(&w).map_err(|e| bad(e.to_string()))?;
        check_ranges(&v, "").map_err(bad)?;
        for (i, c) in w.cameras.iter().enumerate() {
            c.check(i).map_err(bad)?;
            if w.cameras[..i].iter().any(|o| o.name == c.name) {
                return Err(bad(format!("cameras[{i}].name = {:?}: two cameras have this name", c.name)));
            }
        }
        Ok(w)
    }
}

/// The latest simulated epoch accepted (2200-01-01): run times stay far from `i64` nanoseconds' end.
const MAX_EPOCH_NS: u64 = 7_258_118_400_000_000_000;

/// Every number of a world file is a non-negative quantity; these keys are probabilities too.
fn is_probability(key: &str) -> bool {
    ["_tpr", "_fpr", "_check", "p_fail", "base", "collapse_per_step_after_defect"].iter().any(|s| key.ends_with(s))
}

/// Checks that every number under `v` is non-negative (JSON has no NaN or infinity), and every
/// probability at most 1; the error names the JSON path.
fn check_ranges(v: &serde_json::Value, path: &str) -> Result<(), String> {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                check_ranges(x, &p)?;
            }
            Ok(())
        }
        serde_json::Value::Array(a) => {
            a.iter().enumerate().try_for_each(|(i, x)| check_ranges(x, &format!("{path}[{i}]")))
        }
        serde_json::Value::Number(n) => match n.as_f64() {
            Some(x) if x < 0.0 => Err(format!("{path} = {x}: must be a number ≥ 0")),
            Some(x) if x > 1.0 && is_probability(path) => Err(format!("{path} = {x}: a probability, must be 0–1")),
            _ => Ok(()),
        },
        _ => Ok(()),
    }
}

/// Why a world file was not accepted.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The file could not be read.
    #[error("{file}: {source}")]
    Read {
        /// The world file.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a valid world configuration.
    #[error("{file}: {message}")]
    Invalid {
        /// The world file.
        file: String,
        /// What is wrong, with the JSON path.
        message: String,
    },
}

/// The context the hidden failure model of one attempt depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailureInputs<'a> {
    /// Atomic skill.
    pub skill: &'a str,
    /// Policy (transit algorithm).
    pub policy: &'a str,
    /// Transit near the structure at layer ≥ 3.
    pub cluttered: bool,
    /// Previous uses of the brick.
    pub brick_uses: u32,
    /// Uncorrected calibration offset (mm).
    pub offset_mm: f64,
    /// Target layer.
    pub layer: i64,
    /// The step is supported by the other arm.
    pub supported: bool,
}

impl WorldConfig {
    /// The hidden failure modes of one attempt with their probabilities (their sum, clamped to
    /// 0.95, is the attempt's failure probability). The simulator draws from exactly this.
    pub fn failure_modes(&self, x: &FailureInputs) -> Vec<(&'static str, f64)> {
        let f = &self.failure;
        match x.skill {
            skill::TRANSIT => vec![(failure::PLANNING_FAILED, self.motion(x.policy, x.cluttered).p_fail)],
            skill::PICK => {
                vec![(failure::GRASP_FAILED, f.pick.base), (failure::WORN_BRICK, f.pick.per_use * x.brick_uses as f64)]
            }
            skill::PLACE_DOWN => {
                let h = if x.supported {
                    0.0
                } else {
                    f.place_down.per_layer_unsupported * (x.layer - f.place_down.layer_free).max(0) as f64
                };
                vec![
                    (failure::PRESS_FAILED, f.place_down.base),
                    (failure::MISALIGNED, f.place_down.per_mm_offset * x.offset_mm),
                    (failure::UNSUPPORTED_DEFLECTION, h),
                ]
            }
            skill::PLACE_UP => {
                vec![
                    (failure::PRESS_FAILED, f.place_up.base),
                    (failure::MISALIGNED, f.place_up.per_mm_offset * x.offset_mm),
                ]
            }
            skill::SUPPORT_TOP | skill::SUPPORT_BOTTOM => vec![(failure::SUPPORT_SLIPPED, f.support.base)],
            skill::HANDOVER => vec![(failure::HANDOVER_DROPPED, f.handover.base)],
            _ => vec![],
        }
    }

    /// The motion planner model of a transit algorithm in a context.
    pub fn motion(&self, policy: &str, cluttered: bool) -> &MotionContext {
        let algo = if policy == policy::BIT_STAR { &self.transit.bit_star } else { &self.transit.rrt_connect };
        if cluttered {
            &algo.cluttered
        } else {
            &algo.free
        }
    }

    /// Expected bandit reward of a transit algorithm in a context: success probability − κ ·
    /// mean duration relative to nominal (the oracle the evaluators' bandit is measured against).
    pub fn transit_reward(&self, policy: &str, cluttered: bool, kappa: f64) -> f64 {
        let mc = self.motion(policy, cluttered);
        (1.0 - mc.p_fail) - kappa * mc.duration_factor
    }

    /// The hidden failure probability of one attempt.
    pub fn true_p_fail(&self, x: &FailureInputs) -> f64 {
        self.failure_modes(x).iter().map(|m| m.1).sum::<f64>().clamp(0.0, 0.95)
    }
}

#[cfg(test)]
mod tests {
    use super::{WorldConfig, DEFAULT_WORLD};

    /// The harsher worlds the closed loop's notes are measured on stay loadable.
    #[test]
    fn the_bench_worlds_load() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/worlds");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            let w = WorldConfig::load(Some(&p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert!(w.cameras.is_empty() && w.reset_s > 0.0, "{}", p.display());
            n += 1;
        }
        assert_eq!(n, 2);
    }

    /// Out-of-range values used to go in and surface as odd runs (or an overflow of the run
    /// clock); each is an error naming its JSON path.
    #[test]
    fn out_of_range_world_values_are_errors_naming_their_path() {
        for (from, to, path) in [
            ("\"perception_tpr\": 0.9", "\"perception_tpr\": 1.5", "detection.perception_tpr"),
            ("\"repair_s\": 30", "\"repair_s\": -1", "detection.repair_s"),
            ("\"initial_sigma_mm\": 0.8", "\"initial_sigma_mm\": -0.8", "calibration.initial_sigma_mm"),
            ("\"epoch_ns\": 1767225600000000000", "\"epoch_ns\": 18446744073709551615", "epoch_ns"),
        ] {
            assert!(DEFAULT_WORLD.contains(from), "{from}");
            let e = WorldConfig::parse("w.json", &DEFAULT_WORLD.replace(from, to)).unwrap_err().to_string();
            assert!(e.contains("w.json") && e.contains(path), "{e}");
        }
        assert!(WorldConfig::parse("w.json", DEFAULT_WORLD).is_ok());
    }
}

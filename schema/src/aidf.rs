//! Importer for AIDF configuration files (the Skill Graph paper's reference code).
//!
//! Reads `skillgraph.json` (robots, skills with default parameters, meta skills, calibration file
//! references), `assembly_tasks/*.json`, `env_setup/*.json`, `lego_library.json`,
//! `plate_calibration.json` and the DH/base text files. Applies AIDF's defaults to the fields
//! older designs omit, models `b{type}_station{k}` dispensers, and reports every problem with the
//! file, JSON path and value.

use crate::cell::{parse_dh, parse_transform, Cell, RobotModel};
use crate::design::{
    parse_brick_name, AssemblyStep, AssemblyTask, Design, EnvSetup, Manipulation, PressPose, Station, StorageBrick,
    SupportPose,
};
use crate::diag::{index_segment, key_segment, Diagnostics};
use crate::format::{validate_cell, validate_design, validate_graph, DesignPaths};
use crate::graph::{MetaKind, MetaSkill, MetaStep, Nouns, ObjectType, Policy, Robot, Skill, SkillGraph, ROLE_NAMES};
use crate::jv::{as_float, short, Obj};
use crate::lego::{BrickType, LegoLibrary, Plate};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Display name of a path for diagnostics: the path as the user gave it.
pub fn display(path: &Path) -> String {
    path.display().to_string()
}

/// Reads and parses a JSON file, recording an error naming the file on failure.
pub fn read_json(path: &Path, diags: &mut Diagnostics) -> Option<Value> {
    let name = display(path);
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) => {
            diags.error(&name, "", "", format!("cannot read: {e}"));
            return None;
        }
    };
    match serde_json::from_str(&text) {
        Ok(v) => Some(v),
        Err(e) => {
            diags.error(&name, "", "", format!("invalid JSON at line {} column {}: {e}", e.line(), e.column()));
            None
        }
    }
}

/// Parses `lego_library.json`.
pub fn parse_lego_library(file: &str, v: &Value, diags: &mut Diagnostics) -> LegoLibrary {
    let source =
        Path::new(file).file_name().map(|f| f.to_string_lossy().to_string()).unwrap_or_else(|| file.to_string());
    let mut lib = LegoLibrary { types: Default::default(), source };
    let Some(root) = Obj::new(file, String::new(), v, diags) else {
        return lib;
    };
    for (k, entry) in root.map {
        let path = key_segment("", k);
        let Ok(id) = k.trim().parse::<u32>() else {
            diags.error(file, &path, "", "brick type keys must be integers");
            continue;
        };
        let Some(o) = Obj::new(file, path.clone(), entry, diags) else {
            continue;
        };
        let h = o.int("height", None, diags);
        let w = o.int("width", None, diags);
        let inv = o.int("inventory", Some(0), diags).unwrap_or(0);
        let weight = o.float("weight", Some(0.0), diags).unwrap_or(0.0);
        if let (Some(h), Some(w)) = (h, w) {
            if h < 1 || w < 1 {
                diags.error(file, &o.field_path("height"), format!("{h}x{w}"), "brick dimensions must be ≥ 1 stud");
                continue;
            }
            lib.types
                .insert(id, BrickType { id, height: h as u32, width: w as u32, inventory: inv.max(0) as u64, weight });
        }
    }
    lib
}

/// Parses `plate_calibration.json`.
pub fn parse_plates(file: &str, v: &Value, diags: &mut Diagnostics) -> Vec<Plate> {
    let mut plates = vec![];
    let Some(root) = Obj::new(file, String::new(), v, diags) else {
        return plates;
    };
    for (k, entry) in root.map {
        let Some(o) = Obj::new(file, key_segment("", k), entry, diags) else {
            continue;
        };
        let f = |key: &str, d: Option<f64>, diags: &mut Diagnostics| o.float(key, d, diags).unwrap_or(0.0);
        let xyz = [f("x", None, diags), f("y", None, diags), f("z", None, diags)];
        let rpy = [f("roll", Some(0.0), diags), f("pitch", Some(0.0), diags), f("yaw", Some(0.0), diags)];
        let width = o.int("width", Some(48), diags).unwrap_or(48).max(1) as u32;
        let height = o.int("height", Some(48), diags).unwrap_or(48).max(1) as u32;
        plates.push(Plate { name: k.clone(), xyz, rpy, width, height });
    }
    plates
}

/// Parses an AIDF assembly task; step keys are 1-based integers, sorted numerically.
pub fn parse_task(file: &str, name: &str, v: &Value, diags: &mut Diagnostics) -> AssemblyTask {
    let mut steps = vec![];
    if let Some(root) = Obj::new(file, String::new(), v, diags) {
        for (k, entry) in root.map {
            let path = key_segment("", k);
            let Ok(index) = k.trim().parse::<u32>() else {
                diags.error(file, &path, "", "step keys must be integers (\"1\", \"2\", …)");
                continue;
            };
            let Some(o) = Obj::new(file, path, entry, diags) else {
                continue;
            };
            let (bid, x, y, z) = (
                o.int("brick_id", None, diags),
                o.int("x", None, diags),
                o.int("y", None, diags),
                o.int("z", None, diags),
            );
            let ori = o.int("ori", Some(0), diags).unwrap_or(0);
            let mt = o.int("manipulate_type", Some(0), diags).unwrap_or(0);
            let manipulation = match mt {
                0 => Manipulation::PlaceTop,
                1 => Manipulation::HandoverPlaceUp,
                other => {
                    diags.error(
                        file,
                        &o.field_path("manipulate_type"),
                        other,
                        "manipulate_type must be 0 (place from top) or 1 (handover + place-up)",
                    );
                    Manipulation::PlaceTop
                }
            };
            let (Some(bid), Some(x), Some(y), Some(z)) = (bid, x, y, z) else {
                continue;
            };
            // AIDF: no support when any of support_x/y/z is -1; missing or null fields mean no support.
            let sx = o.int("support_x", Some(-1), diags).unwrap_or(-1);
            let sy = o.int("support_y", Some(-1), diags).unwrap_or(-1);
            let sz = o.int("support_z", Some(-1), diags).unwrap_or(-1);
            let so = o.int("support_ori", Some(0), diags).unwrap_or(0);
            let support = if sx == -1 || sy == -1 || sz == -1 || o.get("support_x").is_none() {
                None
            } else {
                Some(SupportPose { x: sx, y: sy, z: sz, ori: so.clamp(0, 255) as u8 })
            };
            let press = PressPose {
                x: o.int("press_x", Some(x), diags).unwrap_or(x),
                y: o.int("press_y", Some(y), diags).unwrap_or(y),
                z: o.int("press_z", Some(z + 1), diags).unwrap_or(z + 1),
                ori: o.int("press_ori", Some(ori), diags).unwrap_or(ori).clamp(0, 255) as u8,
                side: o.int("press_side", Some(1), diags).unwrap_or(1).clamp(0, 255) as u8,
                offset: o.int("press_offset", Some(0), diags).unwrap_or(0),
            };
            let attack_dir = o.int("attack_dir", Some(0), diags).unwrap_or(0).clamp(-128, 127) as i8;
            let brick_seq = o.int("brick_seq", Some(0), diags).filter(|s| *s > 0).map(|s| s as u32);
            steps.push(AssemblyStep {
                index,
                brick_type: bid.max(0) as u32,
                x,
                y,
                z,
                ori: ori.clamp(0, 255) as u8,
                press,
                manipulation,
                attack_dir,
                support,
                brick_seq,
            });
        }
    }
    steps.sort_by_key(|s| s.index);
    for (i, w) in steps.windows(2).enumerate() {
        if w[1].index != w[0].index + 1 {
            diags.warn(
                file,
                &key_segment("", &w[1].index.to_string()),
                "",
                format!("step numbers jump from {} to {} (position {})", w[0].index, w[1].index, i + 2),
            );
        }
    }
    AssemblyTask { name: name.to_string(), steps }
}

/// Parses an AIDF env setup: `b{type}_{k}` bricks and `b{type}_station{k}` dispensers.
pub fn parse_env(file: &str, v: &Value, library: &LegoLibrary, diags: &mut Diagnostics) -> EnvSetup {
    let mut env = EnvSetup::default();
    let Some(root) = Obj::new(file, String::new(), v, diags) else {
        return env;
    };
    for (k, entry) in root.map {
        let path = key_segment("", k);
        let Some(o) = Obj::new(file, path.clone(), entry, diags) else {
            continue;
        };
        let Some((ty, inst)) = parse_brick_name(k) else {
            diags.error(file, &path, "", "expected a brick name b{type}_{k} or a station name b{type}_station{k}");
            continue;
        };
        let (Some(x), Some(y)) = (o.int("x", None, diags), o.int("y", None, diags)) else {
            continue;
        };
        let z = o.int("z", Some(1), diags).unwrap_or(1);
        let ori = o.int("ori", Some(0), diags).unwrap_or(0).clamp(0, 255) as u8;
        match inst {
            Some(_) => {
                let fixed = o.bool("fixed", false, diags);
                env.bricks.push(StorageBrick { name: k.clone(), brick_type: ty, x, y, z, ori, fixed });
            }
            None => {
                let capacity = library.get(ty).map(|b| b.inventory).unwrap_or(0);
                env.stations.push(Station { name: k.clone(), brick_type: ty, x, y, z, ori, capacity });
            }
        }
    }
    env
}

/// Validates an AIDF design with AIDF-style paths (`"7".brick_id`, `"b2_3".x`).
pub fn validate_aidf_design(
    task_file: &str,
    env_file: &str,
    d: &Design,
    library: &LegoLibrary,
    diags: &mut Diagnostics,
) {
    let steps: Vec<String> = d.task.steps.iter().map(|s| s.index.to_string()).collect();
    let bricks: Vec<String> = d.env.bricks.iter().map(|b| b.name.clone()).collect();
    let stations: Vec<String> = d.env.stations.iter().map(|b| b.name.clone()).collect();
    let paths = DesignPaths {
        step: &|i, f| key_segment(&key_segment("", &steps[i]), f),
        storage: &|i, f| key_segment(&key_segment("", &bricks[i]), f),
        station: &|i, f| key_segment(&key_segment("", &stations[i]), f),
        brick_field: "brick_id",
    };
    validate_design(task_file, env_file, d, library, &paths, diags);
}

/// Where an AIDF tree lives and how to resolve its file references.
#[derive(Debug, Clone)]
pub struct AidfTree {
    /// The project root (`$AIDF_PROJECT_ROOT`).
    pub root: PathBuf,
    /// Directory of `skillgraph.json` (normally `root/config/lego_tasks`).
    pub lego_tasks: PathBuf,
}

impl AidfTree {
    /// The tree of an AIDF checkout at `root`: `root/config/lego_tasks/skillgraph.json`, or a flat
    /// copy with `skillgraph.json` in `root` itself.
    pub fn from_root(root: &Path) -> Self {
        let nested = root.join("config").join("lego_tasks");
        let flat = !nested.join("skillgraph.json").is_file() && root.join("skillgraph.json").is_file();
        AidfTree { root: root.to_path_buf(), lego_tasks: if flat { root.to_path_buf() } else { nested } }
    }

    /// The tree containing the given `skillgraph.json`: its root is inferred from a
    /// `…/config/lego_tasks/` location, else the file's own directory (flat layout).
    pub fn from_skillgraph(path: &Path, root: Option<&Path>) -> Self {
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
        let inferred = if dir.ends_with("config/lego_tasks") {
            dir.parent().and_then(Path::parent).map(Path::to_path_buf)
        } else {
            None
        };
        AidfTree { root: root.map(Path::to_path_buf).or(inferred).unwrap_or_else(|| dir.clone()), lego_tasks: dir }
    }

    /// Resolves a reference from `skillgraph.json`: expands `${AIDF_PROJECT_ROOT}`, then tries the
    /// root, the `lego_tasks` directory, and the `lego_tasks` directory with the
    /// `config/lego_tasks/` prefix removed (flat copies). Returns the first that exists, or the
    /// root-relative candidate.
    pub fn resolve(&self, reference: &str) -> PathBuf {
        let root = self.root.to_string_lossy();
        let expanded = reference.replace("${AIDF_PROJECT_ROOT}", &root).replace("$AIDF_PROJECT_ROOT", &root);
        let p = PathBuf::from(&expanded);
        if p.is_absolute() {
            return p;
        }
        let rel = expanded.trim_start_matches("./");
        let stripped = rel.strip_prefix("config/lego_tasks/").unwrap_or(rel);
        let candidates = [self.root.join(rel), self.lego_tasks.join(rel), self.lego_tasks.join(stripped)];
        candidates.iter().find(|c| c.exists()).cloned().unwrap_or_else(|| candidates[0].clone())
    }

    /// `assembly_tasks/NAME.json` in this tree.
    pub fn task_path(&self, name: &str) -> PathBuf {
        self.lego_tasks.join("assembly_tasks").join(format!("{name}.json"))
    }

    /// `env_setup/env_setup_NAME.json` in this tree; if absent and exactly one
    /// `env_setup_NAME_*.json` exists, that one (with a warning).
    pub fn env_path(&self, name: &str, file_for_diag: &str, diags: &mut Diagnostics) -> PathBuf {
        let dir = self.lego_tasks.join("env_setup");
        let exact = dir.join(format!("env_setup_{name}.json"));
        if exact.exists() {
            return exact;
        }
        let prefix = format!("env_setup_{name}_");
        let mut found: Vec<PathBuf> = std::fs::read_dir(&dir)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                p.file_name().and_then(|f| f.to_str()).is_some_and(|f| f.starts_with(&prefix) && f.ends_with(".json"))
            })
            .collect();
        found.sort();
        if found.len() == 1 {
            diags.warn(
                file_for_diag,
                "",
                "",
                format!("{} does not exist; using {}", display(&exact), display(&found[0])),
            );
            return found.remove(0);
        }
        exact
    }
}

/// Result of importing an AIDF tree.
#[derive(Debug, Clone)]
pub struct AidfImport {
    /// The skill graph.
    pub graph: SkillGraph,
    /// The cell (robots, plates, library).
    pub cell: Cell,
    /// The design (the skill graph's own task, or the one asked for).
    pub design: Option<Design>,
}

/// Imports `skillgraph.json` and everything it references. `design` swaps in
/// `assembly_tasks/NAME.json` + `env_setup/env_setup_NAME.json` from the same tree.
/// `vocabulary` supplies verbs, conditions and policies for known skill names.
///
/// One pass over an AIDF tree's files in the order they depend on each other (skill graph, cell,
/// robots, design), each problem reported where it is found: long, but read top to bottom.
#[allow(clippy::too_many_lines)]
pub fn import(
    skillgraph: &Path,
    tree: &AidfTree,
    design: Option<&str>,
    vocabulary: &SkillGraph,
    diags: &mut Diagnostics,
) -> Option<AidfImport> {
    let file = display(skillgraph);
    let v = read_json(skillgraph, diags)?;
    let root = Obj::new(&file, String::new(), &v, diags)?;

    // robots
    let mut robots = vec![];
    if let Some(r) = root.obj("robots", true, diags) {
        let names: Vec<String> = r
            .array("names", true, diags)
            .into_iter()
            .flatten()
            .map(|n| n.as_str().unwrap_or_default().to_string())
            .collect();
        let n = r.int("numRobot", Some(names.len() as i64), diags).unwrap_or(0) as usize;
        if n != names.len() {
            diags.error(&file, &r.field_path("numRobot"), n, format!("but robots.names lists {}", names.len()));
        }
        let strs = |key: &str, diags: &mut Diagnostics| -> Vec<String> {
            r.array(key, false, diags)
                .into_iter()
                .flatten()
                .map(|x| x.as_str().unwrap_or_default().to_string())
                .collect()
        };
        let types = strs("type", diags);
        let grippers = strs("gripperTypes", diags);
        let sensors = strs("sensorTypes", diags);
        let homes = r.array("homePoses", false, diags).cloned().unwrap_or_default();
        for (i, name) in names.iter().enumerate() {
            let home: Vec<f64> = homes
                .get(i)
                .and_then(Value::as_array)
                .map(|a| a.iter().filter_map(as_float).collect())
                .unwrap_or_default();
            robots.push(Robot {
                name: name.clone(),
                robot_type: types.get(i).cloned().unwrap_or_else(|| "gp4".into()),
                gripper: grippers.get(i).cloned().unwrap_or_else(|| "lego".into()),
                sensors: sensors.get(i).cloned().into_iter().collect(),
                home_deg: home,
            });
        }
    }

    // skills per robot type
    let mut skills: Vec<Skill> = vec![];
    if let Some(s) = root.obj("skills", true, diags) {
        for (rtype, per) in s.map {
            let Some(per) = Obj::new(&file, key_segment("skills", rtype), per, diags) else {
                continue;
            };
            for (name, def) in per.map {
                let path = key_segment(&per.path, name);
                let params = def.get("default_params").and_then(Value::as_object).cloned().unwrap_or_default();
                if let Some(existing) = skills.iter_mut().find(|k| &k.name == name) {
                    if !existing.nouns.robot_types.contains(rtype) {
                        existing.nouns.robot_types.push(rtype.clone());
                    }
                    continue;
                }
                let skill = match vocabulary.skill(name) {
                    Some(known) => {
                        let mut k = known.clone();
                        k.nouns.robot_types = vec![rtype.clone()];
                        // AIDF parameters override the vocabulary's defaults for every policy.
                        for p in &mut k.policies {
                            for (pk, pv) in &params {
                                p.params.insert(pk.clone(), pv.clone());
                            }
                        }
                        k
                    }
                    None => {
                        diags.warn(
                            &file,
                            &path,
                            "",
                            "skill not in skillbase's vocabulary: imported without pre/post-conditions",
                        );
                        Skill {
                            name: name.clone(),
                            verb: name.to_ascii_lowercase(),
                            nouns: Nouns { robot_types: vec![rtype.clone()], grippers: vec![], objects: vec![] },
                            policies: vec![Policy { id: "default".into(), params }],
                            pre: vec![],
                            post: vec![],
                            evaluator: "beta_binomial".into(),
                            perception: false,
                        }
                    }
                };
                skills.push(skill);
            }
        }
    }
    // Perception skills are part of skillbase's vocabulary even when AIDF does not list them.
    for k in vocabulary.skills.iter().filter(|k| k.perception) {
        if !skills.iter().any(|s| s.name == k.name) {
            skills.push(k.clone());
        }
    }

    // meta skills: first collect them raw (a step may name another meta skill), then flatten
    struct RawMeta {
        name: String,
        path: String,
        kind: MetaKind,
        n: usize,
        steps: Vec<(String, usize, String)>,
    }
    let mut raws: Vec<RawMeta> = vec![];
    if let Some(m) = root.obj("metaskills", false, diags) {
        for (rtype, per) in m.map {
            let Some(per) = Obj::new(&file, key_segment("metaskills", rtype), per, diags) else {
                continue;
            };
            for (name, def) in per.map {
                let Some(o) = Obj::new(&file, key_segment(&per.path, name), def, diags) else {
                    continue;
                };
                if raws.iter().any(|x| &x.name == name) {
                    continue;
                }
                let kind = match o.string("type", false, diags).as_deref() {
                    Some("spatial") => MetaKind::Spatial,
                    Some("functional") => MetaKind::Functional,
                    _ => MetaKind::Temporal,
                };
                let n = o.int("numRobot", Some(1), diags).unwrap_or(1).max(1) as usize;
                let atoms: Vec<Value> = o.array("atomicSkills", true, diags).cloned().unwrap_or_default();
                let ids: Vec<Value> = o.array("robotId", true, diags).cloned().unwrap_or_default();
                if ids.len() < atoms.len() {
                    diags.error(
                        &file,
                        &o.field_path("robotId"),
                        ids.len(),
                        format!("robotId must have one entry per atomic skill ({})", atoms.len()),
                    );
                } else if ids.len() > atoms.len() {
                    diags.warn(
                        &file,
                        &o.field_path("robotId"),
                        ids.len(),
                        format!("more entries than atomicSkills ({}); the extra ones are ignored", atoms.len()),
                    );
                }
                let mut steps = vec![];
                for (k, a) in atoms.iter().enumerate() {
                    let path = index_segment(&o.field_path("atomicSkills"), k);
                    let Some(sk) = a.as_str() else {
                        diags.error(&file, &path, short(a), "expected a skill name");
                        continue;
                    };
                    let role = ids.get(k).and_then(crate::jv::as_int).unwrap_or(0);
                    if role < 0 || role as usize >= n {
                        diags.error(
                            &file,
                            &index_segment(&o.field_path("robotId"), k),
                            role,
                            format!("robot role out of range for numRobot {n}"),
                        );
                        continue;
                    }
                    steps.push((sk.to_string(), role as usize, path));
                }
                raws.push(RawMeta { name: name.clone(), path: o.path.clone(), kind, n, steps });
            }
        }
    }
    // Flattens a meta skill's steps, expanding nested meta skills (role k of the nested skill is
    // played by outer role (role + k) mod n).
    fn flatten(
        i: usize,
        raws: &[RawMeta],
        skills: &[Skill],
        stack: &mut Vec<usize>,
        file: &str,
        diags: &mut Diagnostics,
    ) -> Option<Vec<MetaStep>> {
        if stack.contains(&i) {
            diags.error(file, &raws[i].path, "", format!("meta skill {} contains itself", raws[i].name));
            return None;
        }
        stack.push(i);
        let mut out = vec![];
        let mut ok = true;
        for (sk, role, path) in &raws[i].steps {
            if skills.iter().any(|s| &s.name == sk) {
                out.push(MetaStep { skill: sk.clone(), role: *role });
            } else if let Some(j) = raws.iter().position(|r| &r.name == sk) {
                match flatten(j, raws, skills, stack, file, diags) {
                    Some(inner) => out.extend(
                        inner.into_iter().map(|st| MetaStep { skill: st.skill, role: (role + st.role) % raws[i].n }),
                    ),
                    None => ok = false,
                }
            } else {
                diags.error(
                    file,
                    path,
                    format!("{sk:?}"),
                    "no such skill in \"skills\" or meta skill in \"metaskills\"",
                );
                ok = false;
            }
        }
        stack.pop();
        ok.then_some(out)
    }
    let mut metas = vec![];
    for i in 0..raws.len() {
        let mut flat_diags = Diagnostics::new();
        let steps = flatten(i, &raws, &skills, &mut vec![], &file, &mut flat_diags);
        // report each problem once (nested skills are visited from every parent)
        for d in flat_diags.items {
            if !diags.items.contains(&d) {
                diags.items.push(d);
            }
        }
        let Some(steps) = steps else { continue };
        let roles = (0..raws[i].n)
            .map(|k| ROLE_NAMES.get(k).map(|s| s.to_string()).unwrap_or_else(|| format!("role{k}")))
            .collect();
        metas.push(MetaSkill {
            name: raws[i].name.clone(),
            kind: raws[i].kind,
            roles,
            steps,
            pre: vec![],
            post: vec![],
        });
    }
    let gname = root
        .obj("environment", false, diags)
        .and_then(|e| e.string("name", false, diags))
        .unwrap_or_else(|| "aidf".into());
    let mut graph = SkillGraph {
        name: gname,
        robots,
        objects: vec![ObjectType { name: "lego_brick".into(), description: "LEGO brick".into() }],
        skills,
        meta_skills: metas,
    };
    validate_graph(&file, &mut graph, diags);

    // cell: calibration, library
    let env = root.obj("environment", true, diags);
    let mut cell =
        Cell { robots: vec![], plates: vec![], library: LegoLibrary::default(), world_base: crate::lego::IDENTITY };
    let mut env_ref = None;
    if let Some(env) = &env {
        if let Some(lib_ref) = env.string("lego_library", true, diags) {
            let p = tree.resolve(&lib_ref);
            if let Some(v) = read_json(&p, diags) {
                cell.library = parse_lego_library(&display(&p), &v, diags);
            }
        }
        env_ref = env.string("object_library", false, diags);
        if let Some(cal) = env.obj("calibration", true, diags) {
            if let Some(w) = cal.string("world", false, diags) {
                let p = tree.resolve(&w);
                match std::fs::read_to_string(&p)
                    .map_err(|e| e.to_string())
                    .and_then(|t| parse_transform(&t).map_err(|e| e.to_string()))
                {
                    Ok(t) => cell.world_base = t,
                    Err(e) => diags.error(&display(&p), "", "", e),
                }
            }
            if let Some(pl) = cal.string("plate", true, diags) {
                let p = tree.resolve(&pl);
                if let Some(v) = read_json(&p, diags) {
                    cell.plates = parse_plates(&display(&p), &v, diags);
                }
            }
            for (i, robot) in graph.robots.iter().enumerate() {
                let key = format!("r{}", i + 1);
                let Some(r) = cal.obj(&key, true, diags) else {
                    continue;
                };
                let mut model = RobotModel {
                    name: robot.name.clone(),
                    dh: vec![],
                    tools: Default::default(),
                    base: crate::lego::IDENTITY,
                    joint_limits_deg: vec![],
                    max_speed_deg_s: vec![],
                };
                for (k, val) in r.map {
                    let Some(reference) = val.as_str() else {
                        diags.error(&file, &r.field_path(k), short(val), "expected a file path");
                        continue;
                    };
                    let p = tree.resolve(reference);
                    let text = match std::fs::read_to_string(&p) {
                        Ok(t) => t,
                        Err(e) => {
                            diags.error(
                                &file,
                                &r.field_path(k),
                                format!("{reference:?}"),
                                format!("cannot read {}: {e}", display(&p)),
                            );
                            continue;
                        }
                    };
                    if k == "robot_base" {
                        match parse_transform(&text) {
                            Ok(t) => model.base = t,
                            Err(e) => diags.error(&display(&p), "", "", e.to_string()),
                        }
                    } else if k == "DH" {
                        match parse_dh(&text) {
                            Ok(t) => model.dh = t,
                            Err(e) => diags.error(&display(&p), "", "", e.to_string()),
                        }
                    } else if let Some(tool) = k.strip_prefix("DH_") {
                        match parse_dh(&text) {
                            Ok(t) => {
                                model.tools.insert(tool.to_string(), t);
                            }
                            Err(e) => diags.error(&display(&p), "", "", e.to_string()),
                        }
                    }
                }
                if model.dh.is_empty() {
                    diags.error(&file, &r.field_path("DH"), "", "no DH table for this robot");
                }
                cell.robots.push(model);
            }
        }
    }
    if !diags.has_errors() {
        validate_cell(&file, &graph, &cell, "environment.calibration.", diags);
    }

    // design
    let (task_path, env_path, dname) = match design {
        Some(name) => (tree.task_path(name), tree.env_path(name, &file, diags), name.to_string()),
        None => {
            let t = root.obj("tasks", false, diags).and_then(|t| t.string("assembly_seq", false, diags));
            match (t, env_ref) {
                (Some(t), Some(e)) => {
                    let tp = tree.resolve(&t);
                    let name = tp.file_stem().and_then(|s| s.to_str()).unwrap_or("design").to_string();
                    (tp, tree.resolve(&e), name)
                }
                _ => return Some(AidfImport { graph, cell, design: None }),
            }
        }
    };
    let design = load_design_files(&task_path, &env_path, &dname, &cell.library, diags);
    Some(AidfImport { graph, cell, design })
}

/// Loads and validates an AIDF task + env setup pair.
pub fn load_design_files(
    task_path: &Path,
    env_path: &Path,
    name: &str,
    library: &LegoLibrary,
    diags: &mut Diagnostics,
) -> Option<Design> {
    let tv = read_json(task_path, diags);
    let ev = read_json(env_path, diags);
    let (tf, ef) = (display(task_path), display(env_path));
    let task = parse_task(&tf, name, &tv?, diags);
    let env = parse_env(&ef, &ev?, library, diags);
    let d = Design { name: name.to_string(), description: format!("AIDF design {name}"), task, env };
    validate_aidf_design(&tf, &ef, &d, library, diags);
    Some(d)
}

//! The project's own file formats (JSON): `skillbase.skillgraph` v1 and `skillbase.design` v1,
//! documented in `docs/skill-graph-format.md`, plus the bundled defaults.

use crate::cell::{Cell, DhRow, RobotModel};
use crate::condition::Condition;
use crate::design::{
    parse_brick_name, AssemblyStep, AssemblyTask, Design, EnvSetup, Manipulation, PressPose, Station, StorageBrick,
    SupportPose,
};
use crate::diag::{index_segment, key_segment, Diagnostics};
use crate::graph::{MetaKind, MetaSkill, MetaStep, Nouns, ObjectType, Policy, Robot, Skill, SkillGraph};
use crate::jv::{short, Obj};
use crate::lego::{footprint, BrickType, LegoLibrary, Plate, Transform, PLATE_STUDS};
use serde::Deserialize;
use serde_json::Value;

/// `format` tag of a skill graph file.
pub const SKILLGRAPH_FORMAT: &str = "skillbase.skillgraph";
/// `format` tag of a design file.
pub const DESIGN_FORMAT: &str = "skillbase.design";
/// The only version of both formats so far.
pub const FORMAT_VERSION: u64 = 1;

/// The bundled default skill graph (two GP4 arms, LEGO tools).
pub const BUNDLED_GRAPH: (&str, &str) =
    ("lego_dual_gp4.skillgraph.json", include_str!("../data/lego_dual_gp4.skillgraph.json"));

/// The bundled designs: (file name, contents).
pub const BUNDLED_DESIGNS: &[(&str, &str)] = &[
    ("tower.design.json", include_str!("../data/designs/tower.design.json")),
    ("overhang.design.json", include_str!("../data/designs/overhang.design.json")),
    ("hanger.design.json", include_str!("../data/designs/hanger.design.json")),
];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGraph {
    format: String,
    version: u64,
    name: String,
    #[serde(default)]
    #[allow(dead_code)]
    description: String,
    robots: Vec<Robot>,
    #[serde(default)]
    objects: Vec<ObjectType>,
    skills: Vec<RawSkill>,
    #[serde(default)]
    meta_skills: Vec<RawMeta>,
    cell: Option<RawCell>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSkill {
    name: String,
    verb: String,
    #[serde(default)]
    nouns: Nouns,
    policies: Vec<Policy>,
    #[serde(default)]
    pre: Vec<String>,
    #[serde(default)]
    post: Vec<String>,
    #[serde(default)]
    evaluator: Option<String>,
    #[serde(default)]
    perception: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMeta {
    name: String,
    #[serde(default)]
    kind: MetaKind,
    roles: Vec<String>,
    steps: Vec<MetaStep>,
    #[serde(default)]
    pre: Vec<String>,
    #[serde(default)]
    post: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCell {
    #[serde(default = "ident")]
    world_base: Transform,
    robots: Vec<RawRobotModel>,
    plates: Vec<Plate>,
    library: Vec<BrickType>,
}

fn ident() -> Transform {
    crate::lego::IDENTITY
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobotModel {
    name: String,
    dh: Vec<[f64; 4]>,
    #[serde(default)]
    tools: std::collections::BTreeMap<String, Vec<[f64; 4]>>,
    base: Transform,
    #[serde(default)]
    joint_limits_deg: Vec<[f64; 2]>,
    #[serde(default)]
    max_speed_deg_s: Vec<f64>,
}

fn dh_rows(rows: &[[f64; 4]]) -> Vec<DhRow> {
    rows.iter().map(|r| DhRow { theta: r[0], d: r[1], a: r[2], alpha: r[3] }).collect()
}

/// Parses a `skillbase.skillgraph` file. Returns the graph and its cell (if the file has one).
pub fn parse_skillgraph(file: &str, text: &str, diags: &mut Diagnostics) -> Option<(SkillGraph, Option<Cell>)> {
    let de = &mut serde_json::Deserializer::from_str(text);
    let raw: RawGraph = match serde_path_to_error::deserialize(de) {
        Ok(r) => r,
        Err(e) => {
            let path = e.path().to_string();
            let path = if path == "." { String::new() } else { path };
            diags.error(file, &path, "", e.into_inner().to_string());
            return None;
        }
    };
    if raw.format != SKILLGRAPH_FORMAT {
        diags.error(file, "format", format!("{:?}", raw.format), format!("expected {SKILLGRAPH_FORMAT:?}"));
    }
    if raw.version != FORMAT_VERSION {
        diags.error(
            file,
            "version",
            raw.version,
            format!("unsupported version (this skillbase reads version {FORMAT_VERSION})"),
        );
    }
    let mut skills = vec![];
    for (i, s) in raw.skills.into_iter().enumerate() {
        let base = index_segment("skills", i);
        let conds = |list: Vec<String>, field: &str, diags: &mut Diagnostics| -> Vec<Condition> {
            let mut out = vec![];
            for (j, c) in list.into_iter().enumerate() {
                match Condition::parse(&c) {
                    Ok(c) => out.push(c),
                    Err(e) => diags.error(
                        file,
                        &index_segment(&key_segment(&base, field), j),
                        format!("{c:?}"),
                        e.to_string(),
                    ),
                }
            }
            out
        };
        let pre = conds(s.pre, "pre", diags);
        let post = conds(s.post, "post", diags);
        if s.policies.is_empty() {
            diags.error(file, &key_segment(&base, "policies"), "[]", "a skill needs at least one policy");
        }
        skills.push(Skill {
            name: s.name,
            verb: s.verb,
            nouns: s.nouns,
            policies: s.policies,
            pre,
            post,
            evaluator: s.evaluator.unwrap_or_else(|| "beta_binomial".into()),
            perception: s.perception,
        });
    }
    let mut metas = vec![];
    for (i, m) in raw.meta_skills.into_iter().enumerate() {
        let base = index_segment("meta_skills", i);
        let mut parse_list = |list: Vec<String>, field: &str| -> Vec<Condition> {
            list.into_iter()
                .enumerate()
                .filter_map(|(j, c)| match Condition::parse(&c) {
                    Ok(c) => Some(c),
                    Err(e) => {
                        diags.error(
                            file,
                            &index_segment(&key_segment(&base, field), j),
                            format!("{c:?}"),
                            e.to_string(),
                        );
                        None
                    }
                })
                .collect()
        };
        let pre = parse_list(m.pre, "pre");
        let post = parse_list(m.post, "post");
        metas.push(MetaSkill { name: m.name, kind: m.kind, roles: m.roles, steps: m.steps, pre, post });
    }
    let mut graph = SkillGraph { name: raw.name, robots: raw.robots, objects: raw.objects, skills, meta_skills: metas };
    validate_graph(file, &mut graph, diags);
    let cell = raw.cell.map(|c| Cell {
        world_base: c.world_base,
        robots: c
            .robots
            .into_iter()
            .map(|r| RobotModel {
                name: r.name,
                dh: dh_rows(&r.dh),
                tools: r.tools.iter().map(|(k, v)| (k.clone(), dh_rows(v))).collect(),
                base: r.base,
                joint_limits_deg: r.joint_limits_deg,
                max_speed_deg_s: r.max_speed_deg_s,
            })
            .collect(),
        plates: c.plates,
        library: LegoLibrary {
            types: c.library.into_iter().map(|b| (b.id, b)).collect(),
            source: format!("the brick library of {file}"),
        },
    });
    if let Some(cell) = &cell {
        validate_cell(file, &graph, cell, "cell.", diags);
    }
    Some((graph, cell))
}

/// Semantic checks shared by every graph source: unique names, known skills and roles in meta
/// skills, consistent compositions (derives meta pre/post where missing).
pub fn validate_graph(file: &str, graph: &mut SkillGraph, diags: &mut Diagnostics) {
    let mut seen = std::collections::BTreeSet::new();
    for (i, s) in graph.skills.iter().enumerate() {
        if !seen.insert(s.name.clone()) {
            diags.error(
                file,
                &key_segment(&index_segment("skills", i), "name"),
                format!("{:?}", s.name),
                "duplicate skill name",
            );
        }
    }
    let robot_types: Vec<&str> = graph.robots.iter().map(|r| r.robot_type.as_str()).collect();
    for (i, s) in graph.skills.iter().enumerate() {
        for (j, t) in s.nouns.robot_types.iter().enumerate() {
            if !robot_types.contains(&t.as_str()) {
                diags.warn(
                    file,
                    &index_segment(&key_segment(&key_segment(&index_segment("skills", i), "nouns"), "robot_types"), j),
                    format!("{t:?}"),
                    "no robot of this type in the graph",
                );
            }
        }
    }
    for (i, m) in graph.meta_skills.iter().enumerate() {
        let base = index_segment("meta_skills", i);
        if m.roles.is_empty() {
            diags.error(file, &key_segment(&base, "roles"), "[]", "a meta skill needs at least one robot role");
        }
        for (k, st) in m.steps.iter().enumerate() {
            let p = index_segment(&key_segment(&base, "steps"), k);
            if graph.skill(&st.skill).is_none() {
                diags.error(
                    file,
                    &key_segment(&p, "skill"),
                    format!("{:?}", st.skill),
                    "no such atomic skill in the graph",
                );
            }
            if st.role >= m.roles.len() {
                diags.error(
                    file,
                    &key_segment(&p, "role"),
                    st.role,
                    format!("role index out of range ({} role(s))", m.roles.len()),
                );
            }
        }
    }
    if !diags.has_errors() {
        if let Err(e) = graph.derive_meta_conditions() {
            diags.error(file, "meta_skills", "", e.to_string());
        }
    }
}

/// Checks a cell against its graph: one kinematic model per robot, sane DH tables and plates.
pub fn validate_cell(file: &str, graph: &SkillGraph, cell: &Cell, prefix: &str, diags: &mut Diagnostics) {
    for r in &graph.robots {
        match cell.robot(&r.name) {
            None => diags.error(
                file,
                &format!("{prefix}robots"),
                format!("{:?}", r.name),
                "no kinematic model for this robot",
            ),
            Some(m) => {
                if m.dh.len() != r.home_deg.len() && !r.home_deg.is_empty() {
                    diags.error(
                        file,
                        &format!("{prefix}robots"),
                        format!("{:?}", r.name),
                        format!("DH table has {} joints but the home pose has {}", m.dh.len(), r.home_deg.len()),
                    );
                }
                if !m.joint_limits_deg.is_empty() && m.joint_limits_deg.len() != m.dh.len() {
                    diags.error(
                        file,
                        &format!("{prefix}robots"),
                        format!("{:?}", r.name),
                        "joint_limits_deg must have one entry per joint",
                    );
                }
            }
        }
    }
    if cell.plate("assemble_plate").is_none() {
        diags.error(file, &format!("{prefix}plates"), "", "no plate named \"assemble_plate\"");
    }
    if cell.library.types.is_empty() {
        diags.error(file, &format!("{prefix}library"), "[]", "the brick library is empty");
    }
}

/// Parses a `skillbase.design` file against a brick library.
pub fn parse_design(file: &str, text: &str, library: &LegoLibrary, diags: &mut Diagnostics) -> Option<Design> {
    let value: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            diags.error(file, "", "", format!("invalid JSON at line {} column {}: {e}", e.line(), e.column()));
            return None;
        }
    };
    let root = Obj::new(file, String::new(), &value, diags)?;
    let fmt = root.string("format", true, diags);
    if fmt.as_deref().is_some_and(|f| f != DESIGN_FORMAT) {
        diags.error(
            file,
            "format",
            short(root.get("format").expect("format was read")),
            format!("expected {DESIGN_FORMAT:?}"),
        );
    }
    if let Some(v) = root.int("version", None, diags) {
        if v as u64 != FORMAT_VERSION {
            diags.error(
                file,
                "version",
                v,
                format!("unsupported version (this skillbase reads version {FORMAT_VERSION})"),
            );
        }
    }
    for k in root.map.keys() {
        if !["format", "version", "name", "description", "steps", "storage", "stations"].contains(&k.as_str()) {
            diags.error(file, &key_segment("", k), "", "unknown field");
        }
    }
    let name = root.string("name", true, diags).unwrap_or_default();
    let description = root.string("description", false, diags).unwrap_or_default();
    let mut steps = vec![];
    for (i, v) in root.array("steps", true, diags).into_iter().flatten().enumerate() {
        let Some(o) = Obj::new(file, index_segment("steps", i), v, diags) else {
            continue;
        };
        let brick = o.int("brick", None, diags);
        let x = o.int("x", None, diags);
        let y = o.int("y", None, diags);
        let z = o.int("z", None, diags);
        let ori = o.int("ori", Some(0), diags).unwrap_or(0);
        let manip = match o.string("manipulation", false, diags).as_deref() {
            None | Some("place_top") => Manipulation::PlaceTop,
            Some("handover_place_up") => Manipulation::HandoverPlaceUp,
            Some(other) => {
                diags.error(
                    file,
                    &o.field_path("manipulation"),
                    format!("{other:?}"),
                    "expected \"place_top\" or \"handover_place_up\"",
                );
                Manipulation::PlaceTop
            }
        };
        let attack_dir = o.int("attack_dir", Some(-1), diags).unwrap_or(-1);
        let support = o.obj("support", false, diags).and_then(|s| {
            Some(SupportPose {
                x: s.int("x", None, diags)?,
                y: s.int("y", None, diags)?,
                z: s.int("z", None, diags)?,
                ori: s.int("ori", Some(0), diags)? as u8,
            })
        });
        let press_o = o.obj("press", false, diags);
        let (Some(brick), Some(x), Some(y), Some(z)) = (brick, x, y, z) else {
            continue;
        };
        let press = PressPose {
            x: press_o.as_ref().and_then(|p| p.int("x", Some(x), diags)).unwrap_or(x),
            y: press_o.as_ref().and_then(|p| p.int("y", Some(y), diags)).unwrap_or(y),
            z: press_o.as_ref().and_then(|p| p.int("z", Some(z + 1), diags)).unwrap_or(z + 1),
            ori: press_o.as_ref().and_then(|p| p.int("ori", Some(ori), diags)).unwrap_or(ori) as u8,
            side: press_o.as_ref().and_then(|p| p.int("side", Some(1), diags)).unwrap_or(1) as u8,
            offset: press_o.as_ref().and_then(|p| p.int("offset", Some(0), diags)).unwrap_or(0),
        };
        let brick_seq = o.int("brick_seq", Some(-1), diags).filter(|s| *s > 0).map(|s| s as u32);
        steps.push((
            o.path.clone(),
            AssemblyStep {
                index: i as u32 + 1,
                brick_type: brick.max(0) as u32,
                x,
                y,
                z,
                ori: ori.clamp(0, 255) as u8,
                press,
                manipulation: manip,
                attack_dir: attack_dir.clamp(-128, 127) as i8,
                support,
                brick_seq,
            },
        ));
    }
    let mut env = EnvSetup::default();
    for (i, v) in root.array("storage", false, diags).into_iter().flatten().enumerate() {
        let Some(o) = Obj::new(file, index_segment("storage", i), v, diags) else {
            continue;
        };
        let Some(name) = o.string("name", true, diags) else {
            continue;
        };
        let Some((ty, Some(_))) = parse_brick_name(&name) else {
            diags.error(file, &o.field_path("name"), format!("{name:?}"), "expected an instance name b{type}_{k}");
            continue;
        };
        let (Some(x), Some(y)) = (o.int("x", None, diags), o.int("y", None, diags)) else {
            continue;
        };
        let z = o.int("z", Some(1), diags).unwrap_or(1);
        let ori = o.int("ori", Some(0), diags).unwrap_or(0) as u8;
        let fixed = o.bool("fixed", false, diags);
        env.bricks.push(StorageBrick { name, brick_type: ty, x, y, z, ori, fixed });
    }
    for (i, v) in root.array("stations", false, diags).into_iter().flatten().enumerate() {
        let Some(o) = Obj::new(file, index_segment("stations", i), v, diags) else {
            continue;
        };
        let Some(name) = o.string("name", true, diags) else {
            continue;
        };
        let Some((ty, None)) = parse_brick_name(&name) else {
            diags.error(file, &o.field_path("name"), format!("{name:?}"), "expected a station name b{type}_station{k}");
            continue;
        };
        let (Some(x), Some(y)) = (o.int("x", None, diags), o.int("y", None, diags)) else {
            continue;
        };
        let z = o.int("z", Some(1), diags).unwrap_or(1);
        let ori = o.int("ori", Some(0), diags).unwrap_or(0) as u8;
        let capacity = library.get(ty).map(|b| b.inventory).unwrap_or(0);
        env.stations.push(Station { name, brick_type: ty, x, y, z, ori, capacity });
    }
    let step_paths: Vec<String> = steps.iter().map(|(p, _)| p.clone()).collect();
    let steps: Vec<AssemblyStep> = steps.into_iter().map(|(_, s)| s).collect();
    let design = Design { name: name.clone(), description, task: AssemblyTask { name, steps }, env };
    let names = DesignPaths {
        step: &|i, f| key_segment(&step_paths[i], f),
        storage: &|i, f| key_segment(&index_segment("storage", i), f),
        station: &|i, f| key_segment(&index_segment("stations", i), f),
        brick_field: "brick",
    };
    validate_design(file, file, &design, library, &names, diags);
    Some(design)
}

/// How to name JSON paths of a design's parts in diagnostics (differs between formats).
pub struct DesignPaths<'a> {
    /// Path of field `f` of step number `i` (0-based position).
    pub step: &'a dyn Fn(usize, &str) -> String,
    /// Path of field `f` of storage entry `i`.
    pub storage: &'a dyn Fn(usize, &str) -> String,
    /// Path of field `f` of station entry `i`.
    pub station: &'a dyn Fn(usize, &str) -> String,
    /// Name of the step's brick-type field (`brick` or `brick_id`).
    pub brick_field: &'a str,
}

/// Semantic checks of a design against the library: known brick types, poses on the plate, valid
/// enumerations, and enough supply of every brick type the task needs.
pub fn validate_design(
    task_file: &str,
    env_file: &str,
    d: &Design,
    library: &LegoLibrary,
    p: &DesignPaths,
    diags: &mut Diagnostics,
) {
    let lib_name = if library.source.is_empty() { "the brick library" } else { library.source.as_str() };
    for (i, s) in d.task.steps.iter().enumerate() {
        let Some(bt) = library.get(s.brick_type) else {
            diags.error(
                task_file,
                &(p.step)(i, p.brick_field),
                s.brick_type,
                format!(
                    "no such brick type in {lib_name} (known: {})",
                    library.types.keys().map(|k| k.to_string()).collect::<Vec<_>>().join(", ")
                ),
            );
            continue;
        };
        if s.ori > 1 {
            diags.error(task_file, &(p.step)(i, "ori"), s.ori, "orientation must be 0 or 1");
        }
        if s.z < 1 {
            diags.error(task_file, &(p.step)(i, "z"), s.z, "layer must be ≥ 1 (1 = on the plate)");
        }
        for (field, v) in [("x", s.x), ("y", s.y)] {
            if !(0..PLATE_STUDS).contains(&v) {
                diags.error(
                    task_file,
                    &(p.step)(i, field),
                    v,
                    format!("outside the {PLATE_STUDS}x{PLATE_STUDS} plate"),
                );
            }
        }
        if s.x >= 0
            && s.y >= 0
            && footprint(bt, s.x, s.y, s.ori.min(1)).iter().any(|(x, y)| *x >= PLATE_STUDS || *y >= PLATE_STUDS)
        {
            diags.error(
                task_file,
                &(p.step)(i, "x"),
                s.x,
                format!("a {} brick at ({}, {}) ori {} extends past the plate edge", bt.label(), s.x, s.y, s.ori),
            );
        }
        if !(1..=4).contains(&s.press.side) {
            diags.error(task_file, &(p.step)(i, "press_side"), s.press.side, "press side must be 1–4");
        }
        if !(-1..=1).contains(&s.attack_dir) {
            diags.error(task_file, &(p.step)(i, "attack_dir"), s.attack_dir, "attack direction must be -1, 0 or 1");
        }
        if let Some(sp) = s.support {
            if sp.x < 0 || sp.x >= PLATE_STUDS || sp.y < 0 || sp.y >= PLATE_STUDS {
                diags.error(
                    task_file,
                    &(p.step)(i, "support_x"),
                    format!("[{}, {}]", sp.x, sp.y),
                    "support pose outside the plate",
                );
            }
        }
    }
    let mut names = std::collections::BTreeSet::new();
    for (i, b) in d.env.bricks.iter().enumerate() {
        if !names.insert(b.name.clone()) {
            diags.error(env_file, &(p.storage)(i, "name"), format!("{:?}", b.name), "duplicate brick name");
        }
        if library.get(b.brick_type).is_none() {
            diags.error(
                env_file,
                &(p.storage)(i, "name"),
                format!("{:?}", b.name),
                format!("brick type {} is not in {lib_name}", b.brick_type),
            );
        }
        if b.x < 0 || b.x >= PLATE_STUDS || b.y < 0 || b.y >= PLATE_STUDS {
            diags.error(env_file, &(p.storage)(i, "x"), format!("[{}, {}]", b.x, b.y), "outside the storage plate");
        }
        if b.ori > 1 {
            diags.error(env_file, &(p.storage)(i, "ori"), b.ori, "orientation must be 0 or 1");
        }
    }
    for (i, s) in d.env.stations.iter().enumerate() {
        if library.get(s.brick_type).is_none() {
            diags.error(
                env_file,
                &(p.station)(i, "name"),
                format!("{:?}", s.name),
                format!("brick type {} is not in {lib_name}", s.brick_type),
            );
        }
        if s.x < 0 || s.x >= PLATE_STUDS || s.y < 0 || s.y >= PLATE_STUDS {
            diags.error(env_file, &(p.station)(i, "x"), format!("[{}, {}]", s.x, s.y), "outside the storage plate");
        }
    }
    let mut need = std::collections::BTreeMap::<u32, u64>::new();
    for s in &d.task.steps {
        *need.entry(s.brick_type).or_default() += 1;
    }
    for (ty, n) in need {
        let have = d.env.supply(ty);
        if have < n && library.get(ty).is_some() {
            diags.warn(env_file, "", "", format!("the task needs {n} brick(s) of type {ty} but storage and stations supply {have}; planning will fail at the first step left without one"));
        }
    }
}

/// Loads the bundled default graph and cell (always valid; tested).
pub fn bundled_graph() -> (SkillGraph, Cell) {
    let mut d = Diagnostics::new();
    let (g, c) = parse_skillgraph(BUNDLED_GRAPH.0, BUNDLED_GRAPH.1, &mut d).expect("bundled graph parses");
    assert!(!d.has_errors(), "bundled graph is invalid: {d:?}");
    (g, c.expect("bundled graph has a cell"))
}

/// Loads a bundled design by name (`tower`, `overhang`, `hanger`).
pub fn bundled_design(name: &str, library: &LegoLibrary) -> Option<Design> {
    let (file, text) = BUNDLED_DESIGNS.iter().find(|(f, _)| f.trim_end_matches(".design.json") == name)?;
    let mut d = Diagnostics::new();
    parse_design(file, text, library, &mut d)
}

/// Detects the kind of a JSON document (own or AIDF formats).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// `skillbase.skillgraph`.
    OwnSkillGraph,
    /// `skillbase.design`.
    OwnDesign,
    /// AIDF `skillgraph.json`.
    AidfSkillGraph,
    /// AIDF `assembly_tasks/*.json` (numeric keys).
    AidfTask,
    /// AIDF `env_setup/*.json` (`b{type}_…` keys).
    AidfEnvSetup,
    /// AIDF `lego_library.json`.
    AidfLegoLibrary,
    /// AIDF `plate_calibration.json`.
    AidfPlateCalibration,
    /// AIDF exported `skillplan.json`.
    AidfSkillPlan,
}

/// Classifies a parsed JSON document.
pub fn detect_kind(v: &Value) -> Option<FileKind> {
    let o = v.as_object()?;
    match o.get("format").and_then(Value::as_str) {
        Some(SKILLGRAPH_FORMAT) => return Some(FileKind::OwnSkillGraph),
        Some(DESIGN_FORMAT) => return Some(FileKind::OwnDesign),
        _ => {}
    }
    if o.contains_key("robots") && o.contains_key("skills") && o.contains_key("environment") {
        return Some(FileKind::AidfSkillGraph);
    }
    if o.contains_key("actions") {
        return Some(FileKind::AidfSkillPlan);
    }
    if o.contains_key("assemble_plate") || o.contains_key("storage_plate") {
        return Some(FileKind::AidfPlateCalibration);
    }
    if o.is_empty() {
        return None;
    }
    if o.keys().all(|k| k.parse::<u64>().is_ok()) {
        let first = o.values().next()?.as_object()?;
        if first.contains_key("brick_id") {
            return Some(FileKind::AidfTask);
        }
        if first.contains_key("height") && first.contains_key("width") {
            return Some(FileKind::AidfLegoLibrary);
        }
        return Some(FileKind::AidfTask);
    }
    if o.keys().all(|k| k.starts_with('b')) {
        return Some(FileKind::AidfEnvSetup);
    }
    None
}

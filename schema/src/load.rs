//! One entry point for the user's input: the project's own files, an AIDF tree, or the bundled
//! defaults. Every command that takes a design (graph, plan, simulate, demo) resolves it here.

use crate::aidf::{self, display, AidfTree};
use crate::cell::Cell;
use crate::design::Design;
use crate::diag::{Diagnostics, LoadError};
use crate::format::{self, detect_kind, FileKind};
use crate::graph::SkillGraph;
use crate::lego::LegoLibrary;
use std::path::{Path, PathBuf};

/// What the user asked for.
#[derive(Debug, Clone, Default)]
pub struct InputSpec {
    /// `--aidf-root DIR` (or `$AIDF_PROJECT_ROOT`): an AIDF checkout.
    pub aidf_root: Option<PathBuf>,
    /// `--graph FILE`: a skill graph file (own format or AIDF `skillgraph.json`).
    pub graph: Option<PathBuf>,
    /// `--design NAME|FILE`: a design name (in the AIDF tree or bundled) or a design file.
    pub design: Option<String>,
}

/// A resolved input.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The skill graph.
    pub graph: SkillGraph,
    /// The cell.
    pub cell: Cell,
    /// The design, if one was asked for or the graph names one.
    pub design: Option<Design>,
    /// Where the graph came from (for messages).
    pub graph_source: String,
    /// Warnings found while loading.
    pub warnings: Diagnostics,
}

/// Names of the bundled designs.
pub fn bundled_design_names() -> Vec<&'static str> {
    format::BUNDLED_DESIGNS.iter().map(|(f, _)| f.trim_end_matches(".design.json")).collect()
}

/// Resolves `spec` into a graph, a cell and (optionally) a design.
pub fn load(spec: &InputSpec) -> Result<Loaded, LoadError> {
    let mut diags = Diagnostics::new();
    let (vocab, bundled_cell) = format::bundled_graph();
    let graph_path = spec
        .graph
        .clone()
        .or_else(|| spec.aidf_root.as_ref().map(|r| AidfTree::from_root(r).lego_tasks.join("skillgraph.json")));
    let (graph, cell, mut design, source, tree) = match &graph_path {
        None => (vocab.clone(), bundled_cell, None, format!("bundled {}", format::BUNDLED_GRAPH.0), None),
        Some(p) => {
            let name = display(p);
            let Some(v) = aidf::read_json(p, &mut diags) else {
                return Err(LoadError { diagnostics: diags });
            };
            match detect_kind(&v) {
                Some(FileKind::OwnSkillGraph) => {
                    let text = v.to_string();
                    let Some((g, c)) = format::parse_skillgraph(&name, &text, &mut diags) else {
                        return Err(LoadError { diagnostics: diags });
                    };
                    (g, c.unwrap_or(bundled_cell), None, name, None)
                }
                Some(FileKind::AidfSkillGraph) => {
                    let tree = AidfTree::from_skillgraph(p, spec.aidf_root.as_deref());
                    let want = spec.design.as_deref().filter(|d| !Path::new(d).is_file());
                    let Some(imp) = aidf::import(p, &tree, want, &vocab, &mut diags) else {
                        return Err(LoadError { diagnostics: diags });
                    };
                    (imp.graph, imp.cell, imp.design, name, Some(tree))
                }
                _ => {
                    diags.error(
                        &name,
                        "",
                        "",
                        "not a skill graph (expected a skillbase.skillgraph file or an AIDF skillgraph.json)",
                    );
                    return Err(LoadError { diagnostics: diags });
                }
            }
        }
    };
    if let Some(d) = &spec.design {
        let as_path = Path::new(d);
        if as_path.is_file() {
            design = load_design_file(as_path, &cell.library, &mut diags);
        } else if tree.is_none() {
            match format::bundled_design(d, &cell.library) {
                Some(b) => design = Some(b),
                None => diags.error(
                    d,
                    "",
                    "",
                    format!(
                        "no such design: not a file, no AIDF tree given to look in, and not a bundled design (bundled: {})",
                        bundled_design_names().join(", ")
                    ),
                ),
            }
        }
    }
    diags.into_result(()).map(|(_, warnings)| Loaded { graph, cell, design, graph_source: source, warnings })
}

/// Loads a design from a file: own format, or an AIDF assembly task with its env setup found
/// beside it (`../env_setup/env_setup_NAME.json` or `env_setup_NAME.json`).
pub fn load_design_file(path: &Path, library: &LegoLibrary, diags: &mut Diagnostics) -> Option<Design> {
    let name = display(path);
    let v = aidf::read_json(path, diags)?;
    match detect_kind(&v) {
        Some(FileKind::OwnDesign) => format::parse_design(&name, &v.to_string(), library, diags),
        Some(FileKind::AidfTask) => {
            let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("design").to_string();
            match find_env_for_task(path, &stem) {
                Some(env) => aidf::load_design_files(path, &env, &stem, library, diags),
                None => {
                    diags.error(&name, "", "", format!("no env setup found for this task (looked for env_setup_{stem}.json beside it and in ../env_setup/)"));
                    None
                }
            }
        }
        _ => {
            diags.error(&name, "", "", "not a design (expected a skillbase.design file or an AIDF assembly task)");
            None
        }
    }
}

fn find_env_for_task(task: &Path, stem: &str) -> Option<PathBuf> {
    let dir = task.parent()?;
    let file = format!("env_setup_{stem}.json");
    let cands = [dir.join("../env_setup").join(&file), dir.join("env_setup").join(&file), dir.join(&file)];
    if let Some(c) = cands.iter().find(|c| c.is_file()) {
        return Some(c.clone());
    }
    // AIDF trees sometimes only have env_setup_NAME_<range>.json; accept a unique match.
    let prefix = format!("env_setup_{stem}_");
    let mut found: Vec<PathBuf> = [dir.join("../env_setup"), dir.to_path_buf()]
        .iter()
        .flat_map(|d| std::fs::read_dir(d).into_iter().flatten().flatten().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|f| f.to_str()).is_some_and(|f| f.starts_with(&prefix) && f.ends_with(".json"))
        })
        .collect();
    found.dedup();
    if found.len() == 1 {
        found.pop()
    } else {
        None
    }
}

fn find_library_near(path: &Path) -> Option<PathBuf> {
    let dir = path.parent()?;
    [dir.join("lego_library.json"), dir.join("../lego_library.json")].into_iter().find(|p| p.is_file())
}

/// What `graph validate` found in one file.
#[derive(Debug, Clone)]
pub struct FileReport {
    /// The file.
    pub file: String,
    /// What kind of file it is, with a short description of its content.
    pub summary: String,
    /// Findings.
    pub diagnostics: Diagnostics,
}

/// Validates one file of any supported kind, reporting every problem found.
pub fn validate_file(path: &Path, aidf_root: Option<&Path>) -> FileReport {
    let file = display(path);
    let mut diags = Diagnostics::new();
    let (vocab, bundled_cell) = format::bundled_graph();
    let Some(v) = aidf::read_json(path, &mut diags) else {
        return FileReport { file, summary: "unreadable".into(), diagnostics: diags };
    };
    let library_for = |diags: &mut Diagnostics| -> LegoLibrary {
        match find_library_near(path) {
            Some(lp) => match aidf::read_json(&lp, diags) {
                Some(lv) => aidf::parse_lego_library(&display(&lp), &lv, diags),
                None => LegoLibrary::default(),
            },
            None => bundled_cell.library.clone(),
        }
    };
    let summary = match detect_kind(&v) {
        Some(FileKind::OwnSkillGraph) => match format::parse_skillgraph(&file, &v.to_string(), &mut diags) {
            Some((g, c)) => format!(
                "skill graph {:?}: {} robots, {} skills, {} meta skills{}",
                g.name,
                g.robots.len(),
                g.skills.len(),
                g.meta_skills.len(),
                if c.is_some() { ", with cell" } else { "" }
            ),
            None => "skill graph (unparseable)".into(),
        },
        Some(FileKind::OwnDesign) => {
            match format::parse_design(&file, &v.to_string(), &bundled_cell.library, &mut diags) {
                Some(d) => design_summary("design", &d),
                None => "design (unparseable)".into(),
            }
        }
        Some(FileKind::AidfSkillGraph) => {
            let tree = AidfTree::from_skillgraph(path, aidf_root);
            match aidf::import(path, &tree, None, &vocab, &mut diags) {
                Some(imp) => format!(
                    "AIDF skill graph: {} robots, {} skills, {} meta skills, {} brick types{}",
                    imp.graph.robots.len(),
                    imp.graph.skills.len(),
                    imp.graph.meta_skills.len(),
                    imp.cell.library.types.len(),
                    imp.design.as_ref().map(|d| format!("; {}", design_summary("task", d))).unwrap_or_default()
                ),
                None => "AIDF skill graph (unparseable)".into(),
            }
        }
        Some(FileKind::AidfTask) => {
            let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("design").to_string();
            let lib = library_for(&mut diags);
            match find_env_for_task(path, &stem) {
                Some(env) => match aidf::load_design_files(path, &env, &stem, &lib, &mut diags) {
                    Some(d) => format!("AIDF {} (env setup {})", design_summary("assembly task", &d), display(&env)),
                    None => "AIDF assembly task".into(),
                },
                None => {
                    let task = aidf::parse_task(&file, &stem, &v, &mut diags);
                    let d = Design { name: stem.clone(), description: String::new(), task, env: Default::default() };
                    let mut tmp = Diagnostics::new();
                    aidf::validate_aidf_design(&file, &file, &d, &lib, &mut tmp);
                    // Without an env setup, supply warnings are meaningless.
                    tmp.items.retain(|x| !x.message.contains("supply"));
                    diags.extend(tmp);
                    diags.warn(&file, "", "", format!("no env_setup_{stem}.json found nearby: storage not checked"));
                    format!("AIDF assembly task {stem}: {} steps", d.task.steps.len())
                }
            }
        }
        Some(FileKind::AidfEnvSetup) => {
            let lib = library_for(&mut diags);
            let env = aidf::parse_env(&file, &v, &lib, &mut diags);
            let d = Design {
                name: String::new(),
                description: String::new(),
                task: crate::design::AssemblyTask { name: String::new(), steps: vec![] },
                env,
            };
            aidf::validate_aidf_design(&file, &file, &d, &lib, &mut diags);
            format!(
                "AIDF env setup: {} bricks ({} fixed), {} stations",
                d.env.bricks.len(),
                d.env.bricks.iter().filter(|b| b.fixed).count(),
                d.env.stations.len()
            )
        }
        Some(FileKind::AidfLegoLibrary) => {
            let lib = aidf::parse_lego_library(&file, &v, &mut diags);
            format!("AIDF lego library: {} brick types", lib.types.len())
        }
        Some(FileKind::AidfPlateCalibration) => {
            let plates = aidf::parse_plates(&file, &v, &mut diags);
            format!("AIDF plate calibration: {} plates", plates.len())
        }
        Some(FileKind::AidfSkillPlan) => {
            let n = v.get("actions").and_then(|a| a.as_array()).map(|a| a.len()).unwrap_or(0);
            format!("AIDF skill plan: {n} actions (structure checked by `skillbase execute`)")
        }
        None => {
            diags.error(&file, "", "", "not a recognized file (skillbase skill graph or design; AIDF skillgraph, assembly task, env setup, lego library, plate calibration)");
            "unknown".into()
        }
    };
    FileReport { file, summary, diagnostics: diags }
}

fn design_summary(what: &str, d: &Design) -> String {
    let handovers =
        d.task.steps.iter().filter(|s| s.manipulation == crate::design::Manipulation::HandoverPlaceUp).count();
    let supports = d.task.steps.iter().filter(|s| s.support.is_some()).count();
    format!(
        "{what} {:?}: {} steps ({} with support, {} handovers); storage {} bricks ({} fixed), {} stations",
        d.name,
        d.task.steps.len(),
        supports,
        handovers,
        d.env.bricks.len(),
        d.env.bricks.iter().filter(|b| b.fixed).count(),
        d.env.stations.len()
    )
}

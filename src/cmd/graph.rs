//! `skillbase graph validate|show|dot`.

use super::input::DesignInput;
use clap::{Args, Subcommand};
use schema::format::{detect_kind, FileKind};
use schema::load::{self, validate_file};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Graph subcommands.
#[derive(Debug, Subcommand)]
pub enum GraphCommand {
    /// Check skill graphs, designs and AIDF files; report every problem with file, JSON path and
    /// value. Exit code 1 if any file has errors.
    ///
    /// With FILEs, each is validated on its own (its kind is detected: skillbase skill graph or
    /// design; AIDF skillgraph.json, assembly task + its env setup, env setup, lego library,
    /// plate calibration). Without FILEs, validates the --aidf-root tree (its skill graph and
    /// every design in assembly_tasks/), or the bundled graph and designs.
    Validate(ValidateArgs),
    /// Print a skill graph: robots, skills with conditions, meta skills, edges, and the design.
    Show(ShowArgs),
    /// Print the skill graph as Graphviz DOT (render with `dot -Tsvg`).
    Dot(ShowArgs),
}

/// Arguments of `graph validate`.
#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// Files to validate.
    #[arg(value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// The design input (used when no FILE is given).
    #[command(flatten)]
    pub input: DesignInput,
    /// Print warnings too (errors are always printed).
    #[arg(long, short)]
    pub verbose: bool,
}

/// Arguments of `graph show` and `graph dot`.
#[derive(Debug, Args)]
pub struct ShowArgs {
    /// A skill graph or design file (same as --graph / --design).
    #[arg(value_name = "FILE")]
    pub file: Option<PathBuf>,
    /// The design input.
    #[command(flatten)]
    pub input: DesignInput,
}

/// Runs a graph subcommand.
pub fn run(cmd: GraphCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        GraphCommand::Validate(a) => validate(a),
        GraphCommand::Show(a) => show(a, false),
        GraphCommand::Dot(a) => show(a, true),
    }
}

fn validate(a: ValidateArgs) -> anyhow::Result<ExitCode> {
    let mut files = a.files.clone();
    let mut reports = vec![];
    if files.is_empty() {
        if let (Some(root), None) = (&a.input.aidf_root, &a.input.design) {
            let lego = schema::aidf::AidfTree::from_root(root).lego_tasks;
            files.push(lego.join("skillgraph.json"));
            let mut tasks: Vec<PathBuf> = std::fs::read_dir(lego.join("assembly_tasks"))
                .map_err(|e| anyhow::anyhow!("{}: {e}", lego.join("assembly_tasks").display()))?
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "json"))
                .collect();
            tasks.sort();
            files.extend(tasks);
        } else {
            // the resolved input as a whole (bundled graph, or an AIDF root + design)
            let name = match (&a.input.graph, &a.input.aidf_root) {
                (Some(g), _) => g.display().to_string(),
                (None, Some(r)) => r.display().to_string(),
                _ => "bundled skill graph".to_string(),
            };
            match a.input.load() {
                Ok(l) => {
                    println!(
                        "ok    {name}: {} robots, {} skills, {} meta skills",
                        l.graph.robots.len(),
                        l.graph.skills.len(),
                        l.graph.meta_skills.len()
                    );
                    if let Some(d) = &l.design {
                        println!(
                            "ok    design {:?}: {} steps, {} storage bricks, {} stations",
                            d.name,
                            d.task.steps.len(),
                            d.env.bricks.len(),
                            d.env.stations.len()
                        );
                    } else if a.input.aidf_root.is_none() && a.input.graph.is_none() {
                        for n in load::bundled_design_names() {
                            let spec = load::InputSpec { design: Some(n.to_string()), ..Default::default() };
                            let d = load::load(&spec)?.design.expect("bundled design");
                            println!("ok    bundled design {n:?}: {} steps", d.task.steps.len());
                        }
                    }
                    return Ok(ExitCode::SUCCESS);
                }
                Err(e) => {
                    println!("FAIL  {name}");
                    eprint!("{e}");
                    return Ok(ExitCode::from(1));
                }
            }
        }
    }
    for f in &files {
        reports.push(validate_file(f, a.input.aidf_root.as_deref()));
    }
    let (mut errors, mut warnings, mut failed) = (0, 0, 0);
    for r in &reports {
        let e = r.diagnostics.error_count();
        errors += e;
        warnings += r.diagnostics.warning_count();
        if e > 0 {
            failed += 1;
            println!("FAIL  {}: {}", r.file, r.summary);
        } else {
            println!("ok    {}: {}", r.file, r.summary);
        }
        for d in &r.diagnostics.items {
            if d.severity == schema::Severity::Error || a.verbose {
                println!("      {d}");
            }
        }
    }
    println!(
        "{} file(s): {} ok, {failed} failed; {errors} error(s), {warnings} warning(s){}",
        reports.len(),
        reports.len() - failed,
        if warnings > 0 && !a.verbose { " (-v to show warnings)" } else { "" }
    );
    Ok(if failed > 0 { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

fn classify(file: &Path) -> anyhow::Result<Option<FileKind>> {
    let text = std::fs::read_to_string(file).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: invalid JSON: {e}", file.display()))?;
    Ok(detect_kind(&v))
}

fn show(a: ShowArgs, dot: bool) -> anyhow::Result<ExitCode> {
    let mut input = a.input.clone();
    if let Some(f) = &a.file {
        match classify(f)? {
            Some(FileKind::OwnDesign | FileKind::AidfTask) => input.design = Some(f.display().to_string()),
            _ => input.graph = Some(f.clone()),
        }
    }
    let l = input.load()?;
    if dot {
        print!("{}", l.graph.to_dot());
        return Ok(ExitCode::SUCCESS);
    }
    let g = &l.graph;
    println!("skill graph {:?} ({}), hash {}", g.name, l.graph_source, &g.content_hash()[..16]);
    println!("\nrobots:");
    for r in &g.robots {
        println!(
            "  {:<10} type {:<5} gripper {:<6} sensors [{}] home {:?}",
            r.name,
            r.robot_type,
            r.gripper,
            r.sensors.join(", "),
            r.home_deg
        );
    }
    println!("\natomic skills:");
    for s in &g.skills {
        let pols: Vec<&str> = s.policies.iter().map(|p| p.id.as_str()).collect();
        println!(
            "  {:<15} verb {:<10} policies [{}]{}",
            s.name,
            s.verb,
            pols.join(", "),
            if s.perception { "  (perception)" } else { "" }
        );
        println!("      pre:  {}", list(&s.pre));
        println!("      post: {}", list(&s.post));
    }
    println!("\nmeta skills:");
    for m in &g.meta_skills {
        let steps: Vec<String> = m
            .steps
            .iter()
            .map(|s| format!("{}[{}]", s.skill, m.roles.get(s.role).map(String::as_str).unwrap_or("?")))
            .collect();
        println!("  {:<24} roles [{}]", m.name, m.roles.join(", "));
        println!("      steps: {}", steps.join(" → "));
        println!("      pre:   {}", list(&m.pre));
        println!("      post:  {}", list(&m.post));
    }
    println!("\nedges (post of s_i establishes pre of s_j):");
    for e in g.edges() {
        println!("  {:<15} → {:<15} via {}", e.from, e.to, e.via.join(", "));
    }
    println!("\nmeta-level edges:");
    for e in g.meta_edges() {
        println!("  {:<24} → {:<24} via {}", e.from, e.to, e.via.join(", "));
    }
    if let Some(d) = &l.design {
        println!(
            "\ndesign {:?}: {} steps; storage {} bricks, {} stations",
            d.name,
            d.task.steps.len(),
            d.env.bricks.len(),
            d.env.stations.len()
        );
        println!(
            "  {:>4}  {:<6} {:>3} {:>3} {:>3} {:>3}  {:<24} support",
            "step", "brick", "x", "y", "z", "ori", "meta skill"
        );
        for s in &d.task.steps {
            let label =
                l.cell.library.get(s.brick_type).map(|b| b.label()).unwrap_or_else(|| format!("#{}", s.brick_type));
            let sup = s.support.map(|p| format!("({}, {}, {})", p.x, p.y, p.z)).unwrap_or_else(|| "-".into());
            println!(
                "  {:>4}  {:<6} {:>3} {:>3} {:>3} {:>3}  {:<24} {sup}",
                s.index,
                label,
                s.x,
                s.y,
                s.z,
                s.ori,
                s.default_meta_skill()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn list(c: &[schema::condition::Condition]) -> String {
    if c.is_empty() {
        "—".into()
    } else {
        c.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(", ")
    }
}

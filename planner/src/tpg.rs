//! Temporal Plan Graph: orders a sequential plan's actions only where needed, so the two arms
//! can work asynchronously (after APEX-MR). Every inter-robot edge records its reason.

use schema::graph::SkillGraph;
use schema::lego::footprint;
use schema::lego::LegoLibrary;
use schema::plan::{Plan, Tpg, TpgEdge, TpgEdgeKind, TpgNode, STRUCTURE_CHECK};
use schema::vocab::skill;

/// Studs around a footprint that count as the same workspace region.
pub const WORKSPACE_MARGIN: i64 = 2;
/// Share of a transit into (or out of) the structure's region spent near the structure.
pub const ZONE_FRACTION: f64 = 0.3;

fn plate_zone(goal: &str) -> bool {
    goal.starts_with("place") || goal.starts_with("support")
}

/// Whether two steps share a region: `Some(true)` when the later one builds on the earlier
/// (overlapping footprints on adjacent layers), `Some(false)` when they are merely within
/// [`WORKSPACE_MARGIN`] studs, `None` when they are independent.
pub fn conflict(a: &[(i64, i64)], za: i64, b: &[(i64, i64)], zb: i64) -> Option<bool> {
    let touching = a.iter().any(|c| b.contains(c)) && (za - zb).abs() == 1;
    let near = a.iter().any(|(xi, yi)| {
        b.iter().any(|(xj, yj)| (xi - xj).abs() <= WORKSPACE_MARGIN && (yi - yj).abs() <= WORKSPACE_MARGIN)
    });
    (touching || near).then_some(touching)
}

/// Builds the TPG of `plan` and computes both makespans.
pub fn build(plan: &Plan, graph: &SkillGraph, library: &LegoLibrary) -> Tpg {
    let mut edges: Vec<TpgEdge> = vec![];
    let acts = &plan.actions;
    // action-level edges first (intra-robot chains are added on nodes below)
    // couplings inside two-robot meta skills (see `coupling`)
    for s in &plan.steps {
        let list: Vec<(&str, &str)> =
            s.actions.iter().map(|&a| (acts[a].skill.as_str(), acts[a].robot.as_str())).collect();
        for c in crate::coupling::couplings(graph, &s.meta_skill, s.step_index, &list) {
            edges.push(TpgEdge {
                from: s.actions[c.from],
                to: s.actions[c.to],
                kind: TpgEdgeKind::Coupling,
                reason: c.reason,
            });
        }
    }
    // nodes: transits into or out of the structure's region are split in two
    let mut nodes: Vec<TpgNode> = vec![];
    let mut first = vec![0usize; acts.len()];
    let mut lastn = vec![0usize; acts.len()];
    let mut prev_in_zone: std::collections::HashMap<&str, (u32, bool)> = Default::default();
    for a in acts {
        let transit = a.skill.starts_with(skill::TRANSIT);
        let was_in = prev_in_zone.get(a.robot.as_str()).is_some_and(|(st, z)| *st == a.step_index && *z);
        let entering = transit && plate_zone(&a.goal);
        let leaving = transit && !entering && was_in;
        let d = a.expected_duration_s;
        let mut push = |segment: &str, duration_s: f64, in_zone: bool| {
            let id = nodes.len();
            nodes.push(TpgNode {
                id,
                action: a.id,
                segment: segment.into(),
                robot: a.robot.clone(),
                duration_s,
                in_zone,
            });
            id
        };
        if entering {
            first[a.id] = push("approach", d * (1.0 - ZONE_FRACTION), false);
            lastn[a.id] = push("enter", d * ZONE_FRACTION, true);
        } else if leaving {
            first[a.id] = push("leave", d * ZONE_FRACTION, true);
            lastn[a.id] = push("depart", d * (1.0 - ZONE_FRACTION), false);
        } else {
            // a structure check holds the structure's region: later steps there wait for it
            let z = plate_zone(&a.goal) || (a.inserted && was_in) || a.skill == STRUCTURE_CHECK;
            first[a.id] = push("whole", d, z);
            lastn[a.id] = first[a.id];
        }
        prev_in_zone.insert(&a.robot, (a.step_index, nodes[lastn[a.id]].in_zone));
    }
    // action-level couplings → node edges
    for e in &mut edges {
        e.from = lastn[e.from];
        e.to = first[e.to];
    }
    // each robot's nodes in order; a structure check is the third-view camera's: it starts once
    // every arm of its step has left the structure's region (its last node there in the step, or
    // its last node of the step when it never entered), and the arm moves on meanwhile; a further
    // look (another side view) waits for the look before it, whose alarm may have the structure
    // repaired first
    let structure = |n: usize| acts[nodes[n].action].skill == STRUCTURE_CHECK;
    let mut last: std::collections::HashMap<&str, usize> = Default::default();
    let mut last_in_zone: std::collections::HashMap<&str, usize> = Default::default();
    let mut last_look: Option<usize> = None;
    for n in &nodes {
        if structure(n.id) {
            let step = acts[n.action].step_index;
            let in_step = |m: usize| acts[nodes[m].action].step_index == step;
            if let Some(prev) = last_look.filter(|&m| in_step(m)) {
                edges.push(TpgEdge {
                    from: prev,
                    to: n.id,
                    kind: TpgEdgeKind::IntraRobot,
                    reason: format!("the structure check of step {step} looks again after its previous look"),
                });
            }
            last_look = Some(n.id);
            for (&r, &prev) in &last {
                if in_step(prev) {
                    let prev = last_in_zone.get(r).copied().filter(|&z| in_step(z)).unwrap_or(prev);
                    let (kind, reason) = if r == n.robot {
                        (TpgEdgeKind::IntraRobot, String::new())
                    } else {
                        (
                            TpgEdgeKind::Coupling,
                            format!("the structure check of step {step} waits until {r} has left the region"),
                        )
                    };
                    edges.push(TpgEdge { from: prev, to: n.id, kind, reason });
                }
            }
            continue;
        }
        if let Some(&prev) = last.get(n.robot.as_str()) {
            edges.push(TpgEdge { from: prev, to: n.id, kind: TpgEdgeKind::IntraRobot, reason: String::new() });
        }
        last.insert(&n.robot, n.id);
        if n.in_zone {
            last_in_zone.insert(&n.robot, n.id);
        }
    }
    // dependencies and workspace conflicts between steps done by different robots: every robot
    // of the earlier step must have left the region before the later step enters it
    let cells: Vec<Vec<(i64, i64)>> = plan
        .steps
        .iter()
        .map(|s| {
            library.get(s.brick_type).map(|bt| footprint(bt, s.target.x, s.target.y, s.target.ori)).unwrap_or_default()
        })
        .collect();
    let step_nodes =
        |s: &schema::plan::PlanStep| -> Vec<usize> { s.actions.iter().flat_map(|&a| first[a]..=lastn[a]).collect() };
    for j in 0..plan.steps.len() {
        let sj = &plan.steps[j];
        let nj = step_nodes(sj);
        let Some(&entry) = nj.iter().find(|&&n| nodes[n].in_zone) else { continue };
        for i in 0..j {
            let si = &plan.steps[i];
            let ni = step_nodes(si);
            let checked = ni.iter().any(|&n| structure(n));
            if si.robots == sj.robots && si.robots.len() == 1 && !checked {
                continue; // same single arm: already ordered
            }
            let Some(touching) = conflict(&cells[i], si.target.z, &cells[j], sj.target.z) else { continue };
            for r in &si.robots {
                let Some(&exit) = ni.iter().rev().find(|&&n| &nodes[n].robot == r && nodes[n].in_zone) else {
                    continue;
                };
                let same_arm = nodes[exit].robot == nodes[entry].robot;
                if same_arm && !structure(exit) {
                    continue; // ordered by the robot's own chain
                }
                if same_arm {
                    let reason =
                        format!("step {} waits for the structure check of step {}", sj.step_index, si.step_index);
                    edges.push(TpgEdge { from: exit, to: entry, kind: TpgEdgeKind::IntraRobot, reason });
                    continue;
                }
                let (kind, reason) = if touching {
                    (
                        TpgEdgeKind::Dependency,
                        format!("step {} builds on the brick {} placed in step {}", sj.step_index, r, si.step_index),
                    )
                } else {
                    (TpgEdgeKind::Workspace, format!("steps {} and {} work within {WORKSPACE_MARGIN} studs of each other: {} leaves before {} enters", si.step_index, sj.step_index, r, nodes[entry].robot))
                };
                edges.push(TpgEdge { from: exit, to: entry, kind, reason });
            }
        }
    }
    edges.retain(|e| e.from != e.to);
    edges.sort_by_key(|e| (e.to, e.from));
    edges.dedup_by(|a, b| a.from == b.from && a.to == b.to);
    let (start_s, makespan_s) = schedule(&nodes, &edges);
    // the cell halts for an intervention: an expected pause adds in full, wherever it falls
    let paused: f64 = plan.actions.iter().map(|a| a.expected_pause_s).sum();
    Tpg { nodes, edges, start_s, makespan_s: makespan_s + paused, sequential_s: plan.sequential_s() }
}

/// Earliest start times by longest path (edges always point forward in node order) and makespan.
pub fn schedule(nodes: &[TpgNode], edges: &[TpgEdge]) -> (Vec<f64>, f64) {
    let n = nodes.len();
    let mut preds: Vec<Vec<usize>> = vec![vec![]; n];
    for e in edges {
        preds[e.to].push(e.from);
    }
    let mut start = vec![0.0f64; n];
    let mut makespan = 0.0f64;
    for v in 0..n {
        let s = preds[v].iter().map(|&u| start[u] + nodes[u].duration_s).fold(0.0, f64::max);
        start[v] = s;
        makespan = makespan.max(s + nodes[v].duration_s);
    }
    (start, makespan)
}

/// True when the edges form a DAG (Kahn's algorithm).
pub fn is_acyclic(n: usize, edges: &[TpgEdge]) -> bool {
    let mut indeg = vec![0usize; n];
    let mut out: Vec<Vec<usize>> = vec![vec![]; n];
    for e in edges {
        indeg[e.to] += 1;
        out[e.from].push(e.to);
    }
    let mut queue: Vec<usize> = (0..n).filter(|&v| indeg[v] == 0).collect();
    let mut seen = 0;
    while let Some(v) = queue.pop() {
        seen += 1;
        for &w in &out[v] {
            indeg[w] -= 1;
            if indeg[w] == 0 {
                queue.push(w);
            }
        }
    }
    seen == n
}

/// Graphviz DOT of the TPG: one cluster per robot, inter-robot edges in red with their kind.
pub fn to_dot(plan: &Plan, tpg: &Tpg) -> String {
    let mut s = format!(
        "digraph \"tpg {}\" {{\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\", fontsize=10];\n",
        plan.design
    );
    let mut robots: Vec<&str> = tpg.nodes.iter().map(|n| n.robot.as_str()).collect();
    robots.sort();
    robots.dedup();
    for (ri, r) in robots.iter().enumerate() {
        s.push_str(&format!("  subgraph cluster_{ri} {{\n    label={r:?};\n"));
        for n in tpg.nodes.iter().filter(|n| n.robot == *r) {
            let a = &plan.actions[n.action];
            let seg = if n.segment == "whole" { String::new() } else { format!(" ({})", n.segment) };
            s.push_str(&format!(
                "    n{} [label=\"{}: {}{seg}\\nstep {} {}\\n{:.1}s @ {:.1}s\"{}];\n",
                n.id,
                a.id,
                a.skill,
                a.step_index,
                a.goal,
                n.duration_s,
                tpg.start_s[n.id],
                if n.in_zone { ", style=filled, fillcolor=\"#ffe9c2\"" } else { "" }
            ));
        }
        s.push_str("  }\n");
    }
    for e in &tpg.edges {
        match e.kind {
            TpgEdgeKind::IntraRobot => s.push_str(&format!("  n{} -> n{};\n", e.from, e.to)),
            _ => s.push_str(&format!(
                "  n{} -> n{} [color=red, label={:?}];\n",
                e.from,
                e.to,
                format!("{:?}", e.kind).to_lowercase()
            )),
        }
    }
    s.push_str("}\n");
    s
}

/// The critical path: node ids from the first to the last node of a longest path.
pub fn critical_path(tpg: &Tpg) -> Vec<usize> {
    let n = tpg.nodes.len();
    if n == 0 {
        return vec![];
    }
    let finish = |v: usize| tpg.start_s[v] + tpg.nodes[v].duration_s;
    let mut v = (0..n).max_by(|&a, &b| finish(a).total_cmp(&finish(b))).expect("n > 0");
    let mut path = vec![v];
    loop {
        let pred =
            tpg.edges.iter().filter(|e| e.to == v).map(|e| e.from).find(|&u| (finish(u) - tpg.start_s[v]).abs() < 1e-9);
        match pred {
            Some(u) => {
                path.push(u);
                v = u;
            }
            None => break,
        }
    }
    path.reverse();
    path
}

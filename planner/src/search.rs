//! Best-first (A*) search over step groundings.
//!
//! A node grounds steps `0..k`. Its cost g = estimated makespan of the two-arm schedule + λ·Σ
//! risk. The schedule follows the TPG's rules (each robot's chain, the meta skill's couplings, no
//! entry into a region over the structure before the earlier steps sharing it have left), so the
//! search optimizes what asynchronous execution will achieve. The heuristic is admissible: the
//! remaining work spread over all arms, and the next step's press after its region frees, both
//! bound the final makespan from below, and every remaining step adds at least its minimal risk.
//! Duplicate states (same step, same bricks used, same relative clocks) are closed.

use crate::problem::{Grounding, Problem};
use schema::vocab::skill;
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

/// Search settings.
#[derive(Debug, Clone)]
pub struct SearchOptions {
    /// Risk weight λ.
    pub lambda: f64,
    /// Heuristic weight (1 = A*; > 1 trades optimality for speed).
    pub weight: f64,
    /// Expansions before the search completes greedily from its best node.
    pub max_expansions: usize,
    /// Storage bricks considered per robot assignment at each expansion (nearest first).
    pub bricks_per_assignment: usize,
    /// Clock resolution of the duplicate-state key (s).
    pub clock_bucket_s: f64,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            lambda: 10.0,
            weight: 1.0,
            max_expansions: 20_000,
            bricks_per_assignment: 1,
            clock_bucket_s: 1.0,
        }
    }
}

/// Why no plan exists.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// A step cannot be grounded at all.
    #[error("no plan: step {step}: {reason}")]
    Step {
        /// 1-based step index.
        step: u32,
        /// Why.
        reason: String,
    },
    /// Problem construction failed.
    #[error("no plan: {0}")]
    Setup(#[from] crate::problem::SetupError),
}

/// What the search found.
#[derive(Debug, Clone)]
pub struct SearchResult {
    /// Grounding index chosen for each step.
    pub choices: Vec<usize>,
    /// Nodes expanded.
    pub expansions: usize,
    /// Nodes generated.
    pub generated: usize,
    /// Duplicate states skipped.
    pub duplicates: usize,
    /// True when the expansion budget ran out and the plan was completed greedily.
    pub greedy: bool,
    /// Estimated makespan of the schedule (s).
    pub makespan_s: f64,
    /// Σ risk.
    pub risk: f64,
}

/// Duplicate-state key: step, bricks used, station counts, bucketed relative clocks.
type StateKey = (usize, Vec<u64>, Vec<u32>, Vec<i64>);

#[derive(Clone)]
struct Node {
    parent: usize,
    choice: usize,
    k: usize,
    used: Vec<u64>,
    stations: Vec<u32>,
    t: Vec<f64>,
    /// When the last [`EXIT_WINDOW`] grounded steps' robots left the region over the structure
    /// (older steps are long gone by the time a conflicting step arrives).
    exits: Vec<f64>,
    risk: f64,
}

impl Node {
    fn makespan(&self) -> f64 {
        self.t.iter().copied().fold(0.0, f64::max)
    }
}

/// How many recent steps' exit times a node keeps.
const EXIT_WINDOW: usize = 32;

/// The earliest time step `nd.k` may enter its region: when every earlier conflicting step
/// within the exit window has left it.
fn gate(p: &Problem, nd: &Node) -> f64 {
    let base = nd.k - nd.exits.len();
    p.conflicts[nd.k].iter().filter(|&&i| i >= base).map(|&i| nd.exits[i - base]).fold(0.0, f64::max)
}

#[derive(PartialEq)]
struct Open {
    f: f64,
    k: usize,
    id: usize,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        // min-heap on f, deeper first on ties, then older first
        o.f.total_cmp(&self.f).then(self.k.cmp(&o.k)).then(o.id.cmp(&self.id))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

struct Bounds {
    zone: Vec<f64>,
    work: Vec<f64>,
    risk: Vec<f64>,
}

/// Runs the search.
pub fn search(p: &Problem, opts: &SearchOptions) -> Result<SearchResult, PlanError> {
    for s in &p.steps {
        if let Some(r) = &s.infeasible {
            return Err(PlanError::Step { step: s.index, reason: r.clone() });
        }
    }
    let n = p.steps.len();
    let n_arms = p.arms.len();
    // suffix sums of per-step lower bounds
    let mut b = Bounds { zone: vec![0.0; n + 1], work: vec![0.0; n + 1], risk: vec![0.0; n + 1] };
    for i in (0..n).rev() {
        let g = &p.steps[i].groundings;
        let mz = g.iter().map(|g| g.zone_lb_s).fold(f64::INFINITY, f64::min);
        let mw = g.iter().map(|g| g.total_s() * g.arms.len() as f64).fold(f64::INFINITY, f64::min);
        let mr = g.iter().map(|g| g.risk).fold(f64::INFINITY, f64::min);
        b.zone[i] = b.zone[i + 1] + mz;
        b.work[i] = b.work[i + 1] + mw;
        b.risk[i] = b.risk[i + 1] + mr;
    }
    let words = p.bricks.len().div_ceil(64).max(1);
    let root = Node {
        parent: usize::MAX,
        choice: 0,
        k: 0,
        used: vec![0; words],
        stations: vec![0; p.bricks.len() - p.n_storage],
        t: vec![0.0; n_arms],
        exits: Vec::with_capacity(EXIT_WINDOW),
        risk: 0.0,
    };
    let h = |nd: &Node| -> f64 {
        let m = nd.makespan();
        // the next step cannot press before the earlier steps sharing its region have left
        let h1 = if nd.k < n { gate(p, nd) + b.zone[nd.k] - b.zone[nd.k + 1] - m } else { 0.0 };
        let h2 = (nd.t.iter().sum::<f64>() + b.work[nd.k]) / n_arms as f64 - m;
        h1.max(h2).max(0.0) + opts.lambda * b.risk[nd.k]
    };
    let g = |nd: &Node| nd.makespan() + opts.lambda * nd.risk;
    let mut arena = vec![root];
    let mut open = BinaryHeap::new();
    open.push(Open { f: h(&arena[0]), k: 0, id: 0 });
    let mut closed: HashSet<StateKey> = HashSet::new();
    let (mut expansions, mut generated, mut duplicates) = (0usize, 0usize, 0usize);
    let mut deepest_fail: Option<(usize, String)> = None;
    let key = |nd: &Node| {
        let m = nd.t.iter().copied().fold(f64::INFINITY, f64::min);
        let mut rel: Vec<i64> = nd.t.iter().map(|t| ((t - m) / opts.clock_bucket_s).round() as i64).collect();
        for e in nd.exits.iter().rev().take(4) {
            rel.push(((e - m) / opts.clock_bucket_s).round() as i64);
        }
        (nd.k, nd.used.clone(), nd.stations.clone(), rel)
    };
    while let Some(Open { id, .. }) = open.pop() {
        let nd = arena[id].clone();
        if nd.k == n {
            return Ok(finish(&arena, id, expansions, generated, duplicates, false));
        }
        if !closed.insert(key(&nd)) {
            duplicates += 1;
            continue;
        }
        expansions += 1;
        if expansions > opts.max_expansions {
            // complete greedily (depth first, best child first) from this node
            return greedy(p, opts, &mut arena, id, &h, &g, expansions, generated, duplicates);
        }
        let kids = children(p, opts, &nd, id);
        if kids.is_empty() {
            let reason = exhausted_reason(p, &nd);
            if deepest_fail.as_ref().is_none_or(|(k, _)| nd.k > *k) {
                deepest_fail = Some((nd.k, reason));
            }
            continue;
        }
        for c in kids {
            generated += 1;
            let f = g(&c) + opts.weight * h(&c);
            let k = c.k;
            arena.push(c);
            open.push(Open { f, k, id: arena.len() - 1 });
        }
    }
    let (k, reason) = deepest_fail.unwrap_or((0, "search space exhausted".into()));
    Err(PlanError::Step { step: p.steps[k.min(n - 1)].index, reason })
}

fn exhausted_reason(p: &Problem, nd: &Node) -> String {
    let s = &p.steps[nd.k];
    format!("no {} brick left in storage (earlier steps used every one a robot able to place it can reach)", s.label)
}

fn apply(nd: &Node, gr: &Grounding, choice: usize, parent: usize, p: &Problem) -> Node {
    let mut c = nd.clone();
    c.parent = parent;
    c.choice = choice;
    c.k = nd.k + 1;
    // a small schedule of the step's actions, with the same rules as the TPG: each robot's
    // chain, the meta skill's couplings, and no entry into the region over the structure before
    // the previous step has left it
    let f = crate::tpg::ZONE_FRACTION;
    let mut end = vec![0.0f64; gr.actions.len()];
    // entry waits for every earlier conflicting step's robots to have left
    let gate = gate(p, nd);
    let mut exit = 0.0f64;
    for (i, a) in gr.actions.iter().enumerate() {
        let mut s = c.t[a.arm];
        for &(u, v) in &gr.couplings {
            if v == i {
                s = s.max(end[u]);
            }
        }
        let transit = a.skill.starts_with(skill::TRANSIT);
        if a.in_plate_zone {
            let lead = if transit { (1.0 - f) * a.duration_s } else { 0.0 };
            s = s.max(gate - lead);
        }
        end[i] = s + a.duration_s;
        c.t[a.arm] = end[i];
        if a.in_plate_zone {
            exit = exit.max(end[i]);
        } else if a.leaving {
            exit = exit.max(s + f * a.duration_s);
        }
    }
    if c.exits.len() == EXIT_WINDOW {
        c.exits.remove(0);
    }
    c.exits.push(exit);
    c.risk += gr.risk;
    let b = &p.bricks[gr.brick];
    if b.station {
        c.stations[gr.brick - p.n_storage] += 1;
    } else {
        c.used[gr.brick / 64] |= 1 << (gr.brick % 64);
    }
    c
}

fn children(p: &Problem, opts: &SearchOptions, nd: &Node, id: usize) -> Vec<Node> {
    let step = &p.steps[nd.k];
    let mut per_assignment: Vec<(Vec<usize>, usize)> = vec![];
    let mut out = vec![];
    for (gi, gr) in step.groundings.iter().enumerate() {
        let b = &p.bricks[gr.brick];
        if b.station {
            if nd.stations[gr.brick - p.n_storage] as u64 >= b.capacity {
                continue;
            }
        } else {
            if nd.used[gr.brick / 64] & (1 << (gr.brick % 64)) != 0 {
                continue;
            }
            match per_assignment.iter_mut().find(|(a, _)| *a == gr.arms) {
                Some((_, n)) if *n >= opts.bricks_per_assignment => continue,
                Some((_, n)) => *n += 1,
                None => per_assignment.push((gr.arms.clone(), 1)),
            }
        }
        out.push(apply(nd, gr, gi, id, p));
    }
    out
}

#[allow(clippy::too_many_arguments)]
fn greedy(
    p: &Problem,
    opts: &SearchOptions,
    arena: &mut Vec<Node>,
    start: usize,
    h: &dyn Fn(&Node) -> f64,
    g: &dyn Fn(&Node) -> f64,
    mut expansions: usize,
    mut generated: usize,
    duplicates: usize,
) -> Result<SearchResult, PlanError> {
    let n = p.steps.len();
    // explicit DFS stack of (node id, remaining sorted children)
    let mut stack: Vec<Vec<usize>> = vec![vec![start]];
    let mut deepest: (usize, String) = (0, String::new());
    while let Some(frame) = stack.last_mut() {
        let Some(id) = frame.pop() else {
            stack.pop();
            continue;
        };
        let nd = arena[id].clone();
        if nd.k == n {
            return Ok(finish(arena, id, expansions, generated, duplicates, true));
        }
        expansions += 1;
        let mut kids = children(p, opts, &nd, id);
        if kids.is_empty() {
            if nd.k >= deepest.0 {
                deepest = (nd.k, exhausted_reason(p, &nd));
            }
            continue;
        }
        kids.sort_by(|a, b| (g(b) + h(b)).total_cmp(&(g(a) + h(a))));
        let mut ids = vec![];
        for c in kids {
            generated += 1;
            arena.push(c);
            ids.push(arena.len() - 1);
        }
        stack.push(ids);
    }
    Err(PlanError::Step { step: p.steps[deepest.0.min(n - 1)].index, reason: deepest.1 })
}

fn finish(
    arena: &[Node],
    mut id: usize,
    expansions: usize,
    generated: usize,
    duplicates: usize,
    greedy: bool,
) -> SearchResult {
    let end = &arena[id];
    let makespan_s = end.makespan();
    let risk = end.risk;
    let mut choices = vec![0; end.k];
    while arena[id].parent != usize::MAX {
        choices[arena[id].k - 1] = arena[id].choice;
        id = arena[id].parent;
    }
    SearchResult { choices, expansions, generated, duplicates, greedy, makespan_s, risk }
}

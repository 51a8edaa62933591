//! The check search: which perception checks a plan holds. Checks whose false alarms abort more
//! runs than they save go; under a makespan budget the least valuable per second go first, then
//! skipped checks that became worth something come back, and a local search over adding,
//! dropping and swapping single checks keeps the selection that scores best on the
//! [`Objective`]: the expected successful builds per hour, or the probability of success.

use crate::assemble::{self, CheckInfo, CheckKey, Checked, Verify};
use crate::problem::Problem;
use crate::{CostModel, Objective, PlannerOptions};
use schema::plan::Plan;
use std::collections::{BTreeMap, BTreeSet};

/// A plan built with a check selection, and the checks it holds.
pub(crate) type Built = (Plan, Vec<CheckInfo>);

/// Builds a plan with a check selection (None: no checks).
pub(crate) type Build<'a> = dyn Fn(Option<&Verify>) -> Built + 'a;

/// The plan with the checks `opts` asks for: above `verify_threshold`, not harmful, within
/// `verify_budget`, chosen for the [`Objective`] (all of them for [`Objective::EveryCheck`]).
/// The local search runs under a budget, and for throughput also without one.
pub(crate) fn select(build: &Build, problem: &Problem, cost: &dyn CostModel, opts: &PlannerOptions) -> Plan {
    let later = Later { steps: problem.steps.iter().map(|s| s.index).collect(), collapse: cost.collapse_per_step() };
    let mut verify =
        opts.verify_threshold.map(|threshold| Verify { threshold, looks: opts.structure_looks, ..Default::default() });
    let (mut plan, mut checks) = build(verify.as_ref());
    if opts.objective == Objective::EveryCheck {
        return plan;
    }
    if let Some(v) = verify.as_mut() {
        // a per-action check in a step its structure check closes adds only what that one
        // misses; where that is less than the aborts its false alarms cause, it goes (dropping
        // one can only add structure checks, so this ends)
        loop {
            let closed = closed_steps(&checks);
            let worse: Vec<CheckKey> = checks.iter().filter(|c| harmful(c, &closed, &later)).map(|c| c.key).collect();
            if worse.is_empty() {
                break;
            }
            v.skip.extend(worse);
            (plan, checks) = build(Some(v));
        }
    }
    let limit = opts.verify_budget.map(|budget| makespan(&build(None).0) * (1.0 + budget.max(0.0)) + 1e-9);
    let search = limit.is_some() || opts.objective == Objective::Throughput;
    let limit = limit.unwrap_or(f64::INFINITY);
    let score = |p: &Plan| opts.score(p);
    // every check the search may choose from: those a plan without skips holds, those that are
    // left out as harmful only while a structure check closes their step, and every look
    let candidates: BTreeSet<CheckKey> = match (&verify, search) {
        (Some(v), true) => {
            let mut all = Verify { skip: BTreeSet::new(), ..v.clone() };
            let mut keys: BTreeSet<CheckKey> = build(Some(&all)).1.iter().map(|c| c.key).collect();
            all.skip = problem.steps.iter().map(|s| (s.index, Checked::Look(0))).collect();
            keys.extend(build(Some(&all)).1.iter().map(|c| c.key));
            for s in &problem.steps {
                keys.extend((0..v.looks.clamp(1, assemble::MAX_LOOKS)).map(|n| (s.index, Checked::Look(n))));
            }
            keys
        }
        _ => BTreeSet::new(),
    };
    if let (Some(v), true) = (verify.as_mut(), search) {
        // Dropping a step's per-action checks raises what its structure check is worth, so a
        // structure check can appear while the plan is cut to the budget: repeat with the checks
        // the plan then holds until it fits (each pass removes checks, so this ends).
        while makespan(&plan) > limit && !checks.is_empty() {
            checks = fit_budget(&build, v, &mut plan, checks, limit, &later);
        }
        // a step whose structure check the budget took has lost what made its per-action
        // checks redundant: give skipped checks that are now worth something back if they fit
        refill(&build, v, &mut plan, checks, limit, &later);
        // the cut is greedy, and a check's value depends on the others (a structure check makes
        // its step's per-action checks redundant and finds earlier steps' defects): search its
        // neighbourhood, and that of the plan without checks, for the selection that scores best,
        // and keep the better of the two
        let mut builds = 0;
        let search = Search { candidates: &candidates, limit, score: &score };
        improve(&build, v, &mut plan, &search, &mut builds);
        let mut w = Verify { skip: v.skip.union(&candidates).copied().collect(), ..v.clone() };
        let mut from_none = build(Some(&w)).0;
        improve(&build, &mut w, &mut from_none, &search, &mut builds);
        if beats(&from_none, &plan, &score) {
            plan = from_none;
        }
    }
    plan
}

/// The TPG makespan of `p` (0 without a TPG).
fn makespan(p: &Plan) -> f64 {
    p.tpg.as_ref().map(|t| t.makespan_s).unwrap_or(0.0)
}

/// Steps a structure check closes among `checks`, with the recall of all its looks together.
fn closed_steps(checks: &[CheckInfo]) -> BTreeMap<u32, f64> {
    let mut closed = BTreeMap::new();
    for c in checks.iter().filter(|c| c.key.1.look().is_some()) {
        let found: &mut f64 = closed.entry(c.key.0).or_default();
        *found = 1.0 - (1.0 - *found) * (1.0 - c.recall);
    }
    closed
}

/// What comes after a step, for what a defect left standing there costs: the plan's steps in
/// order and the cost model's collapse rate per step end.
struct Later {
    /// Step indices in execution order.
    steps: Vec<u32>,
    /// Probability per step end that a structure holding a defect collapses.
    collapse: f64,
}

impl Later {
    /// Probability that a defect still standing when step `k` ends loses the run: the structure
    /// collapses before a later structure check (those in `closed`) finds it and has it
    /// re-seated ([`assemble::found_later`], the model of the steps' `p_unplaced`).
    fn loss_after(&self, k: u32, closed: &BTreeMap<u32, f64>) -> f64 {
        let later = self.steps.iter().skip_while(|s| **s != k).skip(1).map(|s| closed.get(s).copied());
        1.0 - assemble::found_later(self.collapse, later)
    }
}

/// What a check is worth: the runs it saves, the unnoticed-failure probability it removes (its
/// recall × what it guards against; for a per-action check in a step a structure check closes,
/// only the share that one would miss) × the chance that such a defect loses the run (no later
/// structure check finds it before the structure collapses, [`Later::loss_after`]), minus the
/// aborts its false alarms add.
fn check_value(c: &CheckInfo, closed: &BTreeMap<u32, f64>, later: &Later) -> f64 {
    let missed = match closed.get(&c.key.0) {
        Some(r) if c.key.1.look().is_none() => 1.0 - r,
        _ => 1.0,
    };
    c.p_undetected * c.recall * missed * later.loss_after(c.key.0, closed) - c.harm
}

/// A check that costs more runs than it saves: its false alarms' aborts outweigh what it finds,
/// or, for a further look of a structure check, it saves none (later structure checks find the
/// defect before the structure can fall). A step's first structure look, whose alarms abort
/// nothing, is never harmful, only not worth its time, which the budget decides: with later
/// structure checks that find everything before the structure can fall, a check saves no run by
/// its own value, yet dropping all such checks at once would leave none.
fn harmful(c: &CheckInfo, closed: &BTreeMap<u32, f64>, later: &Later) -> bool {
    let further_look = c.key.1.look().is_some_and(|n| n > 0);
    (c.harm > 0.0 || further_look) && check_value(c, closed, later) <= 0.0
}

/// What the checks a plan holds are worth together ([`check_value`] summed).
fn total_value(checks: &[CheckInfo], later: &Later) -> f64 {
    let closed = closed_steps(checks);
    checks.iter().map(|c| check_value(c, &closed, later)).sum()
}

/// Puts skipped checks back while the plan fits `limit`, the one that adds the most value first,
/// as long as each raises the plan's [`total_value`] and leaves no [`harmful`] check in it (a
/// per-action check skipped because its step's structure check made it redundant is worth its
/// full value again once the budget has taken that structure check).
fn refill(build: &Build, v: &mut Verify, plan: &mut Plan, mut checks: Vec<CheckInfo>, limit: f64, later: &Later) {
    loop {
        let now = total_value(&checks, later);
        let mut best: Option<(f64, CheckKey, Built)> = None;
        for key in v.skip.clone() {
            v.skip.remove(&key);
            let (candidate, held) = build(Some(v));
            v.skip.insert(key);
            let closed = closed_steps(&held);
            let fits = makespan(&candidate) <= limit
                && held.iter().any(|c| c.key == key)
                && !held.iter().any(|c| harmful(c, &closed, later));
            let gain = total_value(&held, later) - now;
            if fits && gain > 1e-12 && best.as_ref().is_none_or(|b| gain > b.0) {
                best = Some((gain, key, (candidate, held)));
            }
        }
        let Some((_, key, (candidate, held))) = best else { return };
        v.skip.remove(&key);
        *plan = candidate;
        checks = held;
    }
}

/// Whether plan `a` is better than `b`: a higher `score` (the [`Objective`]'s), or as high and
/// shorter.
fn beats(a: &Plan, b: &Plan, score: &dyn Fn(&Plan) -> f64) -> bool {
    let (sa, sb) = (score(a), score(b));
    let eps = 1e-9 * sb.abs().max(1.0);
    sa > sb + eps || (sa > sb - eps * 1e-3 && makespan(a) < makespan(b) - 1e-6)
}

/// What the local search chooses from and for: the candidate check keys, the makespan limit
/// (infinite without a budget) and the objective's score.
struct Search<'a> {
    candidates: &'a BTreeSet<CheckKey>,
    limit: f64,
    score: &'a dyn Fn(&Plan) -> f64,
}

/// Most plans [`improve`] builds (it stops at a local optimum long before on the bundled and
/// AIDF designs; this bounds its time on a design with hundreds of candidate checks).
const MAX_IMPROVE_BUILDS: usize = 3000;

/// Local search over the check selection under the makespan limit: from `plan` (built with
/// `v`), repeatedly take the best move among the candidates (check keys) that raises the plan's
/// score and still fits. The score is built on [`Plan::planned_success`] (Π (1 − p_unplaced), the
/// cost model's probability that every step ends placed: it counts what each check catches, the
/// aborts its false alarms add and the collapses before a later structure check finds a
/// defect), per expected hour for throughput. A move adds or drops one check, or, where no such
/// move is left, swaps a held check for one that improves the plan but does not fit on its own.
/// Ends at a selection no such move improves.
fn improve(build: &Build, v: &mut Verify, plan: &mut Plan, search: &Search, builds: &mut usize) {
    let Search { candidates, limit, score } = *search;
    // one key per check: a candidate the plan does not hold is skipped, so that adding a step's
    // first look does not bring back further looks or per-action checks nobody chose
    let pin = |v: &mut Verify, held: &[CheckInfo]| {
        v.skip.extend(candidates.iter().filter(|k| !held.iter().any(|c| c.key == **k)));
    };
    let (_, held) = build(Some(v));
    pin(v, &held);
    loop {
        let now = &*plan;
        let mut best: Option<(Verify, Built)> = None;
        // keeps `w`'s plan if it fits and beats the plan now and the best move so far; true when
        // it would raise success but does not fit
        let keep = |w: Verify, built: Built, best: &mut Option<(Verify, Built)>| {
            let fits = makespan(&built.0) <= limit;
            let raises = score(&built.0) > score(now) + 1e-9 * score(now).abs().max(1.0);
            if fits && beats(&built.0, now, score) && best.as_ref().is_none_or(|b| beats(&built.0, &b.1 .0, score)) {
                *best = Some((w, built));
            }
            raises && !fits
        };
        let mut too_long = vec![];
        for &k in candidates {
            if *builds >= MAX_IMPROVE_BUILDS {
                return;
            }
            let mut w = v.clone();
            if !w.skip.remove(&k) {
                w.skip.insert(k);
            }
            let built = build(Some(&w));
            *builds += 1;
            if keep(w, built, &mut best) {
                too_long.push(k);
            }
        }
        if best.is_none() {
            let held: Vec<CheckKey> = candidates.iter().filter(|k| !v.skip.contains(k)).copied().collect();
            for &a in &too_long {
                for &d in &held {
                    if *builds >= MAX_IMPROVE_BUILDS {
                        return;
                    }
                    let mut w = v.clone();
                    w.skip.remove(&a);
                    w.skip.insert(d);
                    let built = build(Some(&w));
                    *builds += 1;
                    keep(w, built, &mut best);
                }
            }
        }
        let Some((mut w, (candidate, held))) = best else { return };
        pin(&mut w, &held);
        *v = w;
        *plan = candidate;
    }
}

/// One pass of cutting `plan`'s `checks` to the makespan `limit`: least value per second first
/// (value: [`check_value`]; cost = the makespan it adds on its own). First only checks whose removal shortens the makespan go (one
/// off the critical path costs nothing and stays); then, if the plan still does not fit, the
/// least valuable ones that only cost time together. Returns the checks `plan` then holds.
fn fit_budget(
    build: &Build,
    v: &mut Verify,
    plan: &mut Plan,
    checks: Vec<CheckInfo>,
    limit: f64,
    later: &Later,
) -> Vec<CheckInfo> {
    let full = makespan(plan);
    let mut held = checks.clone();
    let mut order: Vec<(CheckInfo, f64)> = checks
        .into_iter()
        .map(|c| {
            v.skip.insert(c.key);
            let saving = full - makespan(&build(Some(v)).0);
            v.skip.remove(&c.key);
            (c, saving)
        })
        .collect();
    let closed = closed_steps(&held);
    let per_second = |(c, saving): &(CheckInfo, f64)| check_value(c, &closed, later) / saving.max(1e-9);
    order.sort_by(|a, b| per_second(a).total_cmp(&per_second(b)).then(a.0.key.cmp(&b.0.key)));
    let order: Vec<CheckInfo> = order.into_iter().map(|(c, _)| c).collect();
    for c in &order {
        if makespan(plan) <= limit {
            break;
        }
        v.skip.insert(c.key);
        let (candidate, now) = build(Some(v));
        if makespan(&candidate) < makespan(plan) - 1e-9 {
            *plan = candidate;
            held = now;
        } else {
            v.skip.remove(&c.key);
        }
    }
    for c in &order {
        if makespan(plan) <= limit {
            break;
        }
        if v.skip.insert(c.key) {
            (*plan, held) = build(Some(v));
        }
    }
    held
}

//! Turns a search result into a [`Plan`]: names bricks, lays out actions, inserts perception
//! checks where the predicted failure probability exceeds a threshold.

use crate::cost::{CostModel, SkillContext};
use crate::problem::Problem;
use crate::search::SearchResult;
use schema::plan::{BrickSource, Plan, PlanAction, PlanStep, PLAN_FORMAT, PLAN_VERSION, STRUCTURE_CHECK};
use schema::vocab::{skill, Skill};
use std::collections::BTreeSet;

/// Which actions get a perception check: those whose probability of an unnoticed failure exceeds
/// `threshold`, except the ones in `skip`.
#[derive(Debug, Clone, Default)]
pub struct Verify {
    /// Check where an unnoticed failure is likelier than this.
    pub threshold: f64,
    /// Checked actions, as (step index, index in the meta skill), left without their check.
    pub skip: BTreeSet<CheckKey>,
    /// Most structure checks (looks) after a step (0 counts as 1): a further look is inserted
    /// while what the looks before it leave unnoticed is likelier than `threshold`.
    pub looks: u32,
}

pub use crate::cost::{ASSUMED_INTERVENTION_S, CHECK_FALSE_ALARM, CHECK_RECALL};

/// Most structure looks per step a plan can hold.
pub const MAX_LOOKS: u32 = 8;

/// What a perception check verifies within its step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Checked {
    /// The action at this index in the step's meta skill (a per-action check).
    Action(usize),
    /// The step's structure check (AnomalyCheck after its last action): its n-th look (0: the
    /// first), each from another side view.
    Look(u32),
}

impl Checked {
    /// Which look of its step's structure check this is, or None for a per-action check.
    pub fn look(self) -> Option<u32> {
        match self {
            Checked::Look(n) => Some(n),
            Checked::Action(_) => None,
        }
    }
}

/// Per-action checks first (by action), then structure looks, later looks before earlier ones.
/// The check search breaks ties in this order, so it decides which of two equally good plans
/// is chosen.
impl Ord for Checked {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        use std::cmp::Ordering::{Greater, Less};
        match (self, other) {
            (Checked::Action(a), Checked::Action(b)) => a.cmp(b),
            (Checked::Action(_), Checked::Look(_)) => Less,
            (Checked::Look(_), Checked::Action(_)) => Greater,
            (Checked::Look(a), Checked::Look(b)) => b.cmp(a),
        }
    }
}

impl PartialOrd for Checked {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// A check's identity in a plan: (step index, what it verifies in the step).
pub type CheckKey = (u32, Checked);

/// A perception check the plan holds: the action it verifies and what it protects against.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckInfo {
    /// The step and what the check verifies in it.
    pub key: CheckKey,
    /// Probability that the checked action fails unnoticed without the check (structure check:
    /// that the step leaves a defect its per-action checks miss).
    pub p_undetected: f64,
    /// Probability the check adds of aborting the run, by spending the action's attempts on
    /// retries: the failures it catches and its false alarms ([`abort_harm`]; 0 for a structure
    /// check, whose alarm pauses the run but retries nothing).
    pub harm: f64,
    /// Share of the failures it guards against that the check catches ([`CostModel::check_recall`]).
    pub recall: f64,
}

/// The per-action perception checks [`check_for`] inserts.
pub const PER_ACTION_CHECKS: [&str; 3] = [skill::DETECT_PICK, skill::DETECT_PLACE, skill::DETECT_SUPPORT];

/// The perception check that verifies `skill`, if any: DetectPick after a Pick (and after a
/// Handover, the receiving arm's grasp), DetectPlace after a Place-*, DetectSupport after a
/// Support-*.
pub fn check_for(skill: &str) -> Option<&'static str> {
    Skill::parse(skill).and_then(Skill::check).map(Skill::as_str)
}

/// What a per-action `check` adds to the probability that the run aborts: an attempt ends in a
/// retry when its failure is noticed (by the skill itself, `p_fail − p_undetected`, or by the
/// check, at the cost model's [`CostModel::check_recall`]) or when the check raises a false
/// alarm on a success, and the run aborts when all `cost.max_attempts()` attempts do:
/// q_with^R − q_without^R. When the check defers to the step's structure check on the last
/// attempt (`closed`, [`schema::plan::defers_to_structure_check`]), only the skill's own notice
/// aborts there, q_with^(R−1) · noticed, and the failures the check would have caught on the last
/// attempt go ahead for the structure check, which misses a share 1 − its recall: those are
/// charged too. Zero when the cost model knows no attempt limit.
pub fn abort_harm(cost: &dyn CostModel, check: &str, p_fail: f64, p_undetected: f64, closed: bool) -> f64 {
    let Some(r) = cost.max_attempts().filter(|r| *r > 0) else { return 0.0 };
    let p_fail = p_fail.clamp(0.0, 1.0);
    let p_und = p_undetected.clamp(0.0, p_fail);
    let noticed = p_fail - p_und;
    let recall = cost.check_recall(check).clamp(0.0, 1.0);
    let with = (noticed + p_und * recall + (1.0 - p_fail) * cost.false_alarm(check)).min(1.0);
    let r = i32::try_from(r).unwrap_or(i32::MAX);
    let without = noticed.powi(r);
    if closed && schema::plan::defers_to_structure_check(check) {
        let last = with.powi(r - 1);
        let structure_miss = 1.0 - cost.check_recall(STRUCTURE_CHECK).clamp(0.0, 1.0);
        (last * noticed - without).max(0.0) + last * p_und * recall * structure_miss
    } else {
        (with.powi(r) - without).max(0.0)
    }
}

/// What decides whether a step ends placed (its meta invocation's outcome), accumulated over
/// its actions: the chance that no action uses up its attempts, and that none leaves a defect
/// its own check misses.
#[derive(Debug, Clone, Copy)]
struct StepRisk {
    /// Probability that no action of the step is sent back on every attempt.
    no_abort: f64,
    /// Probability that no action leaves a defect its per-action check (if any) misses.
    no_defect: f64,
    /// Recall of the structure check closing the step, if it has one.
    structure_recall: Option<f64>,
}

impl Default for StepRisk {
    fn default() -> Self {
        StepRisk { no_abort: 1.0, no_defect: 1.0, structure_recall: None }
    }
}

impl StepRisk {
    /// Adds an action that fails with `p_fail`, unnoticed by its skill with `p_undetected`,
    /// verified by the per-action check `checked_by`, in a step a structure check closes or not
    /// (`closed`). An attempt is sent back with probability q (a noticed failure, a failure the
    /// check catches, or its false alarm on a success); the run aborts when all R attempts are
    /// (q^R), and the attempt that goes ahead is a defect the check missed with probability
    /// `left` each time: `left` · (1 + q + … + q^(R−1)). A check that defers to the closing
    /// structure check on the last attempt sends it back only on the skill's own notice
    /// (abort q^(R−1) · noticed) and lets every failure unnoticed by the skill go ahead there:
    /// `left` · (1 + … + q^(R−2)) + q^(R−1) · p_undetected.
    fn action(&mut self, cost: &dyn CostModel, p_fail: f64, p_undetected: f64, checked_by: Option<&str>, closed: bool) {
        let p_fail = p_fail.clamp(0.0, 1.0);
        let p_und = p_undetected.clamp(0.0, p_fail);
        let noticed = p_fail - p_und;
        let (q, left) = match checked_by {
            Some(check) => {
                let r = cost.check_recall(check).clamp(0.0, 1.0);
                ((noticed + p_und * r + (1.0 - p_fail) * cost.false_alarm(check)).min(1.0), p_und * (1.0 - r))
            }
            None => (noticed, p_und),
        };
        let defers = closed && checked_by.is_some_and(schema::plan::defers_to_structure_check);
        let (abort, defect) = match cost.max_attempts().filter(|r| *r > 0) {
            Some(r) => {
                let r = i32::try_from(r).unwrap_or(i32::MAX);
                if defers {
                    let last = q.powi(r - 1);
                    (last * noticed, left * (0..r - 1).map(|i| q.powi(i)).sum::<f64>() + last * p_und)
                } else {
                    (q.powi(r), left * (0..r).map(|i| q.powi(i)).sum::<f64>())
                }
            }
            None if q < 1.0 => (0.0, left / (1.0 - q)),
            None => (0.0, 0.0),
        };
        self.no_abort *= 1.0 - abort;
        self.no_defect *= 1.0 - defect.min(1.0);
    }
}

/// Each step's probability of not ending placed: it aborts, or its defect outlasts its own
/// structure check and every later one (a later structure check that finds it has it re-seated,
/// and the step then counts as placed, unless the structure collapses first, at `collapse` per
/// step end while a defect stands).
fn unplaced(risks: &[StepRisk], collapse: f64) -> Vec<f64> {
    (0..risks.len())
        .map(|k| {
            let own = &risks[k];
            let defect = (1.0 - own.no_defect) * (1.0 - own.structure_recall.unwrap_or(0.0));
            let found = found_later(collapse, risks[k + 1..].iter().map(|r| r.structure_recall));
            1.0 - own.no_abort * (1.0 - defect * (1.0 - found))
        })
        .collect()
}

/// Probability that a defect standing at a step's end is found by a later structure check before
/// the structure collapses: it must survive that step end (`collapse`), then each later step's
/// structure check (`later` in step order, its recall if the step has one) finds it with its
/// recall, and each later step end it survives with 1 − `collapse`.
pub(crate) fn found_later(collapse: f64, later: impl IntoIterator<Item = Option<f64>>) -> f64 {
    let c = collapse.clamp(0.0, 1.0);
    let (mut standing, mut found) = (1.0 - c, 0.0);
    for recall in later {
        if let Some(r) = recall {
            found += standing * r;
            standing *= 1.0 - r;
        }
        standing *= 1.0 - c;
        if standing < 1e-12 {
            break;
        }
    }
    found
}

/// The context of a check-related action of a step: (skill, robot, policy, goal) and whether it
/// is near the structure.
fn step_ctx<'a>(
    design: &'a str,
    info: &crate::problem::StepInfo,
    g: &'a crate::problem::Grounding,
    brick: &'a str,
    (skill, robot, policy, goal): (&'a str, &'a str, &'a str, &'a str),
    near_structure: bool,
) -> SkillContext<'a> {
    SkillContext {
        design,
        skill,
        meta_skill: &g.meta,
        robot,
        policy,
        brick: Some(brick),
        brick_type: info.brick_type,
        brick_uses: 0,
        layer: info.target.z,
        supported: g.support.is_some(),
        step_index: info.index,
        motion_s: 0.0,
        goal,
        near_structure,
    }
}

/// Spare bricks listed per step (least risky first).
pub const MAX_SPARES: usize = 3;

/// Lists each step's spare storage bricks, for the executor to reallocate when the planned
/// brick's pick fails (the paper's b4 → b2): bricks of the step's type that no step uses and the
/// same picking arm reaches, least risky first, at most [`MAX_SPARES`]. The spares are a pool the
/// steps share: several steps may list the same brick and the executor gives it to the first
/// step whose pick fails (a spare is used once per run), so a few spare bricks in storage cover
/// whichever picks fail instead of being tied to one step each.
fn assign_spares(p: &Problem, result: &SearchResult, steps: &mut [PlanStep]) {
    let chosen: Vec<&crate::problem::Grounding> =
        result.choices.iter().enumerate().map(|(k, &c)| &p.steps[k].groundings[c]).collect();
    let taken: BTreeSet<usize> = chosen.iter().map(|g| g.brick).filter(|&b| !p.bricks[b].station).collect();
    let pick_of = |g: &crate::problem::Grounding| g.actions.iter().find(|a| a.skill == skill::PICK).cloned();
    for (k, g) in chosen.iter().enumerate() {
        if p.bricks[g.brick].station {
            continue;
        }
        let Some(pick) = pick_of(g) else { continue };
        let mut spares: Vec<(usize, crate::problem::ActionDraft)> = p.steps[k]
            .groundings
            .iter()
            .filter(|o| o.arms == g.arms && o.meta == g.meta && !p.bricks[o.brick].station && !taken.contains(&o.brick))
            .filter_map(|o| pick_of(o).filter(|a| a.arm == pick.arm).map(|a| (o.brick, a)))
            .collect();
        spares.sort_by(|x, y| x.1.p_fail.total_cmp(&y.1.p_fail).then(x.0.cmp(&y.0)));
        let mut seen = BTreeSet::new();
        spares.retain(|x| seen.insert(x.0));
        steps[k].alternates = spares
            .into_iter()
            .take(MAX_SPARES)
            .map(|(b, a)| schema::plan::BrickAlternate {
                brick: p.bricks[b].name.clone(),
                source: p.bricks[b].source.clone(),
                pick_joints: a.q.clone(),
                p_fail: a.p_fail,
            })
            .collect();
    }
}

/// Builds the plan of `result` and lists its checks; `verify` inserts DetectPick/DetectPlace/
/// DetectSupport after the Pick/Place-*/Handover/Support-* actions it selects, and an AnomalyCheck
/// after a step whose defect would otherwise go unnoticed with probability above the threshold.
///
/// Long by design: actions, checks and step risks are laid out in one pass over the steps,
/// because each check's value depends on the step's risk so far; it reads top to bottom.
#[allow(clippy::too_many_lines)]
pub fn assemble(
    p: &Problem,
    result: &SearchResult,
    cost: &dyn CostModel,
    lambda: f64,
    verify: Option<&Verify>,
    spares: bool,
) -> (Plan, Vec<CheckInfo>) {
    let mut checks = vec![];
    let mut steps = vec![];
    let mut actions: Vec<PlanAction> = vec![];
    let mut station_serial = vec![0u32; p.bricks.len()];
    let mut notes = vec![];
    // probability the structure holds a defect no check has found yet: a structure check finds
    // the defects of every step before it, so what earlier steps left unnoticed carries over
    let mut unchecked = 0.0;
    let mut risks: Vec<StepRisk> = vec![];
    for (k, &choice) in result.choices.iter().enumerate() {
        let info = &p.steps[k];
        let g = &info.groundings[choice];
        let b = &p.bricks[g.brick];
        let (brick, source) = if b.station {
            station_serial[g.brick] += 1;
            let serial = station_serial[g.brick];
            let BrickSource::Station { station, x, y, .. } = &b.source else { unreachable!() };
            (
                format!("{}#{serial}", b.name),
                BrickSource::Station { station: station.clone(), x: *x, y: *y, serial: serial - 1 },
            )
        } else {
            (b.name.clone(), b.source.clone())
        };
        if let Some(n) = &info.note {
            notes.push(n.clone());
        }
        let meta = p.graph.meta_skill(&g.meta);
        let roles: Vec<String> = meta.map(|m| m.roles.clone()).unwrap_or_default();
        // Whether a structure check closes the step decides what a deferring check's last-attempt
        // alarm does (`schema::plan::defers_to_structure_check`), but the structure check is only
        // inserted when what the per-action checks leave is risky enough: the step is laid out
        // assuming it closes where the settings allow one, and again without when it then does not
        // need one (and stays without, so plan and model agree).
        let key = (info.index, Checked::Look(0));
        let primary = g.actions.iter().rev().find(|a| a.role == 0);
        let structure = match (verify, primary, p.graph.skill(STRUCTURE_CHECK)) {
            (Some(v), Some(last), Some(skill)) if !v.skip.contains(&key) => Some((last, skill)),
            _ => None,
        };
        let (actions_before, checks_before) = (actions.len(), checks.len());
        let mut closed = structure.is_some();
        let (mut ids, mut p_ok, mut dur, mut residual, mut risk);
        loop {
            actions.truncate(actions_before);
            checks.truncate(checks_before);
            ids = vec![];
            p_ok = 1.0;
            dur = 0.0;
            // probability that the step leaves a defect no per-action check notices
            residual = 0.0;
            risk = StepRisk::default();
            for a in &g.actions {
                let robot = p.arms[a.arm].name.clone();
                let id = actions.len();
                actions.push(PlanAction {
                    id,
                    step_index: info.index,
                    meta_skill: g.meta.clone(),
                    index_in_meta: a.index_in_meta,
                    skill: a.skill.clone(),
                    robot: robot.clone(),
                    role: roles.get(a.role).cloned().unwrap_or_default(),
                    policy: a.policy.clone(),
                    brick: a.handles_brick.then(|| brick.clone()),
                    goal: a.goal.clone(),
                    goal_joints: a.q.clone(),
                    goal_xyz: a.xyz,
                    expected_duration_s: a.duration_s,
                    p_fail: a.p_fail,
                    inserted: false,
                    nominal_duration_s: a.nominal_s,
                    near_structure: a.near_structure,
                    expected_pause_s: 0.0,
                });
                ids.push(id);
                p_ok *= 1.0 - a.p_fail;
                dur += a.duration_s;
                let actx =
                    step_ctx(&p.design.name, info, g, &brick, (&a.skill, &robot, &a.policy, &a.goal), a.near_structure);
                let (pf_a, p_und) = (cost.p_fail(&actx), cost.p_undetected(&actx));
                let mut checked_by = None;
                if let (Some(v), Some(check)) = (verify, check_for(&a.skill)) {
                    let harm = abort_harm(cost, check, pf_a, p_und, closed);
                    let key = (info.index, Checked::Action(a.index_in_meta));
                    let recall = cost.check_recall(check).clamp(0.0, 1.0);
                    // a check whose retries abort more runs than its catches save is left out
                    let checked = p_und > v.threshold
                        && p_und * recall > harm
                        && !v.skip.contains(&key)
                        && p.graph.skill(check).is_some();
                    residual += if checked { p_und * (1.0 - recall) } else { p_und };
                    if checked {
                        checked_by = Some(check);
                        checks.push(CheckInfo { key, p_undetected: p_und, harm, recall });
                        let policy = p
                            .graph
                            .skill(check)
                            .and_then(|s| s.default_policy())
                            .map(|x| x.id.clone())
                            .unwrap_or_default();
                        let ctx = SkillContext { skill: check, policy: &policy, goal: "inspect", ..actx.clone() };
                        // what the check adds to a run where nothing fails: its own time and the
                        // repeat of the action (and itself) its false alarm on a success costs
                        let look = cost.duration_s(&ctx);
                        let repeat = (1.0 - pf_a) * cost.false_alarm(check).clamp(0.0, 1.0) * (a.duration_s + look);
                        let (d, pf) = (look + repeat, cost.p_fail(&ctx));
                        let nominal = crate::cost::nominal_duration_s(&ctx);
                        // the check runs where the action ended, by the same arm in the same role
                        let checked_action = actions[id].clone();
                        let id = actions.len();
                        actions.push(PlanAction {
                            id,
                            skill: check.to_string(),
                            policy,
                            brick: Some(brick.clone()),
                            goal: "inspect".into(),
                            expected_duration_s: d,
                            p_fail: pf,
                            inserted: true,
                            nominal_duration_s: nominal,
                            ..checked_action
                        });
                        ids.push(id);
                        dur += d;
                        p_ok *= 1.0 - pf;
                    }
                }
                risk.action(cost, pf_a, p_und, checked_by, closed);
            }
            let needs_structure = verify.is_some_and(|v| 1.0 - (1.0 - unchecked) * (1.0 - residual) > v.threshold);
            if closed && !needs_structure {
                closed = false;
                continue;
            }
            break;
        }
        // the structure check: a third-view comparison after the step, run by its primary arm
        let structure_known = verify.is_some() && primary.is_some() && p.graph.skill(STRUCTURE_CHECK).is_some();
        if structure_known {
            unchecked = 1.0 - (1.0 - unchecked) * (1.0 - residual);
            if let (Some((last, skill)), Some(v)) = (structure.filter(|_| closed), verify) {
                // each look (another side view) finds a share `recall` of what the looks before it
                // missed; a further look goes in while what they leave is still above the threshold
                let recall = cost.check_recall(STRUCTURE_CHECK).clamp(0.0, 1.0);
                let policy = skill.default_policy().map(|x| x.id.clone()).unwrap_or_default();
                let robot = p.arms[last.arm].name.clone();
                let ctx = step_ctx(
                    &p.design.name,
                    info,
                    g,
                    &brick,
                    (STRUCTURE_CHECK, &robot, &policy, "inspect"),
                    last.near_structure,
                );
                let (look_s, pf, nominal) =
                    (cost.duration_s(&ctx), cost.p_fail(&ctx), crate::cost::nominal_duration_s(&ctx));
                // what a look adds to a run where nothing fails: its own time and the intervention
                // its false alarm over an intact structure costs (the repair of a defect it finds
                // is the failure's cost, as a noticed failure's retry is); the whole cell waits
                // out that pause, so it is the action's `expected_pause_s`, which the TPG adds to
                // the makespan in full, not part of a duration other arms' work could overlap
                let false_alarm_s = cost.intervention_s().max(0.0) * cost.structure_false_alarm().clamp(0.0, 1.0);
                let mut missed = 1.0;
                for look in 0..v.looks.clamp(1, MAX_LOOKS) {
                    let key = (info.index, Checked::Look(look));
                    if look > 0 && (v.skip.contains(&key) || unchecked <= v.threshold) {
                        break;
                    }
                    checks.push(CheckInfo { key, p_undetected: unchecked, harm: 0.0, recall });
                    let pause = false_alarm_s * (1.0 - unchecked);
                    unchecked *= 1.0 - recall;
                    missed *= 1.0 - recall;
                    let id = actions.len();
                    actions.push(PlanAction {
                        id,
                        step_index: info.index,
                        meta_skill: g.meta.clone(),
                        index_in_meta: last.index_in_meta,
                        skill: STRUCTURE_CHECK.to_string(),
                        robot: robot.clone(),
                        role: roles.first().cloned().unwrap_or_default(),
                        policy: policy.clone(),
                        brick: Some(brick.clone()),
                        goal: "inspect".into(),
                        goal_joints: last.q.clone(),
                        goal_xyz: last.xyz,
                        expected_duration_s: look_s,
                        p_fail: pf,
                        inserted: true,
                        nominal_duration_s: nominal,
                        near_structure: last.near_structure,
                        expected_pause_s: pause,
                    });
                    ids.push(id);
                    dur += look_s + pause;
                    p_ok *= 1.0 - pf;
                }
                risk.structure_recall = Some(1.0 - missed);
            }
            // a defect still unnoticed at the step's end may bring the structure down before a
            // later check can find it: only what stands is left for that check to catch
            unchecked *= 1.0 - cost.collapse_per_step().clamp(0.0, 1.0);
        }
        steps.push(PlanStep {
            step_index: info.index,
            meta_skill: g.meta.clone(),
            brick_type: info.brick_type,
            brick_label: info.label.clone(),
            brick,
            source,
            target: info.target,
            robots: g.arms.iter().map(|a| p.arms[*a].name.clone()).collect(),
            support: g.support,
            support_chosen_by_planner: g.support_by_planner,
            actions: ids,
            expected_duration_s: dur,
            p_fail: 1.0 - p_ok,
            p_unplaced: None,
            alternates: vec![],
        });
        risks.push(risk);
    }
    for (k, p_unplaced) in unplaced(&risks, cost.collapse_per_step()).into_iter().enumerate() {
        steps[k].p_unplaced = Some(p_unplaced);
    }
    notes.push(format!(
        "search: {} expansions, {} generated, {} duplicate states skipped{}",
        result.expansions,
        result.generated,
        result.duplicates,
        if result.greedy { "; expansion budget reached, completed greedily (best child first)" } else { "" }
    ));
    if spares {
        assign_spares(p, result, &mut steps);
    }
    let mut plan = Plan {
        format: PLAN_FORMAT.into(),
        version: PLAN_VERSION,
        plan_id: String::new(),
        design: p.design.name.clone(),
        skill_graph_hash: p.graph.content_hash(),
        cost_model: cost.name(),
        lambda,
        verify_threshold: verify.map(|v| v.threshold),
        steps,
        actions,
        tpg: None,
        notes,
    };
    let digest = schema::sha256::hex(&serde_json::to_vec(&plan).expect("plan serializes"));
    plan.plan_id = format!("plan-{}-{}", plan.design, &digest[..12]);
    (plan, checks)
}

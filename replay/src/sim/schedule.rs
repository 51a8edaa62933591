//! The schedule pass: the attempts placed in time, one after another or along the TPG.

use super::{Attempt, Ctx, Mode};
use std::collections::{BTreeMap, HashMap};

/// Sets every attempt's start time for `ctx.spec.mode`; returns the makespan (s).
pub(super) fn schedule(ctx: &Ctx<'_>, attempts: &mut [Attempt]) -> f64 {
    match ctx.spec.mode {
        Mode::Sequential => {
            let mut t = 0.0;
            for a in attempts.iter_mut() {
                a.start_s = t;
                t += a.duration_s;
            }
        }
        Mode::Tpg => along_tpg(ctx, attempts),
    }
    attempts.iter().map(|a| a.start_s + a.duration_s).fold(0.0, f64::max)
}

/// The TPG's longest paths with the actual durations. An alarm's intervention halts the whole
/// cell: scheduled without it, then every node not yet started when the alarm is raised moves
/// back by the pause.
fn along_tpg(ctx: &Ctx<'_>, attempts: &mut [Attempt]) {
    let (plan, repair_s) = (ctx.plan, ctx.world.detection.repair_s);
    let tpg = plan.tpg.as_ref().expect("a TPG run was checked to have a TPG");
    let mut by_action: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (k, a) in attempts.iter().enumerate() {
        by_action.entry(a.action).or_default().push(k);
    }
    let pause = |k: usize| if attempts[k].alarm.is_some() { repair_s } else { 0.0 };
    let actual: HashMap<usize, f64> =
        by_action.iter().map(|(act, ks)| (*act, ks.iter().map(|&k| attempts[k].duration_s - pause(k)).sum())).collect();
    let paused: HashMap<usize, f64> =
        by_action.iter().map(|(act, ks)| (*act, ks.iter().map(|&k| pause(k)).sum())).collect();
    let durs: Vec<f64> = tpg
        .nodes
        .iter()
        .map(|n| {
            let planned = plan.actions[n.action].expected_duration_s.max(1e-9);
            actual.get(&n.action).map(|a| n.duration_s / planned * a).unwrap_or(0.0)
        })
        .collect();
    let mut preds: Vec<Vec<usize>> = vec![vec![]; tpg.nodes.len()];
    for e in &tpg.edges {
        preds[e.to].push(e.from);
    }
    let mut start = vec![0.0f64; tpg.nodes.len()];
    for v in 0..tpg.nodes.len() {
        start[v] = preds[v].iter().map(|&u| start[u] + durs[u]).fold(0.0, f64::max);
    }
    let mut alarms: Vec<usize> =
        (0..tpg.nodes.len()).filter(|&v| paused.get(&tpg.nodes[v].action).is_some_and(|p| *p > 0.0)).collect();
    alarms.sort_by(|&a, &b| (start[a] + durs[a]).total_cmp(&(start[b] + durs[b])));
    for a in alarms {
        let raised = start[a] + durs[a];
        let p = paused[&tpg.nodes[a].action];
        for (v, s) in start.iter_mut().enumerate() {
            if v != a && *s >= raised - 1e-9 {
                *s += p;
            }
        }
    }
    let mut action_start: HashMap<usize, f64> = HashMap::new();
    for n in &tpg.nodes {
        action_start.entry(n.action).or_insert(start[n.id]);
    }
    for (act, ks) in &by_action {
        let mut t = action_start.get(act).copied().unwrap_or(0.0);
        for &k in ks {
            attempts[k].start_s = t;
            t += attempts[k].duration_s;
        }
    }
}

//! Cross-robot ordering inside a two-robot meta skill, derived from the skills' semantics
//! (instead of AIDF's total order): an action waits for the other robot's action that
//! establishes one of its pre-conditions, a press waits for the support, the supporter holds
//! until the press is done, and the receiver moves on only after the handover.

use schema::condition::Condition;
use schema::graph::SkillGraph;
use schema::vocab::skill;

/// One coupling: action `from` must finish before action `to` starts (indices into the list).
#[derive(Debug, Clone, PartialEq)]
pub struct Coupling {
    /// Earlier action.
    pub from: usize,
    /// Later action.
    pub to: usize,
    /// Why.
    pub reason: String,
}

/// Couplings of a meta skill's actions, given as (skill, robot) in execution order.
pub fn couplings(graph: &SkillGraph, meta: &str, step: u32, actions: &[(&str, &str)]) -> Vec<Coupling> {
    let mut robots: Vec<&str> = actions.iter().map(|a| a.1).collect();
    robots.sort();
    robots.dedup();
    let mut out = vec![];
    if robots.len() < 2 {
        return out;
    }
    let peer_of = |r: &str| robots.iter().find(|x| **x != r).copied().unwrap_or(r).to_string();
    let bind = |c: &Condition, me: &str| {
        let me = me.to_string();
        let peer = peer_of(&me);
        c.rename_robots(&|v| match v {
            "robot" => me.clone(),
            "peer" => peer.clone(),
            o => o.to_string(),
        })
    };
    for (bi, &(bskill, brobot)) in actions.iter().enumerate() {
        if let Some(sb) = graph.skill(bskill) {
            for pre in &sb.pre {
                let pre = bind(pre, brobot);
                let est = (0..bi).rev().find(|&a| {
                    let (askill, arobot) = actions[a];
                    arobot != brobot
                        && graph
                            .skill(askill)
                            .is_some_and(|sa| sa.post.iter().any(|c| bind(c, arobot).establishes(&pre)))
                });
                if let Some(a) = est {
                    out.push(Coupling {
                        from: a,
                        to: bi,
                        reason: format!(
                            "{meta} at step {step}: {} by {} establishes {pre} for {bskill} by {brobot}",
                            actions[a].0, actions[a].1
                        ),
                    });
                }
            }
        }
        if bskill.starts_with("Support") {
            if let Some(press) =
                (bi + 1..actions.len()).find(|&x| actions[x].1 != brobot && actions[x].0.starts_with("Place"))
            {
                out.push(Coupling {
                    from: bi,
                    to: press,
                    reason: format!("{meta} at step {step}: {brobot} supports before {} presses", actions[press].1),
                });
                if let Some(release) = (press + 1..actions.len()).find(|&x| actions[x].1 == brobot) {
                    out.push(Coupling {
                        from: press,
                        to: release,
                        reason: format!("{meta} at step {step}: {brobot} holds the support until the press is done"),
                    });
                }
            }
        }
        if bskill == skill::HANDOVER {
            if let Some(next) = (bi + 1..actions.len()).find(|&x| actions[x].1 != brobot) {
                out.push(Coupling {
                    from: bi,
                    to: next,
                    reason: format!(
                        "{meta} at step {step}: {} moves on only after the handover from {brobot}",
                        actions[next].1
                    ),
                });
            }
        }
    }
    out
}

//! Language instructions: the task string of an episode, generated from the skill's semantics
//! (verb, meta skill, robots, brick, and the `brick_label` / `target` / `goal` context the
//! executor logs), e.g. `pick 2x4 brick b2_3 with left_arm and place it at (24, 25, layer 8)`.

use schema::log::context as key;
use schema::vocab::{meta, skill};
use serde_json::Value;

/// What an instruction is generated from (one candidate episode).
#[derive(Debug, Clone, Default)]
pub struct Semantics<'a> {
    /// `run`, `meta` or `atomic`.
    pub level: &'a str,
    /// Skill or meta skill name (`Pick`, `PickAndPlace`, …).
    pub skill: &'a str,
    /// The skill's verb (`pick`, `place`, `move`, `support`, `hand_over`, `inspect`).
    pub verb: &'a str,
    /// Design of the run.
    pub design: &'a str,
    /// Robots taking part, primary first.
    pub robots: Vec<&'a str>,
    /// Brick instance.
    pub brick: Option<&'a str>,
    /// The invocation's context JSON (may be empty).
    pub context: &'a str,
}

fn brick_phrase(brick: Option<&str>, label: Option<&str>) -> String {
    match (label.filter(|l| !l.is_empty()), brick) {
        (Some(l), Some(b)) => format!("{l} brick {b}"),
        (None, Some(b)) => format!("brick {b}"),
        (Some(l), None) => format!("a {l} brick"),
        (None, None) => "the brick".into(),
    }
}

fn at_phrase(ctx: &Value) -> String {
    match ctx.get(key::TARGET).and_then(|t| t.as_array()) {
        Some(t) if t.len() == 3 => {
            let n = |i: usize| t[i].as_i64().map(|v| v.to_string()).unwrap_or_else(|| t[i].to_string());
            format!(" at ({}, {}, layer {})", n(0), n(1), n(2))
        }
        _ => match ctx.get(key::LAYER).and_then(|l| l.as_i64()) {
            Some(l) => format!(" on layer {l}"),
            None => String::new(),
        },
    }
}

/// The instruction for one episode.
pub fn instruction(s: &Semantics) -> String {
    let ctx: Value = serde_json::from_str(s.context).unwrap_or(Value::Null);
    let label = ctx.get(key::BRICK_LABEL).and_then(|v| v.as_str());
    let brick = brick_phrase(s.brick, label);
    let at = at_phrase(&ctx);
    let r0 = s.robots.first().copied().unwrap_or("the robot");
    let r1 = s.robots.get(1).copied().unwrap_or("the other arm");
    if s.level == "run" {
        return format!("assemble the {} design", s.design);
    }
    if s.level == "meta" {
        return match s.skill {
            meta::PICK_HANDOVER_AND_PLACE => {
                format!("pick {brick} with {r0}, hand it over to {r1} and place it{at}")
            }
            meta::PICK_AND_PLACE_WITH_SUPPORT => {
                format!("pick {brick} with {r0} and place it{at} while {r1} supports the structure")
            }
            _ => format!("pick {brick} with {r0} and place it{at}"),
        };
    }
    match s.verb {
        "pick" => format!("pick {brick} with {r0}"),
        "place" => format!("place {brick}{at} with {r0}"),
        "support" => format!("support the structure below{at} with {r0}"),
        "hand_over" => format!("hand {brick} over with {r0}"),
        "move" => {
            let goal = ctx.get(key::GOAL).and_then(|g| g.as_str()).unwrap_or("the next pose").replace('_', " ");
            format!("move {r0} to {goal}")
        }
        "inspect" => match s.skill {
            skill::DETECT_PICK => format!("check that {r0} holds {brick}"),
            skill::DETECT_PLACE => format!("check that {brick} sits{at}"),
            skill::DETECT_SUPPORT => format!("check that {r0} supports the structure{at}"),
            skill::ANOMALY_CHECK => format!("compare the structure with its model after placing {brick}"),
            other => format!("run {other} with {r0}"),
        },
        other => format!("{} {brick} with {r0}", other.replace('_', " ")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meta_pick_and_place_reads_like_the_issue() {
        let s = Semantics {
            level: "meta",
            skill: "PickAndPlace",
            verb: "pick_and_place",
            design: "tower",
            robots: vec!["left_arm"],
            brick: Some("b2_3"),
            context: r#"{"brick_label":"2x4","target":[24,25,8]}"#,
        };
        assert_eq!(instruction(&s), "pick 2x4 brick b2_3 with left_arm and place it at (24, 25, layer 8)");
    }

    #[test]
    fn atomic_skills_name_their_robot_and_goal() {
        let mut s = Semantics {
            level: "atomic",
            skill: "Transit",
            verb: "move",
            robots: vec!["right_arm"],
            context: r#"{"goal":"pick_approach","layer":3}"#,
            ..Default::default()
        };
        assert_eq!(instruction(&s), "move right_arm to pick approach");
        s.skill = "Place-Down";
        s.verb = "place";
        s.brick = Some("b9_1");
        assert_eq!(instruction(&s), "place brick b9_1 on layer 3 with right_arm");
        s.level = "run";
        s.design = "faucet";
        assert_eq!(instruction(&s), "assemble the faucet design");
    }
}

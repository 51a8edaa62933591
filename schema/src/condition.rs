//! The condition vocabulary: named predicates over the shared cell state.
//!
//! A condition is a literal such as `holding(robot, brick)` or `!gripper_empty(robot)`. Its
//! arguments are *variables* naming entities of the invocation (`robot`, `peer`, `brick`, `step`,
//! `pick_pose`, …). Evaluation against a world state lives with the simulator; this module only
//! fixes the names, arities and argument kinds, so every stage speaks the same language.

use serde::{Deserialize, Serialize};
use std::fmt;

/// The kind of entity a predicate argument refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArgKind {
    /// A robot (bound to a concrete arm when the skill is grounded).
    Robot,
    /// A brick instance.
    Brick,
    /// An assembly step (target pose on the plate).
    Step,
    /// A named pose (joint or Cartesian goal).
    Pose,
}

/// Definition of one predicate of the vocabulary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PredicateDef {
    /// Predicate name as written in conditions.
    pub name: &'static str,
    /// Kinds of its arguments, in order.
    pub args: &'static [ArgKind],
    /// One-line meaning.
    pub doc: &'static str,
}

use ArgKind::*;

/// Every predicate a skill graph may use in its pre- and post-conditions.
pub const PREDICATES: &[PredicateDef] = &[
    PredicateDef { name: "gripper_empty", args: &[Robot], doc: "the robot's gripper holds nothing" },
    PredicateDef { name: "holding", args: &[Robot, Brick], doc: "the robot's gripper holds the brick" },
    PredicateDef {
        name: "in_storage",
        args: &[Brick],
        doc: "the brick is in storage (or at a station) and free to pick",
    },
    PredicateDef { name: "at", args: &[Robot, Pose], doc: "the robot's tool is at the pose" },
    PredicateDef { name: "at_home", args: &[Robot], doc: "the robot is at its home pose" },
    PredicateDef {
        name: "reachable",
        args: &[Robot, Pose],
        doc: "the pose has an IK solution within joint limits for the robot",
    },
    PredicateDef {
        name: "placed",
        args: &[Step],
        doc: "the step's brick is pressed onto the structure at its target pose",
    },
    PredicateDef {
        name: "supported",
        args: &[Step],
        doc: "a support robot holds the structure under (or over) the step's target",
    },
    PredicateDef {
        name: "stable",
        args: &[Step],
        doc: "the step's target connects to the plate or placed bricks through at least one stud, or is supported",
    },
    PredicateDef {
        name: "verified_pick",
        args: &[Robot, Brick],
        doc: "perception confirmed the brick sits correctly in the gripper",
    },
    PredicateDef {
        name: "verified_place",
        args: &[Step],
        doc: "perception confirmed the step's brick is placed correctly",
    },
    PredicateDef {
        name: "verified_support",
        args: &[Step],
        doc: "perception confirmed the support robot holds the structure at the step's target",
    },
    PredicateDef {
        name: "no_anomaly",
        args: &[Step],
        doc: "the anomaly check found the structure intact after the step",
    },
];

/// Looks a predicate up by name.
pub fn predicate(name: &str) -> Option<&'static PredicateDef> {
    PREDICATES.iter().find(|p| p.name == name)
}

/// One literal: a predicate applied to variables, possibly negated.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Condition {
    /// True for `!pred(...)`: the predicate must be (or becomes) false.
    pub negated: bool,
    /// Predicate name (see [`PREDICATES`]).
    pub predicate: String,
    /// Argument variables, e.g. `["robot", "brick"]`.
    pub args: Vec<String>,
}

/// Why a condition string could not be parsed or checked.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConditionError {
    /// Not of the form `name(arg, ...)` or `!name(arg, ...)`.
    #[error("expected `name(arg, ...)` or `!name(arg, ...)`")]
    Syntax,
    /// The predicate is not in the vocabulary.
    #[error("unknown predicate `{0}` (known: {1})")]
    UnknownPredicate(String, String),
    /// Wrong number of arguments.
    #[error("predicate `{name}` takes {expected} argument(s), got {got}")]
    Arity {
        /// Predicate name.
        name: String,
        /// Expected arity.
        expected: usize,
        /// Given arity.
        got: usize,
    },
}

impl Condition {
    /// Parses `name(a, b)` / `!name(a)` and checks the predicate against the vocabulary.
    pub fn parse(text: &str) -> Result<Self, ConditionError> {
        let t = text.trim();
        let (negated, rest) = match t.strip_prefix('!') {
            Some(r) => (true, r.trim_start()),
            None => (false, t),
        };
        let open = rest.find('(').ok_or(ConditionError::Syntax)?;
        let close = rest.rfind(')').ok_or(ConditionError::Syntax)?;
        if close != rest.len() - 1 || close < open {
            return Err(ConditionError::Syntax);
        }
        let name = rest[..open].trim();
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(ConditionError::Syntax);
        }
        let inner = rest[open + 1..close].trim();
        let args: Vec<String> =
            if inner.is_empty() { vec![] } else { inner.split(',').map(|a| a.trim().to_string()).collect() };
        if args.iter().any(|a| a.is_empty() || !a.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')) {
            return Err(ConditionError::Syntax);
        }
        let def = predicate(name).ok_or_else(|| {
            ConditionError::UnknownPredicate(
                name.to_string(),
                PREDICATES.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
            )
        })?;
        if def.args.len() != args.len() {
            return Err(ConditionError::Arity { name: name.to_string(), expected: def.args.len(), got: args.len() });
        }
        Ok(Condition { negated, predicate: name.to_string(), args })
    }

    /// The vocabulary entry of this condition's predicate (always present for parsed conditions).
    pub fn def(&self) -> Option<&'static PredicateDef> {
        predicate(&self.predicate)
    }

    /// The robot-kind arguments: these must match exactly for one literal to establish another;
    /// all other arguments are free variables that unify with anything.
    pub fn robot_args(&self) -> Vec<&str> {
        let Some(def) = self.def() else { return vec![] };
        self.args.iter().zip(def.args).filter(|(_, k)| **k == ArgKind::Robot).map(|(a, _)| a.as_str()).collect()
    }

    /// The identity used when composing effects: predicate plus robot arguments.
    pub fn key(&self) -> (String, Vec<String>) {
        (self.predicate.clone(), self.robot_args().into_iter().map(String::from).collect())
    }

    /// True when this (post-condition) literal makes `pre` true: same predicate and polarity,
    /// same robot arguments; other arguments unify.
    pub fn establishes(&self, pre: &Condition) -> bool {
        self.negated == pre.negated && self.key() == pre.key()
    }

    /// Same literal with robot-kind variables renamed through `map` (role binding).
    pub fn rename_robots(&self, map: &dyn Fn(&str) -> String) -> Condition {
        let def = self.def();
        let args = self
            .args
            .iter()
            .enumerate()
            .map(|(i, a)| match def.and_then(|d| d.args.get(i)) {
                Some(ArgKind::Robot) => map(a),
                _ => a.clone(),
            })
            .collect();
        Condition { negated: self.negated, predicate: self.predicate.clone(), args }
    }

    /// The same literal with the opposite polarity.
    pub fn negate(&self) -> Condition {
        Condition { negated: !self.negated, ..self.clone() }
    }
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.negated {
            f.write_str("!")?;
        }
        write!(f, "{}({})", self.predicate, self.args.join(", "))
    }
}

impl Serialize for Condition {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for Condition {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Condition::parse(&s).map_err(|e| serde::de::Error::custom(format!("condition {s:?}: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints() {
        let c = Condition::parse(" !holding( robot ,brick) ").unwrap();
        assert!(c.negated);
        assert_eq!(c.to_string(), "!holding(robot, brick)");
        assert_eq!(c.robot_args(), vec!["robot"]);
    }

    #[test]
    fn rejects_unknown_and_bad_arity() {
        assert!(matches!(Condition::parse("flying(robot)"), Err(ConditionError::UnknownPredicate(..))));
        assert!(matches!(Condition::parse("holding(robot)"), Err(ConditionError::Arity { .. })));
        assert_eq!(Condition::parse("holding robot"), Err(ConditionError::Syntax));
    }

    #[test]
    fn establishes_unifies_non_robot_args() {
        let post = Condition::parse("at(robot, goal)").unwrap();
        assert!(post.establishes(&Condition::parse("at(robot, pick_pose)").unwrap()));
        assert!(!post.establishes(&Condition::parse("at(peer, pick_pose)").unwrap()));
        assert!(!post.establishes(&Condition::parse("!at(robot, pick_pose)").unwrap()));
    }
}

//! The Skill Graph: robots, objects, atomic skills, meta skills and the edges between skills.

use crate::condition::Condition;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;

/// A robot of the cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    /// Unique name, e.g. `left_arm`.
    pub name: String,
    /// Robot type the skills' nouns refer to, e.g. `gp4`.
    #[serde(rename = "type")]
    pub robot_type: String,
    /// Gripper type, e.g. `lego`.
    pub gripper: String,
    /// Sensors mounted on the arm, e.g. `["fts"]`.
    #[serde(default)]
    pub sensors: Vec<String>,
    /// Home pose in degrees, one entry per joint.
    #[serde(default)]
    pub home_deg: Vec<f64>,
}

/// A kind of object skills act on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectType {
    /// Object type name, e.g. `lego_brick`.
    pub name: String,
    /// What it is.
    #[serde(default)]
    pub description: String,
}

/// The nouns a skill applies to: which robot types, grippers and object types.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Nouns {
    /// Robot types able to execute the skill.
    #[serde(default)]
    pub robot_types: Vec<String>,
    /// Gripper types able to execute the skill (empty = any).
    #[serde(default)]
    pub grippers: Vec<String>,
    /// Object types the skill manipulates (empty = none).
    #[serde(default)]
    pub objects: Vec<String>,
}

/// One implementation of a skill with its default parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Policy {
    /// Implementation id, e.g. `rrt_connect`.
    pub id: String,
    /// Default parameters (AIDF's `default_params`).
    #[serde(default)]
    pub params: Map<String, Value>,
}

/// An atomic, directly executable skill: (verb, nouns, policy, pre, post, evaluator).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Skill {
    /// Unique skill name, e.g. `Place-Down`.
    pub name: String,
    /// The verb, e.g. `place`.
    pub verb: String,
    /// What it applies to.
    #[serde(default)]
    pub nouns: Nouns,
    /// Implementations; the first is the default.
    pub policies: Vec<Policy>,
    /// Conditions that must hold before execution.
    #[serde(default)]
    pub pre: Vec<Condition>,
    /// Conditions the skill establishes on success.
    #[serde(default)]
    pub post: Vec<Condition>,
    /// Evaluator id scoring this skill, e.g. `beta_binomial`.
    #[serde(default = "default_evaluator")]
    pub evaluator: String,
    /// True for perception skills (DetectPick, DetectPlace, AnomalyCheck).
    #[serde(default)]
    pub perception: bool,
}

fn default_evaluator() -> String {
    "beta_binomial".to_string()
}

impl Skill {
    /// The default policy (the first one).
    pub fn default_policy(&self) -> Option<&Policy> {
        self.policies.first()
    }
}

/// Whether a meta skill's atomic skills run one after the other or as a spatial composition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MetaKind {
    /// Ordered in time.
    #[default]
    Temporal,
    /// Composed in space (e.g. translate with rotation).
    Spatial,
    /// A closed-loop composition of a state estimator and an action executor (AIDF "functional").
    Functional,
}

/// One atomic step of a meta skill.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetaStep {
    /// Name of the atomic skill.
    pub skill: String,
    /// Index of the robot role executing it (0 = primary, 1 = helper).
    pub role: usize,
}

/// A meta skill: ordered atomic skills with robot roles and its own pre/post.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetaSkill {
    /// Unique name, e.g. `PickAndPlace`.
    pub name: String,
    /// Temporal or spatial composition.
    #[serde(default)]
    pub kind: MetaKind,
    /// Role names, one per robot taking part (index = role), e.g. `["primary", "helper"]`.
    pub roles: Vec<String>,
    /// The atomic steps in order.
    pub steps: Vec<MetaStep>,
    /// Pre-conditions over role variables; derived from the steps when the file gives none.
    #[serde(default)]
    pub pre: Vec<Condition>,
    /// Post-conditions over role variables; derived from the steps when the file gives none.
    #[serde(default)]
    pub post: Vec<Condition>,
}

/// Standard role names by index.
pub const ROLE_NAMES: [&str; 4] = ["primary", "helper", "third", "fourth"];

/// A directed edge s_i → s_j: a post-condition of `from` establishes a pre-condition of `to`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Edge {
    /// Source skill (or meta skill) name.
    pub from: String,
    /// Target skill (or meta skill) name.
    pub to: String,
    /// The pre-conditions of `to` that `from` establishes, as written in `to`.
    pub via: Vec<String>,
}

/// The whole Skill Graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillGraph {
    /// Graph name, e.g. `lego-dual-gp4`.
    pub name: String,
    /// Robots of the cell.
    pub robots: Vec<Robot>,
    /// Object types.
    pub objects: Vec<ObjectType>,
    /// Atomic skills.
    pub skills: Vec<Skill>,
    /// Meta skills.
    pub meta_skills: Vec<MetaSkill>,
}

impl SkillGraph {
    /// Finds an atomic skill by name.
    pub fn skill(&self, name: &str) -> Option<&Skill> {
        self.skills.iter().find(|s| s.name == name)
    }

    /// Finds a meta skill by name.
    pub fn meta_skill(&self, name: &str) -> Option<&MetaSkill> {
        self.meta_skills.iter().find(|s| s.name == name)
    }

    /// Finds a robot by name.
    pub fn robot(&self, name: &str) -> Option<&Robot> {
        self.robots.iter().find(|r| r.name == name)
    }

    /// Atomic-level edges: s_i → s_j where a post of s_i establishes a pre of s_j.
    pub fn edges(&self) -> Vec<Edge> {
        edges_between(self.skills.iter().map(|s| (s.name.as_str(), &s.pre[..], &s.post[..])))
    }

    /// Meta-level edges, with role variables wildcarded (roles bind to different robots).
    pub fn meta_edges(&self) -> Vec<Edge> {
        let unrole = |c: &Condition| c.rename_robots(&|_| "robot".to_string());
        let owned: Vec<(String, Vec<Condition>, Vec<Condition>)> = self
            .meta_skills
            .iter()
            .map(|m| (m.name.clone(), m.pre.iter().map(unrole).collect(), m.post.iter().map(unrole).collect()))
            .collect();
        edges_between(owned.iter().map(|(n, pre, post)| (n.as_str(), &pre[..], &post[..])))
    }

    /// Fills in the pre/post of every meta skill that has none, by composing its steps.
    pub fn derive_meta_conditions(&mut self) -> Result<(), MetaConditionsError> {
        let mut problems = vec![];
        for i in 0..self.meta_skills.len() {
            if !self.meta_skills[i].pre.is_empty() || !self.meta_skills[i].post.is_empty() {
                continue;
            }
            match compose(self, &self.meta_skills[i]) {
                Ok((pre, post)) => {
                    self.meta_skills[i].pre = pre;
                    self.meta_skills[i].post = post;
                }
                Err(e) => problems.push(*e),
            }
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(MetaConditionsError { problems })
        }
    }

    /// A stable content hash (sha256 of the canonical JSON), logged with every run.
    pub fn content_hash(&self) -> String {
        let json = serde_json::to_vec(self).expect("skill graph serializes");
        crate::sha256::hex(&json)
    }

    /// Graphviz DOT of the atomic skills (boxes), meta skills (clusters of their steps) and edges.
    pub fn to_dot(&self) -> String {
        let mut out = String::new();
        out.push_str(&format!(
            "digraph {:?} {{\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\"];\n",
            self.name
        ));
        for s in &self.skills {
            let shape = if s.perception { "ellipse" } else { "box" };
            out.push_str(&format!(
                "  {:?} [shape={shape}, label={:?}];\n",
                s.name,
                format!("{}\\n({})", s.name, s.verb)
            ));
        }
        for e in self.edges() {
            out.push_str(&format!("  {:?} -> {:?} [label={:?}];\n", e.from, e.to, e.via.join("\\n")));
        }
        for (i, m) in self.meta_skills.iter().enumerate() {
            out.push_str(&format!("  subgraph cluster_{i} {{\n    label={:?};\n    style=dashed;\n", m.name));
            for (k, st) in m.steps.iter().enumerate() {
                let role = m.roles.get(st.role).map(String::as_str).unwrap_or("?");
                out.push_str(&format!(
                    "    \"{}#{k}\" [label={:?}, shape=note];\n",
                    m.name,
                    format!("{k}: {} [{role}]", st.skill)
                ));
                if k > 0 {
                    out.push_str(&format!("    \"{}#{}\" -> \"{}#{k}\" [style=dotted];\n", m.name, k - 1, m.name));
                }
            }
            out.push_str("  }\n");
        }
        out.push_str("}\n");
        out
    }
}

fn edges_between<'a>(items: impl Iterator<Item = (&'a str, &'a [Condition], &'a [Condition])> + Clone) -> Vec<Edge> {
    let mut edges = vec![];
    for (from, _, post) in items.clone() {
        for (to, pre, _) in items.clone() {
            let via: Vec<String> =
                pre.iter().filter(|p| post.iter().any(|q| q.establishes(p))).map(|p| p.to_string()).collect();
            if !via.is_empty() {
                edges.push(Edge { from: from.to_string(), to: to.to_string(), via });
            }
        }
    }
    edges
}

/// Why a meta skill's steps do not compose into one pre/post.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ComposeError {
    /// A step names a skill the graph does not have.
    #[error("meta skill {meta}: step {step} uses unknown skill {skill}")]
    UnknownSkill {
        /// The meta skill.
        meta: String,
        /// Index of the step.
        step: usize,
        /// The unknown skill name.
        skill: String,
    },
    /// A step uses a role index past the meta skill's roles.
    #[error("meta skill {meta}: step {step} uses role {role} but only {roles} roles exist")]
    UnknownRole {
        /// The meta skill.
        meta: String,
        /// Index of the step.
        step: usize,
        /// The role index used.
        role: usize,
        /// How many roles exist.
        roles: usize,
    },
    /// A step requires a condition that an earlier step made false (or true).
    #[error(
        "meta skill {meta}: step {step} ({skill} by {role}) requires {requires} but an earlier step made it {earlier}"
    )]
    Contradiction {
        /// The meta skill.
        meta: String,
        /// Index of the step.
        step: usize,
        /// The step's skill.
        skill: String,
        /// The robot bound to the step.
        role: String,
        /// The condition the step requires.
        requires: String,
        /// The condition an earlier step left.
        earlier: String,
    },
}

/// Every meta skill whose conditions could not be derived, with the reason.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}", problems.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
pub struct MetaConditionsError {
    /// One entry per meta skill that failed.
    pub problems: Vec<ComposeError>,
}

/// Composes a meta skill's atomic steps into its pre and post conditions.
///
/// Each atomic step's `robot` variable is bound to its role name and `peer` to the other role.
/// A step's pre-condition not established by an earlier step becomes a meta pre-condition; one that
/// an earlier step made false is an inconsistency. The post-conditions are the net effect.
pub fn compose(graph: &SkillGraph, meta: &MetaSkill) -> Result<(Vec<Condition>, Vec<Condition>), Box<ComposeError>> {
    let mut pre: Vec<Condition> = vec![];
    // net effect keyed by (predicate, robot args) → literal, in first-touched order
    let mut effect: BTreeMap<(String, Vec<String>), (usize, Condition)> = BTreeMap::new();
    let mut order = 0usize;
    for (k, step) in meta.steps.iter().enumerate() {
        let skill = graph.skill(&step.skill).ok_or_else(|| ComposeError::UnknownSkill {
            meta: meta.name.clone(),
            step: k,
            skill: step.skill.clone(),
        })?;
        let role = meta
            .roles
            .get(step.role)
            .ok_or_else(|| ComposeError::UnknownRole {
                meta: meta.name.clone(),
                step: k,
                role: step.role,
                roles: meta.roles.len(),
            })?
            .clone();
        let peer = meta
            .roles
            .iter()
            .enumerate()
            .find(|(i, _)| *i != step.role)
            .map(|(_, r)| r.clone())
            .unwrap_or_else(|| role.clone());
        let bind = |v: &str| -> String {
            match v {
                "robot" => role.clone(),
                "peer" => peer.clone(),
                other => other.to_string(),
            }
        };
        for c in &skill.pre {
            let c = c.rename_robots(&bind);
            match effect.get(&c.key()) {
                Some((_, e)) if e.negated == c.negated => {}
                Some((_, e)) => {
                    return Err(Box::new(ComposeError::Contradiction {
                        meta: meta.name.clone(),
                        step: k,
                        skill: step.skill.clone(),
                        role: role.clone(),
                        requires: c.to_string(),
                        earlier: e.to_string(),
                    }))
                }
                None => {
                    if !pre.contains(&c) {
                        pre.push(c);
                    }
                }
            }
        }
        for c in &skill.post {
            let c = c.rename_robots(&bind);
            let entry = effect.entry(c.key()).or_insert((order, c.clone()));
            entry.1 = c;
            order += 1;
        }
    }
    let mut post: Vec<(usize, Condition)> = effect.into_values().collect();
    post.sort_by_key(|(o, _)| *o);
    Ok((pre, post.into_iter().map(|(_, c)| c).collect()))
}

//! The cell's vocabulary as types: skills, meta skills, failure modes, how a run ended, the
//! executor modes and the transit bandits. Each word's string (as logged, stored in the lake and
//! typed on the command line) is defined here once.
//!
//! ```
//! use schema::vocab::Skill;
//! assert_eq!(Skill::PlaceDown.as_str(), "Place-Down");
//! assert_eq!("Place-Down".parse::<Skill>(), Ok(Skill::PlaceDown));
//! assert!(Skill::parse("Weld").is_none()); // a skill graph may name skills this cell lacks
//! ```

use std::fmt;

/// A string that names no word of a vocabulary.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {kind} {value:?} (expected one of: {expected})")]
pub struct UnknownWord {
    /// The vocabulary ("skill", "failure mode", …).
    pub kind: &'static str,
    /// The string given.
    pub value: String,
    /// The words it knows, comma-separated.
    pub expected: String,
}

/// What every vocabulary enum has: its words' strings, and parsing them.
pub trait Word: Copy + Sized + 'static {
    /// Every word's string, in definition order.
    const NAMES: &'static [&'static str];
    /// The string it is written as.
    fn name(self) -> &'static str;
    /// The word `s` names, if any.
    fn from_name(s: &str) -> Option<Self>;
}

/// Defines a vocabulary enum with its strings (the first is the one written; further ones are
/// accepted when parsing).
macro_rules! vocabulary {
    ($(#[$meta:meta])* $name:ident, $kind:literal {
        $($(#[$vmeta:meta])* $var:ident = $s:literal $(| $alias:literal)*,)*
    }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $name {
            $($(#[$vmeta])* $var,)*
        }

        impl $name {
            /// Every word, in definition order.
            pub const ALL: &'static [$name] = &[$($name::$var,)*];
            /// Every word's string, in definition order.
            pub const NAMES: &'static [&'static str] = &[$($s,)*];

            /// The string it is written as.
            pub const fn as_str(self) -> &'static str {
                match self {
                    $($name::$var => $s,)*
                }
            }

            /// The word `s` names, if any.
            pub fn parse(s: &str) -> Option<$name> {
                match s {
                    $($s $(| $alias)* => Some($name::$var),)*
                    _ => None,
                }
            }
        }

        impl Word for $name {
            const NAMES: &'static [&'static str] = $name::NAMES;
            fn name(self) -> &'static str {
                self.as_str()
            }
            fn from_name(s: &str) -> Option<$name> {
                $name::parse(s)
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl std::str::FromStr for $name {
            type Err = UnknownWord;
            fn from_str(s: &str) -> Result<$name, UnknownWord> {
                $name::parse(s).ok_or_else(|| UnknownWord {
                    kind: $kind,
                    value: s.to_string(),
                    expected: $name::NAMES.join(", "),
                })
            }
        }
    };
}

vocabulary! {
    /// An atomic skill of the dual-arm LEGO cell (the bundled skill graph's skills).
    Skill, "skill" {
        /// Grasp a brick from storage.
        Pick = "Pick",
        /// Press a brick down onto the structure.
        PlaceDown = "Place-Down",
        /// Press a brick up from below onto the structure.
        PlaceUp = "Place-Up",
        /// Hold the structure from above while the other arm presses.
        SupportTop = "Support-Top",
        /// Hold the structure from below while the other arm presses.
        SupportBottom = "Support-Bottom",
        /// Pass a brick from one arm to the other.
        Handover = "Handover",
        /// A collision-free move between two poses.
        Transit = "Transit",
        /// Third-view comparison of the structure with its model (the structure check).
        AnomalyCheck = "AnomalyCheck",
        /// Wrist-camera check of a grasp.
        DetectPick = "DetectPick",
        /// Check of a placement.
        DetectPlace = "DetectPlace",
        /// Check of a support.
        DetectSupport = "DetectSupport",
    }
}

vocabulary! {
    /// What a skill does (a skill's `verb`).
    Verb, "verb" {
        /// Grasp.
        Pick = "pick",
        /// Press onto the structure.
        Place = "place",
        /// Hold the structure.
        Support = "support",
        /// Pass between arms.
        HandOver = "hand_over",
        /// Move without contact.
        Move = "move",
        /// Look (perception).
        Inspect = "inspect",
    }
}

impl Skill {
    /// The skill's verb in the bundled skill graph.
    pub fn verb(self) -> Verb {
        match self {
            Skill::Pick => Verb::Pick,
            Skill::PlaceDown | Skill::PlaceUp => Verb::Place,
            Skill::SupportTop | Skill::SupportBottom => Verb::Support,
            Skill::Handover => Verb::HandOver,
            Skill::Transit => Verb::Move,
            Skill::AnomalyCheck | Skill::DetectPick | Skill::DetectPlace | Skill::DetectSupport => Verb::Inspect,
        }
    }

    /// A contact skill: it touches a brick or the structure (force-checked, wear-relevant).
    pub fn is_contact(self) -> bool {
        matches!(
            self,
            Skill::Pick
                | Skill::PlaceDown
                | Skill::PlaceUp
                | Skill::SupportTop
                | Skill::SupportBottom
                | Skill::Handover
        )
    }

    /// A placement (`Place-Down` or `Place-Up`).
    pub fn is_place(self) -> bool {
        matches!(self, Skill::PlaceDown | Skill::PlaceUp)
    }

    /// A support (`Support-Top` or `Support-Bottom`).
    pub fn is_support(self) -> bool {
        matches!(self, Skill::SupportTop | Skill::SupportBottom)
    }

    /// A perception check the planner inserts.
    pub fn is_check(self) -> bool {
        matches!(self, Skill::AnomalyCheck | Skill::DetectPick | Skill::DetectPlace | Skill::DetectSupport)
    }

    /// The per-action perception check that verifies this skill, if any: DetectPick after a Pick
    /// (and after a Handover, the receiving arm's grasp), DetectPlace after a placement,
    /// DetectSupport after a support.
    pub fn check(self) -> Option<Skill> {
        match self {
            Skill::Pick | Skill::Handover => Some(Skill::DetectPick),
            Skill::PlaceDown | Skill::PlaceUp => Some(Skill::DetectPlace),
            Skill::SupportTop | Skill::SupportBottom => Some(Skill::DetectSupport),
            _ => None,
        }
    }
}

vocabulary! {
    /// A meta skill of the bundled skill graph: the atomic skills one assembly step runs.
    MetaSkill, "meta skill" {
        /// Pick a brick and place it.
        PickAndPlace = "PickAndPlace",
        /// Pick and place while the other arm supports the structure.
        PickAndPlaceWithSupport = "PickAndPlaceWithSupport",
        /// Pick, hand over to the other arm, which places.
        PickHandoverAndPlace = "PickHandoverAndPlace",
    }
}

vocabulary! {
    /// Why an attempt failed, as the simulated cell logs it (`failure_mode`).
    FailureMode, "failure mode" {
        /// The motion planner found no path in time.
        PlanningFailed = "planning_failed",
        /// The gripper did not hold the brick.
        GraspFailed = "grasp_failed",
        /// A worn brick slipped out of the grasp.
        WornBrick = "worn_brick",
        /// The press did not seat the brick.
        PressFailed = "press_failed",
        /// The brick went down off its studs (calibration offset).
        Misaligned = "misaligned",
        /// An unsupported structure gave under the press.
        UnsupportedDeflection = "unsupported_deflection",
        /// The supporting arm slipped.
        SupportSlipped = "support_slipped",
        /// The brick fell during a handover.
        HandoverDropped = "handover_dropped",
    }
}

vocabulary! {
    /// Why a run ended (`reason` of the run end).
    RunEnd, "run end reason" {
        /// Every step placed, no defect left.
        Completed = "completed",
        /// Every step done, but a defect nothing found is still in the structure.
        CompletedWithDefects = "completed_with_defects",
        /// The structure collapsed on an undetected defect.
        Collapse = "collapse",
        /// One action used up its attempts on noticed failures and false alarms.
        AbortedAfterRetries = "aborted_after_retries",
    }
}

vocabulary! {
    /// How a plan is executed (`--mode`).
    Mode, "executor mode" {
        /// One robot active at a time, actions in plan order.
        Sequential = "seq" | "sequential",
        /// Both arms concurrently, respecting the plan's TPG edges.
        Tpg = "tpg",
    }
}

vocabulary! {
    /// Which bandit picks transit algorithms (`--bandit`).
    Bandit, "bandit" {
        /// Thompson sampling.
        Thompson = "thompson",
        /// LinUCB.
        LinUcb = "linucb",
        /// None: the plan's algorithm.
        Off = "off",
    }
}

vocabulary! {
    /// A transit (motion planning) algorithm of the bundled skill graph.
    TransitPolicy, "transit algorithm" {
        /// RRT-Connect.
        RrtConnect = "rrt_connect",
        /// BIT*.
        BitStar = "bit_star",
    }
}

/// The skills' strings as constants, for code that matches names read from a skill graph
/// (`match name { skill::PICK => … }`); each is its [`Skill`]'s string.
pub mod skill {
    use super::Skill;
    /// [`Skill::Pick`].
    pub const PICK: &str = Skill::Pick.as_str();
    /// [`Skill::PlaceDown`].
    pub const PLACE_DOWN: &str = Skill::PlaceDown.as_str();
    /// [`Skill::PlaceUp`].
    pub const PLACE_UP: &str = Skill::PlaceUp.as_str();
    /// [`Skill::SupportTop`].
    pub const SUPPORT_TOP: &str = Skill::SupportTop.as_str();
    /// [`Skill::SupportBottom`].
    pub const SUPPORT_BOTTOM: &str = Skill::SupportBottom.as_str();
    /// [`Skill::Handover`].
    pub const HANDOVER: &str = Skill::Handover.as_str();
    /// [`Skill::Transit`].
    pub const TRANSIT: &str = Skill::Transit.as_str();
    /// [`Skill::AnomalyCheck`].
    pub const ANOMALY_CHECK: &str = Skill::AnomalyCheck.as_str();
    /// [`Skill::DetectPick`].
    pub const DETECT_PICK: &str = Skill::DetectPick.as_str();
    /// [`Skill::DetectPlace`].
    pub const DETECT_PLACE: &str = Skill::DetectPlace.as_str();
    /// [`Skill::DetectSupport`].
    pub const DETECT_SUPPORT: &str = Skill::DetectSupport.as_str();
}

/// The meta skills' strings as constants (see [`skill`]).
pub mod meta {
    use super::MetaSkill;
    /// [`MetaSkill::PickAndPlace`].
    pub const PICK_AND_PLACE: &str = MetaSkill::PickAndPlace.as_str();
    /// [`MetaSkill::PickAndPlaceWithSupport`].
    pub const PICK_AND_PLACE_WITH_SUPPORT: &str = MetaSkill::PickAndPlaceWithSupport.as_str();
    /// [`MetaSkill::PickHandoverAndPlace`].
    pub const PICK_HANDOVER_AND_PLACE: &str = MetaSkill::PickHandoverAndPlace.as_str();
}

/// The failure modes' strings as constants (see [`skill`]).
pub mod failure {
    use super::FailureMode;
    /// [`FailureMode::PlanningFailed`].
    pub const PLANNING_FAILED: &str = FailureMode::PlanningFailed.as_str();
    /// [`FailureMode::GraspFailed`].
    pub const GRASP_FAILED: &str = FailureMode::GraspFailed.as_str();
    /// [`FailureMode::WornBrick`].
    pub const WORN_BRICK: &str = FailureMode::WornBrick.as_str();
    /// [`FailureMode::PressFailed`].
    pub const PRESS_FAILED: &str = FailureMode::PressFailed.as_str();
    /// [`FailureMode::Misaligned`].
    pub const MISALIGNED: &str = FailureMode::Misaligned.as_str();
    /// [`FailureMode::UnsupportedDeflection`].
    pub const UNSUPPORTED_DEFLECTION: &str = FailureMode::UnsupportedDeflection.as_str();
    /// [`FailureMode::SupportSlipped`].
    pub const SUPPORT_SLIPPED: &str = FailureMode::SupportSlipped.as_str();
    /// [`FailureMode::HandoverDropped`].
    pub const HANDOVER_DROPPED: &str = FailureMode::HandoverDropped.as_str();
}

/// The transit algorithms' strings as constants (see [`skill`]).
pub mod policy {
    use super::TransitPolicy;
    /// [`TransitPolicy::RrtConnect`].
    pub const RRT_CONNECT: &str = TransitPolicy::RrtConnect.as_str();
    /// [`TransitPolicy::BitStar`].
    pub const BIT_STAR: &str = TransitPolicy::BitStar.as_str();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every word's string parses back to the word, and the strings of a vocabulary are distinct.
    fn round_trips<T: Copy + PartialEq + fmt::Debug + std::str::FromStr + fmt::Display>(all: &[T], names: &[&str]) {
        assert_eq!(all.len(), names.len());
        for (w, n) in all.iter().zip(names) {
            assert_eq!(w.to_string(), *n);
            assert!(n.parse::<T>().ok() == Some(*w), "{n}");
        }
        let mut sorted = names.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len());
    }

    #[test]
    fn every_vocabulary_round_trips() {
        round_trips(Skill::ALL, Skill::NAMES);
        round_trips(MetaSkill::ALL, MetaSkill::NAMES);
        round_trips(Verb::ALL, Verb::NAMES);
        round_trips(FailureMode::ALL, FailureMode::NAMES);
        round_trips(RunEnd::ALL, RunEnd::NAMES);
        round_trips(Mode::ALL, Mode::NAMES);
        round_trips(Bandit::ALL, Bandit::NAMES);
        round_trips(TransitPolicy::ALL, TransitPolicy::NAMES);
        assert_eq!(Mode::parse("sequential"), Some(Mode::Sequential));
        let e = "Weld".parse::<Skill>().unwrap_err();
        assert!(e.to_string().contains("unknown skill \"Weld\""), "{e}");
    }

    #[test]
    fn the_bundled_skill_graph_uses_exactly_this_vocabulary() {
        let (g, _) = crate::format::bundled_graph();
        let mut skills: Vec<&str> = g.skills.iter().map(|s| s.name.as_str()).collect();
        skills.sort_unstable();
        let mut ours = Skill::NAMES.to_vec();
        ours.sort_unstable();
        assert_eq!(skills, ours);
        for s in &g.skills {
            let skill = Skill::parse(&s.name).expect("a skill of the vocabulary");
            assert_eq!(s.verb, skill.verb().as_str(), "{}", s.name);
        }
        let mut metas: Vec<&str> = g.meta_skills.iter().map(|s| s.name.as_str()).collect();
        metas.sort_unstable();
        assert_eq!(metas, MetaSkill::NAMES);
        let transit = g.skills.iter().find(|s| s.name == Skill::Transit.as_str()).expect("Transit");
        let policies: Vec<&str> = transit.policies.iter().map(|p| p.id.as_str()).collect();
        assert_eq!(policies, TransitPolicy::NAMES);
    }
}

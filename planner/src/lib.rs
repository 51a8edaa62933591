//! # planner
//!
//! Best-first (A*) grounding of an assembly task into a skill plan over the skill graph from
//! `schema`: each step becomes a meta skill with a primary robot, a helper role and a brick
//! instance, checked against pre-conditions (brick availability, gripper state, reachability via
//! forward/inverse kinematics, support and stability). The planner knows only the [`CostModel`]
//! trait (expected duration and failure probability of a grounded skill); a static default ships
//! here and the fitted models from `evaluators` plug in behind the same trait. Plans are
//! post-processed into a Temporal Plan Graph (TPG) for asynchronous two-robot execution and can be
//! exported to AIDF's `skillplan.json`.

pub mod kin;

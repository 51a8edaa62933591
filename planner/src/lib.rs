//! # planner
//!
//! Best-first (A*) grounding of an assembly task into a skill plan over the skill graph from
//! `schema`: each step becomes a meta skill with a primary robot, a helper role and a brick
//! instance, checked against pre-conditions (brick availability, gripper state, reachability via
//! forward/inverse kinematics, support and stability). The planner knows only a `CostModel` trait
//! (expected duration and failure probability of a grounded skill); a static default ships here and
//! the fitted models from `evaluators` plug in behind the same trait. It also post-processes plans
//! into a Temporal Plan Graph (TPG) for asynchronous two-robot execution.
//!
//! Not built yet: this crate is a placeholder until the planner issue lands.

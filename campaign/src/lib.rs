//! # campaign
//!
//! The closed improvement loop of skillbase, as a library: plan → simulate → ingest → retrain →
//! plan again, round after round, on the simulated cell.
//!
//! - [`pool`]: many simulated runs on a few threads (`skillbase simulate` uses it too).
//! - [`planning`]: the planner settings shared by `plan`, `simulate` and `demo`.
//! - [`advisor`]: the executor's advisor backed by fitted evaluators.
//! - [`designs`]: the designs a campaign builds.
//! - [`rounds`]: the rounds, the maintenance policy between them, and the final analyses.
//! - [`truth`]: estimates against the hidden world, and the bandit's regret.
//! - [`report`]: table cells, pooled success and the HTML report.
//!
//! The CLI's `demo` parses flags, calls [`rounds::run`] and prints the [`rounds::CampaignReport`].

pub mod advisor;
pub mod designs;
mod error;
pub mod planning;
pub mod pool;
pub mod report;
pub mod rounds;
pub mod truth;

pub use error::CampaignError;
pub use rounds::{run, CampaignOptions, CampaignReport, Observer, RoundStats};

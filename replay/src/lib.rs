//! # replay
//!
//! Execution of skill plans: the simulated dual-arm LEGO cell (hidden failure model, brick wear,
//! calibration drift, motion planners that differ by context, perception with true/false positive
//! rates), the sequential and TPG-asynchronous executors in simulated time, and the replay check
//! that re-executes a logged run and compares the logs. Every run is logged through
//! `schema::recorder`, exactly as a real cell integration would log it.

pub mod aidf_plan;
pub mod render;
pub mod sim;
pub mod verify;
pub mod world;

pub use sim::{simulate, simulate_with, Advisor, Mode, NoAdvisor, RunResult, RunSpec, SimError, TransitQuery};
pub use world::WorldConfig;

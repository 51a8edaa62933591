//! # replay
//!
//! Execution of skill plans: the simulated dual-arm LEGO cell (GP4 kinematics from DH parameters,
//! plate occupancy, brick wear, calibration drift and a hidden failure model), the sequential and
//! TPG-asynchronous executors, re-execution of logged runs for determinism checks, and execution of
//! AIDF `skillplan.json` exports. Every run is logged through `schema::recorder`, exactly as a real
//! cell integration would log it.
//!
//! Not built yet: this crate is a placeholder until the executor issue lands.

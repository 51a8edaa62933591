//! # datasets
//!
//! Training-set export. Built: [`segments`] — one labeled row per invocation (outcome, failure
//! mode, conditions, context) as a Parquet file, written atomically. Not built yet: the LeRobot
//! v3.0 export (signals aligned onto a fixed frame grid).

pub mod segments;

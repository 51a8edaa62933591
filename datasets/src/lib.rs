//! # datasets
//!
//! Training-set export: [`segments`] — one labeled row per invocation (outcome, failure mode,
//! conditions, context) as a Parquet file; [`lerobot`] — the lake's signals as a LeRobot v3.0
//! dataset on a fixed frame grid, with skill outcome labels and [`language`] task strings. Both
//! write atomically (temporary name, renamed at the end).

mod cameras;
pub mod language;
pub mod lerobot;
pub mod segments;
mod video;

pub use segments::ExportError;

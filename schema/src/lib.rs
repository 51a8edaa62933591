//! # schema — the shared vocabulary of skillbase
//!
//! Everything the other crates agree on is defined here, once:
//!
//! - [`condition`]: the predicate vocabulary of pre- and post-conditions;
//! - [`graph`]: skills, meta skills, robots, objects and the skill graph with its edges;
//! - [`lego`], [`cell`], [`design`]: LEGO geometry, the physical cell, assembly tasks and storage;
//! - [`format`]: the project's own JSON formats and the bundled default graph and designs;
//! - [`aidf`]: the importer of AIDF configuration trees;
//! - [`load`]: one entry point that resolves the user's input (own files or an AIDF tree);
//! - [`log`]: log format v1 (MCAP topics, JSON schemas, payload types);
//! - [`recorder`]: the crash-safe MCAP writer; [`logread`]: the damage-tolerant reader;
//! - [`durable`]: file writes synced before they are published (registry, exports).

pub mod aidf;
pub mod cell;
pub mod cellmap;
pub mod condition;
pub mod design;
pub mod diag;
pub mod durable;
pub mod example;
pub mod format;
pub mod graph;
pub mod image;
pub mod jv;
pub mod lego;
pub mod load;
pub mod log;
pub mod logread;
pub mod plan;
pub mod recorder;
pub mod sha256;
pub mod tables;
pub mod vocab;

pub use diag::{Diagnostic, Diagnostics, LoadError, Severity};
pub use graph::SkillGraph;

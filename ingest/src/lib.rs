//! # ingest
//!
//! MCAP run logs (log format v1, see `schema::log`) into the lake's Delta Lake tables: runs,
//! invocations, conditions, signals and a lossless `messages` table for foreign channels. Ingest is
//! idempotent (files keyed by sha256), atomic per file across tables, tolerant of truncated files
//! and reports corrupt ones with path and byte offset.
//!
//! Not built yet: this crate is a placeholder until the ingest issue lands.

//! # datasets
//!
//! Training-set export: LeRobot v3.0 datasets with skill outcome labels (signals aligned onto a
//! fixed frame grid) and one-row-per-invocation skill segment tables for failure classifiers.
//!
//! Not built yet: this crate is a placeholder until the datasets issue lands.

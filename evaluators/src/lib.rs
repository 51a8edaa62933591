//! # evaluators
//!
//! Models fitted from the lake (read only through `query`'s training queries): a hierarchical
//! Beta-Binomial transition failure model ([`failure`]), brick wear ([`wear`]), duration ratios
//! ([`durations`]), contextual bandits for transit algorithm choice ([`bandit`]), a Kalman-filter
//! calibration corrector ([`kalman`]) and a `linfa` logistic success classifier
//! ([`classifier`]), bundled into one artifact ([`model::Evaluators`], which implements the
//! planner's `CostModel`), versioned in a registry with promotion on held-out data
//! ([`registry`], [`retrain`]).

pub mod advice;
pub mod bandit;
pub mod classifier;
pub mod data;
pub mod durations;
pub mod explore;
pub mod failure;
pub mod kalman;
pub mod metrics;
pub mod model;
pub mod registry;
pub mod retrain;
pub mod wear;

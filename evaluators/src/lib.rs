//! # evaluators
//!
//! Models fitted from query results: hierarchical Beta-Binomial transition failure model, brick
//! wear, contextual bandits for policy selection, a Kalman-filter calibration corrector and a
//! learned success classifier; versioned artifacts in a registry, nightly retraining, and the
//! implementation of the planner's `CostModel` trait.
//!
//! Not built yet: this crate is a placeholder until the evaluators issue lands.

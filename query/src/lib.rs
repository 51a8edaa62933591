//! # query
//!
//! A DataFusion session over the lake with every table registered, the views (`transitions`,
//! `skill_outcomes`, `bricks`, `arms`) and named analyses kept as `.sql` files, statistical UDFs
//! (Beta posterior, Wilson interval) and the backend of `skillbase sql` and `skillbase stats`.
//!
//! Not built yet: this crate is a placeholder until the query issue lands.

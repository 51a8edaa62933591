//! The campaign's one error type.

use std::path::PathBuf;

/// Why a campaign stopped.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// A file or directory could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The output directory holds something else than an earlier campaign.
    #[error("{0}: exists and is not a skillbase demo directory; choose another output directory")]
    NotACampaignDir(PathBuf),
    /// A design (or the skill graph and cell it needs) could not be loaded.
    #[error("design {design}: {source}")]
    Load {
        /// The design's name.
        design: String,
        /// The cause.
        source: schema::diag::LoadError,
    },
    /// A design name that no source has.
    #[error("design {0}: not found")]
    DesignNotFound(String),
    /// The planner found no plan.
    #[error("planning {design}: {source}")]
    Plan {
        /// The design.
        design: String,
        /// The cause.
        source: planner::PlanError,
    },
    /// A simulated run failed.
    #[error("{design} run {run}: {source}")]
    Run {
        /// The design.
        design: String,
        /// Index of the run in its round.
        run: u32,
        /// The cause.
        source: crate::pool::RunError,
    },
    /// Ingest could not run.
    #[error(transparent)]
    Ingest(#[from] ingest::IngestError),
    /// Ingest rejected one of the campaign's own logs.
    #[error("ingest of {path} failed: {why}")]
    IngestRejected {
        /// The log file.
        path: String,
        /// What ingest said.
        why: String,
    },
    /// Retraining failed.
    #[error(transparent)]
    Retrain(#[from] evaluators::retrain::RetrainError),
    /// The evaluator registry failed.
    #[error(transparent)]
    Registry(#[from] evaluators::registry::RegistryError),
    /// The training data could not be read back.
    #[error(transparent)]
    Data(#[from] evaluators::data::DataError),
    /// An analysis query failed.
    #[error(transparent)]
    Query(#[from] query::QueryError),
    /// The campaign ran no round (so nothing was fitted).
    #[error("the campaign ran no round")]
    NoRounds,
    /// Query results could not be combined.
    #[error(transparent)]
    Arrow(#[from] deltalake::arrow::error::ArrowError),
}

/// `map_err` helper: an I/O error on `path`.
pub(crate) fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> CampaignError {
    let path = path.to_path_buf();
    move |source| CampaignError::Io { path, source }
}

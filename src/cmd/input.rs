//! The design input every design-taking command accepts: `--aidf-root`, `--graph`, `--design`.

use clap::Args;
use schema::load::{self, InputSpec, Loaded};
use std::path::PathBuf;

/// Where the skill graph and design come from.
#[derive(Debug, Clone, Args)]
pub struct DesignInput {
    /// An AIDF checkout: loads DIR/config/lego_tasks/skillgraph.json and resolves
    /// ${AIDF_PROJECT_ROOT} against DIR.
    #[arg(long, value_name = "DIR", env = "AIDF_PROJECT_ROOT")]
    pub aidf_root: Option<PathBuf>,
    /// A skill graph file (skillbase.skillgraph or AIDF skillgraph.json); default: the bundled
    /// graph, or the AIDF root's.
    #[arg(long, value_name = "FILE")]
    pub graph: Option<PathBuf>,
    /// A design: a name in the AIDF tree (assembly_tasks/NAME.json + env_setup/env_setup_NAME.json),
    /// a bundled design (tower, overhang, hanger) or a design file.
    #[arg(long, value_name = "NAME|FILE")]
    pub design: Option<String>,
}

impl DesignInput {
    /// Resolves the input, printing warnings to stderr.
    pub fn load(&self) -> anyhow::Result<Loaded> {
        let spec =
            InputSpec { aidf_root: self.aidf_root.clone(), graph: self.graph.clone(), design: self.design.clone() };
        let loaded = load::load(&spec)?;
        for w in &loaded.warnings.items {
            eprintln!("{w}");
        }
        Ok(loaded)
    }
}

/// The loaded design, or an error telling the user how to give one.
pub fn required_design(loaded: &Loaded) -> anyhow::Result<&schema::design::Design> {
    loaded.design.as_ref().ok_or_else(|| {
        anyhow::anyhow!(
            "no design given: use --design NAME|FILE (bundled: {})",
            load::bundled_design_names().join(", ")
        )
    })
}

/// The simulated world: `--world` and `--no-cameras`.
#[derive(Debug, Clone, Args)]
pub struct WorldInput {
    /// World configuration (docs/world-config.md); default: the bundled world.
    #[arg(long, value_name = "FILE")]
    pub world: Option<PathBuf>,
    /// Simulate without the world's cameras (smaller, faster logs; no images to export).
    #[arg(long)]
    pub no_cameras: bool,
}

impl WorldInput {
    /// Loads the world file (or the bundled world), without its cameras if asked.
    pub fn load(&self) -> anyhow::Result<replay::world::WorldConfig> {
        let w = replay::world::WorldConfig::load(self.world.as_deref())?;
        Ok(if self.no_cameras { w.without_cameras() } else { w })
    }
}

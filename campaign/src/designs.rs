//! The designs a campaign builds: bundled ones, AIDF ones from a checkout, and `block24` (a
//! synthetic 24-brick block).

use crate::error::CampaignError;
use schema::design::Design;
use schema::load::{InputSpec, Loaded};
use std::path::PathBuf;

/// The bundled designs a campaign builds by default.
pub const DEFAULT_DESIGNS: [&str; 4] = ["tower", "overhang", "hanger", "block24"];
/// The default designs with an AIDF checkout.
pub const DEFAULT_AIDF_DESIGNS: [&str; 4] = ["faucet", "fish_high", "tower", "hanger"];
/// The synthetic design made by [`planner::bench::synthetic_block`] with 24 bricks.
pub const BLOCK24: &str = "block24";

/// A design with the skill graph and cell it is built with.
pub struct DesignCtx {
    /// The name it was asked for by.
    pub name: String,
    /// Skill graph, cell and design as loaded.
    pub loaded: Loaded,
    /// The design.
    pub design: Design,
}

/// Loads `names` (the defaults when empty): bundled names from the bundle, others from
/// `aidf_root`.
pub fn load(names: &[String], aidf_root: Option<&PathBuf>) -> Result<Vec<DesignCtx>, CampaignError> {
    let defaults = if aidf_root.is_some() { DEFAULT_AIDF_DESIGNS } else { DEFAULT_DESIGNS };
    let names: Vec<String> = if names.is_empty() { defaults.map(String::from).to_vec() } else { names.to_vec() };
    names.into_iter().map(|n| load_one(n, aidf_root)).collect()
}

fn load_one(name: String, aidf_root: Option<&PathBuf>) -> Result<DesignCtx, CampaignError> {
    let load_err = |n: &str| {
        let design = n.to_string();
        move |source| CampaignError::Load { design, source }
    };
    if name == BLOCK24 {
        let mut loaded = schema::load::load(&InputSpec::default()).map_err(load_err(&name))?;
        let mut design = planner::bench::synthetic_block(24, &loaded.cell.library);
        design.name = BLOCK24.into();
        loaded.design = Some(design.clone());
        return Ok(DesignCtx { name, loaded, design });
    }
    let bundled = schema::load::bundled_design_names().contains(&name.as_str());
    let spec = InputSpec {
        aidf_root: if bundled { None } else { aidf_root.cloned() },
        graph: None,
        design: Some(name.clone()),
    };
    let loaded = schema::load::load(&spec).map_err(load_err(&name))?;
    let design = loaded.design.clone().ok_or_else(|| CampaignError::DesignNotFound(name.clone()))?;
    Ok(DesignCtx { name, loaded, design })
}

//! The evaluator registry: `DIR/vN/` (model.json, metrics.json), `DIR/current` → the serving
//! version (a symlink swapped atomically), `DIR/.lock` held by a retrain, and
//! `DIR/maintenance.json`: the bricks replaced by new ones since (design → brick → serial), which
//! [`load`] applies to the serving model's wear until a retrain has seen the new bricks' picks.

use crate::model::{Evaluators, FORMAT};
use crate::wear::WearModel;
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

/// Registry errors, naming the path.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// A filesystem operation failed.
    #[error("{path}: {message}")]
    Io {
        /// Path.
        path: String,
        /// What failed.
        message: String,
    },
    /// Another retrain holds the lock.
    #[error("{0}: another retrain holds the registry lock")]
    Locked(String),
    /// An artifact did not parse.
    #[error("{path}: not a skillbase evaluator artifact: {message}")]
    Artifact {
        /// Path.
        path: String,
        /// Why.
        message: String,
    },
}

fn io(p: &Path) -> impl Fn(std::io::Error) -> RegistryError + '_ {
    move |e| RegistryError::Io { path: p.display().to_string(), message: e.to_string() }
}

/// A registry directory.
#[derive(Debug, Clone)]
pub struct Registry {
    /// Its root.
    pub root: PathBuf,
}

/// The held lock; released on drop (and by the OS if the process dies).
#[derive(Debug)]
pub struct RegistryLock(#[allow(dead_code)] File);

impl Registry {
    /// Opens (creating) the registry at `root`.
    pub fn open(root: &Path) -> Result<Registry, RegistryError> {
        std::fs::create_dir_all(root).map_err(io(root))?;
        Ok(Registry { root: root.to_path_buf() })
    }

    /// Takes the registry lock without waiting.
    pub fn lock(&self) -> Result<RegistryLock, RegistryError> {
        let p = self.root.join(".lock");
        let f = File::options().create(true).truncate(false).write(true).open(&p).map_err(io(&p))?;
        match f.try_lock() {
            Ok(()) => Ok(RegistryLock(f)),
            Err(std::fs::TryLockError::WouldBlock) => Err(RegistryError::Locked(p.display().to_string())),
            Err(std::fs::TryLockError::Error(e)) => Err(io(&p)(e)),
        }
    }

    /// Stored versions, ascending.
    pub fn versions(&self) -> Result<Vec<u32>, RegistryError> {
        let mut v: Vec<u32> = std::fs::read_dir(&self.root)
            .map_err(io(&self.root))?
            .flatten()
            .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_prefix('v')).and_then(|n| n.parse().ok()))
            .collect();
        v.sort();
        Ok(v)
    }

    /// Directory of version `n`.
    pub fn dir(&self, n: u32) -> PathBuf {
        self.root.join(format!("v{n}"))
    }

    /// The serving version, if any.
    pub fn current_version(&self) -> Option<u32> {
        let target = std::fs::read_link(self.root.join("current")).ok()?;
        target.to_str()?.trim_start_matches('v').parse().ok()
    }

    /// Loads version `n` as fitted (without the recorded replacements).
    pub fn load(&self, n: u32) -> Result<Evaluators, RegistryError> {
        load_artifact(&self.dir(n))
    }

    /// The brick replacements recorded in `maintenance.json` (empty when there is none).
    pub fn replacements(&self) -> Result<Replacements, RegistryError> {
        let p = self.root.join(MAINTENANCE);
        match std::fs::read_to_string(&p) {
            Ok(text) => serde_json::from_str(&text)
                .map_err(|e| RegistryError::Artifact { path: p.display().to_string(), message: e.to_string() }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Replacements::new()),
            Err(e) => Err(io(&p)(e)),
        }
    }

    /// Records that each `(design, brick, serial)` was replaced by a new brick, under the lock
    /// (`maintenance.json` is rewritten atomically). Without a serial, the brick's next one: one
    /// more than the highest recorded or fitted by the serving version. Returns the serials. The
    /// cell must log that serial as `brick_serial` with the new brick's invocations.
    pub fn record_replacements(&self, bricks: &[(String, String, Option<u32>)]) -> Result<Vec<u32>, RegistryError> {
        let _lock = self.lock()?;
        let mut rec = self.replacements()?;
        let serving = match self.current_version() {
            Some(v) => Some(self.load(v)?),
            None => None,
        };
        let mut out = vec![];
        for (design, brick, serial) in bricks {
            let known = rec.get(design).and_then(|b| b.get(brick)).copied().unwrap_or(0).max(
                serving
                    .as_ref()
                    .and_then(|e| e.wear.bricks.get(&WearModel::key(design, brick)))
                    .map_or(0, |w| w.serial),
            );
            let serial = serial.unwrap_or(known + 1);
            rec.entry(design.clone()).or_default().insert(brick.clone(), serial.max(known));
            out.push(serial);
        }
        let p = self.root.join(MAINTENANCE);
        schema::durable::replace_file(&p, &serde_json::to_vec_pretty(&rec).expect("json")).map_err(io(&p))?;
        Ok(out)
    }

    /// Stores `e` as the next version (written to a temporary directory, then renamed), with
    /// `decision` (JSON) beside it; returns its number.
    pub fn store(&self, e: &mut Evaluators, decision: &serde_json::Value) -> Result<u32, RegistryError> {
        let n = self.versions()?.last().copied().unwrap_or(0) + 1;
        e.version = n;
        let tmp = self.root.join(format!(".v{n}.tmp"));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        let write = |name: &str, v: &serde_json::Value| -> Result<(), RegistryError> {
            let p = tmp.join(name);
            schema::durable::write_synced(&p, &serde_json::to_vec_pretty(v).expect("json")).map_err(io(&p))
        };
        write("model.json", &serde_json::to_value(&*e).expect("artifact serializes"))?;
        let mut metrics = serde_json::json!({
            "version": n,
            "code_version": e.code_version,
            "watermark": e.watermark,
            "serving": e.serving,
            "holdout": e.metrics,
        });
        metrics["decision"] = decision.clone();
        write("metrics.json", &metrics)?;
        schema::durable::sync_dir(&tmp).map_err(io(&tmp))?;
        let dir = self.dir(n);
        schema::durable::publish(&tmp, &dir).map_err(io(&dir))?;
        Ok(n)
    }

    /// Points `current` at version `n` (atomic symlink swap).
    pub fn promote(&self, n: u32) -> Result<(), RegistryError> {
        let tmp = self.root.join(".current.tmp");
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(format!("v{n}"), &tmp).map_err(io(&tmp))?;
        let cur = self.root.join("current");
        schema::durable::publish(&tmp, &cur).map_err(io(&cur))
    }
}

/// Brick replacements: design → brick → serial (times replaced).
pub type Replacements = BTreeMap<String, BTreeMap<String, u32>>;

/// The registry's maintenance log, beside the versions.
pub const MAINTENANCE: &str = "maintenance.json";

/// Loads an artifact for serving from a version directory (or `current`), a registry root (its
/// `current`) or a model.json file, with the registry's recorded brick replacements applied to
/// its wear model ([`WearModel::replaced`]: a replaced brick is a new one until a fit saw it).
pub fn load(path: &Path) -> Result<Evaluators, RegistryError> {
    let mut e = load_artifact(path)?;
    let root = if path.join(MAINTENANCE).exists() || path.join("current").is_dir() {
        Some(path.to_path_buf())
    } else if path.is_dir() {
        path.parent().map(Path::to_path_buf)
    } else {
        path.parent().and_then(Path::parent).map(Path::to_path_buf)
    };
    if let Some(root) = root.filter(|r| r.join(MAINTENANCE).exists()) {
        for (design, bricks) in (Registry { root }).replacements()? {
            for (brick, serial) in bricks {
                e.wear.replaced(&design, &brick, serial);
            }
        }
    }
    Ok(e)
}

/// Loads an artifact as fitted (see [`load`]).
fn load_artifact(path: &Path) -> Result<Evaluators, RegistryError> {
    let file = if path.is_dir() {
        let own = path.join("model.json");
        let current = path.join("current").join("model.json");
        if !own.exists() && current.exists() {
            current
        } else {
            own
        }
    } else {
        path.to_path_buf()
    };
    let text = std::fs::read_to_string(&file).map_err(io(&file))?;
    let e: Evaluators = serde_json::from_str(&text)
        .map_err(|err| RegistryError::Artifact { path: file.display().to_string(), message: err.to_string() })?;
    if e.format != FORMAT {
        return Err(RegistryError::Artifact {
            path: file.display().to_string(),
            message: format!("format = {:?}, expected {FORMAT:?}", e.format),
        });
    }
    Ok(e)
}

//! Writes that survive a crash or a power cut: a file's bytes are synced before the rename that
//! publishes it, and the directory is synced after, so that after a restart either the old or
//! the new version is there, whole.
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! let p = dir.path().join("state.json");
//! schema::durable::replace_file(&p, b"{\"v\": 1}").unwrap();
//! schema::durable::replace_file(&p, b"{\"v\": 2}").unwrap();
//! assert_eq!(std::fs::read(&p).unwrap(), b"{\"v\": 2}");
//! ```

use std::ffi::CString;
use std::io::{self, Write};
use std::os::unix::ffi::OsStrExt;
use std::path::Path;

/// Writes `bytes` to a new file `path` and syncs it to the disk.
pub fn write_synced(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut f = std::fs::File::create(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

/// Syncs a directory: the names created, renamed or removed in it are on the disk.
pub fn sync_dir(dir: &Path) -> io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// The directory holding `path` (`.` for a bare name).
fn parent(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Syncs the directory that holds `path`: a file just created there keeps its name after a crash.
pub fn sync_parent(path: &Path) -> io::Result<()> {
    sync_dir(parent(path))
}

/// Syncs every file and directory under `dir` (a tree about to be published by a rename).
pub fn sync_tree(dir: &Path) -> io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let p = entry?.path();
        if p.is_dir() {
            sync_tree(&p)?;
        } else {
            std::fs::File::open(&p)?.sync_all()?;
        }
    }
    sync_dir(dir)
}

/// Removes the leftovers `.NAME.partial-PID` beside `out` of processes that are gone (a writer
/// killed before it could publish); returns how many.
pub fn remove_stale_partials(out: &Path) -> usize {
    let Some(name) = out.file_name().map(|n| n.to_string_lossy().into_owned()) else { return 0 };
    let prefix = format!(".{name}.partial-");
    let entries = std::fs::read_dir(parent(out)).into_iter().flatten().flatten();
    let stale = entries.map(|e| e.path()).filter(|p| {
        let pid = p.file_name().and_then(|n| n.to_str()).and_then(|n| n.strip_prefix(&prefix)).map(str::to_string);
        pid.is_some_and(|pid| !Path::new("/proc").join(pid).exists())
    });
    stale
        .filter(|p| if p.is_dir() { std::fs::remove_dir_all(p).is_ok() } else { std::fs::remove_file(p).is_ok() })
        .count()
}

/// Renames `from` to `to` (replacing it) and syncs the directory of `to`.
pub fn publish(from: &Path, to: &Path) -> io::Result<()> {
    std::fs::rename(from, to)?;
    sync_dir(parent(to))
}

/// Replaces the file `path` with `bytes`: written and synced beside it, then renamed over it.
pub fn replace_file(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = parent(path).join(format!(".{name}.tmp-{}", std::process::id()));
    write_synced(&tmp, bytes)?;
    publish(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Swaps two paths in one step (Linux `renameat2(RENAME_EXCHANGE)`): at every moment each name
/// holds one of the two, so a reader never finds neither. Syncs the directory of `a`.
pub fn exchange(a: &Path, b: &Path) -> io::Result<()> {
    let c =
        |p: &Path| CString::new(p.as_os_str().as_bytes()).map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e));
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: both are valid NUL-terminated paths that live across the call; AT_FDCWD resolves
    // them like rename(2) does.
    let r = unsafe { libc::renameat2(libc::AT_FDCWD, ca.as_ptr(), libc::AT_FDCWD, cb.as_ptr(), libc::RENAME_EXCHANGE) };
    if r != 0 {
        return Err(io::Error::last_os_error());
    }
    sync_dir(parent(a))
}

#[cfg(test)]
mod tests {
    #[test]
    fn exchange_swaps_two_directories_in_one_step() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        std::fs::create_dir(&a).unwrap();
        std::fs::create_dir(&b).unwrap();
        std::fs::write(a.join("x"), "old").unwrap();
        std::fs::write(b.join("x"), "new").unwrap();
        super::exchange(&b, &a).unwrap();
        assert_eq!(std::fs::read_to_string(a.join("x")).unwrap(), "new");
        assert_eq!(std::fs::read_to_string(b.join("x")).unwrap(), "old");
        assert!(super::exchange(&dir.path().join("missing"), &a).is_err());
    }
}

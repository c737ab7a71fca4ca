//! Where the registry is, when no directory is named: the way GStreamer finds its plugins
//! (`GST_PLUGIN_PATH`, then the user's, then the installation's), so that an installed
//! `trex-host` works from any directory.
//!
//! In order, the first that applies:
//! 1. the directory given (`--plugins DIR`);
//! 2. `$TREX_PLUGIN_PATH`, colon-separated directories, all of them;
//! 3. `./registry.d`;
//! 4. `$XDG_CONFIG_HOME/trex/registry.d` (`~/.config/trex/registry.d`);
//! 5. `registry.d` installed beside the binary: `<exe>/../share/trex/registry.d`.

use std::path::{Path, PathBuf};

/// The environment variable with extra registry directories, colon-separated.
pub const PLUGIN_PATH_VAR: &str = "TREX_PLUGIN_PATH";

/// No registry directory was found.
#[derive(Debug, thiserror::Error)]
#[error(
    "no registry directory: {looked}; give --plugins DIR, set {PLUGIN_PATH_VAR}, or install \
     the registry (README, \"Install\")"
)]
pub struct NotFound {
    /// What was looked at, and why each did not count.
    pub looked: String,
}

/// The registry directories to load: `explicit` when given, else the first of the search
/// order above that exists. `$TREX_PLUGIN_PATH`'s entries that do not exist are skipped.
pub fn registry_dirs(explicit: Option<&Path>) -> Result<Vec<PathBuf>, NotFound> {
    if let Some(dir) = explicit {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut looked = Vec::new();
    if let Some(path) = std::env::var_os(PLUGIN_PATH_VAR).filter(|p| !p.is_empty()) {
        let dirs: Vec<PathBuf> = std::env::split_paths(&path)
            .filter(|d| !d.as_os_str().is_empty())
            .collect();
        let existing: Vec<PathBuf> = dirs.iter().filter(|d| d.is_dir()).cloned().collect();
        if !existing.is_empty() {
            return Ok(existing);
        }
        looked.push(format!(
            "${PLUGIN_PATH_VAR} names no existing directory ({})",
            path.to_string_lossy()
        ));
    }
    for dir in fallback_dirs() {
        if dir.is_dir() {
            return Ok(vec![dir]);
        }
        looked.push(format!("{} does not exist", dir.display()));
    }
    Err(NotFound {
        looked: looked.join(", "),
    })
}

/// Steps 3–5 of the search order.
fn fallback_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![PathBuf::from("registry.d")];
    let config = std::env::var_os("XDG_CONFIG_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")));
    if let Some(config) = config {
        dirs.push(config.join("trex/registry.d"));
    }
    if let Some(share) = installed_dir("share/trex/registry.d") {
        dirs.push(share);
    }
    dirs
}

/// `<exe>/../<relative>`: a directory installed beside the running binary (`PREFIX/bin`).
pub fn installed_dir(relative: &str) -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let prefix = exe.parent()?.parent()?;
    Some(prefix.join(relative))
}

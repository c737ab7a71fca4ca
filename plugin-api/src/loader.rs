//! Loading a plugin library: the host's side of the ABI.

use crate::PluginModRef;
use abi_stable::library::{LibraryError, RootModule, lib_header_from_path};
use std::path::{Path, PathBuf};

/// Why a library could not be loaded as a trex plugin.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{path}: no such file")]
    Missing { path: PathBuf },
    #[error("{path}: cannot be opened as a shared library: {reason}")]
    Open { path: PathBuf, reason: String },
    #[error(
        "{path} is not a trex plugin: it exports no abi_stable root module \
         (a plugin calls trex_plugin_api::export_plugin!)"
    )]
    NotAPlugin { path: PathBuf },
    #[error("{path} is incompatible with this host's plugin ABI ({detail}); rebuild it against this trex-plugin-api")]
    Incompatible { path: PathBuf, detail: String },
    #[error("{path}: the plugin failed to initialise: {detail}")]
    Init { path: PathBuf, detail: String },
}

/// Loads the plugin library at `path`. Each path gets its own library handle (abi_stable's
/// per-path header loading); libraries are never unloaded, so the module is `'static`.
pub fn load(path: &Path) -> Result<PluginModRef, LoadError> {
    if !path.exists() {
        return Err(LoadError::Missing { path: path.to_path_buf() });
    }
    let header = lib_header_from_path(path).map_err(|e| classify(path, e))?;
    header
        .init_root_module::<PluginModRef>()
        .map_err(|e| classify(path, e))
}

fn classify(path: &Path, error: LibraryError) -> LoadError {
    let path = path.to_path_buf();
    let detail = one_line(&error.to_string());
    match error {
        LibraryError::OpenError { err, .. } => LoadError::Open { path, reason: one_line(&err.to_string()) },
        LibraryError::GetSymbolError { .. } => LoadError::NotAPlugin { path },
        LibraryError::ParseVersionError(_)
        | LibraryError::IncompatibleVersionNumber { .. }
        | LibraryError::AbiInstability(_)
        | LibraryError::InvalidAbiHeader(_)
        | LibraryError::InvalidCAbi { .. } => LoadError::Incompatible { path, detail: incompatibility(&detail) },
        LibraryError::RootModule { .. } | LibraryError::Many(_) => LoadError::Init { path, detail },
    }
}

/// abi_stable's layout reports run to hundreds of lines; keep the first few that say what
/// differs.
fn incompatibility(detail: &str) -> String {
    const MAX: usize = 400;
    if detail.len() <= MAX {
        return detail.to_string();
    }
    let mut cut = MAX;
    while !detail.is_char_boundary(cut) {
        cut -= 1;
    }
    format!("{}…", &detail[..cut])
}

fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The plugin ABI's name and version, as the host reports it.
pub fn abi_version() -> String {
    format!("{} {}", PluginModRef::NAME, PluginModRef::VERSION_STRINGS.version)
}

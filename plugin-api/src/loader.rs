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
    #[error(
        "{path} is incompatible with this host's plugin ABI ({detail}); rebuild it against this trex-plugin-api"
    )]
    Incompatible { path: PathBuf, detail: String },
    #[error("{path}: the plugin failed to initialise: {detail}")]
    Init { path: PathBuf, detail: String },
}

/// Loads the plugin library at `path`. Each path gets its own library handle (abi_stable's
/// per-path header loading); libraries are never unloaded, so the module is `'static`.
pub fn load(path: &Path) -> Result<PluginModRef, LoadError> {
    if !path.exists() {
        return Err(LoadError::Missing {
            path: path.to_path_buf(),
        });
    }
    let header = lib_header_from_path(path).map_err(|e| classify(path, e))?;
    header
        .init_root_module::<PluginModRef>()
        .map_err(|e| classify(path, e))
}

fn classify(path: &Path, error: LibraryError) -> LoadError {
    let path = path.to_path_buf();
    let incompatible = |detail: String| LoadError::Incompatible {
        path: path.clone(),
        detail,
    };
    match error {
        LibraryError::OpenError { err, .. } => LoadError::Open {
            path,
            reason: one_line(&err.to_string()),
        },
        LibraryError::GetSymbolError { .. } => LoadError::NotAPlugin { path },
        LibraryError::IncompatibleVersionNumber {
            library_name,
            expected_version,
            actual_version,
        } => incompatible(format!(
            "it was built against {library_name} {actual_version}, this host has {expected_version}"
        )),
        // abi_stable's layout reports run to hundreds of lines; what matters is that they differ.
        LibraryError::AbiInstability(_) => {
            incompatible("the layout of its root module differs from this host's".to_string())
        }
        LibraryError::InvalidAbiHeader(header) => incompatible(format!(
            "it was built with an incompatible abi_stable (ABI header {header:?})"
        )),
        LibraryError::InvalidCAbi { .. } => {
            incompatible("it was built by a compiler with a different C ABI".to_string())
        }
        LibraryError::ParseVersionError(e) => incompatible(format!(
            "its version is unreadable: {}",
            one_line(&e.to_string())
        )),
        other @ (LibraryError::RootModule { .. } | LibraryError::Many(_)) => LoadError::Init {
            path,
            detail: one_line(&other.to_string()),
        },
    }
}

fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The plugin ABI's name and version, as the host reports it.
pub fn abi_version() -> String {
    format!(
        "{} {}",
        PluginModRef::NAME,
        PluginModRef::VERSION_STRINGS.version
    )
}

//! Loading a plugin library: the host's side of the ABI.

use crate::{PanicStrategy, PluginModRef};
use abi_stable::library::{LibraryError, RawLibrary, RootModule, lib_header_from_path};
use std::path::{Path, PathBuf};

/// Why a library could not be loaded as a trex plugin.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// Nothing can be read at `path` (no such file, or its metadata is unreadable).
    #[error("{path}: no such file")]
    Missing {
        /// The path asked for.
        path: PathBuf,
    },
    /// A FIFO, device or directory: `dlopen` would block on a FIFO or fail obscurely.
    #[error("{path} is not a regular file ({kind}); a plugin library must be one")]
    NotRegular {
        /// The path asked for.
        path: PathBuf,
        /// What the file is instead, e.g. `a FIFO`.
        kind: &'static str,
    },
    /// The file's headers say it cannot be mapped (truncated, not ELF, not a library).
    #[error("{path}: cannot be opened as a shared library: {reason}")]
    Malformed {
        /// The path asked for.
        path: PathBuf,
        /// Why it cannot be mapped.
        reason: String,
    },
    /// The dynamic loader refused the library (`dlopen` failed, e.g. a missing dependency).
    #[error("{path}: cannot be opened as a shared library: {reason}")]
    Open {
        /// The path asked for.
        path: PathBuf,
        /// The loader's message, on one line.
        reason: String,
    },
    /// The library loads but exports no abi_stable root module: not a trex plugin.
    #[error(
        "{path} is not a trex plugin: it exports no abi_stable root module \
         (a plugin calls trex_plugin_api::export_plugin!)"
    )]
    NotAPlugin {
        /// The path asked for.
        path: PathBuf,
    },
    /// The library is a trex plugin built against another plugin ABI version or layout, or
    /// by an incompatible abi_stable or compiler.
    #[error(
        "{path} is incompatible with this host's plugin ABI ({detail}); rebuild it against this trex-plugin-api"
    )]
    Incompatible {
        /// The path asked for.
        path: PathBuf,
        /// What differs, on one line.
        detail: String,
    },
    /// The root module loaded but failed to initialise.
    #[error("{path}: the plugin failed to initialise: {detail}")]
    Init {
        /// The path asked for.
        path: PathBuf,
        /// abi_stable's report, on one line.
        detail: String,
    },
}

/// Loads the plugin library at `path`. Each path gets its own library handle (abi_stable's
/// per-path header loading); libraries are never unloaded, so the module is `'static`.
///
/// Before the dynamic loader sees the file it must be a regular file whose ELF headers, tables
/// and segments lie within it: a truncated library would otherwise kill the process with
/// SIGBUS inside `dlopen`, and a FIFO would block it forever.
pub fn load(path: &Path) -> Result<PluginModRef, LoadError> {
    check_file(path)?;
    let header = lib_header_from_path(path).map_err(|e| classify(path, e))?;
    header
        .init_root_module::<PluginModRef>()
        .map_err(|e| classify(path, e))
}

/// The symbol [`crate::export_plugin!`] exports with the library's [`PanicStrategy`] (a `u8`,
/// [`PanicStrategy::as_raw`]).
pub const PANIC_STRATEGY_SYMBOL: &str = "trex_plugin_panic_strategy";

/// The panic strategy the plugin library at `path` says it was built with: `None` when it
/// exports no [`PANIC_STRATEGY_SYMBOL`] (built before the symbol existed) or cannot be opened.
/// Reads plain data: nothing of the plugin runs. Call it after [`load`], which has checked the
/// file and keeps the library mapped.
pub fn panic_strategy(path: &Path) -> Option<PanicStrategy> {
    exported_byte(path, PANIC_STRATEGY_SYMBOL).map(PanicStrategy::from_raw)
}

/// The symbol [`crate::export_plugin!`] exports with 1 when the library was built with debug
/// assertions (cargo's dev profile: a debug build), 0 otherwise (a `u8`).
pub const DEBUG_BUILD_SYMBOL: &str = "trex_plugin_debug_build";

/// Whether the plugin library at `path` says it is a debug build (see [`DEBUG_BUILD_SYMBOL`]):
/// `None` for a library built before the symbol existed. A debug build's calls are often tens
/// of times slower than a release build's, so its measured times mislead. Call it after
/// [`load`], as [`panic_strategy`].
pub fn debug_build(path: &Path) -> Option<bool> {
    exported_byte(path, DEBUG_BUILD_SYMBOL).map(|b| b != 0)
}

/// The `u8` static `symbol` of the library at `path`, if it exports one.
fn exported_byte(path: &Path, symbol: &str) -> Option<u8> {
    let library = RawLibrary::load_at(path).ok()?;
    let name = format!("{symbol}\0");
    // SAFETY: the symbols read here are export_plugin!'s `static u8`s; the pointer is read
    // while `library` holds the mapping.
    unsafe {
        let symbol = library.get::<*const u8>(name.as_bytes()).ok()?;
        Some(**symbol)
    }
}

/// The checks `load` makes before mapping anything.
fn check_file(path: &Path) -> Result<(), LoadError> {
    let path_buf = || path.to_path_buf();
    let metadata = std::fs::metadata(path).map_err(|_| LoadError::Missing { path: path_buf() })?;
    let kind = metadata.file_type();
    if !kind.is_file() {
        use std::os::unix::fs::FileTypeExt;
        let kind = if kind.is_dir() {
            "a directory"
        } else if kind.is_fifo() {
            "a FIFO"
        } else if kind.is_socket() {
            "a socket"
        } else if kind.is_block_device() || kind.is_char_device() {
            "a device"
        } else {
            "not a file"
        };
        return Err(LoadError::NotRegular {
            path: path_buf(),
            kind,
        });
    }
    let malformed = |reason: String| LoadError::Malformed {
        path: path_buf(),
        reason,
    };
    let file = std::fs::File::open(path).map_err(|e| malformed(format!("cannot open it: {e}")))?;
    crate::elf::check(&file, metadata.len()).map_err(malformed)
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

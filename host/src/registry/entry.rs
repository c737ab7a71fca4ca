//! One `registry.d/*.toml` file: where the library is and the tool's `[config]`.

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A parsed registry file.
#[derive(Debug, Clone)]
pub struct Entry {
    /// The TOML file itself.
    pub file: PathBuf,
    /// The library as written in the file.
    pub library: String,
    /// The `[config]` table as JSON (an empty object when absent).
    pub config: serde_json::Value,
    /// The `[conformance]` table: what `check` should ask this tool for (objects, instruction)
    /// when the block fixture's defaults do not fit it. Never passed to the plugin.
    pub conformance: Option<serde_json::Value>,
    /// Where the plugin runs: `isolation = "none"` (the default) or `"process"`.
    pub isolation: Isolation,
    /// `call_timeout_s`: how long an isolated call may take before its worker is killed.
    pub call_timeout_s: Option<f64>,
}

/// Where a plugin runs (a registry file's `isolation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Isolation {
    /// Loaded into the host process: the fastest, but a crash in the plugin is the host's.
    #[default]
    None,
    /// In a worker process of its own: an abort, segfault or hang fails the call only.
    Process,
}

impl Isolation {
    /// The name in a registry file.
    pub fn as_str(self) -> &'static str {
        match self {
            Isolation::None => "none",
            Isolation::Process => "process",
        }
    }

    fn parse(name: &str) -> Option<Isolation> {
        [Isolation::None, Isolation::Process]
            .into_iter()
            .find(|i| i.as_str() == name)
    }
}

/// How long an isolated call may take when the registry file does not say (`call_timeout_s`).
pub const DEFAULT_CALL_TIMEOUT_S: f64 = 120.0;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EntryToml {
    library: String,
    #[serde(default)]
    config: Option<toml::Table>,
    #[serde(default)]
    conformance: Option<toml::Table>,
    #[serde(default)]
    isolation: Option<String>,
    #[serde(default)]
    call_timeout_s: Option<f64>,
}

/// Why a registry file is unusable. Every message starts with the file (and line) at fault.
#[derive(Debug, thiserror::Error)]
pub enum EntryError {
    /// The file cannot be read.
    #[error("{file}: cannot read: {source}")]
    Read {
        /// The registry file.
        file: PathBuf,
        /// The I/O failure.
        source: std::io::Error,
    },
    /// The TOML does not parse (or names an unknown key).
    #[error("{file}:{line}: {reason}")]
    Syntax {
        /// The registry file.
        file: PathBuf,
        /// The line at fault.
        line: usize,
        /// The parser's message.
        reason: String,
    },
    /// The TOML parses but a value is unusable.
    #[error("{file}: {reason}")]
    Invalid {
        /// The registry file.
        file: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The library is nowhere it was looked for.
    #[error(
        "{file}: library '{library}' not found (looked in {looked}); build it with \
         `cargo build --release -p {package}` (or the package that builds it), or fix `library`"
    )]
    LibraryMissing {
        /// The registry file.
        file: PathBuf,
        /// The library as written.
        library: String,
        /// The paths tried, comma-separated.
        looked: String,
        /// The cargo package that usually builds it.
        package: String,
    },
    /// The library is missing, but its crate was built as a Rust library only.
    #[error(
        "{file}: library '{library}' not found, but {} is: the crate builds no shared \
         library; add `crate-type = [\"cdylib\", \"rlib\"]` under `[lib]` in its Cargo.toml \
         and build it again",
        rlib.display()
    )]
    OnlyRlib {
        /// The registry file.
        file: PathBuf,
        /// The library as written.
        library: String,
        /// The `.rlib` found where the library was looked for.
        rlib: PathBuf,
    },
    /// The library is there but is not a loadable trex plugin.
    #[error("{file}: {source}")]
    Load {
        /// The registry file.
        file: PathBuf,
        /// Why the loader refused it.
        source: trex_plugin_api::LoadError,
    },
    /// The library was built with `panic = "abort"` and would be loaded into the host.
    #[error(
        "{file}: {} {}; {}",
        library.display(),
        trex_plugin_api::ABORT_BUILD,
        trex_plugin_api::ABORT_BUILD_FIX
    )]
    AbortBuild {
        /// The registry file.
        file: PathBuf,
        /// The library.
        library: PathBuf,
    },
    /// The plugin's `manifest()` failed.
    #[error("{file}: the plugin's manifest() failed: {reason}")]
    Manifest {
        /// The registry file.
        file: PathBuf,
        /// The plugin's error.
        reason: trex_plugin_api::PluginError,
    },
    /// The manifest breaks the ABI's rules.
    #[error("{file}: {} has an invalid manifest: {}", library.display(), problems.join("; "))]
    InvalidManifest {
        /// The registry file.
        file: PathBuf,
        /// The library.
        library: PathBuf,
        /// What is wrong with it.
        problems: Vec<String>,
    },
    /// The plugin's worker process (`isolation = "process"`) could not start the plugin: it
    /// died or hung loading the library or in `manifest()`, or the loader refused the library.
    #[error("{file}: {reason}")]
    Worker {
        /// The registry file.
        file: PathBuf,
        /// What happened, e.g. "the plugin's worker process was killed by SIGSEGV …".
        reason: String,
    },
    /// Another registry file already registered this tool name.
    #[error(
        "{file}: tool name '{name}' is already registered by {}; tool names must be unique",
        first.display()
    )]
    Duplicate {
        /// The registry file.
        file: PathBuf,
        /// The tool name.
        name: String,
        /// The file that registered it first.
        first: PathBuf,
    },
}

impl Entry {
    /// Reads and parses the registry file `file`.
    pub fn read(file: &Path) -> Result<Entry, EntryError> {
        let text = std::fs::read_to_string(file).map_err(|source| EntryError::Read {
            file: file.to_path_buf(),
            source,
        })?;
        Self::parse(file, &text)
    }

    /// Parses `text` as the registry file `file` (named in errors; the library resolves
    /// against its directory).
    pub fn parse(file: &Path, text: &str) -> Result<Entry, EntryError> {
        let parsed: EntryToml = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| line_of(text, s.start)).unwrap_or(1);
            EntryError::Syntax {
                file: file.to_path_buf(),
                line,
                reason: trex_plan::shorten(e.message().trim()),
            }
        })?;
        if parsed.library.trim().is_empty() {
            return Err(EntryError::Invalid {
                file: file.to_path_buf(),
                reason: "`library` is empty".into(),
            });
        }
        let as_json = |table: toml::Table, name: &str| {
            serde_json::to_value(table).map_err(|e| EntryError::Invalid {
                file: file.to_path_buf(),
                reason: format!("[{name}] cannot be passed as JSON: {e}"),
            })
        };
        if let Some(table) = &parsed.config
            && table.contains_key(trex_plugin_api::REGISTRY_DIR_KEY)
        {
            return Err(EntryError::Invalid {
                file: file.to_path_buf(),
                reason: format!(
                    "[config] sets '{}', which the host sets to this file's directory",
                    trex_plugin_api::REGISTRY_DIR_KEY
                ),
            });
        }
        let config = match parsed.config {
            Some(table) => as_json(table, "config")?,
            None => serde_json::Value::Object(Default::default()),
        };
        let conformance = parsed
            .conformance
            .map(|t| as_json(t, "conformance"))
            .transpose()?;
        // Checked now, so that a typo is reported with the file at load, not only by `check`.
        if let Some(table) = &conformance {
            trex_conformance::check_options(table).map_err(|reason| EntryError::Invalid {
                file: file.to_path_buf(),
                reason,
            })?;
        }
        let isolation = match parsed.isolation.as_deref() {
            None => Isolation::None,
            Some(name) => Isolation::parse(name).ok_or_else(|| EntryError::Invalid {
                file: file.to_path_buf(),
                reason: format!("`isolation` must be \"none\" or \"process\", not {name:?}"),
            })?,
        };
        if let Some(timeout) = parsed.call_timeout_s
            && !(timeout.is_finite() && timeout > 0.0)
        {
            return Err(EntryError::Invalid {
                file: file.to_path_buf(),
                reason: format!(
                    "`call_timeout_s` must be a positive number of seconds, not {timeout}"
                ),
            });
        }
        Ok(Entry {
            file: file.to_path_buf(),
            library: parsed.library,
            config,
            conformance,
            isolation,
            call_timeout_s: parsed.call_timeout_s,
        })
    }

    /// Finds the library: relative to the TOML file first, then in an installation's
    /// `PREFIX/lib/trex` (beside the running host's `PREFIX/bin`), then in the cargo output
    /// folders (the ones of the running host first, so a debug host loads debug plugins).
    pub fn resolve_library(&self) -> Result<PathBuf, EntryError> {
        let written = Path::new(&self.library);
        let toml_dir = self.file.parent().unwrap_or(Path::new("."));
        if written.is_absolute() {
            return if written.exists() {
                Ok(written.to_path_buf())
            } else {
                Err(self.missing(&[written.to_path_buf()]))
            };
        }
        let candidates = library_candidates(toml_dir, written);
        candidates
            .iter()
            .find(|p| p.is_file())
            .cloned()
            .ok_or_else(|| self.missing(&candidates))
    }

    fn missing(&self, looked: &[PathBuf]) -> EntryError {
        // cargo built the crate, but only as a Rust library: the .rlib sits where the .so
        // would (`target/<profile>/libX.rlib`).
        if let Some(rlib) = looked
            .iter()
            .map(|p| p.with_extension("rlib"))
            .find(|p| p.is_file())
        {
            return EntryError::OnlyRlib {
                file: self.file.clone(),
                library: self.library.clone(),
                rlib,
            };
        }
        let looked = looked
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ");
        EntryError::LibraryMissing {
            file: self.file.clone(),
            library: self.library.clone(),
            looked,
            package: package_guess(&self.library),
        }
    }
}

fn library_candidates(toml_dir: &Path, library: &Path) -> Vec<PathBuf> {
    let mut candidates = vec![toml_dir.join(library)];
    let Some(file_name) = library.file_name() else {
        return candidates;
    };
    let mut push = |dir: PathBuf| {
        let path = dir.join(file_name);
        if !candidates.contains(&path) {
            candidates.push(path);
        }
    };
    // An installation keeps its plugins in PREFIX/lib/trex beside PREFIX/bin/trex-host.
    if let Some(dir) = super::discover::installed_dir("lib/trex") {
        push(dir);
    }
    if let Some(dir) = own_target_dir() {
        push(dir);
    }
    if let Some(target) = std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from) {
        push(target.join("release"));
        push(target.join("debug"));
    }
    let absolute = std::path::absolute(toml_dir).unwrap_or_else(|_| toml_dir.to_path_buf());
    for dir in absolute
        .ancestors()
        .filter(|d| d.join("Cargo.toml").is_file())
    {
        push(dir.join("target/release"));
        push(dir.join("target/debug"));
    }
    candidates
}

/// `target/<profile>` of the running executable, when it runs from one (tests run from
/// `target/<profile>/deps`).
fn own_target_dir() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let mut dir = exe.parent()?;
    if dir.file_name()? == "deps" {
        dir = dir.parent()?;
    }
    let profile = dir.file_name()?.to_str()?;
    (matches!(profile, "debug" | "release") || dir.parent()?.file_name()? == "target")
        .then(|| dir.to_path_buf())
}

/// `libtrex_center_point.so` → `trex-center-point`, the usual package for that library.
fn package_guess(library: &str) -> String {
    let stem = Path::new(library)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(library);
    stem.strip_prefix("lib").unwrap_or(stem).replace('_', "-")
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn syntax_errors_name_file_and_line() {
        let err = Entry::parse(
            Path::new("r/x.toml"),
            "library = \"a.so\"\n[config]\nk = = 3\n",
        )
        .unwrap_err();
        let text = err.to_string();
        assert!(text.starts_with("r/x.toml:3: "), "{text}");
    }

    #[test]
    fn unknown_keys_and_missing_library_are_errors() {
        let err = Entry::parse(Path::new("x.toml"), "libary = \"a.so\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("libary"), "{err}");
        let err = Entry::parse(Path::new("x.toml"), "[config]\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("library"), "{err}");
    }

    #[test]
    fn isolation_and_call_timeout_are_read_and_checked() {
        let entry = Entry::parse(
            Path::new("x.toml"),
            "library = \"a.so\"\nisolation = \"process\"\ncall_timeout_s = 5\n",
        )
        .unwrap();
        assert_eq!(entry.isolation, Isolation::Process);
        assert_eq!(entry.call_timeout_s, Some(5.0));
        let plain = Entry::parse(Path::new("x.toml"), "library = \"a.so\"\n").unwrap();
        assert_eq!(
            (plain.isolation, plain.call_timeout_s),
            (Isolation::None, None)
        );
        let err = Entry::parse(
            Path::new("r/x.toml"),
            "library = \"a.so\"\nisolation = \"thread\"\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.starts_with("r/x.toml: ") && err.contains("`isolation`") && err.contains("thread"),
            "{err}"
        );
        for bad in ["0", "-1.5", "nan", "inf"] {
            let err = Entry::parse(
                Path::new("r/x.toml"),
                &format!("library = \"a.so\"\ncall_timeout_s = {bad}\n"),
            )
            .unwrap_err()
            .to_string();
            assert!(
                err.starts_with("r/x.toml: ") && err.contains("`call_timeout_s`"),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn config_becomes_json() {
        let entry = Entry::parse(
            Path::new("x.toml"),
            "library = \"a.so\"\n[config]\nbackend = \"color\"\nmin = 3\n",
        )
        .unwrap();
        assert_eq!(
            entry.config,
            serde_json::json!({"backend": "color", "min": 3})
        );
    }

    #[test]
    fn the_hosts_config_key_cannot_be_set_by_hand() {
        let err = Entry::parse(
            Path::new("x.toml"),
            "library = \"a.so\"\n[config]\ntrex_registry_dir = \"/elsewhere\"\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.starts_with("x.toml: ") && err.contains("trex_registry_dir"),
            "{err}"
        );
    }

    #[test]
    fn a_missing_library_says_how_to_build_it() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("t.toml");
        let entry = Entry::parse(&file, "library = \"libtrex_nothing_here.so\"\n").unwrap();
        let err = entry.resolve_library().unwrap_err().to_string();
        assert!(
            err.contains("cargo build --release -p trex-nothing-here"),
            "{err}"
        );
        assert!(
            err.contains(
                &dir.path()
                    .join("libtrex_nothing_here.so")
                    .display()
                    .to_string()
            ),
            "{err}"
        );
    }
}

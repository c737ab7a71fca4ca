//! Measured execution times, persisted so every process sees the running mean.
//!
//! The file is JSON, rewritten atomically (temp file + rename) under an exclusive lock on a
//! sidecar `.lock` file, and always merged with what is on disk at that moment: two hosts
//! recording at once both keep their samples.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

const VERSION: u32 = 1;

/// Calls and total seconds of one tool.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct ToolStats {
    pub calls: u64,
    pub total_s: f64,
}

impl ToolStats {
    pub fn mean_s(&self) -> Option<f64> {
        (self.calls > 0).then(|| self.total_s / self.calls as f64)
    }
}

#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct History {
    pub version: u32,
    pub tools: BTreeMap<String, ToolStats>,
}

#[derive(Debug, thiserror::Error)]
pub enum HistoryError {
    #[error("history {path}: {action}: {source}")]
    Io {
        path: PathBuf,
        action: &'static str,
        source: std::io::Error,
    },
}

/// The outcome of reading the history file.
pub struct Loaded {
    pub history: History,
    /// Set when the file was unreadable and has been moved aside: say so to the user.
    pub warning: Option<String>,
}

/// The default location: `$XDG_STATE_HOME/trex/history.json`, else `~/.local/state/trex/…`.
/// A debug build of the host keeps `history-debug.json` instead: it loads the debug builds of
/// the plugins, several times slower, and their times must not become the tools' costs.
pub fn default_path() -> PathBuf {
    let state = std::env::var_os("XDG_STATE_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/state")))
        .unwrap_or_else(std::env::temp_dir);
    let file = if cfg!(debug_assertions) {
        "history-debug.json"
    } else {
        "history.json"
    };
    state.join("trex").join(file)
}

/// Reads the history at `path`. A missing file is an empty history; a corrupt one is renamed
/// to `<path>.corrupt-<unix seconds>` (never deleted) and reported in `warning`.
pub fn load(path: &Path) -> Result<Loaded, HistoryError> {
    let _lock = lock(path)?;
    read_or_set_aside(path)
}

/// Adds `samples` (tool, seconds) to the history at `path` and returns the merged history.
pub fn record(path: &Path, samples: &[(String, f64)]) -> Result<Loaded, HistoryError> {
    let _lock = lock(path)?;
    let mut loaded = read_or_set_aside(path)?;
    for (tool, seconds) in samples {
        let stats = loaded.history.tools.entry(tool.clone()).or_default();
        stats.calls += 1;
        stats.total_s += seconds;
    }
    loaded.history.version = VERSION;
    write_atomically(path, &loaded.history)?;
    Ok(loaded)
}

fn io<'p>(
    path: &'p Path,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> HistoryError + 'p {
    move |source| HistoryError::Io {
        path: path.to_path_buf(),
        action,
        source,
    }
}

/// Holds an exclusive lock on `<path>.lock` until dropped (the OS releases it with the file).
fn lock(path: &Path) -> Result<File, HistoryError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).map_err(io(path, "cannot create its directory"))?;
    }
    let lock_path = sidecar(path, ".lock");
    let file = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(io(path, "cannot open the lock file"))?;
    file.lock().map_err(io(path, "cannot lock"))?;
    Ok(file)
}

fn read_or_set_aside(path: &Path) -> Result<Loaded, HistoryError> {
    let bytes = match fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok(Loaded {
                history: History {
                    version: VERSION,
                    ..History::default()
                },
                warning: None,
            });
        }
        Err(e) => return Err(io(path, "cannot read")(e)),
    };
    match parse(&bytes) {
        Ok(history) => Ok(Loaded {
            history,
            warning: None,
        }),
        Err(reason) => {
            let stamp = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            let aside = sidecar(path, &format!(".corrupt-{stamp}"));
            fs::rename(path, &aside).map_err(io(path, "cannot move the corrupt file aside"))?;
            Ok(Loaded {
                history: History {
                    version: VERSION,
                    ..History::default()
                },
                warning: Some(format!(
                    "history {} was unreadable ({reason}); moved it to {} and started a new one",
                    path.display(),
                    aside.display()
                )),
            })
        }
    }
}

/// Why a history file's content cannot be used.
#[derive(Debug, thiserror::Error)]
enum Corrupt {
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    #[error("version {0} is not {VERSION}")]
    Version(u32),
    #[error("'{tool}' has total_s {total_s}")]
    Total { tool: String, total_s: f64 },
}

fn parse(bytes: &[u8]) -> Result<History, Corrupt> {
    let history: History = serde_json::from_slice(bytes)?;
    if history.version != VERSION {
        return Err(Corrupt::Version(history.version));
    }
    for (tool, stats) in &history.tools {
        if !(stats.total_s.is_finite() && stats.total_s >= 0.0) {
            return Err(Corrupt::Total {
                tool: tool.clone(),
                total_s: stats.total_s,
            });
        }
    }
    Ok(history)
}

fn write_atomically(path: &Path, history: &History) -> Result<(), HistoryError> {
    let tmp = sidecar(path, &format!(".tmp-{}", std::process::id()));
    let json = serde_json::to_vec_pretty(history).expect("history serialises");
    let mut file = File::create(&tmp).map_err(io(path, "cannot create a temporary file"))?;
    file.write_all(&json)
        .and_then(|_| file.sync_all())
        .map_err(io(path, "cannot write a temporary file"))?;
    fs::rename(&tmp, path).map_err(io(path, "cannot replace"))?;
    Ok(())
}

fn sidecar(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(suffix);
    PathBuf::from(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_merge_and_survive_a_new_reader() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state/history.json");
        record(&path, &[("A".into(), 0.5), ("A".into(), 1.5)]).unwrap();
        record(&path, &[("B".into(), 2.0)]).unwrap();
        let loaded = load(&path).unwrap();
        assert_eq!(loaded.history.tools["A"].mean_s(), Some(1.0));
        assert_eq!(loaded.history.tools["A"].calls, 2);
        assert_eq!(loaded.history.tools["B"].mean_s(), Some(2.0));
        assert!(loaded.warning.is_none());
    }

    #[test]
    fn a_corrupt_file_is_set_aside_not_lost() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("history.json");
        fs::write(&path, b"{not json").unwrap();
        let loaded = record(&path, &[("A".into(), 1.0)]).unwrap();
        let warning = loaded.warning.expect("a warning");
        assert!(warning.contains("unreadable"), "{warning}");
        let aside: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".corrupt-"))
            .collect();
        assert_eq!(aside.len(), 1);
        assert_eq!(fs::read(aside[0].path()).unwrap(), b"{not json");
        assert_eq!(load(&path).unwrap().history.tools["A"].calls, 1);
    }

    #[test]
    fn concurrent_writers_lose_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("history.json");
        let threads: Vec<_> = (0..4)
            .map(|_| {
                let path = path.clone();
                std::thread::spawn(move || {
                    for _ in 0..25 {
                        record(&path, &[("A".into(), 0.01)]).unwrap();
                    }
                })
            })
            .collect();
        for t in threads {
            t.join().unwrap();
        }
        assert_eq!(load(&path).unwrap().history.tools["A"].calls, 100);
    }
}

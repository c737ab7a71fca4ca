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

/// How many of a tool's most recent calls the estimate looks at.
pub const RECENT_CALLS: usize = 100;
/// The share of those calls left out at each end: a 10 % trimmed mean.
const TRIM: f64 = 0.1;
/// Below this many recent calls there is too little to trim: the plain mean.
const MIN_TO_TRIM: usize = 10;

/// Calls and seconds of one tool.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct ToolStats {
    /// Calls measured, ever.
    pub calls: u64,
    /// Their seconds, summed.
    pub total_s: f64,
    /// The seconds of the most recent calls, oldest first, at most [`RECENT_CALLS`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub recent_s: Vec<f64>,
}

impl ToolStats {
    /// One more call of `seconds`. The count saturates: a file claiming 2⁶⁴−1 calls must not
    /// wrap to 0 (and silently bring back the prior).
    pub fn add(&mut self, seconds: f64) {
        self.calls = self.calls.saturating_add(1);
        self.total_s += seconds;
        self.recent_s.push(seconds);
        let excess = self.recent_s.len().saturating_sub(RECENT_CALLS);
        self.recent_s.drain(..excess);
    }

    /// The paper's "average historical execution time", made robust: the mean of the most
    /// recent [`RECENT_CALLS`] calls with the slowest and the fastest 10 % left out, so that one
    /// pathological call (a cold cache, a swapped-out page) cannot make a millisecond tool look
    /// like a slow one. With fewer than 10 recent calls, the plain mean of every call.
    pub fn mean_s(&self) -> Option<f64> {
        if self.recent_s.len() >= MIN_TO_TRIM {
            let mut sorted = self.recent_s.clone();
            sorted.sort_by(f64::total_cmp);
            let cut = (sorted.len() as f64 * TRIM).floor() as usize;
            let kept = &sorted[cut..sorted.len() - cut];
            return Some(kept.iter().sum::<f64>() / kept.len() as f64);
        }
        (self.calls > 0).then(|| self.total_s / self.calls as f64)
    }
}

/// The history file's content.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct History {
    /// The format's version (1).
    pub version: u32,
    /// Per tool, by name.
    pub tools: BTreeMap<String, ToolStats>,
}

/// Why the history file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum HistoryError {
    /// An I/O step failed.
    #[error("history {path}: {action}: {source}")]
    Io {
        /// The history file.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The I/O failure.
        source: std::io::Error,
    },
}

/// The outcome of reading the history file.
pub struct Loaded {
    /// What the file held (empty when it was missing or set aside).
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
        loaded
            .history
            .tools
            .entry(tool.clone())
            .or_default()
            .add(*seconds);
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
/// Temporary files are written only under the lock, so any found on taking it were left by a
/// process that died mid-write: they are removed.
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
    remove_stale_temporaries(path);
    Ok(file)
}

/// Removes `<path>.tmp-*` (best effort: a file that cannot be removed is left).
fn remove_stale_temporaries(path: &Path) {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else {
        return;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let prefix = format!("{}.tmp-", name.to_string_lossy());
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        if entry.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = fs::remove_file(entry.path());
        }
    }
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
            let aside = free_name(path, ".corrupt");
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
    #[error("'{tool}' has a time of {seconds} s")]
    Seconds { tool: String, seconds: f64 },
    #[error("'{tool}' keeps {len} recent calls, more than {RECENT_CALLS}")]
    Recent { tool: String, len: usize },
}

fn parse(bytes: &[u8]) -> Result<History, Corrupt> {
    let history: History = serde_json::from_slice(bytes)?;
    if history.version != VERSION {
        return Err(Corrupt::Version(history.version));
    }
    for (tool, stats) in &history.tools {
        let bad = std::iter::once(stats.total_s)
            .chain(stats.recent_s.iter().copied())
            .find(|s| !(s.is_finite() && *s >= 0.0));
        if let Some(seconds) = bad {
            return Err(Corrupt::Seconds {
                tool: tool.clone(),
                seconds,
            });
        }
        if stats.recent_s.len() > RECENT_CALLS {
            return Err(Corrupt::Recent {
                tool: tool.clone(),
                len: stats.recent_s.len(),
            });
        }
    }
    Ok(history)
}

/// `<path><suffix>-<unix seconds>`, or with `-2`, `-3`, … added when that exists: a file set
/// aside is never overwritten, even when two are set aside in the same second. (Callers hold
/// the lock, so no other host picks the same name meanwhile.)
fn free_name(path: &Path, suffix: &str) -> PathBuf {
    let stamp = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let base = format!("{suffix}-{stamp}");
    let mut candidate = sidecar(path, &base);
    let mut n = 2u64;
    while candidate.exists() {
        candidate = sidecar(path, &format!("{base}-{n}"));
        n += 1;
    }
    candidate
}

fn write_atomically(path: &Path, history: &History) -> Result<(), HistoryError> {
    let tmp = sidecar(path, &format!(".tmp-{}", std::process::id()));
    let written = write_file(&tmp, history)
        .and_then(|()| fs::rename(&tmp, path).map_err(|e| (e, "cannot replace")));
    written.map_err(|(source, action)| {
        // A full disk must not leave an empty temporary file behind.
        let _ = fs::remove_file(&tmp);
        HistoryError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    })
}

fn write_file(tmp: &Path, history: &History) -> Result<(), (std::io::Error, &'static str)> {
    let json = serde_json::to_vec_pretty(history).expect("history serialises");
    let mut file = File::create(tmp).map_err(|e| (e, "cannot create a temporary file"))?;
    file.write_all(&json)
        .and_then(|_| file.sync_all())
        .map_err(|e| (e, "cannot write a temporary file"))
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
    fn corrupt_files_set_aside_in_the_same_second_are_all_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("history.json");
        for i in 0..3 {
            fs::write(&path, format!("{{corrupt {i}")).unwrap();
            load(&path).unwrap().warning.expect("a warning");
        }
        let mut kept: Vec<String> = fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".corrupt-"))
            .map(|e| fs::read_to_string(e.path()).unwrap())
            .collect();
        kept.sort();
        assert_eq!(kept, ["{corrupt 0", "{corrupt 1", "{corrupt 2"]);
    }

    /// One pathological call (58 ms among calls of 1.3 ms) moved the plain mean to several
    /// times the tool's usual time; the trimmed mean of the recent calls does not move.
    #[test]
    fn one_outlier_does_not_move_the_estimate() {
        let mut stats = ToolStats::default();
        for i in 0..30 {
            stats.add(0.0013 + 1e-5 * f64::from(i % 3));
        }
        let before = stats.mean_s().unwrap();
        stats.add(0.058);
        let after = stats.mean_s().unwrap();
        assert!((after - before).abs() < 1e-4, "{before} → {after}");
        assert!(
            stats.total_s / stats.calls as f64 > 0.003,
            "the plain mean would have moved"
        );
        for _ in 0..200 {
            stats.add(0.002);
        }
        assert_eq!(stats.recent_s.len(), RECENT_CALLS);
        assert!(
            (stats.mean_s().unwrap() - 0.002).abs() < 1e-12,
            "it follows a real change"
        );
        assert_eq!(stats.calls, 231);
    }

    #[test]
    fn a_huge_call_count_saturates_instead_of_wrapping() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("history.json");
        let max = u64::MAX;
        fs::write(
            &path,
            format!(r#"{{"version": 1, "tools": {{"A": {{"calls": {max}, "total_s": 1.0}}}}}}"#),
        )
        .unwrap();
        let merged = record(&path, &[("A".into(), 0.5)]).unwrap();
        assert!(merged.warning.is_none());
        assert_eq!(merged.history.tools["A"].calls, max);
        assert!(merged.history.tools["A"].mean_s().is_some_and(|m| m > 0.0));
    }

    #[test]
    fn temporaries_left_by_a_killed_writer_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("history.json");
        for pid in [11, 12] {
            fs::write(dir.path().join(format!("history.json.tmp-{pid}")), b"").unwrap();
        }
        fs::write(dir.path().join("other.json.tmp-13"), b"not ours").unwrap();
        record(&path, &[("A".into(), 1.0)]).unwrap();
        let mut left: Vec<String> = fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect();
        left.sort();
        assert_eq!(
            left,
            ["history.json", "history.json.lock", "other.json.tmp-13"]
        );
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

//! Reading a tool's registry `[config]` table (JSON by the time a plugin sees it) with errors
//! that name the key at fault.

use serde_json::{Map, Value};
use std::path::{Path, PathBuf};
use trex_plugin_api::{PluginError, REGISTRY_DIR_KEY};

/// Keys the host adds to every config ([`REGISTRY_DIR_KEY`]): accepted whatever the tool
/// knows.
pub const HOST_KEYS: &[&str] = &[REGISTRY_DIR_KEY];

/// Why a config is unusable. Every message names the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The config is not a table; the value it is instead, as JSON.
    #[error("config must be a table of keys, got {0}")]
    NotATable(String),
    /// A key the tool does not know (a typo must not fall back to a default).
    #[error("unknown config key '{key}' (known: {known})")]
    UnknownKey {
        /// The key.
        key: String,
        /// The keys the tool knows, comma-separated.
        known: String,
    },
    /// A value of the wrong type or outside its range.
    #[error("config key '{key}' must be {expected}, got {got}")]
    BadValue {
        /// The key.
        key: String,
        /// What it must be ("an integer in 1..=64").
        expected: String,
        /// The value written, as JSON.
        got: String,
    },
    /// A key the tool cannot do without.
    #[error("config key '{key}' is required: {why}")]
    Missing {
        /// The key.
        key: String,
        /// Why it is needed.
        why: String,
    },
    /// A value that is still unusable once read (an HSV range that fails its checks, two
    /// entries for one object).
    #[error("config key '{key}': {reason}")]
    Invalid {
        /// The key.
        key: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl From<ConfigError> for PluginError {
    fn from(e: ConfigError) -> Self {
        PluginError::bad_input(e.to_string())
    }
}

/// A config table whose keys have been checked against the ones a tool knows.
#[derive(Clone, Copy, Debug)]
pub struct Config<'a> {
    map: &'a Map<String, Value>,
}

impl<'a> Config<'a> {
    /// The table `value`, refusing anything but a table and any key not in `known` (or
    /// [`HOST_KEYS`]): a typo in a registry file must not silently fall back to a default.
    pub fn new(value: &'a Value, known: &[&str]) -> Result<Self, ConfigError> {
        let Value::Object(map) = value else {
            return Err(ConfigError::NotATable(value.to_string()));
        };
        if let Some(key) = map
            .keys()
            .find(|k| !known.contains(&k.as_str()) && !HOST_KEYS.contains(&k.as_str()))
        {
            return Err(ConfigError::UnknownKey {
                key: key.clone(),
                known: known.join(", "),
            });
        }
        if let Some(dir) = map.get(REGISTRY_DIR_KEY)
            && !dir.is_string()
        {
            return Err(bad_value(REGISTRY_DIR_KEY, dir, "a directory path"));
        }
        Ok(Config { map })
    }

    /// The directory of the registry file this config came from, when the host said.
    pub fn registry_dir(&self) -> Option<&'a Path> {
        self.map
            .get(REGISTRY_DIR_KEY)
            .and_then(Value::as_str)
            .map(Path::new)
    }

    /// A path written in the config: absolute as written; relative, against the registry
    /// file's directory when the host named one and the file is there, else as written
    /// (relative to the working directory).
    pub fn resolve_path(&self, written: &str) -> PathBuf {
        let path = Path::new(written);
        if path.is_absolute() {
            return path.to_path_buf();
        }
        match self.registry_dir() {
            Some(dir) if dir.join(path).exists() || !path.exists() => dir.join(path),
            _ => path.to_path_buf(),
        }
    }

    /// Where [`Config::resolve_path`] looks for a relative path, for error messages.
    pub fn relative_paths_note(&self) -> String {
        match self.registry_dir() {
            Some(dir) => format!(
                "relative paths are relative to the registry file's directory, {}, or else to \
                 the working directory",
                dir.display()
            ),
            None => "relative paths are relative to the host's working directory".to_string(),
        }
    }

    /// The raw value of `key`, if present.
    pub fn get(&self, key: &str) -> Option<&'a Value> {
        self.map.get(key)
    }

    /// Whether `key` is present.
    pub fn contains(&self, key: &str) -> bool {
        self.map.contains_key(key)
    }

    /// An integer in `min..=max`, or `default` when absent.
    pub fn integer(&self, key: &str, default: u64, min: u64, max: u64) -> Result<u64, ConfigError> {
        match self.map.get(key) {
            None => Ok(default),
            Some(v) => v
                .as_u64()
                .filter(|n| (min..=max).contains(n))
                .ok_or_else(|| bad_value(key, v, &format!("an integer in {min}..={max}"))),
        }
    }

    /// A number in `min..=max`, or `default` when absent.
    pub fn number(&self, key: &str, default: f64, min: f64, max: f64) -> Result<f64, ConfigError> {
        match self.map.get(key) {
            None => Ok(default),
            Some(v) => v
                .as_f64()
                .filter(|n| (min..=max).contains(n))
                .ok_or_else(|| bad_value(key, v, &format!("a number in {min}..={max}"))),
        }
    }

    /// One of `choices`, or `default` when absent.
    pub fn choice(
        &self,
        key: &str,
        default: &'static str,
        choices: &[&'static str],
    ) -> Result<&'static str, ConfigError> {
        let expected = || {
            let quoted: Vec<String> = choices.iter().map(|c| format!("\"{c}\"")).collect();
            format!("one of {}", quoted.join(", "))
        };
        match self.map.get(key) {
            None => Ok(default),
            Some(Value::String(s)) => choices
                .iter()
                .find(|c| **c == s.as_str())
                .copied()
                .ok_or_else(|| bad_value(key, &Value::String(s.clone()), &expected())),
            Some(other) => Err(bad_value(key, other, &expected())),
        }
    }

    /// A string, if present.
    pub fn string(&self, key: &str) -> Result<Option<&'a str>, ConfigError> {
        match self.map.get(key) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.as_str())),
            Some(other) => Err(bad_value(key, other, "a string")),
        }
    }

    /// A table, if present.
    pub fn table(&self, key: &str) -> Result<Option<&'a Map<String, Value>>, ConfigError> {
        match self.map.get(key) {
            None => Ok(None),
            Some(Value::Object(t)) => Ok(Some(t)),
            Some(other) => Err(bad_value(key, other, "a table")),
        }
    }
}

/// The error for `key = value` when `expected` was wanted.
pub fn bad_value(key: &str, value: &Value, expected: &str) -> ConfigError {
    ConfigError::BadValue {
        key: key.to_string(),
        expected: expected.to_string(),
        got: value.to_string(),
    }
}

/// Object names are matched case-insensitively and without surrounding space.
pub fn object_key(name: &str) -> String {
    name.trim().to_lowercase()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let v = json!({"spacing_m": 0.02, "oops": 1});
        let e = Config::new(&v, &["spacing_m"]).unwrap_err();
        assert!(e.to_string().contains("'oops'"), "{e}");
        let v = json!({"spacing_m": -1, "rule": "sideways", "n": 2.5});
        let c = Config::new(&v, &["spacing_m", "rule", "n"]).expect("known keys");
        let e = c.number("spacing_m", 0.02, 0.001, 1.0).unwrap_err();
        assert!(e.to_string().contains("'spacing_m'"), "{e}");
        let e = c.choice("rule", "up", &["up", "down"]).unwrap_err();
        assert!(e.to_string().contains("\"up\", \"down\""), "{e}");
        assert!(c.integer("n", 1, 0, 10).is_err());
        assert_eq!(c.integer("absent", 7, 0, 10), Ok(7));
        assert!(Config::new(&json!([1]), &[]).is_err());
    }

    #[test]
    fn the_hosts_registry_dir_is_accepted_and_resolves_relative_paths() {
        let dir = std::env::temp_dir().join(format!("trex-config-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("models")).expect("temp dir");
        std::fs::write(dir.join("models/a.ply"), "ply").expect("file");
        let v = json!({"spacing_m": 0.02, REGISTRY_DIR_KEY: dir.display().to_string()});
        let c = Config::new(&v, &["spacing_m"]).expect("the host's key is no typo");
        assert_eq!(c.registry_dir(), Some(dir.as_path()));
        assert_eq!(c.resolve_path("models/a.ply"), dir.join("models/a.ply"));
        // Neither there nor here: the registry dir's reading, so the error names it.
        assert_eq!(c.resolve_path("nowhere.ply"), dir.join("nowhere.ply"));
        // Absolute paths stay; a file only the working directory has is found there.
        assert_eq!(c.resolve_path("/x/y.ply"), PathBuf::from("/x/y.ply"));
        assert_eq!(c.resolve_path("Cargo.toml"), PathBuf::from("Cargo.toml"));
        assert!(c.relative_paths_note().contains(&dir.display().to_string()));
        let _ = std::fs::remove_dir_all(&dir);

        let none = json!({});
        let c = Config::new(&none, &[]).expect("empty");
        assert_eq!(c.registry_dir(), None);
        assert_eq!(c.resolve_path("m.ply"), PathBuf::from("m.ply"));
        let bad = json!({REGISTRY_DIR_KEY: 3});
        let e = Config::new(&bad, &[]).unwrap_err();
        assert!(e.to_string().contains(REGISTRY_DIR_KEY), "{e}");
    }
}

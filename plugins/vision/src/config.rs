//! Reading a tool's registry `[config]` table (JSON by the time a plugin sees it) with errors
//! that name the key at fault.

use serde_json::{Map, Value};
use trex_plugin_api::PluginError;

/// Why a config is unusable. Every message names the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("config must be a table of keys, got {0}")]
    NotATable(String),
    #[error("unknown config key '{key}' (known: {known})")]
    UnknownKey { key: String, known: String },
    #[error("config key '{key}' must be {expected}, got {got}")]
    BadValue {
        key: String,
        expected: String,
        got: String,
    },
    #[error("config key '{key}' is required: {why}")]
    Missing { key: String, why: String },
    #[error("config key '{key}': {reason}")]
    Invalid { key: String, reason: String },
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
    /// The table `value`, refusing anything but a table and any key not in `known`: a typo
    /// in a registry file must not silently fall back to a default.
    pub fn new(value: &'a Value, known: &[&str]) -> Result<Self, ConfigError> {
        let Value::Object(map) = value else {
            return Err(ConfigError::NotATable(value.to_string()));
        };
        if let Some(key) = map.keys().find(|k| !known.contains(&k.as_str())) {
            return Err(ConfigError::UnknownKey {
                key: key.clone(),
                known: known.join(", "),
            });
        }
        Ok(Config { map })
    }

    pub fn get(&self, key: &str) -> Option<&'a Value> {
        self.map.get(key)
    }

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
}

//! Prompt templates: versioned text files (`cog/prompts/cog-v1/*.md`, compiled into the crate
//! as [`Prompts::builtin`]) with
//! `{{placeholder}}`s for the registry JSON, the prelude documentation, worked examples and
//! the task. A template that names a placeholder nobody fills is an error, not a prompt with
//! a hole in it.

use std::collections::BTreeMap;
use std::path::Path;

/// The templates a prompt set must have.
pub const REQUIRED: [&str; 10] = [
    "system.md",
    "single.md",
    "phase1.md",
    "phase2.md",
    "phase3.md",
    "phase4.md",
    "no-cog.md",
    "repair.md",
    "reanswer.md",
    "examples.md",
];

/// A prompt set that could not be loaded or rendered.
#[derive(Debug, thiserror::Error)]
pub enum PromptError {
    /// The directory (or a file in it) could not be read.
    #[error("{dir}: cannot read the prompt directory: {source}")]
    Dir {
        /// The directory, as given.
        dir: String,
        /// Why reading it failed.
        #[source]
        source: std::io::Error,
    },
    /// A template the phases need is not in the set.
    #[error("prompt set {version}: {file} is missing")]
    Missing {
        /// The prompt set's version.
        version: String,
        /// The template's file name (`repair.md`, …).
        file: String,
    },
    /// A template names a placeholder no value was given for.
    #[error("prompt set {version}: {file}: no value for placeholder {{{{{name}}}}}")]
    Unfilled {
        /// The prompt set's version.
        version: String,
        /// The template's file name.
        file: String,
        /// The placeholder's name, without the braces.
        name: String,
    },
}

/// The built-in prompt set's version (its directory under `cog/prompts/`).
pub const BUILTIN_VERSION: &str = "cog-v1";

/// The built-in set's templates, in [`REQUIRED`]'s order, compiled in so that a host plans
/// from any directory.
const BUILTIN: [(&str, &str); 10] = {
    macro_rules! files {
        ($($name:literal),*) => {
            [$(($name, include_str!(concat!("../prompts/cog-v1/", $name)))),*]
        };
    }
    files!(
        "system.md",
        "single.md",
        "phase1.md",
        "phase2.md",
        "phase3.md",
        "phase4.md",
        "no-cog.md",
        "repair.md",
        "reanswer.md",
        "examples.md"
    )
};

impl PromptError {
    /// True when the prompt set is at fault (a missing template or value); false when its
    /// directory could not be read.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, PromptError::Dir { .. })
    }
}

/// A prompt set: its version (the directory name) and its templates.
#[derive(Clone, Debug, PartialEq)]
pub struct Prompts {
    version: String,
    files: BTreeMap<String, String>,
}

impl Prompts {
    /// Templates given as (file name, text), e.g. compiled in with `include_str!`.
    ///
    /// # Errors
    /// [`PromptError::Missing`] when a template of [`REQUIRED`] is not among them.
    pub fn from_files(version: &str, files: &[(&str, &str)]) -> Result<Prompts, PromptError> {
        let prompts = Prompts {
            version: version.to_string(),
            files: files
                .iter()
                .map(|(name, text)| (name.to_string(), text.to_string()))
                .collect(),
        };
        prompts.check_complete()?;
        Ok(prompts)
    }

    /// The prompt set compiled into this crate ([`BUILTIN_VERSION`]).
    pub fn builtin() -> Prompts {
        Prompts {
            version: BUILTIN_VERSION.to_string(),
            files: BUILTIN
                .iter()
                .map(|(name, text)| (name.to_string(), text.to_string()))
                .collect(),
        }
    }

    /// Every `*.md` of `dir`; the version is the directory's name.
    ///
    /// # Errors
    /// [`PromptError::Dir`] when the directory or a file in it cannot be read,
    /// [`PromptError::Missing`] when a template of [`REQUIRED`] is not in it.
    pub fn from_dir(dir: &Path) -> Result<Prompts, PromptError> {
        let unreadable = |source: std::io::Error| PromptError::Dir {
            dir: dir.display().to_string(),
            source,
        };
        let mut files = BTreeMap::new();
        for entry in std::fs::read_dir(dir).map_err(unreadable)? {
            let path = entry.map_err(unreadable)?.path();
            if path.extension().is_some_and(|x| x == "md")
                && let Some(name) = path.file_name().and_then(|n| n.to_str())
            {
                files.insert(
                    name.to_string(),
                    std::fs::read_to_string(&path).map_err(unreadable)?,
                );
            }
        }
        let version = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prompts = Prompts { version, files };
        prompts.check_complete()?;
        Ok(prompts)
    }

    fn check_complete(&self) -> Result<(), PromptError> {
        match REQUIRED.iter().find(|f| !self.files.contains_key(**f)) {
            Some(file) => Err(PromptError::Missing {
                version: self.version.clone(),
                file: file.to_string(),
            }),
            None => Ok(()),
        }
    }

    /// The set's version (`cog-v1`), recorded in transcripts.
    pub fn version(&self) -> &str {
        &self.version
    }

    /// The template `file` as written, placeholders and all.
    pub fn template(&self, file: &str) -> Option<&str> {
        self.files.get(file).map(String::as_str)
    }

    /// `file` with every `{{name}}` replaced by its value in `vars`. Values are inserted as
    /// they are: a value containing `{{…}}` is not expanded again.
    ///
    /// # Errors
    /// [`PromptError::Missing`] when there is no template `file`,
    /// [`PromptError::Unfilled`] when it names a placeholder `vars` has no value for.
    pub fn render(&self, file: &str, vars: &Vars) -> Result<String, PromptError> {
        let template = self.files.get(file).ok_or_else(|| PromptError::Missing {
            version: self.version.clone(),
            file: file.to_string(),
        })?;
        let mut out = String::with_capacity(template.len());
        let mut rest = template.as_str();
        while let Some(start) = rest.find("{{") {
            out.push_str(&rest[..start]);
            let after = &rest[start + 2..];
            let Some(end) = after.find("}}") else {
                out.push_str(&rest[start..]);
                rest = "";
                break;
            };
            let name = after[..end].trim();
            let value = vars.get(name).ok_or_else(|| PromptError::Unfilled {
                version: self.version.clone(),
                file: file.to_string(),
                name: name.to_string(),
            })?;
            out.push_str(value);
            rest = &after[end + 2..];
        }
        out.push_str(rest);
        Ok(out)
    }
}

/// Placeholder values, by name (without the braces).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Vars(BTreeMap<String, String>);

impl Vars {
    /// Sets `name` to `value`, replacing any value it had.
    pub fn set(&mut self, name: &str, value: impl Into<String>) -> &mut Vars {
        self.0.insert(name.to_string(), value.into());
        self
    }

    /// These values with `name` set to `value` (builder style).
    pub fn with(mut self, name: &str, value: impl Into<String>) -> Vars {
        self.set(name, value);
        self
    }

    /// The value of `name`, if one is set.
    pub fn get(&self, name: &str) -> Option<&str> {
        self.0.get(name).map(String::as_str)
    }

    /// These values, with `other`'s added (and winning where both have one).
    pub fn merged(mut self, other: &Vars) -> Vars {
        self.0
            .extend(other.0.iter().map(|(k, v)| (k.clone(), v.clone())));
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(extra: &[(&str, &str)]) -> Result<Prompts, PromptError> {
        let mut files: Vec<(&str, &str)> = REQUIRED.iter().map(|f| (*f, "x")).collect();
        files.extend_from_slice(extra);
        Prompts::from_files("test", &files)
    }

    #[test]
    fn placeholders_are_filled_once_and_unfilled_ones_are_errors() {
        let mut files: Vec<(&str, &str)> = REQUIRED.iter().map(|f| (*f, "x")).collect();
        files[0].1 = "a {{ who }} b {{what}}";
        let prompts = Prompts::from_files("v", &files).unwrap();
        let vars = Vars::default().with("who", "{{what}}").with("what", "ok");
        assert_eq!(
            prompts.render("system.md", &vars).unwrap(),
            "a {{what}} b ok"
        );
        let err = prompts
            .render("system.md", &Vars::default().with("who", "me"))
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "prompt set v: system.md: no value for placeholder {{what}}"
        );
    }

    #[test]
    fn the_builtin_set_is_complete_and_matches_its_directory() {
        let builtin = Prompts::builtin();
        builtin.check_complete().unwrap();
        let names: Vec<&str> = BUILTIN.iter().map(|(name, _)| *name).collect();
        assert_eq!(names, REQUIRED);
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("prompts/cog-v1");
        assert_eq!(Prompts::from_dir(&dir).unwrap(), builtin);
    }

    #[test]
    fn an_unreadable_directory_keeps_the_io_error() {
        let err = Prompts::from_dir(Path::new("/nonexistent/cog-v0")).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("/nonexistent/cog-v0: cannot read the prompt directory: "),
            "{err}"
        );
        assert!(std::error::Error::source(&err).is_some_and(|e| e.is::<std::io::Error>()));
    }

    #[test]
    fn a_set_without_a_required_file_is_refused() {
        assert!(set(&[]).is_ok());
        let err = Prompts::from_files("v", &[("system.md", "x")]).unwrap_err();
        assert_eq!(err.to_string(), "prompt set v: single.md is missing");
    }
}

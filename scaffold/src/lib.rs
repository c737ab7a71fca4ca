//! # trex-scaffold: a new extractor plugin crate, ready to build and to pass the kit
//!
//! [`write()`] lays out a crate (`trex-host new-plugin NAME --kind KIND` calls it) with a
//! minimal working tool of the asked [`RepresentationKind`]: it finds objects by the colour
//! word in their names and answers that kind from their pixels. The crate is a `cdylib` (what
//! the host loads) and an `rlib` (what its test names), depends on `trex-plugin-api` and, for
//! its test, the conformance kit by path, and comes with a registry file, a test that runs the
//! kit in process and in a child process, and a README.

use std::path::{Path, PathBuf};
use trex_plugin_api::RepresentationKind;

/// What to write.
#[derive(Debug, Clone)]
pub struct Spec {
    /// The crate's name: lowercase ASCII letters, digits and `-`, starting with a letter
    /// (`my-detector`). The tool is named after it in CamelCase (`MyDetector`).
    pub name: String,
    /// What the tool answers.
    pub kind: RepresentationKind,
    /// The `trex-plugin-api` crate's directory (the dependency is by path).
    pub plugin_api: PathBuf,
    /// The conformance kit's crate directory (`trex-conformance`, the test's dev-dependency).
    pub conformance: PathBuf,
    /// The plugin authors' helper crate's directory (`trex-vision`, by path).
    pub vision: PathBuf,
}

/// Why nothing was written.
#[derive(Debug, thiserror::Error)]
pub enum ScaffoldError {
    /// The name cannot be a crate name (or a tool name made from it).
    #[error(
        "'{0}' cannot name a plugin crate: use lowercase letters, digits and '-', starting with \
         a letter (e.g. my-detector), and not a Rust keyword, a built-in crate, a dependency \
         (serde-json, trex-plugin-api, trex-vision, trex-conformance) or a name the template \
         uses (segment, \
         request, result, …)"
    )]
    Name(String),
    /// The crate directory exists and is not empty (or is a file): nothing is overwritten.
    #[error("{0} already exists and is not an empty directory; nothing was written")]
    Exists(PathBuf),
    /// A dependency's directory has no Cargo.toml.
    #[error("{path} is not a crate directory (no Cargo.toml there); {hint}")]
    NotACrate {
        /// The directory.
        path: PathBuf,
        /// Which crate it should have been, and how to say where it is.
        hint: &'static str,
    },
    /// Writing failed (the files written before stay; the message names the file).
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O failure.
        #[source]
        source: std::io::Error,
    },
}

/// One file of the new crate, relative to its directory.
pub struct File {
    /// Where, relative to the crate directory.
    pub path: String,
    /// What.
    pub text: String,
}

/// The files of the crate `spec` describes, without writing anything.
///
/// # Errors
/// [`ScaffoldError::Name`] for a name that cannot be a crate name.
pub fn files(spec: &Spec) -> Result<Vec<File>, ScaffoldError> {
    check_name(&spec.name)?;
    let lib = spec.name.replace('-', "_");
    let tool = camel_case(&spec.name);
    let (kind_variant, what, section) = kind_parts(spec.kind);
    let library_file = format!("lib{lib}.so");
    let fill = |template: &str| {
        template
            .replace("{{kind_section}}", &section)
            .replace("{{crate}}", &spec.name)
            .replace("{{lib}}", &lib)
            .replace("{{Tool}}", &tool)
            .replace("{{Kind}}", kind_variant)
            .replace("{{kind}}", spec.kind.as_str())
            .replace("{{what}}", what)
            .replace("{{library_file}}", &library_file)
            .replace("{{plugin_api}}", &toml_path(&spec.plugin_api))
            .replace("{{conformance}}", &toml_path(&spec.conformance))
            .replace("{{vision}}", &toml_path(&spec.vision))
    };
    let file = |path: &str, template: &str| File {
        path: path.to_string(),
        text: fill(template),
    };
    Ok(vec![
        file("Cargo.toml", include_str!("../templates/Cargo.toml.in")),
        file("src/lib.rs", include_str!("../templates/lib.rs.in")),
        file(
            "tests/conformance.rs",
            include_str!("../templates/conformance.rs.in"),
        ),
        file(
            &format!("registry.d/{}.toml", spec.name),
            include_str!("../templates/registry.toml.in"),
        ),
        file("README.md", include_str!("../templates/README.md.in")),
        file(".gitignore", include_str!("../templates/gitignore.in")),
    ])
}

/// Writes the crate `spec` describes into `dir` (created; it must not exist or be empty) and
/// returns the files written.
///
/// # Errors
/// A [`ScaffoldError`]: a bad name, a non-empty `dir`, dependency directories that are not
/// crates, or a write failure.
pub fn write(dir: &Path, spec: &Spec) -> Result<Vec<PathBuf>, ScaffoldError> {
    let files = files(spec)?;
    check_crate(
        &spec.plugin_api,
        "the trex-plugin-api crate (plugin-api/ in a trex checkout)",
    )?;
    check_crate(
        &spec.conformance,
        "the conformance kit's crate (tests/ in a trex checkout)",
    )?;
    check_crate(
        &spec.vision,
        "the plugin helpers' crate (plugins/vision/ in a trex checkout)",
    )?;
    // A file there, or a directory with anything in it: nothing is written over.
    let occupied = match std::fs::read_dir(dir) {
        Ok(mut entries) => entries.next().is_some(),
        Err(_) => dir.symlink_metadata().is_ok(),
    };
    if occupied {
        return Err(ScaffoldError::Exists(dir.to_path_buf()));
    }
    let mut written = Vec::with_capacity(files.len());
    for file in files {
        let path = dir.join(&file.path);
        let write = |path: &Path| {
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent)?;
            }
            std::fs::write(path, &file.text)
        };
        write(&path).map_err(|source| ScaffoldError::Write {
            path: path.clone(),
            source,
        })?;
        written.push(path);
    }
    Ok(written)
}

/// The tool's name for crate `name`: `my-detector` → `MyDetector`.
pub fn camel_case(name: &str) -> String {
    name.split('-')
        .map(|word| {
            let mut chars = word.chars();
            chars.next().map_or_else(String::new, |first| {
                first.to_ascii_uppercase().to_string() + chars.as_str()
            })
        })
        .collect()
}

/// Crate names the new crate cannot have: Rust's keywords and built-in crates (cargo or rustc
/// refuse them) and the crates it depends on.
const RESERVED_CRATES: &[&str] = &[
    "as",
    "async",
    "await",
    "break",
    "const",
    "continue",
    "crate",
    "dyn",
    "else",
    "enum",
    "extern",
    "false",
    "fn",
    "for",
    "gen",
    "if",
    "impl",
    "in",
    "let",
    "loop",
    "match",
    "mod",
    "move",
    "mut",
    "pub",
    "ref",
    "return",
    "self",
    "static",
    "struct",
    "super",
    "trait",
    "true",
    "try",
    "type",
    "unsafe",
    "use",
    "where",
    "while",
    "abstract",
    "become",
    "box",
    "do",
    "final",
    "macro",
    "override",
    "priv",
    "typeof",
    "unsized",
    "virtual",
    "yield",
    "std",
    "core",
    "alloc",
    "test",
    "proc_macro",
    "serde_json",
    "trex_plugin_api",
    "trex_vision",
    "trex_conformance",
];

/// Type names the template already uses: a tool struct of that name would clash with them.
const RESERVED_TYPES: &[&str] = &[
    "Segment",
    "Segmenter",
    "SegmentError",
    "Config",
    "ErrorKind",
    "Extraction",
    "Host",
    "InputKind",
    "Manifest",
    "Plugin",
    "PluginError",
    "Point3",
    "Representation",
    "RepresentationKind",
    "Request",
    "Result",
    "Option",
    "Ok",
    "Err",
    "Some",
    "None",
    "String",
    "Vec",
    "Box",
    "Self",
    "StateMachine",
    "Transition",
    "SubImage",
    "Pose",
    "Vector3",
];

fn check_name(name: &str) -> Result<(), ScaffoldError> {
    let ok = name.starts_with(|c: char| c.is_ascii_lowercase())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
        && !name.ends_with('-')
        && !name.contains("--")
        && !RESERVED_CRATES.contains(&name.replace('-', "_").as_str())
        && !RESERVED_TYPES.contains(&camel_case(name).as_str());
    if ok {
        Ok(())
    } else {
        Err(ScaffoldError::Name(name.to_string()))
    }
}

fn check_crate(dir: &Path, hint: &'static str) -> Result<(), ScaffoldError> {
    if dir.join("Cargo.toml").is_file() {
        Ok(())
    } else {
        Err(ScaffoldError::NotACrate {
            path: dir.to_path_buf(),
            hint,
        })
    }
}

/// A path as a TOML basic string's contents (backslashes and quotes escaped).
fn toml_path(path: &Path) -> String {
    path.display()
        .to_string()
        .replace('\\', "\\\\")
        .replace('"', "\\\"")
}

/// The kind's `RepresentationKind` variant, what the tool does in words, and the code that
/// answers it.
fn kind_parts(kind: RepresentationKind) -> (&'static str, &'static str, String) {
    let centroid = include_str!("../templates/kinds/centroid.rs");
    match kind {
        RepresentationKind::Points => (
            "Points",
            "answers the centroid of each object's visible surface",
            [include_str!("../templates/kinds/points.rs"), centroid].concat(),
        ),
        RepresentationKind::Vectors => (
            "Vectors",
            "answers one vector across each object's longer image extent",
            include_str!("../templates/kinds/vectors.rs").to_string(),
        ),
        RepresentationKind::Pose => (
            "Pose",
            "answers a pose at each object's surface centroid (no orientation yet)",
            [include_str!("../templates/kinds/pose.rs"), centroid].concat(),
        ),
        RepresentationKind::SubImage => (
            "SubImage",
            "answers the colour crop around each object",
            include_str!("../templates/kinds/sub_image.rs").to_string(),
        ),
        RepresentationKind::StateMachine => (
            "StateMachine",
            "answers whether each object is near the camera or far from it",
            [
                include_str!("../templates/kinds/state_machine.rs"),
                centroid,
            ]
            .concat(),
        ),
        RepresentationKind::Order => (
            "Order",
            "answers the objects ordered from nearest the camera to farthest",
            [include_str!("../templates/kinds/order.rs"), centroid].concat(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str) -> Spec {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        Spec {
            name: name.to_string(),
            kind: RepresentationKind::Points,
            plugin_api: root.join("plugin-api"),
            conformance: root.join("tests"),
            vision: root.join("plugins/vision"),
        }
    }

    #[test]
    fn names_become_tools_and_bad_names_are_refused() {
        assert_eq!(camel_case("my-detector-2"), "MyDetector2");
        for bad in [
            "",
            "My",
            "2d",
            "a_b",
            "a-",
            "a--b",
            "a b",
            "segment",
            "result",
            "plugin-error",
            "request",
            "test",
            "std",
            "self",
            "type",
            "serde-json",
            "trex-plugin-api",
        ] {
            assert!(
                matches!(files(&spec(bad)), Err(ScaffoldError::Name(_))),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn every_placeholder_is_filled_for_every_kind() {
        for kind in RepresentationKind::ALL {
            let files = files(&Spec {
                kind,
                ..spec("box-finder")
            })
            .expect("files");
            for file in &files {
                assert!(
                    !file.text.contains("{{"),
                    "{} ({kind}): {}",
                    file.path,
                    file.text
                );
            }
            let lib = &files
                .iter()
                .find(|f| f.path == "src/lib.rs")
                .expect("lib")
                .text;
            assert!(lib.contains("pub struct BoxFinder"));
            assert!(lib.contains(&format!(
                "output(RepresentationKind::{}",
                kind_parts(kind).0
            )));
        }
    }

    #[test]
    fn a_non_empty_directory_is_not_written_into() {
        let tmp = tempfile::tempdir().expect("tmp");
        std::fs::write(tmp.path().join("keep.txt"), "mine").expect("write");
        let err = write(tmp.path(), &spec("box-finder")).expect_err("refused");
        assert!(matches!(err, ScaffoldError::Exists(_)), "{err}");
        assert_eq!(std::fs::read_dir(tmp.path()).expect("dir").count(), 1);
        let file = tmp.path().join("keep.txt");
        let err = write(&file, &spec("box-finder")).expect_err("a file is not a directory");
        assert!(matches!(err, ScaffoldError::Exists(_)), "{err}");
        assert_eq!(std::fs::read_to_string(&file).expect("kept"), "mine");
    }
}

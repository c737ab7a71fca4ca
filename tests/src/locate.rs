//! Finding a workspace package's built plugin library from a test.

use std::io;
use std::path::{Path, PathBuf};

/// Why [`built_library`] found no library.
#[derive(Debug, thiserror::Error)]
pub enum LocateError {
    /// `std::env::current_exe` failed.
    #[error("cannot tell where the running binary is: {0}")]
    CurrentExe(#[source] io::Error),
    /// The running binary (the path given) has no parent directory to look in.
    #[error("the running binary {0} is not inside a cargo target directory")]
    NoProfileDir(PathBuf),
    /// The library is in neither place: it has not been built with this profile.
    #[error(
        "{path} does not exist: `cargo test` does not build other packages' cdylibs, \
         run `cargo build --workspace` (with the same profile) first"
    )]
    NotBuilt {
        /// Where it was expected, in the profile directory.
        path: PathBuf,
    },
}

/// The cdylib of package `package` (e.g. `trex-test-misbehaving`) in the target profile
/// directory the running binary was built into (`target/<profile>/`, the parent of `deps/`),
/// or in `deps/` itself, where `cargo test` leaves the cdylib of the crate under test —
/// whichever is newer when both are there (a `cargo build` leaves the profile directory's
/// copy behind when a later `cargo test` rebuilds the crate).
///
/// `cargo test` does not build other packages' cdylibs: build them first
/// (`cargo build --workspace`, same profile).
///
/// # Errors
/// A [`LocateError`] when the running binary cannot be placed or the library is not there.
pub fn built_library(package: &str) -> Result<PathBuf, LocateError> {
    let exe = std::env::current_exe().map_err(LocateError::CurrentExe)?;
    let dir = profile_dir(&exe).ok_or_else(|| LocateError::NoProfileDir(exe.clone()))?;
    let file = library_file_name(package);
    let path = dir.join(&file);
    // Both can exist: `cargo build` puts the library in deps/ and links it into the profile
    // directory; a later `cargo test` rebuilds only deps/'s. The newer one is the current one.
    let modified = |p: &PathBuf| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    [path.clone(), dir.join("deps").join(&file)]
        .into_iter()
        .filter_map(|p| modified(&p).map(|time| (time, p)))
        .max_by_key(|(time, _)| *time)
        .map(|(_, p)| p)
        .ok_or(LocateError::NotBuilt { path })
}

/// `target/<profile>` for a binary in it or in its `deps/` or `examples/`.
fn profile_dir(exe: &Path) -> Option<PathBuf> {
    let dir = exe.parent()?;
    match dir.file_name().and_then(|n| n.to_str()) {
        Some("deps" | "examples") => dir.parent().map(Path::to_path_buf),
        _ => Some(dir.to_path_buf()),
    }
}

/// The platform's file name for package `package`'s cdylib: `-` becomes `_`, with the
/// platform's prefix and suffix — `libtrex_test_misbehaving.so` for
/// `trex-test-misbehaving` on Linux.
pub fn library_file_name(package: &str) -> String {
    format!(
        "{}{}{}",
        std::env::consts::DLL_PREFIX,
        package.replace('-', "_"),
        std::env::consts::DLL_SUFFIX
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_binaries_in_deps_map_to_the_profile_dir() {
        let dir = profile_dir(Path::new("/w/target/debug/deps/kit-0123")).expect("a parent");
        assert_eq!(dir, Path::new("/w/target/debug"));
        let dir =
            profile_dir(Path::new("/w/target/debug/trex-conformance-child")).expect("a parent");
        assert_eq!(dir, Path::new("/w/target/debug"));
        assert!(library_file_name("trex-test-x").contains("trex_test_x"));
    }
}

//! Shared helpers of the host's end-to-end tests: paths to the built binary and plugins, and
//! fixture frame directories.
#![allow(dead_code)] // each test binary uses a different subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use trex_conformance::fixtures::Scene;

pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// `target/<profile>`, from this test binary's path (`target/<profile>/deps/<test>`).
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .to_path_buf()
}

/// A cdylib of this workspace. Cargo does not build other packages' cdylibs for a test run,
/// hence the README's `cargo build --workspace` before `cargo test`.
pub fn plugin(lib_name: &str) -> PathBuf {
    let path = profile_dir().join(format!("lib{lib_name}.so"));
    assert!(
        path.is_file(),
        "{} is missing: run `cargo build --workspace` before the tests",
        path.display()
    );
    path
}

pub fn trex_host(registry: &Path, history: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trex-host"))
        .arg("--plugins")
        .arg(registry)
        .arg("--history")
        .arg(history)
        .args(args)
        .output()
        .expect("run trex-host")
}

pub fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

pub fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// Writes a registry file for `library` with a `[config]` body.
pub fn register(registry: &Path, file: &str, library: &Path, config: &str) {
    std::fs::create_dir_all(registry).expect("registry dir");
    let text = format!(
        "library = {:?}\n[config]\n{config}\n",
        library.display().to_string()
    );
    std::fs::write(registry.join(file), text).expect("write registry file");
}

/// Renders the blocks scene into `dir` as a frame directory.
pub fn blocks_frame(dir: &Path) -> Scene {
    let scene = Scene::blocks();
    scene.render().write_dir(dir).expect("write frame");
    scene
}

pub fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

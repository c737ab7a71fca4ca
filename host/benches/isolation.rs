//! `cargo bench -p trex-host --bench isolation`: what running a plugin in a worker process
//! (`isolation = "process"`) costs per call over running it in the host. The same tool
//! (CenterPointExtractor, colour back-end) on the same 640×480 RGB-D frame through
//! `Registry::extract`, in process and isolated; medians over many calls and their
//! difference. Needs the plugin built in the same profile:
//! `cargo build --release -p trex-center-point` first.

use std::path::{Path, PathBuf};
use std::time::Instant;
use trex_conformance::fixtures::Scene;
use trex_host::isolation::WorkerCommand;
use trex_host::registry::RegistryOptions;
use trex_host::{Frame, Registry};

/// Median seconds per call over `samples` calls, after a few unmeasured ones.
fn median(samples: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..5 {
        f();
    }
    let mut times: Vec<f64> = (0..samples)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[samples / 2]
}

fn plugin_path() -> PathBuf {
    let exe = std::env::current_exe().expect("bench executable path");
    let profile_dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target/<profile>/deps");
    let path = profile_dir.join("libtrex_center_point.so");
    assert!(
        path.is_file(),
        "{} is missing: run `cargo build --release -p trex-center-point` first",
        path.display()
    );
    path
}

/// A registry of the one tool, isolated or not.
fn registry(dir: &Path, isolation: &str) -> Registry {
    std::fs::write(
        dir.join("center-point.toml"),
        format!(
            "library = {:?}\nisolation = {isolation:?}\n[config]\nbackend = \"color\"\n",
            plugin_path().display().to_string()
        ),
    )
    .expect("write registry");
    let options = RegistryOptions::default()
        .worker(WorkerCommand::new(env!("CARGO_BIN_EXE_trex-plugin-worker")));
    let registry =
        Registry::load_with(&[dir], &dir.join("history.json"), options).expect("registry");
    assert!(registry.problems.is_empty(), "{:?}", registry.problems);
    registry
}

fn ms(s: f64) -> String {
    format!("{:.3} ms", s * 1e3)
}

fn main() {
    let fixture = Scene::blocks().render();
    let frame: &Frame = &fixture;
    let (in_dir, iso_dir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let in_process = registry(in_dir.path(), "none");
    let isolated = registry(iso_dir.path(), "process");
    let tool = "CenterPointExtractor";
    println!(
        "CenterPointExtractor through Registry::extract, {}x{} RGB-D frame",
        frame.width, frame.height
    );

    // The call alone: an object the tool refuses at once ("mug" names no colour it knows),
    // so what is left is the frame reaching the tool and the answer coming back.
    let refused = |registry: &Registry| {
        std::hint::black_box(
            registry
                .extract(tool, frame, &["mug"], "")
                .err()
                .expect("refused"),
        );
    };
    let refused_in = median(1001, || refused(&in_process));
    let refused_iso = median(1001, || refused(&isolated));
    println!("  object refused at once (the call itself), median of 1001 calls:");
    println!("    in process   {}", ms(refused_in));
    println!("    isolated     {}", ms(refused_iso));
    println!(
        "    overhead     {} per call (goal <= 0.5 ms)",
        ms(refused_iso - refused_in)
    );

    // The real job: the red block found on the whole frame.
    let found = |registry: &Registry| {
        std::hint::black_box(
            registry
                .extract(tool, frame, &["red block"], "")
                .expect("red block"),
        );
    };
    let found_in = median(301, || found(&in_process));
    let found_iso = median(301, || found(&isolated));
    println!("  the red block on the whole frame, median of 301 calls:");
    println!("    in process   {}", ms(found_in));
    println!("    isolated     {}", ms(found_iso));
    println!(
        "    overhead     {} per call (goal <= 0.5 ms)",
        ms(found_iso - found_in)
    );
}

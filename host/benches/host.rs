//! `cargo bench -p trex-host`: the host's per-call overhead through the plugin ABI, and
//! CenterPointExtractor on a full 640×480 frame. Needs the plugin built in the same profile:
//! `cargo build --release --workspace` first.
//!
//! A plain timing harness rather than criterion: the figures wanted are medians and their
//! difference, measured in one run, and this prints exactly those.

use std::path::PathBuf;
use std::time::Instant;
use trex_conformance::fixtures::Scene;
use trex_host::{Frame, Registry};
use trex_plugin_api::{
    Host, OfflineServices, Plugin, Roi,
    std_types::{ROption, RStr},
};

/// Median and 95th percentile of per-iteration seconds over `samples` batches of `batch`.
fn measure(samples: usize, batch: usize, mut f: impl FnMut()) -> (f64, f64) {
    for _ in 0..batch.max(3) {
        f();
    }
    let mut times: Vec<f64> = (0..samples)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..batch {
                f();
            }
            start.elapsed().as_secs_f64() / batch as f64
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (
        times[samples / 2],
        times[(samples * 95 / 100).min(samples - 1)],
    )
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
        "{} is missing: run `cargo build --release --workspace` first",
        path.display()
    );
    path
}

/// The pixel box of `name` in the fixture, padded: a small region so the tool's own work is
/// small and the call overhead shows.
fn roi_around(scene: &Scene, name: &str, half: u32) -> Roi {
    let top = scene.truth_top_center(name).expect("fixture object");
    let (u, v) = scene.camera.project(&top).expect("object in view");
    Roi {
        x: u as u32 - half,
        y: v as u32 - half,
        width: 2 * half,
        height: 2 * half,
    }
}

fn ms(s: f64) -> String {
    format!("{:.3} ms", s * 1e3)
}

fn us(s: f64) -> String {
    format!("{:.2} µs", s * 1e6)
}

fn main() {
    let scene = Scene::blocks();
    let fixture = scene.render();
    let objects = [RStr::from_str("red block")];
    let config = serde_json::json!({"backend": "color"});
    let services = OfflineServices;
    let handle = services.handle();

    let direct = trex_center_point::CenterPoint::open(&config).expect("open directly");
    let module = trex_plugin_api::load(&plugin_path()).expect("load the plugin");
    let through_abi = (module.open())(RStr::from_str(&config.to_string()))
        .into_result()
        .expect("open through the ABI");

    println!(
        "frame: {}x{} RGB-D (the request borrows it; nothing is copied)",
        fixture.width, fixture.height
    );

    // (a) Overhead. First a request the tool refuses at once ("mug" names no colour), so the
    // figure is the call itself; then the same small real job both ways.
    let mug = [RStr::from_str("mug")];
    let refused = fixture.request(&mug, "");
    let (refused_direct, _) = measure(201, 2000, || {
        std::hint::black_box(
            direct
                .extract(&refused, &Host::new(&handle))
                .expect_err("refused"),
        );
    });
    let (refused_abi, _) = measure(201, 2000, || {
        std::hint::black_box(
            through_abi
                .extract(&refused, &handle)
                .into_result()
                .expect_err("refused"),
        );
    });
    println!("(a) per-call overhead with a 640x480 RGB-D frame, request refused at once:");
    println!("    direct call          median {}", us(refused_direct));
    println!("    through the ABI      median {}", us(refused_abi));
    println!(
        "    ABI overhead         {} median (goal <= 2 µs)",
        us(refused_abi - refused_direct)
    );

    let mut small = fixture.request(&objects, "");
    small.roi = ROption::RSome(roi_around(&scene, "red block", 12));
    let samples = 201;
    let (direct_p50, direct_p95) = measure(samples, 200, || {
        std::hint::black_box(
            direct
                .extract(&small, &Host::new(&handle))
                .expect("direct call"),
        );
    });
    let (abi_p50, abi_p95) = measure(samples, 200, || {
        std::hint::black_box(
            through_abi
                .extract(&small, &handle)
                .into_result()
                .expect("ABI call"),
        );
    });
    println!("    the same, on a 24x24 search region around the red block:");
    println!(
        "    direct call          median {}  p95 {}",
        us(direct_p50),
        us(direct_p95)
    );
    println!(
        "    through the ABI      median {}  p95 {}",
        us(abi_p50),
        us(abi_p95)
    );
    println!(
        "    difference           {} median",
        us(abi_p50 - direct_p50)
    );

    // The host's whole extract path: ABI call + timing + result checks + world frame.
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(
        dir.path().join("center-point.toml"),
        format!(
            "library = {:?}\n[config]\nbackend = \"color\"\n",
            plugin_path().display().to_string()
        ),
    )
    .expect("write registry");
    let registry =
        Registry::load(&[dir.path()], &dir.path().join("history.json")).expect("registry");
    let frame: &Frame = &fixture;
    let (host_p50, _) = measure(51, 20, || {
        std::hint::black_box(
            registry
                .extract("CenterPointExtractor", frame, &["red block"], "")
                .expect("host extract"),
        );
    });
    println!(
        "    Registry::extract    median {} (one object, full frame: ABI call + timing + result checks + world frame)",
        ms(host_p50)
    );

    // (b) The tool on the whole frame, one core.
    let full = fixture.request(&objects, "");
    let (full_p50, full_p95) = measure(51, 5, || {
        std::hint::black_box(
            through_abi
                .extract(&full, &handle)
                .into_result()
                .expect("full frame"),
        );
    });
    let three = [
        RStr::from_str("red block"),
        RStr::from_str("green block"),
        RStr::from_str("blue block"),
    ];
    let full3 = fixture.request(&three, "");
    let (full3_p50, _) = measure(31, 3, || {
        std::hint::black_box(
            through_abi
                .extract(&full3, &handle)
                .into_result()
                .expect("three objects"),
        );
    });
    println!(
        "(b) CenterPointExtractor, 640x480, one object:   median {}  p95 {} (goal <= 10 ms)",
        ms(full_p50),
        ms(full_p95)
    );
    println!(
        "    CenterPointExtractor, 640x480, three objects: median {}",
        ms(full3_p50)
    );
}

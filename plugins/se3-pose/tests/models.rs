//! The committed fixture models (`registry.d/models/`): binary PLYs of the workbench
//! objects' surfaces in their object frames, written by the fixtures. The registry's
//! `se3-pose.toml` names them.

use std::path::PathBuf;
use trex_conformance::fixtures::{PlyEncoding, Point3, Scene, write_ply};

/// (file, object of the workbench scene).
const MODELS: [(&str, &str); 3] = [
    ("cube_5cm.ply", "red block"),
    ("bracket.ply", "cyan bracket"),
    ("hammer.ply", "yellow hammer"),
];
const SPACING_M: f64 = 0.003;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../registry.d/models")
}

/// Rewrites the committed models: `cargo test -p trex-se3-pose --test models -- --ignored`.
#[test]
#[ignore = "writes the committed fixture models"]
fn write_the_fixture_models() {
    let scene = Scene::workbench();
    std::fs::create_dir_all(dir()).expect("models dir");
    for (file, object) in MODELS {
        let samples = scene
            .model_surface(object, SPACING_M)
            .expect("a workbench object");
        write_ply(&dir().join(file), &samples, PlyEncoding::BinaryLittleEndian).expect("written");
    }
}

#[test]
fn the_committed_models_are_the_workbench_surfaces() {
    let scene = Scene::workbench();
    for (file, object) in MODELS {
        let cloud = trex_vision::ply::read(&dir().join(file)).unwrap_or_else(|e| panic!("{e}"));
        let pose = scene.truth_pose(object).expect("a workbench object");
        assert!(cloud.points.len() > 500, "{file}: {}", cloud.points.len());
        assert!(cloud.normals.is_some(), "{file} has normals");
        let worst = cloud
            .points
            .iter()
            .map(|p| {
                scene
                    .surface_distance(object, &(pose * Point3::new(p.x, p.y, p.z)))
                    .expect("known")
            })
            .fold(0.0, f64::max);
        // float32 in the file.
        assert!(worst < 1e-6, "{file}: {worst} m off the surface");
    }
}

/// `registry.d/se3-pose.toml` names the models relative to itself; the host passes the
/// registry file's directory as `trex_registry_dir`, whatever its own working directory.
#[test]
fn relative_model_paths_are_relative_to_the_registry_file() {
    use trex_plugin_api::{Plugin, REGISTRY_DIR_KEY};
    let registry_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../registry.d");
    let registry_dir = registry_dir.display().to_string();
    let config = serde_json::json!({
        REGISTRY_DIR_KEY: registry_dir,
        "models": {"red block": "models/cube_5cm.ply"},
    });
    // The test runs in plugins/se3-pose/, where that relative path leads nowhere.
    assert!(!PathBuf::from("models/cube_5cm.ply").exists());
    trex_se3_pose::Se3Pose::open(&config).expect("found beside the registry file");

    let config = serde_json::json!({
        REGISTRY_DIR_KEY: registry_dir,
        "models": {"red block": "models/nothing.ply"},
    });
    let e = trex_se3_pose::Se3Pose::open(&config).expect_err("no such model");
    assert!(
        e.message.contains("models.\"red block\"") && e.message.contains(&registry_dir),
        "{e}"
    );
}

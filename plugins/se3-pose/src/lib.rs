//! # SE3PoseEstimator
//!
//! The 6D pose (`camera_from_object`, 4×4) of an object with a known model: a point cloud
//! or mesh per object id, from PLY files named in the config — the classical stand-in for
//! the paper's SAM-6D.
//!
//! 1. **Models** are read once, at `open`: each PLY (ASCII or binary; a mesh is sampled over
//!    its triangles; a relative path is relative to the registry file's directory, which the
//!    host passes as `trex_registry_dir`, else to the working directory) is scaled (`scale`, e.g. 0.001 for millimetres), thinned to
//!    `model_spacing_m`, given normals (from the file, else estimated) and a k-d tree.
//! 2. **Segmentation**: the object is found by colour ([`trex_vision::segment`]: the colour
//!    word in its id or a configured range) and its pixels back-projected; the points are
//!    thinned to the model's spacing and capped at `max_scene_points`.
//! 3. **Global initialisation**: the model's principal axes are laid onto the scene points'
//!    in all 24 axis-to-axis correspondences (principal axes have no sign, a partial view can
//!    swap their order, and symmetric objects have several right answers), each also turned
//!    by the `spins_deg` about the scene's flattest axis. Every candidate gets a few
//!    point-to-point ICP steps on a few points, the best eight some more, and the best
//!    `refine_candidates` of those go on.
//! 4. **Refinement**: point-to-plane ICP with outlier rejection (correspondences longer than
//!    3× the median, at least 4 mm, are dropped), scene → model, so that only the seen part
//!    of the model is pulled onto the data: converged on 150 of the scene points (the
//!    winner of step 5 is then polished on all of them).
//! 5. **Verification**: fitness = the fraction of the scene points within
//!    `inlier_distance_m` of the posed model; free-space violations = the fraction of posed
//!    model points that the camera sees *through* (the depth image reads more than
//!    `free_space_margin_m` beyond them). The score is fitness × (1 − violations); the best
//!    candidate wins, and a best score below `min_score` is `not found` — a wrong model, a
//!    wrong segment or a view too partial to pin the pose — rather than a wrong pose.
//!    Refinement stops at the first candidate scoring 0.97 or more; the winner's three
//!    half-turns about the model's principal axes are then refined and judged too, since a
//!    nearly symmetric object fitted back to front can score that high.
//!
//! For a symmetric object (a cube), any of its symmetric poses may be returned.

use nalgebra::Point3 as NPoint;
use serde_json::{Map, Value};
use std::path::{Path, PathBuf};
use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Representation, RepresentationKind,
    Request, export_plugin,
};
use trex_vision::abi;
use trex_vision::cloud::{self, Pca, Vec3};
use trex_vision::config::{Config, ConfigError, bad_value, object_key};
use trex_vision::geometry;
use trex_vision::icp::{self, IcpParams, Metric, Model, ModelError};
use trex_vision::ply;
use trex_vision::segment::{self, SEGMENT_KEYS, Segmenter};

/// The registry name.
pub const NAME: &str = "SE3PoseEstimator";

const OWN_KEYS: &[&str] = &[
    "models",
    "model_spacing_m",
    "max_scene_points",
    "inlier_distance_m",
    "free_space_margin_m",
    "min_score",
    "spins_deg",
    "refine_candidates",
];

/// 3 mm between model points: a few thousand points for a hand-sized object, and finer than
/// the 4 mm inlier distance, so a face is never "missed" between samples.
const DEFAULT_MODEL_SPACING_M: f64 = 0.003;
const DEFAULT_MAX_SCENE_POINTS: u64 = 400;
/// A scene point this close to the posed model is explained by it: depth noise of a
/// RealSense at arm's length is 1–3 mm.
const DEFAULT_INLIER_DISTANCE_M: f64 = 0.004;
const DEFAULT_FREE_SPACE_MARGIN_M: f64 = 0.01;
const DEFAULT_MIN_SCORE: f64 = 0.7;
const DEFAULT_REFINE_CANDIDATES: u64 = 4;
/// Points of the coarse passes: enough to rank candidates, few enough for 24 of them.
const COARSE_POINTS: usize = 60;
/// Every candidate gets this many point-to-point steps…
const SCREEN_ITERATIONS: usize = 4;
/// …and the best few this many more, before the ranking that picks what to refine.
const SHORTLIST: usize = 8;
const COARSE_ITERATIONS: usize = 8;
const REFINE_ITERATIONS: usize = 30;
/// Refinement converges on this many of the scene points, and the winner is then polished
/// on all of them for at most `POLISH_ITERATIONS`: most of its steps are the long ones from
/// a coarse start, which a few of the points take as well. (100 turned one heading of the
/// plush-toy test's 16 by 90°; 150 holds them all.)
const REFINE_POINTS: usize = 150;
const POLISH_ITERATIONS: usize = 8;
/// A refined candidate this good is accepted without refining the rest: the remaining ones
/// ranked lower, and for a symmetric object they are its other right answers.
const EARLY_ACCEPT_SCORE: f64 = 0.97;

/// One object model.
#[derive(Debug)]
struct ObjectModel {
    /// The id as written in the config.
    id: String,
    path: PathBuf,
    model: Model,
}

/// The tool, opened with its config: the colour segmentation, the models (read and prepared
/// at `open`), and the search's and verification's settings.
#[derive(Debug)]
pub struct Se3Pose {
    segmenter: Segmenter,
    models: Vec<ObjectModel>,
    max_scene_points: usize,
    inlier_distance_m: f64,
    free_space_margin_m: f64,
    min_score: f64,
    spins_deg: Vec<f64>,
    refine_candidates: usize,
}

/// An estimated pose and how it was judged.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// `camera_from_object`.
    pub pose: icp::Pose,
    /// Fraction of the scene points within the inlier distance of the posed model.
    pub fitness: f64,
    /// RMS distance of those inliers (metres).
    pub rmse: f64,
    /// Fraction of the posed model's points the camera sees through.
    pub violations: f64,
    /// `fitness × (1 − violations)`.
    pub score: f64,
    /// Scene points used.
    pub scene_points: usize,
}

impl Plugin for Se3Pose {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            .inputs(&[
                InputKind::RgbImage,
                InputKind::DepthImage,
                InputKind::PredefinedObjectId,
            ])
            .output(
                RepresentationKind::Pose,
                "6d_poses of object : camera_from_object, the 4x4 rigid transform of each predefined object's model frame in the camera frame",
            )
            .format(serde_json::json!({"type": "float", "shape": [4, 4]}))
            .summary(
                "Model-based: the object's model point cloud (PLY from the config) is registered to \
                 its depth points (segmented by the colour word in its id or a configured HSV range): \
                 24 PCA axis-correspondence candidates, coarse point-to-point ICP, point-to-plane ICP \
                 with outlier rejection on the best few, then verification by fitness and free-space \
                 violations; not found when the best score is below min_score. No SAM-6D.",
            )
            // Measured with `cargo bench` (release, 640×480 workbench frame, on a 2-core machine
            // shared with other builds, load 2–4): 7.0–10.5 ms median for one
            // object (the L-shaped bracket), 4.4 ms for a cube, 28–29 ms for five objects.
            .prior_s(0.008)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        let keys: Vec<&str> = SEGMENT_KEYS.iter().chain(OWN_KEYS).copied().collect();
        let config = Config::new(config, &keys)?;
        let spacing = config.number("model_spacing_m", DEFAULT_MODEL_SPACING_M, 0.0005, 0.05)?;
        // Every cheap setting is checked before the models are read, so a typo is reported
        // as such and not hidden behind a missing file.
        let mut tool = Se3Pose {
            segmenter: Segmenter::from_config(&config)?,
            models: Vec::new(),
            max_scene_points: config.integer(
                "max_scene_points",
                DEFAULT_MAX_SCENE_POINTS,
                20,
                100_000,
            )? as usize,
            inlier_distance_m: config.number(
                "inlier_distance_m",
                DEFAULT_INLIER_DISTANCE_M,
                0.0001,
                0.1,
            )?,
            free_space_margin_m: config.number(
                "free_space_margin_m",
                DEFAULT_FREE_SPACE_MARGIN_M,
                0.0,
                1.0,
            )?,
            min_score: config.number("min_score", DEFAULT_MIN_SCORE, 0.0, 1.0)?,
            spins_deg: spins(&config)?,
            refine_candidates: config.integer(
                "refine_candidates",
                DEFAULT_REFINE_CANDIDATES,
                1,
                1000,
            )? as usize,
        };
        tool.models = match config.table("models")? {
            Some(table) => load_models(&config, table, spacing)?,
            None => {
                return Err(ConfigError::Missing {
                    key: "models".into(),
                    why: "a table of object id → PLY path (or {path, scale}) naming each object's model"
                        .into(),
                }
                .into());
            }
        };
        Ok(tool)
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let objects = segment::distinct_objects(request);
        // Check every id before doing any work: an unknown id is the caller's mistake.
        for object in &objects {
            self.model(object)?;
        }
        // Object by object: one not found (or not fitted) is missing, the others answered.
        Extraction::per_object(objects, |object| {
            let estimate = self.estimate_object(request, object)?;
            let pose = abi::pose(&estimate.pose);
            Ok((
                Representation::Pose(pose),
                Some(estimate.score.clamp(0.0, 1.0)),
            ))
        })
    }
}

export_plugin!(Se3Pose);

impl Se3Pose {
    fn model(&self, object: &str) -> Result<&ObjectModel, PluginError> {
        let key = object_key(object);
        self.models
            .iter()
            .find(|m| object_key(&m.id) == key)
            .ok_or_else(|| {
                let known: Vec<&str> = self.models.iter().map(|m| m.id.as_str()).collect();
                PluginError::bad_input(format!(
                    "no model for '{object}' (models are configured for: {})",
                    known.join(", ")
                ))
                .for_object(object)
            })
    }

    /// The pose of `object`, or why there is none.
    pub fn estimate_object(
        &self,
        request: &Request<'_>,
        object: &str,
    ) -> Result<Estimate, PluginError> {
        let model = self.model(object)?;
        self.estimate(request, object, model)
    }

    fn estimate(
        &self,
        request: &Request<'_>,
        object: &str,
        model: &ObjectModel,
    ) -> Result<Estimate, PluginError> {
        let (_, surface) = self.segmenter.object_surface(request, object)?;
        let points: Vec<Vec3> = surface.points.iter().map(|p| cloud::vec3(*p)).collect();
        let thinned = cloud::voxel_downsample(&points, model.model.spacing.max(1e-4));
        let scene = cloud::evenly_picked(&thinned, self.max_scene_points);
        let Some(pca) = Pca::of(&scene) else {
            return Err(PluginError::not_found(
                object,
                "too few surface points to fit its model",
            ));
        };
        let best = self
            .register(request, &model.model, &scene, &pca)
            .ok_or_else(|| {
                PluginError::not_found(object, "its model could not be registered to its points")
            })?;
        if best.score < self.min_score {
            return Err(PluginError::not_found(
                object,
                format!(
                    "the model {} fits poorly: score {:.2} < min_score {:.2} ({:.0}% of {} points within {:.1} mm, \
                     {:.0}% of the model where the camera sees free space)",
                    model.path.display(),
                    best.score,
                    self.min_score,
                    100.0 * best.fitness,
                    best.scene_points,
                    1e3 * self.inlier_distance_m,
                    100.0 * best.violations
                ),
            ));
        }
        Ok(best)
    }

    /// Global initialisation, coarse ICP, refinement and verification; the best estimate.
    fn register(
        &self,
        request: &Request<'_>,
        model: &Model,
        scene: &[Vec3],
        pca: &Pca,
    ) -> Option<Estimate> {
        let coarse = cloud::evenly_picked(scene, COARSE_POINTS);
        let coarse_params = |max_iterations| IcpParams {
            max_iterations,
            max_correspondence_m: 2.0 * model.radius,
            metric: Metric::PointToPoint,
            ..IcpParams::default()
        };
        // Best fitness first; ties (symmetric candidates) by residual, then candidate order.
        let rank = |poses: Vec<icp::Pose>, iterations| {
            let mut ranked: Vec<(f64, f64, icp::Pose)> = poses
                .into_iter()
                .map(|init| {
                    let r = icp::icp(model, &coarse, init, &coarse_params(iterations));
                    let (fit, rmse) =
                        icp::fitness(model, &coarse, &r.pose, 2.0 * self.inlier_distance_m);
                    (fit, rmse, r.pose)
                })
                .collect();
            ranked.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)));
            ranked
                .into_iter()
                .map(|(_, _, pose)| pose)
                .collect::<Vec<_>>()
        };
        let screened = rank(
            icp::pca_candidates(model, pca, &self.spins_deg),
            SCREEN_ITERATIONS,
        );
        let shortlist = rank(
            screened.into_iter().take(SHORTLIST).collect(),
            COARSE_ITERATIONS,
        );
        let refine_params = IcpParams {
            max_iterations: REFINE_ITERATIONS,
            max_correspondence_m: (0.5 * model.radius).max(4.0 * self.inlier_distance_m),
            metric: Metric::PointToPlane,
            tolerance: 1e-5,
            ..IcpParams::default()
        };
        let converge = cloud::evenly_picked(scene, REFINE_POINTS);
        let polish_params = IcpParams {
            max_iterations: POLISH_ITERATIONS,
            ..refine_params
        };
        let refine = |init| {
            let r = icp::icp(model, &converge, init, &refine_params);
            self.judge(request, model, scene, r.pose)
        };
        let mut best: Option<Estimate> = None;
        // The first of equal scores wins: deterministic.
        let keep = |best: &mut Option<Estimate>, estimate: Estimate| {
            if best.as_ref().is_none_or(|b| estimate.score > b.score) {
                *best = Some(estimate);
            }
        };
        for init in shortlist.into_iter().take(self.refine_candidates) {
            keep(&mut best, refine(init));
            if best.as_ref().is_some_and(|b| b.score >= EARLY_ACCEPT_SCORE) {
                break;
            }
        }
        // The winner's half-turned twins, refined and judged the same way: a toy fitted
        // back to front explains all but its snout's points, which the coarse ranking on a
        // few points cannot see, so even a high score is not proof against them.
        if let Some(winner) = best.as_ref().map(|b| b.pose) {
            for twin in icp::half_turns(model, &winner) {
                keep(&mut best, refine(twin));
            }
        }
        // Only the winner is polished on every point: every candidate was judged on all of
        // them, and polishing moves a converged pose by little.
        if let Some(winner) = best.as_ref().map(|b| b.pose) {
            let r = icp::icp(model, scene, winner, &polish_params);
            keep(&mut best, self.judge(request, model, scene, r.pose));
        }
        best
    }

    fn judge(
        &self,
        request: &Request<'_>,
        model: &Model,
        scene: &[Vec3],
        pose: icp::Pose,
    ) -> Estimate {
        let (fitness, rmse) = icp::fitness(model, scene, &pose, self.inlier_distance_m);
        let posed = model.points.iter().map(|p| {
            let q = pose * NPoint::from(*p);
            [q.x, q.y, q.z]
        });
        let (violated, checked) =
            geometry::free_space_violations(request, posed, self.free_space_margin_m);
        let violations = if checked > 0 {
            violated as f64 / checked as f64
        } else {
            0.0
        };
        Estimate {
            pose,
            fitness,
            rmse,
            violations,
            score: fitness * (1.0 - violations),
            scene_points: scene.len(),
        }
    }
}

/// Reads every model of the `models` table; relative paths are resolved against the registry
/// file's directory ([`Config::resolve_path`]).
fn load_models(
    config: &Config<'_>,
    table: &Map<String, Value>,
    spacing: f64,
) -> Result<Vec<ObjectModel>, ConfigError> {
    if table.is_empty() {
        return Err(ConfigError::Invalid {
            key: "models".into(),
            reason: "names no model".into(),
        });
    }
    let mut models = Vec::with_capacity(table.len());
    for (id, entry) in table {
        let key = format!("models.\"{id}\"");
        if let Some(other) = table
            .keys()
            .find(|o| *o != id && object_key(o) == object_key(id))
        {
            return Err(ConfigError::Invalid {
                key,
                reason: format!(
                    "models.\"{other}\" names the same object (ids are case-insensitive)"
                ),
            });
        }
        let (path, scale) = match entry {
            Value::String(path) => (path.clone(), 1.0),
            Value::Object(t) => {
                let sub = Value::Object(t.clone());
                let c =
                    Config::new(&sub, &["path", "scale"]).map_err(|e| ConfigError::Invalid {
                        key: key.clone(),
                        reason: e.to_string(),
                    })?;
                let path = c
                    .string("path")
                    .map_err(|e| ConfigError::Invalid {
                        key: key.clone(),
                        reason: e.to_string(),
                    })?
                    .ok_or_else(|| ConfigError::Missing {
                        key: format!("{key}.path"),
                        why: "the model's PLY file".into(),
                    })?
                    .to_string();
                let scale =
                    c.number("scale", 1.0, 1e-9, 1e9)
                        .map_err(|e| ConfigError::Invalid {
                            key: key.clone(),
                            reason: e.to_string(),
                        })?;
                (path, scale)
            }
            other => {
                return Err(bad_value(
                    &key,
                    other,
                    "a PLY path or a table {path, scale}",
                ));
            }
        };
        let path = config.resolve_path(&path);
        let model = load_model(&path, scale, spacing).map_err(|reason| ConfigError::Invalid {
            key: key.clone(),
            reason: format!("{reason} ({})", config.relative_paths_note()),
        })?;
        models.push(ObjectModel {
            id: id.clone(),
            path,
            model,
        });
    }
    Ok(models)
}

/// Why a model's PLY file gave no model for registration.
#[derive(Debug, thiserror::Error)]
enum ModelLoadError {
    #[error(transparent)]
    Ply(#[from] ply::PlyError),
    #[error("{}: {source}", .path.display())]
    Sampling {
        path: PathBuf,
        #[source]
        source: ply::TooManySamples,
    },
    #[error("{}: {source}", .path.display())]
    Model {
        path: PathBuf,
        #[source]
        source: ModelError,
    },
}

fn load_model(path: &Path, scale: f64, spacing: f64) -> Result<Model, ModelLoadError> {
    let cloud = ply::read(path)?.scaled(scale);
    let (points, normals) =
        cloud
            .surface_samples(spacing)
            .map_err(|source| ModelLoadError::Sampling {
                path: path.to_path_buf(),
                source,
            })?;
    Model::new(points, normals).map_err(|source| ModelLoadError::Model {
        path: path.to_path_buf(),
        source,
    })
}

fn spins(config: &Config<'_>) -> Result<Vec<f64>, ConfigError> {
    let Some(value) = config.get("spins_deg") else {
        return Ok(vec![0.0]);
    };
    let list = value
        .as_array()
        .filter(|l| !l.is_empty())
        .ok_or_else(|| bad_value("spins_deg", value, "a non-empty list of angles in degrees"))?;
    list.iter()
        .map(|v| {
            v.as_f64()
                .filter(|a| a.is_finite() && a.abs() <= 360.0)
                .ok_or_else(|| bad_value("spins_deg", value, "a list of angles within ±360°"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use trex_plugin_api::ErrorKind;

    #[test]
    fn the_manifest_is_valid() {
        assert_eq!(Se3Pose::manifest().problems(), Vec::<String>::new());
    }

    #[test]
    fn model_file_errors_name_the_file_and_keep_the_cause() {
        let missing = Path::new("/nonexistent/mug.ply");
        let err = load_model(missing, 1.0, 0.005).unwrap_err();
        assert!(
            matches!(err, ModelLoadError::Ply(ply::PlyError::Read { .. })),
            "{err:?}"
        );
        assert!(
            err.to_string()
                .starts_with("/nonexistent/mug.ply: cannot read: "),
            "{err}"
        );
        let dir = tempfile::tempdir().unwrap();
        let square = dir.path().join("square.ply");
        std::fs::write(
            &square,
            "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
             property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
             0 0 0\n0.1 0 0\n0.1 0.1 0\n0 0.1 0\n4 0 1 2 3\n",
        )
        .unwrap();
        let err = load_model(&square, 1.0, 1e-6).unwrap_err();
        assert!(matches!(err, ModelLoadError::Sampling { .. }), "{err:?}");
        assert!(
            err.to_string().starts_with(&format!(
                "{}: sampling the mesh every 0.0 mm would take ",
                square.display()
            )),
            "{err}"
        );
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({}), "'models'"),
            (json!({"models": {}}), "'models'"),
            (json!({"models": {"mug": 3}}), "models.\"mug\""),
            (
                json!({"models": {"mug": "/nonexistent/mug.ply"}}),
                "/nonexistent/mug.ply",
            ),
            (
                json!({"models": {"mug": {"file": "x.ply"}}}),
                "models.\"mug\"",
            ),
            (
                json!({"models": {"mug": {"scale": 2}}}),
                "models.\"mug\".path",
            ),
            (
                json!({"models": {"mug": "a.ply", "MUG": "b.ply"}}),
                "same object",
            ),
            (
                json!({"models": {"mug": "a.ply"}, "min_score": 2}),
                "'min_score'",
            ),
            (
                json!({"models": {"mug": "a.ply"}, "spins_deg": []}),
                "'spins_deg'",
            ),
        ] {
            let e = Se3Pose::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput);
            assert!(e.message.contains(key), "{e} should name {key}");
        }
    }
}

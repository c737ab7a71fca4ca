//! # UniformSceneKeypoints
//!
//! Keypoints spread uniformly over each object's visible surface, `spacing_m` apart: a
//! dense, even sampling a planner can pick contact or placement points from.
//!
//! Each object is segmented by colour ([`trex_vision::segment`]) and its pixels
//! back-projected (depth outliers rejected by MAD). The keypoints are a maximal subset of
//! those surface points no two of which are closer than the spacing, chosen greedily in
//! image order ([`trex_vision::cloud::spaced_subset`]): every keypoint is a measured surface
//! point, no two are closer than the spacing, and every visible surface point is within the
//! spacing of one. When an object would need more than `max_points_per_object`, the spacing
//! is widened for that object until it fits, so the sampling stays uniform rather than
//! stopping part-way. Points are listed in image order (top row first).

use serde_json::Value;
use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Point3, Representation,
    RepresentationKind, Request, export_plugin,
};
use trex_vision::cloud::{self, Vec3};
use trex_vision::config::Config;
use trex_vision::segment::{self, SEGMENT_KEYS, Segmenter};

/// The registry name.
pub const NAME: &str = "UniformSceneKeypoints";

const OWN_KEYS: &[&str] = &["spacing_m", "max_points_per_object"];

/// 2 cm: a gripper finger's width, and about 15 px at arm's length.
const DEFAULT_SPACING_M: f64 = 0.02;
const DEFAULT_MAX_POINTS: u64 = 64;
/// Each widening of the spacing, when an object needs too many points.
const WIDEN: f64 = 1.15;

/// The tool, opened with its config: the colour segmentation, the point spacing and the
/// most points per object.
#[derive(Debug)]
pub struct UniformKeypoints {
    segmenter: Segmenter,
    spacing_m: f64,
    max_points: usize,
}

impl Plugin for UniformKeypoints {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::DepthImage, InputKind::ObjectList])
            .output(
                RepresentationKind::Points,
                "uniform_scene_keypoints : points uniformly distributed over each object's visible surface, a configured spacing apart, camera frame",
            )
            .format(serde_json::json!([{"x": "float", "y": "float", "z": "float"}, "..."]))
            .summary(
                "Segments each object by the colour word in its name (or a configured HSV range), \
                 back-projects its pixels with depth and keeps a maximal set of surface points no two \
                 closer than the spacing (greedy Poisson-disk on a hash grid, image order); the \
                 spacing widens per object to stay within a point budget.",
            )
            // Measured with `cargo bench` (release, 640×480 workbench frame, on a 2-core machine
            // shared with other builds, load 2–4): 1.9–2.2 ms median for one
            // object (the hammer), 5.7–5.8 ms for five.
            .prior_s(0.002)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        let keys: Vec<&str> = SEGMENT_KEYS.iter().chain(OWN_KEYS).copied().collect();
        let config = Config::new(config, &keys)?;
        Ok(UniformKeypoints {
            segmenter: Segmenter::from_config(&config)?,
            spacing_m: config.number("spacing_m", DEFAULT_SPACING_M, 0.001, 1.0)?,
            max_points: config.integer("max_points_per_object", DEFAULT_MAX_POINTS, 1, 100_000)?
                as usize,
        })
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let objects = segment::distinct_objects(request);
        for object in &objects {
            self.segmenter
                .appearance(object)
                .map_err(|e| e.for_object(object))?;
        }
        // Object by object: one not found is missing, the others are answered.
        Extraction::per_object(objects, |object| {
            let (_, surface) = self.segmenter.object_surface(request, object)?;
            let points: Vec<Vec3> = surface.points.iter().map(|p| cloud::vec3(*p)).collect();
            let keypoints = self.sample(&points);
            Ok((Representation::Points(keypoints.into()), None))
        })
    }
}

export_plugin!(UniformKeypoints);

impl UniformKeypoints {
    /// The keypoints of one object's surface points, in input order.
    pub fn sample(&self, points: &[Vec3]) -> Vec<Point3> {
        let mut spacing = self.spacing_m;
        let mut chosen = cloud::spaced_subset(points, spacing);
        while chosen.len() > self.max_points {
            // The count falls with the square of the spacing on a surface; step towards the
            // budget without overshooting far.
            let ratio = (chosen.len() as f64 / self.max_points as f64).sqrt();
            spacing *= ratio.clamp(WIDEN, 4.0);
            chosen = cloud::spaced_subset(points, spacing);
        }
        chosen
            .into_iter()
            .map(|i| cloud::point3(points[i]))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use trex_plugin_api::ErrorKind;

    #[test]
    fn the_manifest_is_valid() {
        assert_eq!(
            UniformKeypoints::manifest().problems(),
            Vec::<String>::new()
        );
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({"spacing": 0.02}), "'spacing'"),
            (json!({"spacing_m": 0}), "'spacing_m'"),
            (
                json!({"max_points_per_object": 0}),
                "'max_points_per_object'",
            ),
        ] {
            let e = UniformKeypoints::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput);
            assert!(e.message.contains(key), "{e} should name {key}");
        }
    }

    #[test]
    fn the_budget_widens_the_spacing_and_keeps_it_uniform() {
        // A 20 cm × 20 cm plane sampled every 2 mm: 1 cm spacing would need ~400 points.
        let points: Vec<Vec3> = (0..100)
            .flat_map(|i| {
                (0..100).map(move |j| Vec3::new(f64::from(i), f64::from(j), 400.0) * 0.002)
            })
            .collect();
        let tool = UniformKeypoints::open(&json!({"spacing_m": 0.01, "max_points_per_object": 50}))
            .expect("opens");
        let keypoints = tool.sample(&points);
        assert!(
            keypoints.len() <= 50 && keypoints.len() >= 25,
            "{}",
            keypoints.len()
        );
        // Spread over the whole plane, not bunched at its start.
        let max_x = keypoints.iter().map(|p| p.x).fold(0.0, f64::max);
        let max_y = keypoints.iter().map(|p| p.y).fold(0.0, f64::max);
        assert!(max_x > 0.15 && max_y > 0.15, "{max_x} {max_y}");
    }
}

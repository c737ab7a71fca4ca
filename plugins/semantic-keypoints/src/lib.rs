//! # SemanticKeypointExtractor
//!
//! A handful of keypoints per object, one per part of it that looks or faces differently —
//! the classical stand-in for the paper's DINOv2-features + K-means pipeline.
//!
//! 1. The object is segmented by colour ([`trex_vision::segment`]) and its pixels
//!    back-projected (depth outliers rejected by MAD); at most `max_samples` of them,
//!    evenly spread, are clustered.
//! 2. Each point gets a feature: its 3D position relative to the object's centroid in units
//!    of the object's RMS radius (× `position_weight`), its surface normal from the depth
//!    image (× `normal_weight`: faces that point differently are different parts), and its
//!    RGB (× `color_weight`: parts that look different). Points on silhouettes and creases
//!    have no reliable normal and are left out of the clustering.
//! 3. K-means (Lloyd, started by farthest-point sampling in feature space, so it is
//!    deterministic) with `k = min(max_keypoints, points / min_points_per_keypoint)`.
//! 4. Each cluster's keypoint is its member nearest the cluster's 3D mean: a measured
//!    surface point, never a point in mid-air between two faces. Clusters smaller than
//!    `min_points_per_keypoint` are dropped; keypoints closer than `merge_distance_m` to a
//!    keypoint of a larger cluster are merged into it.
//! 5. Keypoints are ordered by their pixel, row by row (top of the image first), so the
//!    same view gives the same order.

use serde_json::Value;
use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Point3, Representation,
    RepresentationKind, Request, export_plugin,
};
use trex_vision::cloud::{self, Vec3};
use trex_vision::config::Config;
use trex_vision::geometry;
use trex_vision::segment::{self, SEGMENT_KEYS, Segmenter, SurfacePoints};

/// The registry name.
pub const NAME: &str = "SemanticKeypointExtractor";

const OWN_KEYS: &[&str] = &[
    "max_keypoints",
    "min_points_per_keypoint",
    "merge_distance_m",
    "position_weight",
    "normal_weight",
    "color_weight",
    "max_samples",
];

const DEFAULT_MAX_KEYPOINTS: u64 = 8;
const DEFAULT_MIN_POINTS: u64 = 25;
/// Closer than 1.5 cm, two keypoints are one place for a gripper.
const DEFAULT_MERGE_DISTANCE_M: f64 = 0.015;
const DEFAULT_POSITION_WEIGHT: f64 = 1.0;
const DEFAULT_NORMAL_WEIGHT: f64 = 0.6;
const DEFAULT_COLOR_WEIGHT: f64 = 0.4;
const DEFAULT_MAX_SAMPLES: u64 = 2000;
const KMEANS_ITERATIONS: usize = 30;
/// Normals from neighbours two pixels away each side: less noisy than one, still local.
const NORMAL_STEP_PX: u32 = 2;
/// A neighbour more than this off in depth is across a silhouette.
const NORMAL_MAX_JUMP_M: f64 = 0.01;
/// Feature dimensions: position (3), normal (3), colour (3).
const DIM: usize = 9;

/// The tool, opened with its config: the colour segmentation, the clustering's sizes and
/// feature weights, and the merge distance.
#[derive(Debug)]
pub struct SemanticKeypoints {
    segmenter: Segmenter,
    max_keypoints: usize,
    min_points: usize,
    merge_distance_m: f64,
    position_weight: f64,
    normal_weight: f64,
    color_weight: f64,
    max_samples: usize,
}

impl Plugin for SemanticKeypoints {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::DepthImage, InputKind::ObjectList])
            .output(
                RepresentationKind::Points,
                "object_keypoints : a handful of keypoints on each object in object_list, one per distinct part (by appearance, surface orientation and position), on its visible surface, in the camera coordinate frame",
            )
            .format(serde_json::json!([{"x": "float", "y": "float", "z": "float"}, "..."]))
            .summary(
                "Segments each object by the colour word in its name (or a configured HSV range), \
                 back-projects it with depth, clusters its surface points by K-means over 3D position, \
                 depth-image normal and RGB (farthest-point init, deterministic), takes each cluster's \
                 member nearest its 3D mean, merges close keypoints and bounds the count; ordered by \
                 image row. Classical features, not DINOv2.",
            )
            // Measured with `cargo bench` (release, 640×480 workbench frame, on a 2-core machine
            // shared with other builds, load 2–4): 2.7–2.9 ms median for one
            // object (the hammer), 11.9–12.3 ms for five.
            .prior_s(0.003)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        let keys: Vec<&str> = SEGMENT_KEYS.iter().chain(OWN_KEYS).copied().collect();
        let config = Config::new(config, &keys)?;
        Ok(SemanticKeypoints {
            segmenter: Segmenter::from_config(&config)?,
            max_keypoints: config.integer("max_keypoints", DEFAULT_MAX_KEYPOINTS, 1, 64)? as usize,
            min_points: config.integer("min_points_per_keypoint", DEFAULT_MIN_POINTS, 1, 100_000)?
                as usize,
            merge_distance_m: config.number(
                "merge_distance_m",
                DEFAULT_MERGE_DISTANCE_M,
                0.0,
                1.0,
            )?,
            position_weight: config.number(
                "position_weight",
                DEFAULT_POSITION_WEIGHT,
                0.0,
                100.0,
            )?,
            normal_weight: config.number("normal_weight", DEFAULT_NORMAL_WEIGHT, 0.0, 100.0)?,
            color_weight: config.number("color_weight", DEFAULT_COLOR_WEIGHT, 0.0, 100.0)?,
            max_samples: config.integer("max_samples", DEFAULT_MAX_SAMPLES, 10, 1_000_000)?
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
            let keypoints = self.keypoints(request, &surface);
            Ok((Representation::Points(keypoints.into()), None))
        })
    }
}

export_plugin!(SemanticKeypoints);

/// One point being clustered.
struct Sample {
    point: Vec3,
    pixel: (u32, u32),
}

impl SemanticKeypoints {
    /// The keypoints of one object's surface.
    pub fn keypoints(&self, request: &Request<'_>, surface: &SurfacePoints) -> Vec<Point3> {
        let picks = cloud::evenly(surface.len(), self.max_samples);
        let mut samples = Vec::with_capacity(picks.len());
        let mut normals = Vec::with_capacity(picks.len());
        for &i in &picks {
            let pixel = surface.pixels[i];
            if let Some(n) = geometry::normal_at(request, pixel, NORMAL_STEP_PX, NORMAL_MAX_JUMP_M)
            {
                samples.push(Sample {
                    point: cloud::vec3(surface.points[i]),
                    pixel,
                });
                normals.push(Vec3::from(n));
            }
        }
        // A small or thin object may have few interior normals: cluster everything then,
        // with the normal term left out.
        if samples.len() < self.min_points.max(3) {
            samples = picks
                .iter()
                .map(|&i| Sample {
                    point: cloud::vec3(surface.points[i]),
                    pixel: surface.pixels[i],
                })
                .collect();
            normals = vec![Vec3::zeros(); samples.len()];
        }
        let features = self.features(request, &samples, &normals);
        let k = self
            .max_keypoints
            .min(samples.len() / self.min_points.max(1))
            .max(1);
        let init = cloud::farthest_point_sampling(&features, DIM, k, farthest_from_mean(&features));
        let clusters = cloud::kmeans(&features, DIM, &init, KMEANS_ITERATIONS);
        self.pick(&samples, &clusters)
    }

    /// Row-major features, [`DIM`] per sample.
    fn features(&self, request: &Request<'_>, samples: &[Sample], normals: &[Vec3]) -> Vec<f64> {
        let points: Vec<Vec3> = samples.iter().map(|s| s.point).collect();
        let centre = cloud::mean(&points).unwrap_or_else(Vec3::zeros);
        let rms = (points
            .iter()
            .map(|p| (p - centre).norm_squared())
            .sum::<f64>()
            / points.len().max(1) as f64)
            .sqrt()
            .max(1e-6);
        let mut features = Vec::with_capacity(DIM * samples.len());
        for (s, n) in samples.iter().zip(normals) {
            let p = (s.point - centre) * (self.position_weight / rms);
            let [r, g, b] = request.rgb_at(s.pixel.0, s.pixel.1);
            let c = self.color_weight / 255.0;
            features.extend([p.x, p.y, p.z]);
            features.extend([n.x, n.y, n.z].map(|v| v * self.normal_weight));
            features.extend([f64::from(r) * c, f64::from(g) * c, f64::from(b) * c]);
        }
        features
    }

    /// One keypoint per large enough cluster, close ones merged, in image order.
    fn pick(&self, samples: &[Sample], clusters: &cloud::KMeans) -> Vec<Point3> {
        let sizes = clusters.sizes();
        let mut candidates: Vec<(usize, usize)> = Vec::new(); // (cluster size, sample index)
        for (c, &size) in sizes.iter().enumerate() {
            let members: Vec<usize> = (0..samples.len())
                .filter(|&i| clusters.assignment[i] == c)
                .collect();
            let points: Vec<Vec3> = members.iter().map(|&i| samples[i].point).collect();
            let Some(mean) = cloud::mean(&points) else {
                continue;
            };
            let nearest = members.iter().copied().min_by(|&a, &b| {
                (samples[a].point - mean)
                    .norm_squared()
                    .total_cmp(&(samples[b].point - mean).norm_squared())
            });
            let Some(nearest) = nearest else { continue };
            candidates.push((size, nearest));
        }
        // The largest cluster first, so that merging keeps the better-supported keypoint; ties
        // by sample index, so the order is deterministic.
        candidates.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        let biggest = candidates.first().map_or(0, |c| c.0);
        let mut kept: Vec<usize> = Vec::new();
        for (size, i) in candidates {
            // Never drop the largest cluster: a small object still gets its keypoint.
            if size < self.min_points && size < biggest {
                continue;
            }
            let far = kept
                .iter()
                .all(|&j| (samples[j].point - samples[i].point).norm() >= self.merge_distance_m);
            if far {
                kept.push(i);
            }
        }
        kept.sort_by_key(|&i| (samples[i].pixel.1, samples[i].pixel.0));
        kept.into_iter()
            .map(|i| cloud::point3(samples[i].point))
            .collect()
    }
}

/// The row farthest from the mean of all rows: a deterministic, extreme start for
/// farthest-point sampling.
fn farthest_from_mean(features: &[f64]) -> usize {
    let n = features.len() / DIM;
    if n == 0 {
        return 0;
    }
    let mut mean = [0.0; DIM];
    for row in features.chunks_exact(DIM) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v / n as f64;
        }
    }
    features
        .chunks_exact(DIM)
        .map(|row| {
            row.iter()
                .zip(&mean)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
        })
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |best, (i, d)| {
            if d > best.1 { (i, d) } else { best }
        })
        .0
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use trex_plugin_api::ErrorKind;

    #[test]
    fn the_manifest_is_valid() {
        assert_eq!(
            SemanticKeypoints::manifest().problems(),
            Vec::<String>::new()
        );
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({"k": 3}), "'k'"),
            (json!({"max_keypoints": 0}), "'max_keypoints'"),
            (json!({"merge_distance_m": -0.1}), "'merge_distance_m'"),
            (json!({"color_weight": "high"}), "'color_weight'"),
        ] {
            let e = SemanticKeypoints::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput);
            assert!(e.message.contains(key), "{e} should name {key}");
        }
    }
}

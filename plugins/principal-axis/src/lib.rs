//! # PrincipalAxisExtractor
//!
//! One vector per object: its principal (longest) axis, from the 3D points of its visible
//! surface, oriented by a configurable rule — so that "point the hammer's head at the nail"
//! or "stand the bottle up" needs no VLM call.
//!
//! 1. The object is segmented by colour ([`trex_vision::segment`]) and its pixels
//!    back-projected (depth outliers rejected by MAD).
//! 2. The points are thinned on a voxel grid so that every part of the surface weighs by its
//!    area, not by how many pixels it covers (near faces cover more).
//! 3. PCA: the axis of largest variance, through the centroid of the visible surface moved,
//!    level and across the axis, to the middle of the surface's extent that way (the side a
//!    camera above sees pulls the centroid towards it; an axis within 30° of vertical keeps
//!    the centroid). The vector runs between the 2nd and 98th percentiles of the points
//!    along the axis, so it spans the object's visible length.
//! 4. The sign comes from the `orient` rule: `thicker_end` (the end whose cross-section
//!    spreads more, e.g. a hammer's head), `thinner_end`, `up` / `down` (world z, from
//!    `world_from_camera`), `away_from_camera` / `towards_camera`. When the rule cannot tell
//!    (both ends alike, an axis level with the horizon or across the view), the `fallback`
//!    rule decides (default `away_from_camera`, or `up` for the camera rules), then the
//!    image's right/down direction, and the score says so.
//!
//! The score is the axis's elongation `1 − √(λ₂/λ₁)` (0 for a round blob, near 1 for a
//! rod), halved when the primary rule could not decide. Objects less elongated than
//! `min_elongation` are `not found`, their "axis" being a guess. The default is 0 (always
//! answer, and let the score speak): a 5 cm cube seen from above and in front measures
//! 0.06–0.1, a bar 0.75–0.9; set e.g. `min_elongation = 0.3` to refuse blobs.

use serde_json::Value;
use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Point3, Representation,
    RepresentationKind, Request, Vector3, export_plugin,
};
use trex_vision::abi;
use trex_vision::cloud::{self, Pca, Vec3};
use trex_vision::config::{Config, ConfigError};
use trex_vision::geometry;
use trex_vision::segment::{self, SEGMENT_KEYS, Segmenter};

/// The registry name.
pub const NAME: &str = "PrincipalAxisExtractor";

const OWN_KEYS: &[&str] = &[
    "orient",
    "fallback",
    "min_thickness_ratio",
    "end_fraction",
    "min_elongation",
    "voxel_m",
];

const RULES: &[&str] = &[
    "thicker_end",
    "thinner_end",
    "up",
    "down",
    "away_from_camera",
    "towards_camera",
];

/// One end must spread at least this much more than the other to be "thicker": below it,
/// depth noise and the view decide, not the object.
const DEFAULT_MIN_THICKNESS_RATIO: f64 = 1.25;
/// Each end is this fraction of the object's length.
const DEFAULT_END_FRACTION: f64 = 0.25;
/// Answer for every object by default; the score carries the elongation (see the crate doc).
const DEFAULT_MIN_ELONGATION: f64 = 0.0;
/// 3 mm voxels: fine against objects of a few centimetres, coarse against pixel spacing at
/// arm's length (~1.3 mm at 0.8 m), so every voxel holds several pixels.
const DEFAULT_VOXEL_M: f64 = 0.003;
/// A direction within ~6° of perpendicular to the rule's reference cannot be signed by it.
const MIN_ALIGNMENT: f64 = 0.1;

/// How to choose which way an axis points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// `thicker_end`: towards the end whose cross-section spreads more (a hammer's head), by
    /// at least `min_thickness_ratio`.
    ThickerEnd,
    /// `thinner_end`: towards the end whose cross-section spreads less.
    ThinnerEnd,
    /// `up`: along world +z (from `world_from_camera`).
    Up,
    /// `down`: along world −z.
    Down,
    /// `away_from_camera`: along the line of sight from the camera to the object's centroid.
    AwayFromCamera,
    /// `towards_camera`: back along that line of sight, towards the camera.
    TowardsCamera,
}

impl Rule {
    fn parse(name: &str) -> Rule {
        match name {
            "thicker_end" => Rule::ThickerEnd,
            "thinner_end" => Rule::ThinnerEnd,
            "up" => Rule::Up,
            "down" => Rule::Down,
            "towards_camera" => Rule::TowardsCamera,
            _ => Rule::AwayFromCamera,
        }
    }
}

/// The tool, opened with its config: the colour segmentation, the orientation rule and its
/// fallback, and the thresholds an axis must pass.
#[derive(Debug)]
pub struct PrincipalAxis {
    segmenter: Segmenter,
    orient: Rule,
    fallback: Rule,
    min_thickness_ratio: f64,
    end_fraction: f64,
    min_elongation: f64,
    voxel_m: f64,
}

/// An object's axis, before it becomes a representation.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// The axis's tail: where the visible extent along it begins (2nd percentile), camera
    /// frame, metres.
    pub start: Vec3,
    /// The axis's head, the end the orientation rule points to (98th percentile), camera
    /// frame, metres.
    pub end: Vec3,
    /// `1 − √(λ₂/λ₁)`.
    pub elongation: f64,
    /// Whether the configured `orient` rule set the direction (not the fallback).
    pub decided_by_rule: bool,
}

impl Plugin for PrincipalAxis {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::DepthImage, InputKind::ObjectList])
            .output(
                RepresentationKind::Vectors,
                "principal_axes : each object's principal (longest) axis as one start→end vector spanning its visible length, pointing by the configured rule (e.g. towards the thicker end), camera frame",
            )
            .format(serde_json::json!([{
                "start_point": {"x": "float", "y": "float", "z": "float"},
                "end_point": {"x": "float", "y": "float", "z": "float"}
            }, "..."]))
            .summary(
                "Segments each object by the colour word in its name (or a configured HSV range), \
                 back-projects it with depth, thins the points on a voxel grid and takes the PCA \
                 axis of largest variance through their centroid, moved level across the axis to \
                 the middle of their extent (so a lying object's seen side does not pull it \
                 off-centre); the sign follows a configured \
                 rule (thicker end, up, away from the camera, …) with a fallback when the rule \
                 cannot tell. Classical, no model; the score is the elongation (low for objects \
                 without a long axis).",
            )
            // Measured with `cargo bench` (release, 640×480 workbench frame, on a 2-core machine
            // shared with other builds, load 2–4): 1.7–2.4 ms median for one
            // object (the hammer), 5.5–6.0 ms for five.
            .prior_s(0.002)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        let keys: Vec<&str> = SEGMENT_KEYS.iter().chain(OWN_KEYS).copied().collect();
        let config = Config::new(config, &keys)?;
        let orient = Rule::parse(config.choice("orient", "thicker_end", RULES)?);
        // The default fallback is the camera rule, or "up" for the camera rules themselves.
        let default_fallback = match orient {
            Rule::AwayFromCamera | Rule::TowardsCamera => "up",
            _ => "away_from_camera",
        };
        let fallback = Rule::parse(config.choice("fallback", default_fallback, RULES)?);
        if fallback == orient {
            return Err(ConfigError::Invalid {
                key: "fallback".into(),
                reason: "must differ from 'orient' (it decides when 'orient' cannot)".into(),
            }
            .into());
        }
        Ok(PrincipalAxis {
            segmenter: Segmenter::from_config(&config)?,
            orient,
            fallback,
            min_thickness_ratio: config.number(
                "min_thickness_ratio",
                DEFAULT_MIN_THICKNESS_RATIO,
                1.0,
                100.0,
            )?,
            end_fraction: config.number("end_fraction", DEFAULT_END_FRACTION, 0.05, 0.5)?,
            min_elongation: config.number("min_elongation", DEFAULT_MIN_ELONGATION, 0.0, 1.0)?,
            voxel_m: config.number("voxel_m", DEFAULT_VOXEL_M, 0.0, 0.1)?,
        })
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let objects = segment::distinct_objects(request);
        for object in &objects {
            self.segmenter
                .appearance(object)
                .map_err(|e| e.for_object(object))?;
        }
        let up = abi::up_in_camera(request);
        // Object by object: one not found is missing, the others are answered.
        Extraction::per_object(objects, |object| {
            let (_, surface) = self.segmenter.object_surface(request, object)?;
            let points: Vec<Vec3> = surface.points.iter().map(|p| cloud::vec3(*p)).collect();
            let axis = self
                .axis(&points, up)
                .map_err(|why| PluginError::not_found(object, why.to_string()))?;
            let score = if axis.decided_by_rule {
                axis.elongation
            } else {
                axis.elongation / 2.0
            };
            let vector = Vector3 {
                start: cloud::point3(axis.start),
                end: cloud::point3(axis.end),
            };
            Ok((Representation::Vectors(vec![vector].into()), Some(score)))
        })
    }
}

export_plugin!(PrincipalAxis);

impl PrincipalAxis {
    /// The oriented axis of an object's surface points (camera frame); `up` is the world's
    /// up direction in the camera frame. `Err` says why there is no axis.
    pub fn axis(&self, points: &[Vec3], up: Vec3) -> Result<Axis, NoAxis> {
        let thinned = cloud::voxel_downsample(points, self.voxel_m);
        let pca = Pca::of(&thinned).ok_or(NoAxis::TooFewPoints)?;
        let [l1, l2, _] = pca.variances;
        let elongation = if l1 > 0.0 {
            1.0 - (l2 / l1).sqrt()
        } else {
            0.0
        };
        if elongation < self.min_elongation {
            return Err(NoAxis::NotElongated {
                elongation,
                min_elongation: self.min_elongation,
            });
        }
        let a = pca.axis(0);
        let mut t: Vec<f64> = thinned.iter().map(|p| a.dot(&(p - pca.mean))).collect();
        let (lo, hi) = geometry::extent(&mut t, 0.02).unwrap_or((0.0, 0.0));
        let ends = EndThickness::of(&thinned, &pca, lo, hi, self.end_fraction);
        let context = Context {
            a,
            up,
            centre: pca.mean,
            ends,
            ratio: self.min_thickness_ratio,
        };
        let (sign, decided_by_rule) = match context.sign(self.orient) {
            Some(s) => (s, true),
            None => (
                context.sign(self.fallback).unwrap_or_else(|| image_sign(a)),
                false,
            ),
        };
        let through = pca.mean + level_middle(&thinned, &pca.mean, &a, &up);
        let (start, end) = (through + a * lo, through + a * hi);
        let (start, end) = if sign > 0.0 {
            (start, end)
        } else {
            (end, start)
        };
        Ok(Axis {
            start,
            end,
            elongation,
            decided_by_rule,
        })
    }
}

/// Axes within this angle of vertical have no one level direction across them.
const MAX_LEVEL_SIN: f64 = 0.5;

/// The shift, level and across the axis `a` (world `up` in the same frame), from the points'
/// centroid `mean` to the middle of their extent (2nd to 98th percentile) that way. A camera
/// above a lying object sees its top and the side facing it, and that side pulls the
/// centroid towards the camera (a slipper's by 9 mm); the extent across ends at the top's
/// far edge and the near side, whose middle is the object's. None for a near-vertical axis.
fn level_middle(points: &[Vec3], mean: &Vec3, a: &Vec3, up: &Vec3) -> Vec3 {
    let across = a.cross(up);
    if across.norm() < MAX_LEVEL_SIN {
        return Vec3::zeros();
    }
    let across = across.normalize();
    let mut s: Vec<f64> = points.iter().map(|p| across.dot(&(p - mean))).collect();
    let (lo, hi) = geometry::extent(&mut s, 0.02).unwrap_or((0.0, 0.0));
    across * (0.5 * (lo + hi))
}

/// Why an object has no principal axis (the text follows the object's name in "not found").
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NoAxis {
    /// Fewer surface points than a PCA needs, after thinning.
    #[error("too few surface points for an axis")]
    TooFewPoints,
    /// The points spread about as much across as along: a blob, not a bar.
    #[error(
        "it has no dominant direction (elongation {elongation:.2} < min_elongation {min_elongation:.2})"
    )]
    NotElongated {
        /// The points' elongation, `1 − √(λ₂/λ₁)`.
        elongation: f64,
        /// The configured least elongation.
        min_elongation: f64,
    },
}

/// How far the points of each end of the object spread across the axis (RMS distance from
/// the end's own centroid, perpendicular to the axis).
#[derive(Clone, Copy, Debug)]
struct EndThickness {
    /// The end at the axis's negative side.
    low: f64,
    high: f64,
}

impl EndThickness {
    fn of(points: &[Vec3], pca: &Pca, lo: f64, hi: f64, fraction: f64) -> EndThickness {
        let a = pca.axis(0);
        let span = hi - lo;
        let spread = |keep: &dyn Fn(f64) -> bool| {
            let across: Vec<Vec3> = points
                .iter()
                .map(|p| p - pca.mean)
                .filter(|d| keep(a.dot(d)))
                .map(|d| d - a * a.dot(&d))
                .collect();
            let Some(c) = cloud::mean(&across) else {
                return 0.0;
            };
            (across.iter().map(|d| (d - c).norm_squared()).sum::<f64>() / across.len() as f64)
                .sqrt()
        };
        EndThickness {
            low: spread(&|t| t <= lo + fraction * span),
            high: spread(&|t| t >= hi - fraction * span),
        }
    }
}

/// What the rules look at.
struct Context {
    a: Vec3,
    up: Vec3,
    centre: Vec3,
    ends: EndThickness,
    ratio: f64,
}

impl Context {
    /// +1 to keep the axis, −1 to flip it, `None` when `rule` cannot tell.
    fn sign(&self, rule: Rule) -> Option<f64> {
        let along = |reference: Vec3| {
            let c = self.a.dot(&reference);
            (c.abs() >= MIN_ALIGNMENT).then(|| c.signum())
        };
        let thicker_high = || {
            let (lo, hi) = (self.ends.low, self.ends.high);
            if hi >= self.ratio * lo {
                Some(1.0)
            } else if lo >= self.ratio * hi {
                Some(-1.0)
            } else {
                None
            }
        };
        let view = self.centre.try_normalize(1e-12)?;
        match rule {
            Rule::ThickerEnd => thicker_high(),
            Rule::ThinnerEnd => thicker_high().map(|s| -s),
            Rule::Up => along(self.up),
            Rule::Down => along(-self.up),
            Rule::AwayFromCamera => along(view),
            Rule::TowardsCamera => along(-view),
        }
    }
}

/// The last resort, so that the answer is deterministic: point right in the image, or down
/// when the axis is vertical in it.
fn image_sign(a: Vec3) -> f64 {
    if a.x.abs() >= MIN_ALIGNMENT {
        a.x.signum()
    } else if a.y != 0.0 {
        a.y.signum()
    } else {
        1.0
    }
}

/// A point as the API's type (for tests and benches).
pub fn point(v: Vec3) -> Point3 {
    cloud::point3(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use trex_plugin_api::ErrorKind;

    fn tool(config: Value) -> PrincipalAxis {
        PrincipalAxis::open(&config).expect("opens")
    }

    /// A flat rod along `dir` with a knob (wider) at its +dir end.
    fn hammer(dir: Vec3) -> Vec<Vec3> {
        let side = dir.cross(&Vec3::y()).normalize();
        let mut points = Vec::new();
        for i in 0..=100 {
            let t = -0.1 + 0.002 * f64::from(i);
            let half_width = if t > 0.07 { 0.04 } else { 0.01 };
            for j in -4..=4 {
                points.push(
                    Vec3::new(0.0, 0.0, 0.8) + dir * t + side * half_width * f64::from(j) / 4.0,
                );
            }
        }
        points
    }

    #[test]
    fn the_manifest_is_valid() {
        assert_eq!(PrincipalAxis::manifest().problems(), Vec::<String>::new());
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({"orient": "sideways"}), "'orient'"),
            (json!({"orient": "up", "fallback": "up"}), "'fallback'"),
            (json!({"end_fraction": 0.9}), "'end_fraction'"),
            (json!({"min_thickness_ratio": 0.5}), "'min_thickness_ratio'"),
            (json!({"axis": 1}), "'axis'"),
        ] {
            let e = PrincipalAxis::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput);
            assert!(e.message.contains(key), "{e} should name {key}");
        }
    }

    #[test]
    fn rules_orient_the_axis() {
        let dir = Vec3::new(1.0, 0.0, 0.2).normalize();
        let up = Vec3::new(0.0, -1.0, 0.0);
        let points = hammer(dir);
        let axis = tool(json!({})).axis(&points, up).expect("an axis");
        let got = (axis.end - axis.start).normalize();
        assert!(got.dot(&dir) > 0.999, "towards the knob: {got:?}");
        assert!(axis.decided_by_rule && axis.elongation > 0.5);
        let axis = tool(json!({"orient": "thinner_end"}))
            .axis(&points, up)
            .expect("an axis");
        assert!((axis.end - axis.start).normalize().dot(&dir) < -0.999);
        // Pointing away from the camera (+z) decides for a rod that recedes.
        let receding = hammer(Vec3::new(0.0, 0.3, -1.0).normalize());
        let axis = tool(json!({"orient": "away_from_camera"}))
            .axis(&receding, up)
            .expect("an axis");
        assert!(
            axis.end.z > axis.start.z,
            "away from the camera, against the knob"
        );
        // A rod level with the horizon cannot be signed by "up": the fallback decides.
        let axis = tool(json!({"orient": "up", "fallback": "thicker_end"}))
            .axis(&points, up)
            .expect("an axis");
        assert!(!axis.decided_by_rule);
        assert!((axis.end - axis.start).normalize().dot(&dir) > 0.999);
    }

    /// A lying box (16 × 6.5 × 2.5 cm, along x, up z) as a camera above and to its +y side
    /// sees it: its top and its +y side, 2 mm apart.
    fn lying_box_seen_from_one_side() -> Vec<Vec3> {
        let (hx, hy, h) = (0.08, 0.0325, 0.025);
        let mut points = Vec::new();
        for i in 0..=80 {
            let x = -hx + 0.002 * f64::from(i);
            for j in 0..=32 {
                points.push(Vec3::new(x, -hy + 2.0 * hy * f64::from(j) / 32.0, h));
            }
            for k in 0..12 {
                points.push(Vec3::new(x, hy, 0.002 * f64::from(k)));
            }
        }
        points
    }

    #[test]
    fn the_axis_runs_along_the_middle_of_a_lying_box_not_towards_the_side_seen() {
        let points = lying_box_seen_from_one_side();
        let centroid = points.iter().sum::<Vec3>() / points.len() as f64;
        // The seen side pulls the centroid this far off the box's middle line...
        assert!(centroid.y > 0.006, "{centroid:?}");
        let axis = tool(json!({})).axis(&points, Vec3::z()).expect("an axis");
        let dir = (axis.end - axis.start).normalize();
        assert!(dir.x.abs() > 0.999, "along the box: {dir:?}");
        // ...and the vector runs along it all the same, its length across the visible extent.
        for end in [axis.start, axis.end] {
            assert!(end.y.abs() < 0.0015, "{end:?}");
        }
        assert!((axis.end - axis.start).norm() > 0.15);
        // An upright axis has no level direction across it: it keeps its centroid.
        let tilted = Vec3::new(0.3, 0.0, 1.0).normalize();
        let shift = level_middle(&points, &centroid, &tilted, &Vec3::z());
        assert_eq!(shift, Vec3::zeros());
    }

    #[test]
    fn a_round_blob_has_no_axis() {
        let blob: Vec<Vec3> = (0..400)
            .map(|i| {
                let a = f64::from(i) * 0.1;
                let r = 0.02 * (f64::from(i) / 400.0).sqrt();
                Vec3::new(r * a.cos(), r * a.sin(), 0.8)
            })
            .collect();
        let e = tool(json!({"min_elongation": 0.3}))
            .axis(&blob, Vec3::y())
            .expect_err("no axis");
        assert!(matches!(e, NoAxis::NotElongated { .. }), "{e:?}");
        assert!(e.to_string().contains("min_elongation"), "{e}");
    }
}

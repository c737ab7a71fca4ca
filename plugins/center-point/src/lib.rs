//! # CenterPointExtractor
//!
//! One point per object: its visual centre in the camera frame, back-projected with depth.
//!
//! Two backends, chosen by the registry `[config]`:
//!
//! * `backend = "color"` (default): the object is found by colour. The colour word in its
//!   name ("red block"), or an explicit range `colors."<object>" = {h_min = …, …}`, gives an
//!   HSV range; the search region is masked, opened to remove speckle, split into connected
//!   components, and the largest component of at least `min_area_px` pixels is the object.
//!   Its pixels are back-projected (pixels without depth are skipped), depth outliers are
//!   rejected by MAD, and the answer is the area-weighted centroid of its upward-facing
//!   surface (see [`trex_vision::geometry::TopSurface`] for why not the plain mean).
//! * `backend = "server"`: one request to an open-vocabulary detector server (`url`) with
//!   every object as a text prompt; each object's best box at or above `box_threshold` is
//!   back-projected at its centre with the median depth of a window around it. The server
//!   speaks the Open Inference Protocol (`protocol = "oip"`, `model = "…"`: Triton, KServe,
//!   MLServer) or Roboflow-style JSON (the default); https, `headers`, `token_env`, `ca_file`,
//!   `timeout_s` and `retries` as [`DetectorConfig::from_config`] reads them.
//!
//! An object that is not there is `NotFound`, never a guess.

use serde_json::Value;
use trex_geometry::Vector3;
use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Point3, Representation,
    RepresentationKind, Request, Roi, export_plugin,
};
use trex_vision::abi;
use trex_vision::config::Config;
use trex_vision::geometry::{self, OutlierRejection, TopSurface};
use trex_vision::segment::{
    Appearance, MIN_DEPTH_READINGS, SegmentError, Segmenter, distinct_objects,
};
use trex_vision::server::{
    DetectorClient, DetectorConfig, SERVER_KEYS, ServerError, best_detection,
};

/// The registry name.
pub const NAME: &str = "CenterPointExtractor";

const COLOR_KEYS: &[&str] = &["colors", "min_area_px", "open_radius_px"];

const DEFAULT_BOX_THRESHOLD: f64 = 0.35;
const DEFAULT_TIMEOUT_S: f64 = 10.0;

/// The box-centre depth is the median of at least this many readings.
const MIN_BOX_DEPTH_READINGS: usize = 9;

/// The tool, opened with its config.
#[derive(Debug)]
pub struct CenterPoint {
    backend: Backend,
}

#[derive(Debug)]
enum Backend {
    Color(ColorBackend),
    // Boxed: the HTTP agent is large, and a tool is one or the other for its life.
    Server(Box<ServerBackend>),
}

#[derive(Debug)]
struct ColorBackend {
    /// The shared colour segmentation (`colors`, `min_area_px`, `open_radius_px`; this tool
    /// takes every pixel of the object, so `erode_px` is not among its keys).
    segmenter: Segmenter,
}

#[derive(Debug)]
struct ServerBackend {
    client: DetectorClient,
}

impl Plugin for CenterPoint {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::DepthImage, InputKind::ObjectList])
            .output(
                RepresentationKind::Points,
                "visual_center_points : coordinates of each object's visual center in the camera frame",
            )
            .format(serde_json::json!([{"x": "float", "y": "float", "z": "float"}, "..."]))
            .summary(
                "Segments each object by the colour word in its name (or a configured HSV range: mask, \
                 opening, largest connected component), rejects depth outliers by MAD and returns the \
                 centroid of its upward-facing surface; with backend=server, takes boxes from an \
                 open-vocabulary detector server and back-projects each box centre with median depth.",
            )
            // Measured: ~3 ms median for three blocks on 640×480 in release (colour backend).
            .prior_s(0.003)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        let keys: Vec<&str> = ["backend"]
            .iter()
            .chain(COLOR_KEYS)
            .chain(SERVER_KEYS)
            .copied()
            .collect();
        let config = Config::new(config, &keys)?;
        let backend = match config.choice("backend", "color", &["color", "server"])? {
            "color" => Backend::Color(ColorBackend::from_config(&config)?),
            _ => Backend::Server(Box::new(ServerBackend::from_config(&config)?)),
        };
        Ok(CenterPoint { backend })
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let objects = distinct_objects(request);
        // Object by object: one not found is missing, the others are answered.
        let located = match &self.backend {
            Backend::Color(b) => b.locate_all(request, &objects)?,
            Backend::Server(b) => b.locate_all(request, &objects)?,
        };
        Extraction::per_object(objects, |object| {
            let (point, score) = located(object)?;
            Ok((Representation::Points(vec![point].into()), score))
        })
    }
}

export_plugin!(CenterPoint);

impl ColorBackend {
    fn from_config(config: &Config<'_>) -> Result<Self, PluginError> {
        reject_keys_of_other_backend(config, SERVER_KEYS, "color")?;
        Ok(ColorBackend {
            segmenter: Segmenter::from_config(config)?,
        })
    }

    /// Checks every name, then gives each object's point when asked.
    fn locate_all<'s>(
        &'s self,
        request: &'s Request<'_>,
        objects: &[&str],
    ) -> Result<Locator<'s>, PluginError> {
        // Check every name before doing any work: a name the tool cannot read is the caller's
        // mistake whatever the image shows.
        for object in objects {
            self.appearance(object)?;
        }
        let region = request.search_region();
        Ok(Box::new(move |object| {
            let look = self.appearance(object)?;
            Ok((self.locate(request, region, object, &look)?, None))
        }))
    }

    fn appearance(&self, object: &str) -> Result<Appearance, PluginError> {
        self.segmenter
            .appearance(object)
            .map_err(|e| e.for_object(object))
    }

    fn locate(
        &self,
        request: &Request<'_>,
        region: Roi,
        object: &str,
        look: &Appearance,
    ) -> Result<Point3, PluginError> {
        let blob = self
            .segmenter
            .find_in(request, region, look)
            .map_err(|e| e.for_object(object))?;
        let mut points = geometry::back_project(request, blob.mask.pixels());
        if points.len() < MIN_DEPTH_READINGS {
            return Err(SegmentError::NoDepth {
                readings: points.len(),
                area: blob.area,
                needed: MIN_DEPTH_READINGS,
            }
            .for_object(object));
        }
        OutlierRejection::default().retain_inliers(&mut points);
        visual_centre(&points, &abi::up_in_camera(request)).ok_or_else(|| {
            PluginError::not_found(object, "no depth readings left after outlier rejection")
        })
    }
}

/// The visual centre of an object's back-projected points (already free of depth outliers).
///
/// Seen from above, it is the centroid of the upward-facing surface: a cube seen at 45°
/// shows its top and front faces in about equal measure, and their plain 3D mean sits ~1.8 cm
/// from the top face's centre, inside the cube. The top surface's centre is where a gripper
/// descends and where another object is stacked. A camera that does not look down sees no
/// top surfaces, so there the centre is the plain area-weighted centroid.
///
/// Measured on the fixture blocks frame (camera ~48° down): the plain robust mean is
/// 16–19 mm from the top-face centres, this centroid 3–4 mm (the residual is the upper strip
/// of the front face that the height band admits).
fn visual_centre(points: &[Point3], up: &Vector3<f64>) -> Option<Point3> {
    if geometry::looks_down(up) {
        TopSurface::default().centroid(points, up)
    } else {
        geometry::weighted_mean(points, geometry::area_weight)
    }
}

/// A back-end's answer for one object: its point and the tool's confidence if it has one, or
/// why there is none.
type Locator<'s> = Box<dyn Fn(&str) -> Result<(Point3, Option<f64>), PluginError> + 's>;

impl ServerBackend {
    fn from_config(config: &Config<'_>) -> Result<Self, PluginError> {
        reject_keys_of_other_backend(config, COLOR_KEYS, "server")?;
        let config = DetectorConfig::from_config(config, DEFAULT_BOX_THRESHOLD, DEFAULT_TIMEOUT_S)?;
        // from_config has read everything else: what is left to refuse is the URL.
        let client = DetectorClient::new(config)
            .map_err(|e| PluginError::bad_input(format!("config key 'url': {e}")))?;
        Ok(ServerBackend { client })
    }

    /// Asks the detector about every object at once, then gives each object's point when
    /// asked.
    fn locate_all<'s>(
        &'s self,
        request: &'s Request<'_>,
        objects: &[&str],
    ) -> Result<Locator<'s>, PluginError> {
        let detections = self.client.detect(request, objects).map_err(server_error)?;
        let threshold = self.client.config().box_threshold;
        let (w, h) = (request.width, request.height);
        Ok(Box::new(move |object| {
            let best = best_detection(&detections, object, threshold).ok_or_else(|| {
                PluginError::not_found(
                    object,
                    format!(
                        "the detector at {} returned no box for it at box_threshold {threshold}",
                        self.client.config().url
                    ),
                )
            })?;
            let bbox = best.bbox(w, h);
            let max_half = bbox.width.max(bbox.height) / 2 + 1;
            let point = geometry::back_project_robust(
                request,
                (best.x, best.y),
                bbox,
                MIN_BOX_DEPTH_READINGS,
                max_half,
            )
            .ok_or_else(|| {
                PluginError::not_found(
                    object,
                    format!("too few depth readings in its box {bbox:?}"),
                )
            })?;
            Ok((point, Some(best.confidence.clamp(0.0, 1.0))))
        }))
    }
}

/// A server failure is the tool's (Internal), and the message names the URL.
fn server_error(e: ServerError) -> PluginError {
    PluginError::internal(e.to_string())
}

fn reject_keys_of_other_backend(
    config: &Config<'_>,
    keys: &[&str],
    backend: &str,
) -> Result<(), PluginError> {
    match keys.iter().find(|k| config.contains(k)) {
        Some(key) => Err(PluginError::bad_input(format!(
            "config key '{key}' does not apply to backend = \"{backend}\""
        ))),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use trex_plugin_api::ErrorKind;

    fn open_err(config: Value) -> PluginError {
        match CenterPoint::open(&config) {
            Ok(tool) => panic!("{config} should be refused, opened {tool:?}"),
            Err(e) => e,
        }
    }

    #[test]
    fn the_manifest_is_valid() {
        let m = CenterPoint::manifest();
        assert_eq!(m.problems(), Vec::<String>::new());
        assert_eq!(m.name, NAME);
    }

    #[test]
    fn defaults_open() {
        let tool = CenterPoint::open(&json!({})).expect("opens");
        assert!(matches!(
            &tool.backend,
            Backend::Color(ColorBackend { segmenter }) if segmenter.min_area_px == 100
        ));
        CenterPoint::open(
            &json!({"backend": "color", "min_area_px": 50, "colors": {"Mug": {"h_min": 20}}}),
        )
        .expect("opens");
    }

    #[test]
    fn config_errors_name_the_key() {
        let cases = [
            (json!({"colour": {}}), "'colour'"),
            (json!({"backend": "sever"}), "'backend'"),
            (json!({"backend": 3}), "'backend'"),
            (json!({"min_area_px": -1}), "'min_area_px'"),
            (json!({"min_area_px": 2.5}), "'min_area_px'"),
            (json!({"open_radius_px": 100}), "'open_radius_px'"),
            (json!({"colors": {"mug": {"h_min": 400}}}), "colors.\"mug\""),
            (json!({"colors": {"mug": {"hue": 4}}}), "colors.\"mug\""),
            (json!({"colors": {"mug": {}, "MUG": {}}}), "colors.\"MUG\""),
            (json!({"colors": []}), "'colors'"),
            (json!({"url": "http://x"}), "'url'"),
            (json!({"backend": "server"}), "'url'"),
            (
                json!({"backend": "server", "url": "ftp://x/infer"}),
                "ftp://x",
            ),
            (
                json!({"backend": "server", "url": "http://x", "protocol": "oip"}),
                "'model'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "model": "m"}),
                "'model'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "protocol": "grpc"}),
                "'protocol'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "retries": 9}),
                "'retries'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "headers": {"X-Key": 1}}),
                "'headers.X-Key'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "token_env": "TREX_NO_SUCH_VAR_7"}),
                "TREX_NO_SUCH_VAR_7",
            ),
            (
                json!({"backend": "server", "url": "http://x", "ca_file": "/nonexistent/ca.pem"}),
                "'ca_file'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "ca_file": "/dev/null"}),
                "no certificate",
            ),
            (
                json!({"backend": "server", "url": "http://x", "headers": {"X-Key": "a\nb"}}),
                "'headers.X-Key'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "headers": {"bad name": "v"}}),
                "'headers.bad name'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "protocol": "oip", "model": "a/b"}),
                "'model'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "protocol": "oip", "model": "m",
                       "model_version": ".."}),
                "'model_version'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "box_threshold": 2}),
                "'box_threshold'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "timeout_s": 0}),
                "'timeout_s'",
            ),
            (
                json!({"backend": "server", "url": "http://x", "min_area_px": 5}),
                "'min_area_px'",
            ),
        ];
        for (config, named) in cases {
            let e = open_err(config.clone());
            assert_eq!(e.kind, ErrorKind::BadInput, "{config}: {e}");
            assert!(
                e.message.contains(named),
                "{config}: '{e}' should name {named}"
            );
        }
        assert_eq!(open_err(json!([1])).kind, ErrorKind::BadInput);
    }

    #[test]
    fn appearance_prefers_configured_ranges() {
        let tool =
            CenterPoint::open(&json!({"colors": {"Red Block": {"h_min": 100, "h_max": 140}}}))
                .expect("opens");
        let Backend::Color(b) = &tool.backend else {
            panic!("colour backend")
        };
        let configured = b.appearance("red block").expect("configured");
        assert_eq!(configured.hsv.h_min, 100.0);
        assert_eq!(b.appearance("blue block").expect("named").hsv.h_min, 195.0);
        let e = b.appearance("mug").expect_err("no colour");
        assert_eq!(e.kind, ErrorKind::BadInput);
        assert!(
            e.message.contains("cannot tell what 'mug' looks like"),
            "{e}"
        );
        assert_eq!(e.object(), Some("mug"));
    }
}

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
//!   back-projected at its centre with the median depth of a window around it.
//!
//! An object that is not there is `NotFound`, never a guess.

use serde_json::{Map, Value};
use std::time::Duration;
use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Point3, Representation,
    RepresentationKind, Request, Roi, export_plugin,
};
use trex_vision::color::{self, HsvRange};
use trex_vision::geometry::{self, OutlierRejection, TopSurface};
use trex_vision::server::{DetectorClient, DetectorConfig, ServerError, best_detection};
use trex_vision::{Connectivity, Labeling};

/// The registry name.
pub const NAME: &str = "CenterPointExtractor";

const CONFIG_KEYS: &[&str] = &[
    "backend",
    "colors",
    "min_area_px",
    "open_radius_px",
    "url",
    "box_threshold",
    "timeout_s",
];
const COLOR_KEYS: &[&str] = &["colors", "min_area_px", "open_radius_px"];
const SERVER_KEYS: &[&str] = &["url", "box_threshold", "timeout_s"];

/// A 10×10 patch: the smallest object worth reporting at arm's length in 640×480 (a 2 cm
/// object at 1 m covers ~150 px); anything smaller is a reflection or a stray pixel.
const DEFAULT_MIN_AREA_PX: u64 = 100;
/// A 3×3 opening removes single-pixel speckle and one-pixel bridges to neighbouring objects
/// without eating into a real object.
const DEFAULT_OPEN_RADIUS_PX: u64 = 1;
const DEFAULT_BOX_THRESHOLD: f64 = 0.35;
const DEFAULT_TIMEOUT_S: f64 = 10.0;

/// Fewer depth readings than this on an object's pixels is too little to trust a centroid.
const MIN_DEPTH_READINGS: usize = 10;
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
    Server(ServerBackend),
}

#[derive(Debug)]
struct ColorBackend {
    /// Explicit ranges by object name, lower-cased and trimmed.
    colors: Vec<(String, HsvRange)>,
    min_area_px: usize,
    open_radius_px: u32,
}

#[derive(Debug)]
struct ServerBackend {
    client: DetectorClient,
}

/// What an object looks like, and how to say so in a message.
struct Appearance {
    hsv: HsvRange,
    described: String,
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
        let Value::Object(map) = config else {
            return Err(PluginError::bad_input(format!(
                "config must be a table of keys, got {config}"
            )));
        };
        if let Some(key) = map.keys().find(|k| !CONFIG_KEYS.contains(&k.as_str())) {
            return Err(PluginError::bad_input(format!(
                "unknown config key '{key}' (known: {})",
                CONFIG_KEYS.join(", ")
            )));
        }
        let backend = match map.get("backend") {
            None => "color",
            Some(Value::String(s)) => s.as_str(),
            Some(other) => return Err(bad_value("backend", other, "\"color\" or \"server\"")),
        };
        let backend = match backend {
            "color" => Backend::Color(ColorBackend::from_config(map)?),
            "server" => Backend::Server(ServerBackend::from_config(map)?),
            other => {
                return Err(PluginError::bad_input(format!(
                    "config key 'backend' must be \"color\" or \"server\", got \"{other}\""
                )));
            }
        };
        Ok(CenterPoint { backend })
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let objects = distinct_objects(request);
        let points = match &self.backend {
            Backend::Color(b) => b.locate_all(request, &objects)?,
            Backend::Server(b) => b.locate_all(request, &objects)?,
        };
        let mut result = Extraction::new();
        for (object, point, score) in points {
            result.push(object, Representation::Points(vec![point].into()), score);
        }
        Ok(result)
    }
}

export_plugin!(CenterPoint);

/// The objects asked for, each once, in order: answering a repeated name twice would make
/// the result invalid.
fn distinct_objects<'a>(request: &Request<'a>) -> Vec<&'a str> {
    let mut objects: Vec<&str> = Vec::new();
    for o in request.objects() {
        if !objects.contains(&o) {
            objects.push(o);
        }
    }
    objects
}

impl ColorBackend {
    fn from_config(map: &Map<String, Value>) -> Result<Self, PluginError> {
        reject_keys_of_other_backend(map, SERVER_KEYS, "color")?;
        Ok(ColorBackend {
            colors: parse_colors(map.get("colors"))?,
            min_area_px: integer(map, "min_area_px", DEFAULT_MIN_AREA_PX, 1, 10_000_000)? as usize,
            open_radius_px: integer(map, "open_radius_px", DEFAULT_OPEN_RADIUS_PX, 0, 20)? as u32,
        })
    }

    fn locate_all<'a>(
        &self,
        request: &Request<'_>,
        objects: &[&'a str],
    ) -> Result<Vec<Located<'a>>, PluginError> {
        // Check every name before doing any work: a name the tool cannot read is the caller's
        // mistake whatever the image shows.
        let appearances = objects
            .iter()
            .map(|o| self.appearance(o))
            .collect::<Result<Vec<_>, _>>()?;
        let region = request.search_region();
        objects
            .iter()
            .zip(&appearances)
            .map(|(object, look)| Ok((*object, self.locate(request, region, object, look)?, None)))
            .collect()
    }

    fn appearance(&self, object: &str) -> Result<Appearance, PluginError> {
        let key = object.trim().to_lowercase();
        if let Some((_, hsv)) = self.colors.iter().find(|(name, _)| *name == key) {
            return Ok(Appearance {
                hsv: *hsv,
                described: format!("pixels in the configured colors.\"{object}\" range"),
            });
        }
        match color::colour_in_name(object) {
            Some(c) => Ok(Appearance {
                hsv: c.hsv,
                described: format!("{} pixels", c.word),
            }),
            None => Err(PluginError::bad_input(format!(
                "cannot tell what '{object}' looks like: name a colour or configure colors.\"{object}\""
            ))
            .for_object(object)),
        }
    }

    fn locate(
        &self,
        request: &Request<'_>,
        region: Roi,
        object: &str,
        look: &Appearance,
    ) -> Result<Point3, PluginError> {
        let mask = color::mask(request, &look.hsv, region).open(self.open_radius_px);
        let labeling = Labeling::of(&mask, Connectivity::Eight);
        let Some(blob) = labeling.largest(self.min_area_px) else {
            let largest = labeling
                .components()
                .iter()
                .map(|c| c.area)
                .max()
                .unwrap_or(0);
            let why = if largest == 0 {
                format!("no {} in the search region", look.described)
            } else {
                format!(
                    "no region of {} of at least min_area_px = {} px (the largest has {largest} px)",
                    look.described, self.min_area_px
                )
            };
            return Err(PluginError::not_found(object, why));
        };
        let mut points = geometry::back_project(request, labeling.pixels(blob));
        if points.len() < MIN_DEPTH_READINGS {
            return Err(PluginError::not_found(
                object,
                format!(
                    "only {} of its {} px have a depth reading (need {MIN_DEPTH_READINGS})",
                    points.len(),
                    blob.area
                ),
            ));
        }
        OutlierRejection::default().retain_inliers(&mut points);
        visual_centre(&points, &request.world_from_camera).ok_or_else(|| {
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
fn visual_centre(points: &[Point3], world_from_camera: &[f64; 16]) -> Option<Point3> {
    let up = geometry::up_in_camera(world_from_camera);
    if geometry::looks_down(up) {
        TopSurface::default().centroid(points, up)
    } else {
        geometry::weighted_mean(points, geometry::area_weight)
    }
}

/// An object's answer: its name, its point, and the tool's confidence if it has one.
type Located<'a> = (&'a str, Point3, Option<f64>);

impl ServerBackend {
    fn from_config(map: &Map<String, Value>) -> Result<Self, PluginError> {
        reject_keys_of_other_backend(map, COLOR_KEYS, "server")?;
        let url = match map.get("url") {
            Some(Value::String(url)) => url.clone(),
            Some(other) => return Err(bad_value("url", other, "an http:// URL string")),
            None => {
                return Err(PluginError::bad_input(
                    "config key 'url' is required with backend = \"server\" (the detector's http:// endpoint)",
                ));
            }
        };
        let config = DetectorConfig {
            url,
            box_threshold: number(map, "box_threshold", DEFAULT_BOX_THRESHOLD, 0.0, 1.0)?,
            timeout: Duration::from_secs_f64(number(
                map,
                "timeout_s",
                DEFAULT_TIMEOUT_S,
                0.001,
                3600.0,
            )?),
        };
        let client = DetectorClient::new(config)
            .map_err(|e| PluginError::bad_input(format!("config key 'url': {e}")))?;
        Ok(ServerBackend { client })
    }

    fn locate_all<'a>(
        &self,
        request: &Request<'_>,
        objects: &[&'a str],
    ) -> Result<Vec<Located<'a>>, PluginError> {
        let detections = self.client.detect(request, objects).map_err(server_error)?;
        let threshold = self.client.config().box_threshold;
        let (w, h) = (request.width, request.height);
        objects
            .iter()
            .map(|&object| {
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
                    PluginError::not_found(object, format!("too few depth readings in its box {bbox:?}"))
                })?;
                Ok((object, point, Some(best.confidence.clamp(0.0, 1.0))))
            })
            .collect()
    }
}

/// A server failure is the tool's (Internal), and the message names the URL.
fn server_error(e: ServerError) -> PluginError {
    PluginError::internal(e.to_string())
}

fn reject_keys_of_other_backend(
    map: &Map<String, Value>,
    keys: &[&str],
    backend: &str,
) -> Result<(), PluginError> {
    match keys.iter().find(|k| map.contains_key(**k)) {
        Some(key) => Err(PluginError::bad_input(format!(
            "config key '{key}' does not apply to backend = \"{backend}\""
        ))),
        None => Ok(()),
    }
}

fn parse_colors(value: Option<&Value>) -> Result<Vec<(String, HsvRange)>, PluginError> {
    let entries = match value {
        None => return Ok(Vec::new()),
        Some(Value::Object(entries)) => entries,
        Some(other) => {
            return Err(bad_value(
                "colors",
                other,
                "a table of object name → HSV range",
            ));
        }
    };
    let mut colors = Vec::with_capacity(entries.len());
    for (name, range) in entries {
        let key = name.trim().to_lowercase();
        let range = HsvRange::from_json(range)
            .map_err(|e| PluginError::bad_input(format!("config key 'colors.\"{name}\"': {e}")))?;
        if let Some(other) = entries
            .keys()
            .find(|n| *n != name && n.trim().to_lowercase() == key)
        {
            return Err(PluginError::bad_input(format!(
                "config keys 'colors.\"{other}\"' and 'colors.\"{name}\"' name the same object (names are case-insensitive)"
            )));
        }
        colors.push((key, range));
    }
    Ok(colors)
}

fn integer(
    map: &Map<String, Value>,
    key: &str,
    default: u64,
    min: u64,
    max: u64,
) -> Result<u64, PluginError> {
    match map.get(key) {
        None => Ok(default),
        Some(v) => v
            .as_u64()
            .filter(|n| (min..=max).contains(n))
            .ok_or_else(|| bad_value(key, v, &format!("an integer in {min}..={max}"))),
    }
}

fn number(
    map: &Map<String, Value>,
    key: &str,
    default: f64,
    min: f64,
    max: f64,
) -> Result<f64, PluginError> {
    match map.get(key) {
        None => Ok(default),
        Some(v) => v
            .as_f64()
            .filter(|n| (min..=max).contains(n))
            .ok_or_else(|| bad_value(key, v, &format!("a number in {min}..={max}"))),
    }
}

fn bad_value(key: &str, value: &Value, expected: &str) -> PluginError {
    PluginError::bad_input(format!(
        "config key '{key}' must be {expected}, got {value}"
    ))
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
            tool.backend,
            Backend::Color(ColorBackend {
                min_area_px: 100,
                ..
            })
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
                json!({"backend": "server", "url": "https://x/infer"}),
                "https",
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
        let e = b.appearance("mug").err().expect("no colour");
        assert_eq!(e.kind, ErrorKind::BadInput);
        assert!(
            e.message.contains("cannot tell what 'mug' looks like"),
            "{e}"
        );
        assert_eq!(e.object(), Some("mug"));
    }
}

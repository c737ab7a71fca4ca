//! `check_plugin` on tools linked into the test: the kit's SKIPs for a VLM tool and for a
//! `predefined_object_id` tool, and the kit's own config options.

use serde_json::json;
use trex_conformance::{OPTIONS_KEY, Report, Status, check_plugin};
use trex_plugin_api::{
    CompletionRequest, Extraction, Host, IDENTITY, InputKind, Manifest, Plugin, PluginError, Pose,
    Representation, RepresentationKind, Request,
};

fn text(report: &Report) -> String {
    let mut out = Vec::new();
    report
        .write_text(&mut out)
        .expect("writing to a Vec cannot fail");
    String::from_utf8_lossy(&out).into_owned()
}

fn status(report: &Report, name: &str) -> Status {
    report
        .check(name)
        .unwrap_or_else(|| panic!("no check '{name}'"))
        .status
}

/// Asks the host's VLM for every request.
struct VlmTool;

impl Plugin for VlmTool {
    fn manifest() -> Manifest {
        Manifest::new("VlmPoints", "0.1.0")
            .inputs(&[
                InputKind::RgbImage,
                InputKind::ObjectList,
                InputKind::Instruction,
            ])
            .output(
                RepresentationKind::Points,
                "points : what the VLM says, camera frame",
            )
            .format(json!([{"x": "float", "y": "float", "z": "float"}, "..."]))
            .summary("Asks the host's VLM where each object is.")
    }

    fn open(_config: &serde_json::Value) -> Result<Self, PluginError> {
        Ok(VlmTool)
    }

    fn extract(&self, request: &Request<'_>, host: &Host<'_>) -> Result<Extraction, PluginError> {
        let prompt = format!(
            "where is {}?",
            request.objects().collect::<Vec<_>>().join(", ")
        );
        let answer = host.complete(&CompletionRequest {
            prompt,
            ..Default::default()
        })?;
        Err(PluginError::internal(format!("cannot parse {answer}")))
    }
}

#[test]
fn a_vlm_tool_is_skipped_not_failed_without_a_vlm() {
    let report = check_plugin::<VlmTool>(&json!({}));
    assert!(report.passed(), "{}", text(&report));
    let output = report.check("output").expect("output");
    assert_eq!(output.status, Status::Skip, "{}", text(&report));
    assert!(output.reason.contains("needs a VLM"), "{}", text(&report));
    assert_eq!(status(&report, "absent object"), Status::Skip);
    // Refused by the export shim before the VLM is asked:
    assert_eq!(status(&report, "no objects"), Status::Pass);
    assert_eq!(status(&report, "empty frame"), Status::Pass);
    assert_eq!(status(&report, "no depth"), Status::Skip, "no depth input");
    assert!(
        report.tool == "VlmPoints"
            && report
                .library
                .display()
                .to_string()
                .starts_with("in-process:")
    );
}

/// Knows one object model, `cube_5cm`, and rejects config keys it does not know.
struct ModelTool;

impl Plugin for ModelTool {
    fn manifest() -> Manifest {
        Manifest::new("CubePose", "0.1.0")
            .inputs(&[InputKind::DepthImage, InputKind::PredefinedObjectId])
            .output(
                RepresentationKind::Pose,
                "pose : camera_from_object of the model",
            )
            .format(json!({"type": "float", "shape": [4, 4]}))
            .summary("Places the model at the point under the image centre.")
    }

    fn open(config: &serde_json::Value) -> Result<Self, PluginError> {
        match config.as_object().and_then(|m| m.keys().next()) {
            Some(key) => Err(PluginError::bad_input(format!(
                "unknown config key '{key}'"
            ))),
            None => Ok(ModelTool),
        }
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let mut result = Extraction::new();
        for id in request.objects() {
            if id != "cube_5cm" {
                return Err(PluginError::bad_input(format!("no model named '{id}'")));
            }
            let p = request
                .point_at(request.width / 2, request.height / 2)
                .ok_or_else(|| PluginError::not_found(id, "no depth at the image centre"))?;
            let mut matrix = IDENTITY;
            (matrix[3], matrix[7], matrix[11]) = (p.x, p.y, p.z);
            result = result.with(id, Representation::Pose(Pose { matrix }));
        }
        Ok(result)
    }
}

#[test]
fn a_model_id_tool_is_skipped_without_ids_for_the_fixture() {
    let report = check_plugin::<ModelTool>(&json!({}));
    let output = report.check("output").expect("output");
    assert_eq!(output.status, Status::Skip, "{}", text(&report));
    assert!(output.reason.contains(OPTIONS_KEY), "{}", text(&report));
    assert!(report.passed(), "{}", text(&report));
}

#[test]
fn kit_options_name_the_fixture_objects_and_are_not_passed_to_the_tool() {
    let config = json!({ OPTIONS_KEY: { "objects": ["cube_5cm"] } });
    let report = check_plugin::<ModelTool>(&config);
    assert!(
        report.checks.iter().all(|c| c.status == Status::Pass),
        "{}",
        text(&report)
    );
    let bad = check_plugin::<ModelTool>(&json!({ OPTIONS_KEY: { "objects": "cube_5cm" } }));
    assert_eq!(status(&bad, "opens"), Status::Fail, "{}", text(&bad));
}

/// The eight corners of each object's camera-aligned bounding box: a fixed-length format.
/// `CORNERS` is how many it answers (a broken variant answers seven).
struct BoxCorners<const CORNERS: usize>;

impl<const CORNERS: usize> Plugin for BoxCorners<CORNERS> {
    fn manifest() -> Manifest {
        let xyz = json!({"x": "float", "y": "float", "z": "float"});
        Manifest::new("BoxCorners", "0.1.0")
            .inputs(&[
                InputKind::RgbImage,
                InputKind::DepthImage,
                InputKind::ObjectList,
            ])
            .output(
                RepresentationKind::Points,
                "box_corners : the 8 corners of each object's camera-aligned box, camera frame",
            )
            .format(serde_json::Value::Array(vec![xyz; 8]))
            .summary("Red or green pixels by dominant channel; min and max of their points.")
    }

    fn open(_config: &serde_json::Value) -> Result<Self, PluginError> {
        Ok(BoxCorners)
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let mut result = Extraction::new();
        for object in request.objects() {
            let red = object.contains("red");
            if !red && !object.contains("green") {
                return Err(PluginError::not_found(object, "neither red nor green"));
            }
            let mut points = Vec::new();
            for v in 0..request.height {
                for u in 0..request.width {
                    let [r, g, b] = request.rgb_at(u, v).map(i32::from);
                    let hit = if red {
                        r > 120 && r > 2 * g && r > 2 * b
                    } else {
                        g > 90 && g > r + 40 && g > b + 40
                    };
                    points.extend(hit.then(|| request.point_at(u, v)).flatten());
                }
            }
            if points.len() < 30 {
                return Err(PluginError::not_found(object, "too few pixels with depth"));
            }
            let lo = |f: fn(&trex_plugin_api::Point3) -> f64| {
                points.iter().map(f).fold(f64::MAX, f64::min)
            };
            let hi = |f: fn(&trex_plugin_api::Point3) -> f64| {
                points.iter().map(f).fold(f64::MIN, f64::max)
            };
            let (x, y, z) = (
                [lo(|p| p.x), hi(|p| p.x)],
                [lo(|p| p.y), hi(|p| p.y)],
                [lo(|p| p.z), hi(|p| p.z)],
            );
            let corners: Vec<_> = (0..8)
                .map(|i| trex_plugin_api::Point3::new(x[i & 1], y[(i >> 1) & 1], z[i >> 2]))
                .take(CORNERS)
                .collect();
            result = result.with(object, Representation::Points(corners.into()));
        }
        Ok(result)
    }
}

#[test]
fn a_fixed_length_format_is_valid_and_an_answer_of_another_length_fails_output() {
    let report = check_plugin::<BoxCorners<8>>(&json!({}));
    assert!(
        report.checks.iter().all(|c| c.status == Status::Pass),
        "{}",
        text(&report)
    );
    let short = check_plugin::<BoxCorners<7>>(&json!({}));
    assert_eq!(status(&short, "manifest"), Status::Pass, "{}", text(&short));
    let output = short.check("output").expect("output");
    assert_eq!(output.status, Status::Fail, "{}", text(&short));
    assert!(
        output.reason.contains("expected 8 elements, found 7"),
        "{}",
        text(&short)
    );
}

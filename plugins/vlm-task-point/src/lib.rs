//! # VLMTaskPointExtractor
//!
//! The paper's VLM point tool: "prompt the VLM to generate extraction code that invokes
//! multiple basic vision tools based on image and instruction". Here the code is a
//! [vision script](trex_vision_script) — sandboxed Rhai over colour, HSV, RGB-distance, depth
//! and height masks, mask algebra and morphology, connected components and blob geometry, in
//! pixel space — and the tool:
//!
//! 1. asks the host's VLM (the frame's image attached, a strict JSON schema
//!    `{"reasoning", "script"}`) with the language reference, the instruction and the object
//!    list, for a script whose result maps each object to its task-relevant pixels
//!    `[[u, v], …]` (or `()` when it is not in the image);
//! 2. runs the script in the sandbox (operation, depth, size and pixel-work limits; no file,
//!    network or environment access — a call to `open` or `read_file` does not compile);
//! 3. on any problem — the script does not compile, fails, hits a limit, returns the wrong
//!    shape, omits an object, or picks a pixel without depth — sends **one** repair request
//!    (`max_repairs`) with the script and the error;
//! 4. back-projects each pixel with the median depth of the 5×5 window around it
//!    (`depth_window_px`), camera frame: one point set per object.
//!
//! An object the script gives `()` for is `not found`, as is one it still omits or places
//! without depth after the repair; any other answer that is never usable is an `internal`
//! error naming the tool and what was wrong. A frame without depth is refused before the VLM
//! is asked. Without a VLM in the host the error says so (it contains "VLM").

use serde_json::Value;
use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Representation, RepresentationKind,
    Request, export_plugin,
};
use trex_vision_script::ScriptFrame;
use trex_vision_script::pixels::PixelError;
use trex_vision_script::shapes::{self, PerObject, Pixel, ShapeError};
use trex_vision_script::tool::{self, ScriptKind, ScriptTool};

/// The registry name.
pub const NAME: &str = "VLMTaskPointExtractor";

/// The tool, opened with its config: the shared vision-script tool (sandbox limits, repairs,
/// depth window, token limit) with [`Points`] as its result kind.
#[derive(Debug)]
pub struct VlmTaskPoint {
    tool: ScriptTool,
}

/// Pixels per object, back-projected to points.
pub struct Points;

impl ScriptKind for Points {
    type Pixels = Vec<Pixel>;

    const WHAT: &'static str = "the task-relevant points of each object";

    const RESULT_DOC: &'static str = r#"The script's last expression is a map from each object's name, exactly as listed, to an array of its task-relevant pixels `[[u, v], …]`: one to a few per object — where to grasp it, the centre of the face to put something on, the tip or edge to touch — on the object's surface, or `()` for an object that is not in the image. A single `[u, v]` is one point. For example, for the objects "red block" and "mug":

```rhai
let red = components(color_mask("red"));
let mugs = components(open_mask(color_mask("white"), 2));
#{
    "red block": if red.is_empty() { () } else { [centroid(top_face(red[0]))] },
    "mug": if mugs.is_empty() { () } else { [extreme_point(mugs[0], "top"), centroid(mugs[0])] },
}
```"#;

    fn read(value: &Value, objects: &[String]) -> Result<PerObject<Vec<Pixel>>, ShapeError> {
        shapes::points(value, objects)
    }

    fn project(
        frame: &ScriptFrame,
        pixels: &Vec<Pixel>,
        half_px: u32,
    ) -> Result<Representation, PixelError> {
        tool::project_points(frame, pixels, half_px)
    }
}

impl Plugin for VlmTaskPoint {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            // The paper lists rgb_image and instruction; depth is what turns the script's
            // pixels into points, and the object list names the result's entries.
            .inputs(&[
                InputKind::RgbImage,
                InputKind::DepthImage,
                InputKind::Instruction,
                InputKind::ObjectList,
            ])
            .output(
                RepresentationKind::Points,
                "task_relevant_points : the points of each object in object_list that the instruction needs (grasp point, face centre, tip), chosen by the VLM, camera frame",
            )
            .format(serde_json::json!([{"x": "float", "y": "float", "z": "float"}, "..."]))
            .summary(
                "Prompts the VLM (image, instruction, objects) to write a sandboxed vision script \
                 composing basic operators — colour/HSV/depth/height masks, mask algebra, \
                 morphology, connected components, blob centroid/extremes/axis, top face — that \
                 returns each object's task-relevant pixels; runs it under operation, size and \
                 pixel-work limits (one repair round with the error), and back-projects the \
                 pixels with the median depth of a 5x5 window.",
            )
            // The paper's measurement (a hosted VLM's latency dominates); the script and the
            // back-projection take 2–9 ms of it for 1–3 objects on 640×480 (release, 2 shared
            // cores; the seconds are the VLM's) (`cargo bench -p trex-vlm-task-point`).
            .prior_s(4.1)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        Ok(VlmTaskPoint {
            tool: ScriptTool::from_config(NAME, config)?,
        })
    }

    fn extract(&self, request: &Request<'_>, host: &Host<'_>) -> Result<Extraction, PluginError> {
        self.tool.extract::<Points>(request, host)
    }
}

export_plugin!(VlmTaskPoint);

impl VlmTaskPoint {
    /// The settings the tool runs with.
    pub fn settings(&self) -> &ScriptTool {
        &self.tool
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use trex_plugin_api::ErrorKind;

    #[test]
    fn the_manifest_is_valid() {
        assert_eq!(VlmTaskPoint::manifest().problems(), Vec::<String>::new());
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({"max_repairs": 9}), "'max_repairs'"),
            (json!({"max_operations": 5}), "'max_operations'"),
            (json!({"depth_window_px": -1}), "'depth_window_px'"),
            (json!({"repairs": 1}), "'repairs'"),
        ] {
            let e = VlmTaskPoint::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput);
            assert!(e.message.contains(key), "{e} should name {key}");
        }
        let tool =
            VlmTaskPoint::open(&json!({"max_repairs": 0, "max_operations": 5000})).expect("opens");
        assert_eq!(tool.settings().max_repairs, 0);
        assert_eq!(tool.settings().sandbox.limits().max_operations, 5000);
    }
}

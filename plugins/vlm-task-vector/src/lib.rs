//! # VLMTaskVectorExtractor
//!
//! The paper's VLM vector tool: "prompt the VLM to generate extraction code for ordered point
//! pairs that represent task-relevant vectors" — an object's axis, the direction from a
//! handle to a head, a motion path. As [`VLMTaskPointExtractor`]'s sibling it shares the
//! [vision script](trex_vision_script) sandbox and dialogue, and differs in the result:
//!
//! 1. the VLM (the frame's image attached, strict schema `{"reasoning", "script"}`) writes a
//!    script whose result maps each object to its vector `[[u0, v0], [u1, v1]]` (start pixel,
//!    end pixel), an array of such vectors, or `()` when the object is not in the image;
//! 2. the script runs in the sandbox (operation, depth, size and pixel-work limits; no file,
//!    network or environment access);
//! 3. any problem — compile or run-time error, limit, wrong shape, a zero-length vector, an
//!    omitted object, an end without depth — gets **one** repair request with the script and
//!    the error (`max_repairs`);
//! 4. both ends of every vector are back-projected with the median depth of the 5×5 window
//!    around them (`depth_window_px`): camera-frame start → end points.
//!
//! Errors are as for the point tool: `()` or an object still omitted (or placed without
//! depth) after the repair is `not found`; an answer never usable is `internal`, naming the
//! tool and the problem; a frame without depth is refused before the VLM is asked; without a
//! VLM in the host the error says so.
//!
//! [`VLMTaskPointExtractor`]: https://docs.rs/trex-vlm-task-point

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
pub const NAME: &str = "VLMTaskVectorExtractor";

/// The tool, opened with its config: the shared vision-script tool (sandbox limits, repairs,
/// depth window, token limit) with [`Vectors`] as its result kind.
#[derive(Debug)]
pub struct VlmTaskVector {
    tool: ScriptTool,
}

/// Start and end pixels per vector, back-projected to camera-frame vectors.
pub struct Vectors;

impl ScriptKind for Vectors {
    type Pixels = Vec<[Pixel; 2]>;

    const WHAT: &'static str = "the task-relevant vectors of each object (ordered start → end point pairs: an axis, a direction, a motion)";

    const RESULT_DOC: &'static str = r#"The script's last expression is a map from each object's name, exactly as listed, to its vector `[[u0, v0], [u1, v1]]` — the start pixel, then the end pixel; the 3D vector runs from the start's 3D point to the end's — or an array of such vectors, or `()` for an object that is not in the image. Both ends must be on surfaces with depth, and apart. Mind the direction: `principal_axis` points right in the image (down if vertical); `.reverse()` flips a vector. For example, for the objects "hammer" (a yellow handle with a grey head) and "red block":

```rhai
let handle = components(color_mask("yellow"));
let head = components(color_mask("grey"));
let red = components(color_mask("red"));
#{
    // From the handle's far end through the head: the way the hammer points.
    "hammer": if handle.is_empty() || head.is_empty() { () } else {
        let c = centroid(nearest(head, centroid(handle[0])));
        let axis = principal_axis(handle[0]);
        if distance_px(axis[0], c) < distance_px(axis[1], c) { axis.reverse(); }
        [axis[0], c]
    },
    // The top face's long axis.
    "red block": if red.is_empty() { () } else { principal_axis(top_face(red[0])) },
}
```"#;

    fn read(value: &Value, objects: &[String]) -> Result<PerObject<Self::Pixels>, ShapeError> {
        shapes::vectors(value, objects)
    }

    fn project(
        frame: &ScriptFrame,
        pairs: &Self::Pixels,
        half_px: u32,
    ) -> Result<Representation, PixelError> {
        tool::project_vectors(frame, pairs, half_px)
    }
}

impl Plugin for VlmTaskVector {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            // The paper lists rgb_image and instruction; depth turns the script's pixels into
            // points, and the object list names the result's entries.
            .inputs(&[
                InputKind::RgbImage,
                InputKind::DepthImage,
                InputKind::Instruction,
                InputKind::ObjectList,
            ])
            .output(
                RepresentationKind::Vectors,
                "task_relevant_vectors : ordered start→end point pairs of each object in object_list that the instruction needs (an axis, a pointing direction, a motion), chosen by the VLM, camera frame",
            )
            .format(serde_json::json!([{
                "start_point": {"x": "float", "y": "float", "z": "float"},
                "end_point": {"x": "float", "y": "float", "z": "float"}
            }, "..."]))
            .summary(
                "Prompts the VLM (image, instruction, objects) to write a sandboxed vision script \
                 composing basic operators — colour/HSV/depth/height masks, mask algebra, \
                 morphology, connected components, blob axis/extremes/centroid, top face — that \
                 returns each object's start and end pixels; runs it under operation, size and \
                 pixel-work limits (one repair round with the error), and back-projects both \
                 ends with the median depth of a 5x5 window.",
            )
            // The paper's measurement (a hosted VLM's latency dominates); the script and the
            // back-projection take 2–9 ms of it for 1–3 objects on 640×480 (release, 2 shared
            // cores; the seconds are the VLM's) (`cargo bench -p trex-vlm-task-vector`).
            .prior_s(4.0)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        Ok(VlmTaskVector {
            tool: ScriptTool::from_config(NAME, config)?,
        })
    }

    fn extract(&self, request: &Request<'_>, host: &Host<'_>) -> Result<Extraction, PluginError> {
        self.tool.extract::<Vectors>(request, host)
    }
}

export_plugin!(VlmTaskVector);

impl VlmTaskVector {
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
        assert_eq!(VlmTaskVector::manifest().problems(), Vec::<String>::new());
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({"max_repairs": -1}), "'max_repairs'"),
            (json!({"max_pixel_work": 10}), "'max_pixel_work'"),
            (json!({"max_tokens": "many"}), "'max_tokens'"),
            (json!({"orient": "up"}), "'orient'"),
        ] {
            let e = VlmTaskVector::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput);
            assert!(e.message.contains(key), "{e} should name {key}");
        }
    }
}

//! What the script-writing tools (`VLMTaskPointExtractor`, `VLMTaskVectorExtractor`) share:
//! their config, the prompt, and one extraction — ask the VLM for a script, run it in the
//! sandbox, read its result, back-project its pixels — with one repair on any problem.

use crate::frame::ScriptFrame;
use crate::pixels::{self, DEFAULT_DEPTH_WINDOW_PX, PixelError};
use crate::sandbox::{Limits, Sandbox};
use crate::shapes::{Located, PerObject, ShapeError};
use crate::vlm::{Dialogue, Problem, script_answer, script_schema};
use serde_json::Value;
use std::sync::Arc;
use trex_plugin_api::{Extraction, Host, LogLevel, PluginError, Representation, Request};
use trex_vision::config::Config;

/// The config keys every script tool reads.
pub const SCRIPT_TOOL_KEYS: &[&str] = &[
    "max_repairs",
    "max_operations",
    "max_pixel_work",
    "depth_window_px",
    "max_tokens",
];

/// One repair: a VLM usually fixes a script from its error message at once, and each round
/// costs a VLM call (seconds).
pub const DEFAULT_MAX_REPAIRS: u64 = 1;
/// A script and a sentence of reasoning fit easily.
pub const DEFAULT_MAX_TOKENS: u64 = 2000;

/// What a script tool asks for and how it turns pixels into a representation.
pub trait ScriptKind {
    /// One object's pixels, as the result holds them.
    type Pixels;
    /// What to find, for the prompt: "the task-relevant points of each object".
    const WHAT: &'static str;
    /// The result's shape, for the prompt (markdown).
    const RESULT_DOC: &'static str;
    /// Reads the script's result per asked object.
    fn read(value: &Value, objects: &[String]) -> Result<PerObject<Self::Pixels>, ShapeError>;
    /// The representation of one object's pixels.
    fn project(
        frame: &ScriptFrame,
        pixels: &Self::Pixels,
        half_px: u32,
    ) -> Result<Representation, PixelError>;
}

/// A script tool's settings, from its `[config]`.
#[derive(Clone, Debug)]
pub struct ScriptTool {
    /// The registry name, for messages.
    pub name: &'static str,
    /// Runs the scripts, with the configured operation and pixel-work limits.
    pub sandbox: Sandbox,
    /// Repair requests after the first answer (`max_repairs`, 0–5).
    pub max_repairs: u32,
    /// Half the side of the depth window a pixel is back-projected with, in pixels
    /// (`depth_window_px`, 0–10; 2 is the 5×5 window).
    pub depth_window_px: u32,
    /// Each completion's token limit (`max_tokens`).
    pub max_tokens: u32,
}

impl ScriptTool {
    /// Reads [`SCRIPT_TOOL_KEYS`]; errors name the key.
    pub fn from_config(name: &'static str, config: &Value) -> Result<ScriptTool, PluginError> {
        let config = Config::new(config, SCRIPT_TOOL_KEYS)?;
        let defaults = Limits::default();
        let limits = Limits {
            max_operations: config.integer(
                "max_operations",
                defaults.max_operations,
                1_000,
                100_000_000,
            )?,
            max_pixel_work: config.integer(
                "max_pixel_work",
                defaults.max_pixel_work,
                100_000,
                10_000_000_000,
            )?,
            ..defaults
        };
        Ok(ScriptTool {
            name,
            sandbox: Sandbox::new(limits),
            max_repairs: config.integer("max_repairs", DEFAULT_MAX_REPAIRS, 0, 5)? as u32,
            depth_window_px: config.integer(
                "depth_window_px",
                u64::from(DEFAULT_DEPTH_WINDOW_PX),
                0,
                10,
            )? as u32,
            max_tokens: config.integer("max_tokens", DEFAULT_MAX_TOKENS, 100, 100_000)? as u32,
        })
    }

    /// The system message: the role and the whole language reference.
    pub fn system_prompt(&self) -> String {
        format!(
            "You are the vision module of a robot arm. You are shown one RGB image of an RGB-D \
             camera, an instruction and a list of objects. You write a short script in the \
             vision-script language documented below; it runs on the image and its depth, and \
             the pixels it returns become 3D points through the depth. Look at the image and \
             choose the operators, colours and thresholds from what you see. Answer with a JSON \
             object {{\"reasoning\": \"…\", \"script\": \"…\"}}: first one or two sentences on \
             what you see and how the script finds it, then the script.\n\n{}",
            crate::PRELUDE
        )
    }

    /// The user message: the instruction, the objects and the result wanted.
    pub fn prompt<K: ScriptKind>(&self, frame: &ScriptFrame) -> String {
        let objects: Vec<String> = frame.objects.iter().map(|o| format!("\"{o}\"")).collect();
        let region = if frame.search_region == frame.image() {
            String::new()
        } else {
            let r = frame.search_region;
            format!(
                " The objects are expected within pixels u {}..{}, v {}..{} (the masks cover \
                 only that region).",
                r.x,
                r.x + r.width,
                r.y,
                r.y + r.height
            )
        };
        format!(
            "# Task\n\nInstruction: {instruction}\n\nObjects (the keys of the script's result): \
             {objects}\n\nThe image is {w}x{h} pixels.{region}\n\nWrite a vision script that \
             finds {what}, as the instruction needs them.\n\n# The result\n\n{doc}",
            instruction = frame.instruction.trim(),
            objects = objects.join(", "),
            w = frame.width,
            h = frame.height,
            what = K::WHAT,
            doc = K::RESULT_DOC,
        )
    }

    /// One extraction: the dialogue, the script, the representations.
    pub fn extract<K: ScriptKind>(
        &self,
        request: &Request<'_>,
        host: &Host<'_>,
    ) -> Result<Extraction, PluginError> {
        let frame = Arc::new(ScriptFrame::from_request(request)?);
        if !frame.has_depth() {
            return Err(PluginError::bad_input(format!(
                "the frame has no depth readings in the search region: {} turns the script's \
                 pixels into 3D points with depth",
                self.name
            )));
        }
        let dialogue = Dialogue {
            tool: self.name,
            system: self.system_prompt(),
            schema: script_schema(),
            max_tokens: self.max_tokens,
            max_repairs: self.max_repairs,
        };
        let prompt = self.prompt::<K>(&frame);
        let answered = dialogue.run(host, &prompt, |answer| {
            self.attempt::<K>(&frame, answer, host)
        })?;
        let mut result = Extraction::new();
        for (object, located) in answered.value {
            match located {
                Located::Found(representation) => result.push(&object, representation, None),
                // Missing; the objects the script found are still answered.
                Located::NotVisible => result.push_missing(
                    &object,
                    format!(
                        "{}: the VLM's script found no '{object}' in the image (it gave () for \
                         it)",
                        self.name
                    ),
                ),
            }
        }
        Ok(result)
    }

    /// One answer: its script run and read, or what was wrong.
    fn attempt<K: ScriptKind>(
        &self,
        frame: &Arc<ScriptFrame>,
        answer: &str,
        host: &Host<'_>,
    ) -> Result<PerObject<Representation>, Problem> {
        let script = script_answer(answer)?;
        let run = self
            .sandbox
            .run(frame, &script)
            .map_err(|e| Problem::internal(e.to_string()).showing(&script))?;
        for line in &run.log {
            host.log(LogLevel::Debug, &format!("script: {line}"));
        }
        let at = |line: Option<usize>| line.map(|l| format!(" (line {l})")).unwrap_or_default();
        let located = K::read(&run.value, &frame.objects).map_err(|e| {
            let message = format!("the script's result{} {e}", at(run.result_line));
            match &e {
                ShapeError::Missing { missing, .. } => {
                    Problem::not_found(&missing[0], message).showing(&script)
                }
                ShapeError::Shape(_) => Problem::internal(message).showing(&script),
            }
        })?;
        located
            .into_iter()
            .map(|(object, l)| match l {
                Located::NotVisible => Ok((object, Located::NotVisible)),
                Located::Found(pixels) => K::project(frame, &pixels, self.depth_window_px)
                    .map(|r| (object.clone(), Located::Found(r)))
                    .map_err(|e| {
                        let message = format!("the script's result for \"{object}\": {e}");
                        match e {
                            PixelError::NoDepth { .. } => Problem::not_found(&object, message),
                            PixelError::Outside { .. } => Problem::internal(message),
                        }
                        .showing(&script)
                    }),
            })
            .collect()
    }
}

/// Back-projects every pixel, for a points tool.
pub fn project_points(
    frame: &ScriptFrame,
    pixels: &[crate::shapes::Pixel],
    half_px: u32,
) -> Result<Representation, PixelError> {
    pixels
        .iter()
        .map(|p| pixels::back_project(frame, *p, half_px))
        .collect::<Result<Vec<_>, _>>()
        .map(|points| Representation::Points(points.into()))
}

/// Back-projects both ends of every pixel pair, for a vectors tool.
pub fn project_vectors(
    frame: &ScriptFrame,
    pairs: &[[crate::shapes::Pixel; 2]],
    half_px: u32,
) -> Result<Representation, PixelError> {
    pairs
        .iter()
        .map(|[s, e]| {
            Ok(trex_plugin_api::Vector3 {
                start: pixels::back_project(frame, *s, half_px)?,
                end: pixels::back_project(frame, *e, half_px)?,
            })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(|vectors| Representation::Vectors(vectors.into()))
}

//! Where a run's plan comes from: a plan in hand (a file, a bundled task's), or the Chain of
//! Grounding asking a VLM on the frame. `plan`, `run` and `bench` use this one planner.
//!
//! Plans are validated against the live registry the same way whatever wrote them: the tools
//! exist, their inputs can be supplied, the code compiles and reads only what the tools give
//! ([`trex_cog::validate()`]).

use crate::registry::Registry;
use crate::services::frame_png;
use std::sync::Arc;
use trex_cog::{
    Capabilities, Catalogue, CatalogueTool, Cog, CogError, Options, PlanProblem, PngImage, Prompts,
    Transcript, VlmClient,
};
use trex_constraints::Engine;
use trex_frame::Frame;
use trex_plan::Plan;

/// Why no plan came out.
#[derive(Debug, thiserror::Error)]
pub enum PlanningError {
    /// A plan in hand does not fit the registry or the frame (bad input).
    #[error("{origin}: {} problem(s):\n{}", problems.len(), list(problems))]
    Invalid {
        /// Where the plan came from (its file, or a bundled task).
        origin: String,
        /// What is wrong, each naming its stage and field.
        problems: Vec<PlanProblem>,
    },
    /// The CoG found no valid plan (the VLM failed, or its plans stayed invalid).
    #[error("the CoG found no plan: {0}")]
    Cog(#[from] CogError),
    /// The frame could not be shown to the VLM.
    #[error("cannot encode the frame as PNG for the VLM: {0}")]
    Image(#[from] image::ImageError),
}

impl PlanningError {
    /// True when the plan given was at fault, not the VLM or the machine.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, PlanningError::Invalid { .. })
    }
}

fn list(problems: &[PlanProblem]) -> String {
    problems
        .iter()
        .map(|p| format!("  {p}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A plan, or why there is none, and the planning's transcript, when the planner keeps one.
pub struct Planned {
    /// The plan.
    pub plan: Result<Plan, PlanningError>,
    /// The record of the planning.
    pub transcript: Option<TranscriptText>,
}

/// A transcript as written to disk: its JSON with the API key already redacted, so that no
/// later writer can leak it, and what a summary line says of it.
#[derive(Debug, Clone)]
pub struct TranscriptText {
    /// Pretty JSON.
    pub json: String,
    /// `single`, `staged`, `no-cog` or `plan-file`.
    pub mode: String,
    /// VLM calls made.
    pub calls: usize,
}

impl TranscriptText {
    /// `transcript` as JSON, passed through `redact` as a whole.
    pub fn new(transcript: &Transcript, redact: &dyn Fn(&str) -> String) -> TranscriptText {
        TranscriptText {
            json: transcript.to_json_string(redact),
            mode: transcript.mode.clone(),
            calls: transcript.calls.len(),
        }
    }
}

/// Something that plans for a frame.
pub trait Planner {
    /// A plan for `frame`.
    fn plan(&self, frame: &Frame) -> Planned;
}

/// A plan in hand is its own planner: the same plan for every frame.
impl Planner for Plan {
    fn plan(&self, _: &Frame) -> Planned {
        Planned {
            plan: Ok(self.clone()),
            transcript: None,
        }
    }
}

/// The CoG with a VLM: every frame is planned afresh.
pub struct CogPlanner<'a> {
    /// The registry the plan's tools come from (shown to the VLM with measured times).
    pub registry: &'a Registry,
    /// The VLM that plans.
    pub vlm: Arc<VlmClient>,
    /// The prompt set ([`Prompts::builtin`] unless a directory is given).
    pub prompts: Prompts,
    /// Mode, repairs, λ.
    pub options: Options,
    /// The task as said.
    pub instruction: String,
}

impl Planner for CogPlanner<'_> {
    fn plan(&self, frame: &Frame) -> Planned {
        let (plan, transcript) = self.plan_recorded(frame);
        Planned {
            plan,
            transcript: Some(transcript),
        }
    }
}

impl CogPlanner<'_> {
    /// Plans for `frame`; the transcript records every call, also when planning fails.
    pub fn plan_recorded(&self, frame: &Frame) -> (Result<Plan, PlanningError>, TranscriptText) {
        let mut transcript = Transcript::default();
        let plan = self.plan_into(frame, &mut transcript);
        (
            plan,
            TranscriptText::new(&transcript, &|t| self.vlm.redact(t)),
        )
    }

    fn plan_into(&self, frame: &Frame, transcript: &mut Transcript) -> Result<Plan, PlanningError> {
        let png = frame_png(frame)?;
        let task = trex_cog::Task {
            instruction: self.instruction.clone(),
            image: PngImage::from_png_bytes(&png),
            capabilities: capabilities(frame, &self.instruction),
        };
        let catalogue = catalogue(self.registry);
        let engine = Engine::default();
        let cog = Cog {
            vlm: self.vlm.as_ref(),
            prompts: &self.prompts,
            catalogue: &catalogue,
            engine: &engine,
        };
        Ok(cog.plan(&task, &self.options, transcript)?)
    }
}

/// Checks a plan in hand against the registry and what `frame` supplies, as the CoG checks
/// the VLM's plans; the transcript records the check (mode `plan-file`).
pub fn check_plan(
    registry: &Registry,
    plan: &Plan,
    origin: &str,
    frame: &Frame,
    instruction: &str,
) -> (Result<(), PlanningError>, TranscriptText) {
    let mut transcript = Transcript::default();
    let problems = trex_cog::check_plan(
        plan,
        &catalogue(registry),
        &capabilities(frame, instruction),
        &Engine::default(),
        &mut transcript,
    );
    let result = if problems.is_empty() {
        Ok(())
    } else {
        Err(PlanningError::Invalid {
            origin: origin.to_string(),
            problems,
        })
    };
    (result, TranscriptText::new(&transcript, &|t| t.to_string()))
}

fn capabilities(frame: &Frame, instruction: &str) -> Capabilities {
    Capabilities::frame(frame.width, frame.height, instruction)
}

/// The live registry as the CoG validates against it and shows it to the VLM.
pub fn catalogue(registry: &Registry) -> Catalogue {
    let tools = registry
        .tools
        .iter()
        .map(|t| CatalogueTool {
            name: t.name().to_string(),
            inputs: t.manifest.inputs.iter().map(|i| i.to_string()).collect(),
            output_kind: t.manifest.output_kind.to_string(),
            point_names: t
                .manifest
                .point_names
                .iter()
                .map(|n| n.to_string())
                .collect(),
        })
        .collect();
    Catalogue::new(tools, registry.to_json())
}

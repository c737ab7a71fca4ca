//! Chain of Grounding (CoG) for trex: an instruction and one RGB-D frame become a validated
//! `plan.json` (ARCHITECTURE.md, "Plan").
//!
//! * [`client`] — an OpenAI-compatible Chat Completions client: image parts, strict JSON
//!   schemas, timeouts, retries, and an API key that never prints.
//! * [`schema`] — the answer types and schemas of the four phases, the single-call answer and
//!   the plan; JSON extraction from free text.
//! * [`prompts`] — versioned prompt templates with placeholders.
//! * [`phases`] — the planner: `single`, `staged` and `--no-cog`.
//! * [`catalogue`], [`validate`](mod@validate) — the live registry and the checks every plan passes.
//! * [`repair`] — the bounded repair loop's pieces.
//! * [`transcript`] — the record of a run, written beside the plan.
//!
//! ```no_run
//! use trex_cog::{Capabilities, Catalogue, Cog, Options, PngImage, Prompts, Task, Transcript,
//!                VlmClient, VlmConfig};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let client = VlmClient::new(VlmConfig::new("http://localhost:11434/v1", "qwen2.5vl"))?;
//! let prompts = Prompts::builtin();
//! let catalogue = Catalogue::new(vec![], serde_json::json!({"tool_registry": []}));
//! let engine = trex_constraints::Engine::default();
//! let cog = Cog { vlm: &client, prompts: &prompts, catalogue: &catalogue, engine: &engine };
//! let task = Task {
//!     instruction: "put the red block on the green block".into(),
//!     image: PngImage::from_png_bytes(&std::fs::read("frame/rgb.png")?),
//!     capabilities: Capabilities::frame(640, 480, "put the red block on the green block"),
//! };
//! let mut transcript = Transcript::default();
//! let plan = cog.plan(&task, &Options::default(), &mut transcript)?;
//! # let _ = plan; Ok(()) }
//! ```

pub mod catalogue;
pub mod client;
pub mod phases;
pub mod prompts;
pub mod repair;
pub mod schema;
#[cfg(feature = "fake-server")]
pub mod testing;
pub mod transcript;
pub mod validate;

pub use catalogue::{Capabilities, Catalogue, CatalogueTool, Unsupplied};
pub use client::{
    AnswerSchema, ApiKey, ChatAnswer, ChatRequest, Message, PngImage, RetryPolicy, Role, Usage,
    Vlm, VlmClient, VlmConfig, VlmError,
};
pub use phases::{Cog, CogError, MAX_REPAIRS, Mode, Options, Task, check_plan};
pub use prompts::{PromptError, Prompts, Vars};
pub use transcript::Transcript;
pub use trex_plan::{Plan, PlanProblem};
pub use validate::validate;

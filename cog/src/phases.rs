//! The Chain of Grounding: an instruction and a frame become a validated plan.
//!
//! The four dependent phases of the paper (appendix "Details of CoG"): stage decomposition
//! with representation-agnostic hints (D), natural-language constraints with their objects
//! (C), a tool per object per stage from the registry, the simplest whose output is enough,
//! trading success against measured time with λ (S), and constraint code (E). `single` asks
//! for all four in one structured answer, in that order; `staged` makes four calls, each
//! phase's answer fed to the next. `--no-cog` is the paper's ablation: one simple prompt for
//! the plan. Whatever the mode, the plan is validated and repaired (see [`crate::repair`]).

use std::time::{Duration, Instant};

use serde::de::DeserializeOwned;
use serde_json::Value;
use trex_constraints::Engine;
use trex_plan::{Plan, PlanProblem};

use crate::catalogue::{Capabilities, Catalogue};
use crate::client::{AnswerSchema, ChatRequest, Message, PngImage, Vlm, VlmError};
use crate::prompts::{PromptError, Prompts, Vars};
use crate::repair::{self, Budget};
use crate::schema::{
    self, AnswerError, Code, Constraints, Decomposition, Phase, SingleAnswer, ToolSelection,
};
use crate::transcript::{Call, Transcript, Validation};
use crate::validate::validate;

/// How the four phases are asked for (`--mode`); ignored with [`Options::no_cog`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Mode {
    /// One call; the answer holds the four phases in order.
    #[default]
    Single,
    /// Four calls, one per phase.
    Staged,
}

impl Mode {
    /// The mode's name, as the command line and transcripts spell it: `"single"` or
    /// `"staged"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Single => "single",
            Mode::Staged => "staged",
        }
    }
}

/// How to plan; the default is one call, two repairs, a 600 s deadline and λ = 0.1.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// One call or four.
    pub mode: Mode,
    /// The ablation: one simple prompt, no phases.
    pub no_cog: bool,
    /// Repair calls allowed in all (`--repairs`), at most [`MAX_REPAIRS`]; a re-answer of
    /// an unreadable answer takes from the same budget.
    pub repairs: u32,
    /// Planning as a whole, every call, re-answer and repair included; each call is also
    /// bounded by the client's own deadline (`--plan-timeout`).
    pub deadline: Duration,
    /// The paper's λ, per second of measured extraction time (`--latency-weight`).
    pub latency_weight: f64,
    /// Each call's `max_tokens`; `None` leaves it to the server.
    pub max_tokens: Option<u32>,
    /// Each call's sampling temperature; `None` leaves it to the server.
    pub temperature: Option<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            mode: Mode::Single,
            no_cog: false,
            repairs: 2,
            deadline: Duration::from_secs(600),
            // A second of extraction weighs as much as a 10% lower chance of success: fast
            // tools win ties, but never over a tool whose output the task needs.
            latency_weight: 0.1,
            max_tokens: None,
            temperature: None,
        }
    }
}

/// The most repairs a plan may take: each is a full call to the model, and past a few the
/// answers stop improving.
pub const MAX_REPAIRS: u32 = 16;

/// What to plan for: the instruction, the frame's RGB image, and what the frame supplies.
#[derive(Clone, Debug)]
pub struct Task {
    /// The free-form instruction; the plan's `instruction` is set to it.
    pub instruction: String,
    /// The frame's RGB image, sent with every call.
    pub image: PngImage,
    /// What the frame and task can give a tool, for validation.
    pub capabilities: Capabilities,
}

/// Why planning produced no plan.
#[derive(Debug, thiserror::Error)]
pub enum CogError {
    /// A call to the model failed.
    #[error("{call}: {source}")]
    Vlm {
        /// The call's name in the transcript (`single`, `repair`, …).
        call: String,
        /// How it failed.
        source: VlmError,
    },
    /// The prompt set could not be loaded or lacks a template or value.
    #[error(transparent)]
    Prompt(#[from] PromptError),
    /// The model's answer could not be read, after every re-answer allowed.
    #[error("{call}: the answer could not be read, and no repairs are left: {error}")]
    Unparseable {
        /// The last call's name in the transcript.
        call: String,
        /// Why its answer could not be read.
        #[source]
        error: AnswerError,
    },
    /// The plan still has problems after every repair allowed.
    #[error("the plan still has {} problem(s) after {repairs} repair(s): {}", problems.len(), join(problems))]
    Invalid {
        /// The last candidate's problems.
        problems: Vec<PlanProblem>,
        /// Repairs (and re-answers) spent.
        repairs: u32,
    },
}

impl CogError {
    /// True when the user's setup is at fault (the VLM configuration, a prompt set missing a
    /// template); false for a runtime failure: the model unreachable or refusing, an answer
    /// that stayed unreadable or a plan that stayed invalid, a prompt file that could not be
    /// read.
    pub fn is_bad_input(&self) -> bool {
        match self {
            CogError::Vlm { source, .. } => source.is_bad_input(),
            CogError::Prompt(e) => e.is_bad_input(),
            CogError::Unparseable { .. } | CogError::Invalid { .. } => false,
        }
    }
}

fn join(problems: &[PlanProblem]) -> String {
    problems
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

/// The planner: a VLM, a prompt set, the live registry and the constraint engine.
pub struct Cog<'a> {
    /// The model every call goes to.
    pub vlm: &'a dyn Vlm,
    /// The prompt templates.
    pub prompts: &'a Prompts,
    /// The registered tools: shown in the prompt, and what plans are validated against.
    pub catalogue: &'a Catalogue,
    /// Compiles the plan's constraint code, to check it.
    pub engine: &'a Engine,
}

/// A plan the VLM proposed, with the JSON to show it if it needs repair.
struct Candidate {
    plan: Result<Plan, Vec<PlanProblem>>,
    json: String,
    after: String,
}

impl Cog<'_> {
    /// Plans `task`, recording every call in `transcript` (also when planning fails);
    /// `transcript` is replaced, not appended to.
    ///
    /// # Errors
    /// A [`CogError`]: a call failed, the prompts lack a template or value, an answer stayed
    /// unreadable or the plan stayed invalid once the repairs were spent.
    pub fn plan(
        &self,
        task: &Task,
        options: &Options,
        transcript: &mut Transcript,
    ) -> Result<Plan, CogError> {
        let mode = if options.no_cog {
            "no-cog"
        } else {
            options.mode.as_str()
        };
        *transcript = Transcript::new(mode, &task.instruction);
        transcript.model = Some(self.vlm.model().to_string());
        transcript.prompts = Some(self.prompts.version().to_string());
        let started = Instant::now();
        let result = self.run(task, options, transcript);
        transcript.total_s = started.elapsed().as_secs_f64();
        transcript.accepted = result.is_ok();
        transcript.failure = result.as_ref().err().map(ToString::to_string);
        result
    }

    fn run(
        &self,
        task: &Task,
        options: &Options,
        transcript: &mut Transcript,
    ) -> Result<Plan, CogError> {
        let vars = self.vars(task, options)?;
        let asker = Asker {
            cog: self,
            task,
            options,
            deadline: Instant::now() + options.deadline,
            system: Message::system(self.prompts.render("system.md", &vars)?),
            vars,
        };
        let mut budget = Budget::new(options.repairs.min(MAX_REPAIRS));
        let mut candidate = match (options.no_cog, options.mode) {
            (true, _) => asker.plan_call(
                "no-cog",
                "no-cog.md",
                &Vars::default(),
                &mut budget,
                transcript,
            )?,
            (false, Mode::Single) => asker.single(&mut budget, transcript)?,
            (false, Mode::Staged) => asker.staged(&mut budget, transcript)?,
        };
        loop {
            let problems = match &candidate.plan {
                Ok(plan) => validate(plan, self.catalogue, &task.capabilities, self.engine),
                Err(problems) => problems.clone(),
            };
            transcript.validations.push(Validation {
                after: candidate.after.clone(),
                problems: problems.iter().map(ToString::to_string).collect(),
            });
            if problems.is_empty()
                && let Ok(plan) = candidate.plan
            {
                return Ok(plan);
            }
            if !budget.take() {
                return Err(CogError::Invalid {
                    problems,
                    repairs: budget.used(),
                });
            }
            let extra = Vars::default()
                .with("plan", candidate.json.clone())
                .with("problems", repair::problems_text(&problems));
            candidate = asker.plan_call("repair", "repair.md", &extra, &mut budget, transcript)?;
        }
    }

    /// The placeholders every prompt of the run may use.
    fn vars(&self, task: &Task, options: &Options) -> Result<Vars, PromptError> {
        let registry = serde_json::to_string_pretty(&self.catalogue.registry_json)
            .unwrap_or_else(|_| self.catalogue.registry_json.to_string());
        let image_size = match task.capabilities.image_size {
            Some((w, h)) => format!("{w}×{h} pixels"),
            None => "unknown size".to_string(),
        };
        Ok(Vars::default()
            .with("instruction", task.instruction.clone())
            .with("registry_json", registry)
            .with("prelude_doc", Engine::prelude_doc())
            .with(
                "examples",
                self.prompts.render("examples.md", &Vars::default())?,
            )
            .with("latency_weight", format!("{}", options.latency_weight))
            .with("image_size", image_size))
    }
}

/// Makes the calls of one planning run.
struct Asker<'a> {
    cog: &'a Cog<'a>,
    task: &'a Task,
    options: &'a Options,
    /// When planning must be over (`Options::deadline` from the start).
    deadline: Instant,
    system: Message,
    vars: Vars,
}

impl Asker<'_> {
    fn single(
        &self,
        budget: &mut Budget,
        transcript: &mut Transcript,
    ) -> Result<Candidate, CogError> {
        let (answer, json): (SingleAnswer, Value) = self.ask(
            "single",
            "single.md",
            schema::single_schema(),
            &Vars::default(),
            budget,
            transcript,
        )?;
        let plan = schema::assemble(
            &self.task.instruction,
            &answer.phase1_decomposition,
            &answer.phase2_constraints,
            &answer.phase3_tools,
            &answer.phase4_code,
        );
        Ok(Candidate {
            plan,
            json: serde_json::to_string_pretty(&json).unwrap_or_default(),
            after: "single".into(),
        })
    }

    fn staged(
        &self,
        budget: &mut Budget,
        transcript: &mut Transcript,
    ) -> Result<Candidate, CogError> {
        let mut previous = serde_json::Map::new();
        let d: Decomposition =
            self.phase(Phase::Decomposition, &mut previous, budget, transcript)?;
        let c: Constraints = self.phase(Phase::Constraints, &mut previous, budget, transcript)?;
        let t: ToolSelection = self.phase(Phase::Tools, &mut previous, budget, transcript)?;
        let k: Code = self.phase(Phase::Code, &mut previous, budget, transcript)?;
        Ok(Candidate {
            plan: schema::assemble(&self.task.instruction, &d, &c, &t, &k),
            json: serde_json::to_string_pretty(&previous).unwrap_or_default(),
            after: Phase::Code.key().into(),
        })
    }

    /// One phase of the staged mode, shown the answers of the phases before it; its own
    /// answer joins them.
    fn phase<T: DeserializeOwned>(
        &self,
        phase: Phase,
        previous: &mut serde_json::Map<String, Value>,
        budget: &mut Budget,
        transcript: &mut Transcript,
    ) -> Result<T, CogError> {
        let extra = Vars::default().with(
            "previous",
            serde_json::to_string_pretty(previous).unwrap_or_default(),
        );
        let file = format!("{}.md", phase.key());
        let (answer, value) = self.ask(
            phase.key(),
            &file,
            phase.schema(),
            &extra,
            budget,
            transcript,
        )?;
        previous.insert(phase.field().into(), value);
        Ok(answer)
    }

    /// A call answered by a whole plan (`--no-cog`, repairs).
    fn plan_call(
        &self,
        name: &str,
        file: &str,
        extra: &Vars,
        budget: &mut Budget,
        transcript: &mut Transcript,
    ) -> Result<Candidate, CogError> {
        let (mut plan, _): (Plan, Value) =
            self.ask(name, file, schema::plan_schema(), extra, budget, transcript)?;
        // The plan is for the instruction given, whatever the model echoed back.
        plan.instruction = self.task.instruction.clone();
        let json = serde_json::to_string_pretty(&plan).unwrap_or_default();
        Ok(Candidate {
            plan: Ok(plan),
            json,
            after: name.to_string(),
        })
    }

    /// One call, and the re-answers it takes to get JSON of type `T`; the answer both typed
    /// and as the JSON it came as.
    fn ask<T: DeserializeOwned>(
        &self,
        name: &str,
        file: &str,
        schema: AnswerSchema,
        extra: &Vars,
        budget: &mut Budget,
        transcript: &mut Transcript,
    ) -> Result<(T, Value), CogError> {
        let vars = self.vars.clone().merged(extra);
        let user = Message::user(self.cog.prompts.render(file, &vars)?)
            .with_image(self.task.image.clone());
        let mut request = ChatRequest {
            messages: vec![self.system.clone(), user],
            schema: Some(schema),
            max_tokens: self.options.max_tokens,
            temperature: self.options.temperature,
            deadline: Some(self.deadline),
        };
        let mut call_name = name.to_string();
        loop {
            let mut call = Call::new(&call_name, &request);
            let answer = match self.cog.vlm.chat(&request) {
                Ok(answer) => answer,
                Err(source) => {
                    call.error = Some(source.to_string());
                    transcript.calls.push(call);
                    return Err(CogError::Vlm {
                        call: call_name,
                        source,
                    });
                }
            };
            call.answered(&answer);
            transcript.add_usage(answer.usage);
            match schema::parse_answer::<T>(&answer.text) {
                Ok(parsed) => {
                    transcript.calls.push(call);
                    return Ok(parsed);
                }
                Err(error) => {
                    call.parse_error = Some(error.to_string());
                    transcript.calls.push(call);
                    if !budget.take() {
                        return Err(CogError::Unparseable {
                            call: call_name,
                            error,
                        });
                    }
                    let follow_up = self.cog.prompts.render(
                        "reanswer.md",
                        &vars.clone().with("error", error.to_string()),
                    )?;
                    request = repair::reanswer(&request, &answer.text, follow_up);
                    call_name = format!("{name} (re-answer)");
                }
            }
        }
    }
}

/// Validates a plan written by hand (`plan --plan FILE`), recording the result in
/// `transcript` (replaced); the problems found, none for a valid plan.
pub fn check_plan(
    plan: &Plan,
    catalogue: &Catalogue,
    capabilities: &Capabilities,
    engine: &Engine,
    transcript: &mut Transcript,
) -> Vec<PlanProblem> {
    let started = Instant::now();
    *transcript = Transcript::new("plan-file", &plan.instruction);
    let problems = validate(plan, catalogue, capabilities, engine);
    transcript.validations.push(Validation {
        after: "plan-file".into(),
        problems: problems.iter().map(ToString::to_string).collect(),
    });
    transcript.accepted = problems.is_empty();
    if !problems.is_empty() {
        transcript.failure = Some(format!("{} problem(s)", problems.len()));
    }
    transcript.total_s = started.elapsed().as_secs_f64();
    problems
}

//! # trex-policy: what a plan does next, decided by a stage's policy
//!
//! A plan stage may carry a `policy` (plan.json `stages[i].policy`): a sandboxed Rhai script,
//! written by the VLM or by hand, that defines `fn policy(reps)`. The executor evaluates it at
//! the start of its stage, once the objects the stage reads have been (re-)perceived, and
//! gets back an [`Action`]:
//!
//! | the script returns | [`Action`] | the executor |
//! | --- | --- | --- |
//! | `run()` | [`Action::Run`] | runs the stage now, as if it had no policy |
//! | `repeat(names)` | [`Action::Repeat`] (`through: None`) | runs the stage once per element of `names`, in order |
//! | `repeat(names, "last stage")` | [`Action::Repeat`] (`through: Some`) | runs this stage through `last stage`, a block, once per element |
//! | `go_to("stage")` | [`Action::Goto`] | continues at that stage (forwards or backwards) |
//! | `finish("why")` | [`Action::Finish`] | ends the task; the reason is an event of the report |
//!
//! While a repeated block runs for an element, constraint code (and a policy) reads the
//! element as `reps.item` ([`trex_constraints::Reps::with_item`]), and the string [`ITEM`]
//! (`"{item}"`) in the block's `grasp`, `tools[].object` and `constraints[].objects` stands
//! for it. (Rhai reserves the word `goto`, which it cannot call: the script writes `go_to`.)
//!
//! The script runs in the same sandbox as constraint code ([`trex_sandbox::engine`]: no
//! file, network, clock or module access, strict variables, every call checked to exist
//! before anything runs), with the same prelude and `reps` values
//! ([`trex_constraints::embed`]) and the same limits, plus a wall-time budget
//! ([`TIME_BUDGET`]): a policy that loops or recurses without end is stopped, and the error
//! names the stage and says it was its policy.
//!
//! ```
//! use trex_constraints::{Rep, Reps};
//! use trex_policy::{Action, Policy};
//!
//! let policy = Policy::compile(
//!     "check the drawer",
//!     r#"fn policy(reps) {
//!            if reps["drawer"].state == "closed" { go_to("open the drawer") }
//!            else { finish("the drawer is open already") }
//!        }"#,
//! )
//! .unwrap();
//! assert_eq!(policy.named_stages(), [("open the drawer".to_string(), Some(2))]);
//! let mut reps = Reps::default();
//! reps.insert("drawer", Rep::StateMachine {
//!     states: vec!["closed".into(), "open".into()],
//!     current: "open".into(),
//!     transitions: vec![],
//! });
//! assert_eq!(policy.decide(&reps).unwrap(), Action::Finish("the drawer is open already".into()));
//! ```

mod cursor;

pub use cursor::{Applied, Cursor, CursorError, instantiate};

use std::fmt;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use rhai::{ASTNode, Array, CallFnOptions, Dynamic, EvalAltResult, Expr, ImmutableString, Scope};
use trex_constraints::Reps;
use trex_sandbox::calls::{self, CallError};
use trex_sandbox::{Failure, LimitKind};

/// The string that stands for the current element of a repeated block in a stage's `grasp`,
/// `tools[].object` and `constraints[].objects`.
pub const ITEM: &str = "{item}";

/// The name and arity of the function a policy script defines.
pub const POLICY_FUNCTION: &str = "policy";

/// Wall-clock time one decision may take. A policy compares a few states and returns an
/// action in microseconds; 5 ms is far beyond that on a busy machine and still stops a
/// runaway script within a camera frame or two of the closed loop.
pub const TIME_BUDGET: Duration = Duration::from_millis(5);

/// What a policy decided.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Action {
    /// Run this stage now (what a stage without a policy does).
    Run,
    /// Run this stage — or, with `through`, this stage through the named later stage (a
    /// block) — once per element of `items`, in order, each time with `reps.item` (and
    /// `"{item}"` in the block's grasp, tools and constraint objects) standing for the
    /// element. No elements: the block is skipped. `repeat(names, "<this stage>")` is
    /// `repeat(names)`: `through` is then `None`.
    Repeat {
        /// The elements, object names, in the order to handle them.
        items: Vec<String>,
        /// The last stage of the block, when it is not this stage.
        through: Option<String>,
    },
    /// Continue at the named stage (forwards or backwards; the executor bounds revisits).
    Goto(String),
    /// End the task here, for this reason (an event of the report).
    Finish(String),
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Action::Run => write!(f, "run()"),
            Action::Repeat { items, through } => {
                let items: Vec<String> = items.iter().map(|i| format!("\"{i}\"")).collect();
                match through {
                    None => write!(f, "repeat([{}])", items.join(", ")),
                    Some(last) => write!(f, "repeat([{}], \"{last}\")", items.join(", ")),
                }
            }
            Action::Goto(stage) => write!(f, "go_to(\"{stage}\")"),
            Action::Finish(why) => write!(f, "finish(\"{why}\")"),
        }
    }
}

/// Why a policy could not be compiled or did not decide. Every one names the stage and says
/// that it was the stage's policy.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// The script does not parse, has a top-level statement, or calls a function that does
    /// not exist (with that many arguments).
    #[error("stage \"{stage}\": the policy does not compile{}: {message}", at_line(*line))]
    Compile {
        /// The stage the policy belongs to.
        stage: String,
        /// The line at fault, when known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// The script compiles but defines no `fn policy(reps)`.
    #[error(
        "stage \"{stage}\": the policy defines no fn policy(reps); it defines {}",
        list(defined)
    )]
    NoPolicyFunction {
        /// The stage the policy belongs to.
        stage: String,
        /// The functions it does define, as `name/arity`.
        defined: Vec<String>,
    },
    /// The decision read something the representations do not have, or used a value as the
    /// wrong type: the policy is wrong whatever the scene shows (plan validation reports it
    /// from a trial on placeholders).
    #[error("stage \"{stage}\": the policy failed{}: {message}", at_line(*line))]
    Type {
        /// The stage the policy belongs to.
        stage: String,
        /// The line of the innermost failure, when known.
        line: Option<usize>,
        /// What went wrong.
        message: String,
    },
    /// The decision failed on these values (a `throw`, an index past the end, …).
    #[error("stage \"{stage}\": the policy failed{}: {message}", at_line(*line))]
    Runtime {
        /// The stage the policy belongs to.
        stage: String,
        /// The line of the innermost failure, when known.
        line: Option<usize>,
        /// What went wrong.
        message: String,
    },
    /// The sandbox stopped the decision at one of its limits (an endless loop or recursion).
    #[error(
        "stage \"{stage}\": the policy was stopped at the limit on {} ({limit}{}){}: a policy \
         decides at once from the representations, without endless loops or recursion",
        kind.what(),
        if *kind == LimitKind::Time { " ms" } else { "" },
        at_line(*line)
    )]
    Limit {
        /// The stage the policy belongs to.
        stage: String,
        /// Which limit stopped it.
        kind: LimitKind,
        /// Its configured value (milliseconds for time).
        limit: u64,
        /// The line the script had reached, when known.
        line: Option<usize>,
    },
    /// `fn policy(reps)` returned something that is not an action.
    #[error(
        "stage \"{stage}\": the policy returned {found}; it must return run(), repeat(names), \
         repeat(names, \"last stage\"), go_to(\"stage\") or finish(\"why\")"
    )]
    BadAction {
        /// The stage the policy belongs to.
        stage: String,
        /// What it returned, described.
        found: String,
    },
}

impl PolicyError {
    /// The stage whose policy failed.
    pub fn stage(&self) -> &str {
        match self {
            PolicyError::Compile { stage, .. }
            | PolicyError::NoPolicyFunction { stage, .. }
            | PolicyError::Type { stage, .. }
            | PolicyError::Runtime { stage, .. }
            | PolicyError::Limit { stage, .. }
            | PolicyError::BadAction { stage, .. } => stage,
        }
    }

    /// The script line at fault, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            PolicyError::Compile { line, .. }
            | PolicyError::Type { line, .. }
            | PolicyError::Runtime { line, .. }
            | PolicyError::Limit { line, .. } => *line,
            PolicyError::NoPolicyFunction { .. } | PolicyError::BadAction { .. } => None,
        }
    }

    /// The message without the leading `stage "…": the policy …` (for callers that locate the
    /// policy themselves, as plan validation does with `stages[i].policy`).
    pub fn detail(&self) -> String {
        match self {
            PolicyError::Compile { message, .. }
            | PolicyError::Type { message, .. }
            | PolicyError::Runtime { message, .. } => message.clone(),
            other => {
                let text = other.to_string();
                let prefix = format!("stage \"{}\": ", other.stage());
                text.strip_prefix(&prefix).unwrap_or(&text).to_owned()
            }
        }
    }

    /// Whether the policy is wrong whatever the representations hold: it does not compile,
    /// reads what they cannot have, returns no action or runs into a limit. False for a
    /// failure that depends on the values ([`PolicyError::Runtime`]).
    pub fn is_plan_error(&self) -> bool {
        !matches!(self, PolicyError::Runtime { .. })
    }
}

fn at_line(line: Option<usize>) -> String {
    line.map(|l| format!(" (line {l})")).unwrap_or_default()
}

fn list(names: &[String]) -> String {
    if names.is_empty() {
        "no functions".to_owned()
    } else {
        names.join(", ")
    }
}

/// The limits a decision runs within: constraint code's ([`trex_constraints::Limits`]'s
/// defaults and its expression depth) and the wall-time budget [`TIME_BUDGET`].
pub fn default_limits() -> trex_sandbox::Limits {
    let constraint = trex_constraints::Limits::default();
    trex_sandbox::Limits {
        max_operations: constraint.max_operations,
        max_call_levels: constraint.max_call_levels,
        max_expr_depth: trex_constraints::MAX_EXPR_DEPTH,
        max_string_size: constraint.max_string_size,
        max_array_size: constraint.max_array_size,
        max_map_size: constraint.max_map_size,
        max_variables: usize::MAX,
        time_budget: Some(TIME_BUDGET),
    }
}

/// The sandboxed engine policies run in, with the prelude and the actions registered.
struct PolicyEngine {
    rhai: rhai::Engine,
    /// Every native function a policy can call: name → argument counts.
    natives: calls::Arities,
    limits: trex_sandbox::Limits,
}

impl PolicyEngine {
    fn new(limits: trex_sandbox::Limits) -> PolicyEngine {
        let mut rhai = trex_sandbox::engine(&limits);
        // As in constraint code: `/` of two ints is the prelude's float division.
        rhai.set_fast_operators(false);
        // No optimisation: a policy runs once per stage, and the stage names it passes to
        // go_to and repeat must stay in the AST as the literals they are (full optimisation
        // would evaluate `go_to("x")` at compile time).
        rhai.set_optimization_level(rhai::OptimizationLevel::None);
        trex_constraints::embed::register_prelude(&mut rhai);
        register_actions(&mut rhai);
        let natives = calls::native_arities(&rhai);
        PolicyEngine {
            rhai,
            natives,
            limits,
        }
    }

    /// The engine with [`default_limits`], built once per process.
    fn shared() -> Arc<PolicyEngine> {
        static SHARED: OnceLock<Arc<PolicyEngine>> = OnceLock::new();
        SHARED
            .get_or_init(|| Arc::new(PolicyEngine::new(default_limits())))
            .clone()
    }
}

/// The tag on the errors the actions raise for arguments of the wrong type (an element of
/// `names` that is not a string): they are type errors ([`PolicyError::Type`]).
const ARGUMENT_ERROR_TAG: i16 = 0x706f;

fn argument_error(message: String) -> Box<EvalAltResult> {
    let mut message = Dynamic::from(message);
    message.set_tag(ARGUMENT_ERROR_TAG.into());
    Box::new(EvalAltResult::ErrorRuntime(message, rhai::Position::NONE))
}

fn is_argument_error(err: &EvalAltResult) -> bool {
    matches!(err, EvalAltResult::ErrorRuntime(value, _)
        if i64::from(value.tag()) == i64::from(ARGUMENT_ERROR_TAG))
}

/// `run()`, `repeat(names)`, `repeat(names, last)`, `go_to(stage)`, `finish(why)` and the
/// `action` type they return.
fn register_actions(engine: &mut rhai::Engine) {
    engine.register_type_with_name::<Action>("action");
    engine.register_fn("to_string", |a: &mut Action| a.to_string());
    engine.register_fn("to_debug", |a: &mut Action| a.to_string());
    engine.register_fn("run", || Action::Run);
    engine.register_fn(
        "repeat",
        |names: Array| -> Result<Action, Box<EvalAltResult>> {
            Ok(Action::Repeat {
                items: item_names(names)?,
                through: None,
            })
        },
    );
    engine.register_fn(
        "repeat",
        |names: Array, through: ImmutableString| -> Result<Action, Box<EvalAltResult>> {
            Ok(Action::Repeat {
                items: item_names(names)?,
                through: Some(through.to_string()),
            })
        },
    );
    engine.register_fn("go_to", |stage: ImmutableString| {
        Action::Goto(stage.to_string())
    });
    engine.register_fn("finish", |why: ImmutableString| {
        Action::Finish(why.to_string())
    });
}

/// The elements of `repeat(names)`: each must be a string (an object name).
fn item_names(names: Array) -> Result<Vec<String>, Box<EvalAltResult>> {
    names
        .into_iter()
        .enumerate()
        .map(|(i, name)| {
            let name = name.flatten();
            if name.is_string() {
                Ok(name.to_string())
            } else {
                Err(argument_error(format!(
                    "repeat(names): element {i} of names is a {}, not an object name (a string); \
                     pass an order, e.g. reps[\"toy\"].order",
                    name.type_name()
                )))
            }
        })
        .collect()
}

/// What to write instead, for the mistakes a policy writer makes most.
const ACTIONS_HINT: &str = "a policy returns run(), repeat(names) or repeat(names, \"last stage\") \
     with names an array of object-name strings, go_to(\"stage\") or finish(\"why\")";

/// One stage's compiled policy. `Send + Sync`; compile once, decide at every visit.
pub struct Policy {
    stage: String,
    ast: rhai::AST,
    engine: Arc<PolicyEngine>,
    named: Vec<(String, Option<usize>)>,
    through: Vec<(String, Option<usize>)>,
    repeats: bool,
}

impl fmt::Debug for Policy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Policy")
            .field("stage", &self.stage)
            .field("named_stages", &self.named)
            .field("repeats", &self.repeats)
            .finish_non_exhaustive()
    }
}

impl Policy {
    /// Compiles the policy of stage `stage`, within [`default_limits`]. The top level may only
    /// define functions, one of them `fn policy(reps)`; every call must name an action, a
    /// prelude function or a function of the script, with that many arguments.
    pub fn compile(stage: &str, script: &str) -> Result<Policy, PolicyError> {
        Policy::compile_in(PolicyEngine::shared(), stage, script)
    }

    /// [`Policy::compile`] within other limits (a fresh engine is built for them).
    pub fn compile_with_limits(
        stage: &str,
        script: &str,
        limits: trex_sandbox::Limits,
    ) -> Result<Policy, PolicyError> {
        Policy::compile_in(Arc::new(PolicyEngine::new(limits)), stage, script)
    }

    fn compile_in(
        engine: Arc<PolicyEngine>,
        stage: &str,
        script: &str,
    ) -> Result<Policy, PolicyError> {
        let compile_error = |line: Option<usize>, message: String| PolicyError::Compile {
            stage: stage.to_owned(),
            line,
            message,
        };
        let mut ast = engine
            .rhai
            .compile(script)
            .map_err(|err| compile_error(err.position().line(), parse_message(&err)))?;
        if let Some(statement) = ast.statements().first() {
            return Err(compile_error(
                statement.position().line(),
                "only `fn` definitions may appear at the top level: `fn policy(reps) { … }` \
                 and its helpers; move this statement inside them"
                    .to_owned(),
            ));
        }
        if let Err(err) = calls::check_calls(&ast, &engine.natives) {
            return Err(compile_error(err.line(), unknown_call_message(&err)));
        }
        let has_policy = ast
            .iter_functions()
            .any(|f| f.name == POLICY_FUNCTION && f.params.len() == 1);
        if !has_policy {
            let mut defined: Vec<String> = ast
                .iter_functions()
                .map(|f| format!("{}/{}", f.name, f.params.len()))
                .collect();
            defined.sort();
            return Err(PolicyError::NoPolicyFunction {
                stage: stage.to_owned(),
                defined,
            });
        }
        ast.set_source(stage);
        let literals = StageLiterals::of(&ast);
        Ok(Policy {
            stage: stage.to_owned(),
            ast,
            engine,
            named: literals.named,
            through: literals.through,
            repeats: literals.repeats,
        })
    }

    /// The stage this policy belongs to.
    pub fn stage(&self) -> &str {
        &self.stage
    }

    /// Every stage name the script passes as a string literal to `go_to(…)` or as the last
    /// stage of `repeat(names, …)`, with its line, in source order (dead code included):
    /// plan validation checks each names a stage. A name computed at run time is not seen.
    pub fn named_stages(&self) -> Vec<(String, Option<usize>)> {
        self.named.clone()
    }

    /// The literal last stages of its `repeat(names, "last stage")` calls, with their lines:
    /// a block runs forwards, so each must come after this stage.
    pub fn repeat_ends(&self) -> Vec<(String, Option<usize>)> {
        self.through.clone()
    }

    /// Whether the script calls `repeat` anywhere (dead code included): only then can a stage
    /// at or after this one run for an element, and use `"{item}"`.
    pub fn repeats(&self) -> bool {
        self.repeats
    }

    /// Calls `fn policy(reps)` on `reps` and returns its action. A loop or recursion without
    /// end is stopped by the sandbox ([`PolicyError::Limit`]).
    pub fn decide(&self, reps: &Reps) -> Result<Action, PolicyError> {
        let options = CallFnOptions::new().eval_ast(false).rewind_scope(true);
        let mut scope = Scope::new();
        let result = self
            .engine
            .rhai
            .call_fn_with_options::<Dynamic>(
                options,
                &mut scope,
                &self.ast,
                POLICY_FUNCTION,
                (trex_constraints::embed::reps_value(reps),),
            )
            .map_err(|err| self.error(*err))?;
        let result = result.flatten();
        match result.clone().try_cast::<Action>() {
            Some(Action::Repeat {
                items,
                through: Some(last),
            }) if last == self.stage => Ok(Action::Repeat {
                items,
                through: None,
            }),
            Some(action) => Ok(action),
            None => Err(PolicyError::BadAction {
                stage: self.stage.clone(),
                found: describe_value(&self.engine.rhai, &result),
            }),
        }
    }

    /// A failed call as a PolicyError: the innermost failure, its line, and which kind.
    fn error(&self, err: EvalAltResult) -> PolicyError {
        let stage = self.stage.clone();
        let mut failure = Failure::of(err);
        let line = failure.line;
        if let Some(kind) = failure.limit() {
            return PolicyError::Limit {
                stage,
                kind,
                limit: self.engine.limits.value(kind),
                line,
            };
        }
        let type_error = is_type_error(&failure.error);
        failure.error.clear_position();
        let mut message = match &failure.error {
            EvalAltResult::ErrorRuntime(value, ..) if value.is_string() => value.to_string(),
            other => other.to_string(),
        };
        if matches!(failure.error, EvalAltResult::ErrorFunctionNotFound(..)) {
            message.push_str(&format!(
                "; no such function for these argument types ({ACTIONS_HINT})"
            ));
        }
        message.push_str(&failure.in_helpers());
        if type_error {
            PolicyError::Type {
                stage,
                line,
                message,
            }
        } else {
            PolicyError::Runtime {
                stage,
                line,
                message,
            }
        }
    }
}

/// Whether the innermost error of a failed decision is one the values cannot excuse: a read
/// of what the representations lack, or a value used as the wrong type.
fn is_type_error(err: &EvalAltResult) -> bool {
    trex_constraints::embed::is_access_error(err)
        || is_argument_error(err)
        || matches!(
            err,
            EvalAltResult::ErrorFunctionNotFound(..)
                | EvalAltResult::ErrorMismatchDataType(..)
                | EvalAltResult::ErrorMismatchOutputType(..)
                | EvalAltResult::ErrorIndexingType(..)
                | EvalAltResult::ErrorDotExpr(..)
                | EvalAltResult::ErrorPropertyNotFound(..)
                | EvalAltResult::ErrorVariableNotFound(..)
                | EvalAltResult::ErrorFor(..)
        )
}

/// A parse error, with what to do about the mistakes Rhai's wording leaves unclear.
fn parse_message(err: &rhai::ParseError) -> String {
    let mut message = err.err_type().to_string();
    if message.contains("'goto'") {
        message.push_str(": Rhai reserves the word goto; write go_to(\"stage\")");
    } else if message.contains("'eval'") {
        message.push_str(": policies cannot evaluate code");
    } else if message.starts_with("Undefined variable") {
        message.push_str(
            " (a function sees only its parameters and its own variables: define constants \
             inside the function)",
        );
    }
    message
}

fn unknown_call_message(err: &CallError) -> String {
    match err {
        CallError::Unknown { .. } => format!(
            "{err}: it is neither an action (run, repeat, go_to, finish), nor in the prelude, \
             nor defined in the script"
        ),
        CallError::WrongArity { .. } => err.to_string(),
    }
}

/// "a i64", "() (nothing: …)", for a result that is no action.
fn describe_value(engine: &rhai::Engine, value: &Dynamic) -> String {
    if value.is_unit() {
        "() (nothing: does fn policy end with its action, without a `;`?)".to_owned()
    } else {
        format!("a {}", engine.map_type_name(value.type_name()))
    }
}

/// The stage names a script passes as literals, found by walking its AST.
#[derive(Default)]
struct StageLiterals {
    /// `go_to("x")` and `repeat(_, "x")`.
    named: Vec<(String, Option<usize>)>,
    /// `repeat(_, "x")` alone.
    through: Vec<(String, Option<usize>)>,
    repeats: bool,
}

impl StageLiterals {
    fn of(ast: &rhai::AST) -> StageLiterals {
        let mut found = StageLiterals::default();
        ast.walk(&mut |path: &[ASTNode]| {
            let (call, pos) = match path.last() {
                Some(ASTNode::Expr(Expr::FnCall(call, pos)))
                | Some(ASTNode::Stmt(rhai::Stmt::FnCall(call, pos))) => (call, *pos),
                _ => return true,
            };
            let literal = |i: usize| match call.args.get(i) {
                Some(Expr::StringConstant(s, ..)) => Some(s.to_string()),
                _ => None,
            };
            match (call.name.as_str(), call.args.len()) {
                ("go_to", 1) => {
                    if let Some(stage) = literal(0) {
                        found.named.push((stage, pos.line()));
                    }
                }
                ("repeat", n) => {
                    found.repeats = true;
                    if n == 2
                        && let Some(stage) = literal(1)
                    {
                        found.named.push((stage.clone(), pos.line()));
                        found.through.push((stage, pos.line()));
                    }
                }
                _ => {}
            }
            true
        });
        found
    }
}

#[cfg(test)]
mod send_sync {
    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn a_policy_is_shareable_between_threads() {
        assert_send_sync::<super::Policy>();
        assert_send_sync::<super::Action>();
    }
}

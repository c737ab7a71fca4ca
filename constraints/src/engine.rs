//! The sandboxed engine: compile a stage's script once, evaluate its cost functions many times.

use std::collections::BTreeSet;
use std::time::Duration;

use nalgebra::Isometry3;
use rhai::{ASTNode, CallFnOptions, Dynamic, EvalAltResult, Expr, Scope};
use trex_sandbox::calls::{self, CallError};
use trex_sandbox::{Failure, Output};

use crate::prelude;
use crate::reps::Reps;
use crate::values::{PoseVal, RepsVal};

/// Resource limits for one cost call. Each is enforced by the engine; exceeding one is a
/// [`ConstraintError::Limit`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Limits {
    /// Operations (roughly: expressions and statements evaluated) per call.
    pub max_operations: u64,
    /// Nesting of function calls (script recursion included).
    pub max_call_levels: usize,
    /// Bytes of any one string.
    pub max_string_size: usize,
    /// Elements of any one array (nested arrays count their elements; a representation's
    /// `.points` and `.vectors` are arrays too).
    pub max_array_size: usize,
    /// Entries of any one object map.
    pub max_map_size: usize,
    /// Wall-clock time per call, or none; checked every [`trex_sandbox::TIME_CHECK_EVERY`]
    /// operations.
    pub time_budget: Option<Duration>,
}

/// The default [`Limits::time_budget`] of one cost call: 50 ms.
///
/// A legitimate cost function takes microseconds (the bench's take 0.4–4 µs), and a call that
/// loops on cheap operations stops at the operation limit after a few milliseconds. The budget
/// stops what the operation count cannot: a call whose operations are each expensive (a
/// search, comparison or sort over a whole array is one operation). It is ten thousand times a
/// legitimate call and several times the operation limit's worth of cheap operations even on
/// a busy machine, so that no legitimate call, and no call the operation limit would stop, is
/// stopped by the clock instead.
pub const DEFAULT_TIME_BUDGET: Duration = Duration::from_millis(50);

impl Default for Limits {
    fn default() -> Self {
        Limits {
            // A cost function is a handful of vector operations; 100k operations is a few
            // milliseconds of looping and stops a runaway script long before it hurts a solve.
            max_operations: 100_000,
            max_call_levels: 32,
            max_string_size: 10_000,
            // A representation has a few points (the bundled keypoint tools give at most 64);
            // one operation over a whole array costs ~0.3 µs an element, so this keeps any one
            // operation under a millisecond and the time budget's overrun small.
            max_array_size: 1_000,
            max_map_size: 1_000,
            time_budget: Some(DEFAULT_TIME_BUDGET),
        }
    }
}

/// Nesting depth of expressions, at top level and inside functions. Fixed (not in [`Limits`])
/// because it guards the parser's own recursion, not the cost of a call.
pub const MAX_EXPR_DEPTH: usize = 64;

impl Limits {
    /// The sandbox's limits: these, the fixed expression depth and no limit on variables
    /// (Rhai's default).
    fn sandbox(&self) -> trex_sandbox::Limits {
        trex_sandbox::Limits {
            max_operations: self.max_operations,
            max_call_levels: self.max_call_levels,
            max_expr_depth: MAX_EXPR_DEPTH,
            max_string_size: self.max_string_size,
            max_array_size: self.max_array_size,
            max_map_size: self.max_map_size,
            max_variables: usize::MAX,
            time_budget: self.time_budget,
        }
    }
}

/// An error from compiling or evaluating a constraint script. Every one names the stage, and
/// (for evaluation) the function called.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConstraintError {
    /// The stage's code does not compile (syntax, an unknown call, a top-level statement).
    #[error("stage \"{stage}\": the constraint code does not compile{}: {message}", at_line(*line))]
    Compile {
        /// The stage.
        stage: String,
        /// The script line at fault, when known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// Evaluation asked for a function the script does not define as `fn name(ee, reps)`.
    #[error(
        "stage \"{stage}\": the constraint code has no function {function}(ee, reps); it has {}",
        list(available)
    )]
    UnknownFunction {
        /// The stage.
        stage: String,
        /// The function asked for.
        function: String,
        /// The script's cost functions (see [`StageScript::functions`]).
        available: Vec<String>,
    },
    /// The call failed at run time (a type error, a missing object or field, a `throw`).
    #[error("stage \"{stage}\", function {function}{}: {message}", at_line(*line))]
    Runtime {
        /// The stage.
        stage: String,
        /// The function called.
        function: String,
        /// The script line of the innermost failure, when known.
        line: Option<usize>,
        /// Rhai's message, or the prelude's.
        message: String,
        /// Whether the error depends on how many elements the data has.
        kind: RuntimeKind,
    },
    /// The call was stopped by one of the [`Limits`].
    #[error("stage \"{stage}\", function {function}: stopped at the limit on {what} ({limit}{}){}", unit(what), at_line(*line))]
    Limit {
        /// The stage.
        stage: String,
        /// The function called.
        function: String,
        /// `operations`, `call depth`, `string size`, `array size`, `map size`, `variables` or
        /// `time`.
        what: String,
        /// The limit's value; for `time`, in milliseconds.
        limit: u64,
        /// The script line it was stopped at, when known.
        line: Option<usize>,
    },
    /// The call returned something that is not a cost: not a number or a bool, or NaN or
    /// infinite.
    #[error(
        "stage \"{stage}\", function {function}: returned {found}; a cost must be a finite number or a bool"
    )]
    BadResult {
        /// The stage.
        stage: String,
        /// The function called.
        function: String,
        /// What it returned instead (`NaN`, `inf`, `a string`, `()`).
        found: String,
    },
}

/// What kind of run-time error a [`ConstraintError::Runtime`] is. Plan validation evaluates
/// every function once on stand-in representations whose lengths are arbitrary: an index past
/// their end says nothing about the function, anything else does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuntimeKind {
    /// An index past the end of an array, string or bit field (or one an indexer refuses).
    OutOfRange,
    /// An error the values caused: a prelude function's domain error (`normalize` of a zero
    /// vector), or the script's own `throw`.
    Domain,
    /// Anything else: a value of the wrong type, a function or property that does not exist
    /// for it, a read of something the representations do not have.
    Other,
}

impl RuntimeKind {
    fn of(err: &EvalAltResult) -> RuntimeKind {
        match err {
            EvalAltResult::ErrorArrayBounds(..)
            | EvalAltResult::ErrorStringBounds(..)
            | EvalAltResult::ErrorBitFieldBounds(..)
            | EvalAltResult::ErrorIndexNotFound(..) => RuntimeKind::OutOfRange,
            EvalAltResult::ErrorRuntime(..) if !crate::values::is_access_error(err) => {
                RuntimeKind::Domain
            }
            _ => RuntimeKind::Other,
        }
    }
}

impl ConstraintError {
    /// The stage whose script failed.
    pub fn stage(&self) -> &str {
        match self {
            ConstraintError::Compile { stage, .. }
            | ConstraintError::UnknownFunction { stage, .. }
            | ConstraintError::Runtime { stage, .. }
            | ConstraintError::Limit { stage, .. }
            | ConstraintError::BadResult { stage, .. } => stage,
        }
    }

    /// The function called, for evaluation errors.
    pub fn function(&self) -> Option<&str> {
        match self {
            ConstraintError::Compile { .. } => None,
            ConstraintError::UnknownFunction { function, .. }
            | ConstraintError::Runtime { function, .. }
            | ConstraintError::Limit { function, .. }
            | ConstraintError::BadResult { function, .. } => Some(function),
        }
    }

    /// The script line at fault, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            ConstraintError::Compile { line, .. }
            | ConstraintError::Runtime { line, .. }
            | ConstraintError::Limit { line, .. } => *line,
            ConstraintError::UnknownFunction { .. } | ConstraintError::BadResult { .. } => None,
        }
    }
}

/// The unit of a limit's value in messages: only the time budget has one.
fn unit(what: &str) -> &'static str {
    if what == trex_sandbox::LimitKind::Time.what() {
        " ms"
    } else {
        ""
    }
}

fn at_line(line: Option<usize>) -> String {
    line.map(|l| format!(" (line {l})")).unwrap_or_default()
}

fn list(names: &[String]) -> String {
    if names.is_empty() {
        "none".to_owned()
    } else {
        names.join(", ")
    }
}

/// The constraint-script engine: the sandbox, the limits and the prelude. `Send + Sync`: share
/// one between solver threads.
pub struct Engine {
    rhai: rhai::Engine,
    limits: Limits,
    /// Every native function a script can call: name → the argument counts it accepts.
    natives: calls::Arities,
    /// `limits` as the sandbox enforces them, for naming the one a call hit.
    sandbox_limits: trex_sandbox::Limits,
}

impl Default for Engine {
    fn default() -> Self {
        Engine::new(Limits::default())
    }
}

impl Engine {
    /// A sandboxed engine: a raw Rhai engine (no file, network, module or time access exists
    /// in it), the few standard packages scripts need, the prelude, and `limits`. `print` and
    /// `debug` go nowhere until [`Engine::with_logger`].
    pub fn new(limits: Limits) -> Engine {
        // The sandbox: the standard packages flattened into one module (every call that misses
        // the prelude — operators on numbers, with fast operators off — then costs one lookup,
        // not eight), no `eval`, undefined variables a compile error (found before any solve
        // starts), the limits, output dropped.
        let sandbox_limits = limits.sandbox();
        let mut rhai = trex_sandbox::engine(&sandbox_limits);
        // With fast operators on, int/int `/` would bypass the prelude's float division.
        rhai.set_fast_operators(false);
        // Full optimisation evaluates prelude calls on constants once, at compile time:
        // `vec3(0, 0, 0.05)`, `rad(60)`, `up()` become constants. Every prelude function is pure.
        rhai.set_optimization_level(rhai::OptimizationLevel::Full);
        prelude::register(&mut rhai);
        let natives = calls::native_arities(&rhai);
        Engine {
            rhai,
            limits,
            natives,
            sandbox_limits,
        }
    }

    /// Routes the scripts' `print(x)` and `debug(x)` to `logger` (never to stdout).
    /// `debug` lines carry the stage and line: `[stage line 3] text`.
    pub fn with_logger(mut self, logger: impl Fn(&str) + Send + Sync + 'static) -> Engine {
        trex_sandbox::set_logger(&mut self.rhai, move |output| match output {
            Output::Print(text) => logger(text),
            Output::Debug { text, source, line } => {
                let stage = source.unwrap_or("?");
                match line {
                    Some(line) => logger(&format!("[{stage} line {line}] {text}")),
                    None => logger(&format!("[{stage}] {text}")),
                }
            }
        });
        self
    }

    /// The limits every cost call runs under.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Compiles one stage's script. The top level may only define functions: a script has no
    /// side effects at load, and constants belong inside the functions that use them.
    pub fn compile(&self, stage: &str, code: &str) -> Result<StageScript, ConstraintError> {
        let compile_error = |line: Option<usize>, message: String| ConstraintError::Compile {
            stage: stage.to_owned(),
            line,
            message,
        };
        let mut ast = self.rhai.compile(code).map_err(|err| {
            let mut message = err.err_type().to_string();
            if message.contains("'eval'") {
                message.push_str(": constraint scripts cannot evaluate code");
            }
            // Rhai's own words for `f.curry(x)` are "Expecting name of a property".
            if message.contains("curry") || word_at(code, err.position()) == Some("curry") {
                message = "`curry` is disabled: constraint scripts cannot curry functions; pass \
                           the values as arguments, or capture them in a closure"
                    .to_owned();
            }
            if message.starts_with("Undefined variable") {
                message.push_str(
                    " (a function sees only its parameters and its own variables: define \
                     constants inside the function)",
                );
            }
            compile_error(err.position().line(), message)
        })?;
        if let Some(statement) = ast.statements().first() {
            return Err(compile_error(
                statement.position().line(),
                "only `fn name(ee, reps) { … }` definitions may appear at the top level; \
                 move this statement (constants too) inside the functions that use it"
                    .to_owned(),
            ));
        }
        if let Err(err) = calls::check_calls(&ast, &self.natives) {
            return Err(compile_error(err.line(), unknown_call_message(&err)));
        }
        ast.set_source(stage);

        let mut functions: Vec<String> = ast
            .iter_functions()
            .filter(|f| f.params.len() == 2 && f.access == rhai::FnAccess::Public)
            .map(|f| f.name.to_owned())
            .collect();
        functions.sort();
        // The names the cost functions call their second parameter (usually `reps`).
        let mut reps_params: BTreeSet<String> = ast
            .iter_functions()
            .filter(|f| f.params.len() == 2)
            .map(|f| f.params[1].to_owned())
            .collect();
        reps_params.insert("reps".to_owned());
        let fields_read = literal_reps_reads(&ast, &reps_params);

        Ok(StageScript {
            stage: stage.to_owned(),
            ast,
            functions,
            fields_read,
        })
    }

    /// Markdown documentation of everything a script can use, for the VLM's prompt.
    pub fn prelude_doc() -> &'static str {
        prelude::DOC
    }
}

/// The identifier starting at `position` in `code`, if one does: what a parse error points at.
fn word_at(code: &str, position: rhai::Position) -> Option<&str> {
    let line = code.lines().nth(position.line()?.checked_sub(1)?)?;
    let start = line
        .char_indices()
        .nth(position.position()?.checked_sub(1)?)
        .map(|(i, _)| i)?;
    let rest = &line[start..];
    let end = rest
        .find(|c: char| !(c.is_alphanumeric() || c == '_'))
        .unwrap_or(rest.len());
    (end > 0).then(|| &rest[..end])
}

/// A call to a function that exists neither in the script nor in the prelude with that many
/// arguments: plan validation sends it back to the VLM before any solve.
fn unknown_call_message(err: &CallError) -> String {
    match err {
        CallError::Unknown { .. } => {
            format!("{err}: it is neither in the prelude nor defined in the script")
        }
        CallError::WrongArity { .. } => err.to_string(),
    }
}

/// Every `reps["literal"]` (and `reps["literal"].field`) in the script, as (name, field).
fn literal_reps_reads(
    ast: &rhai::AST,
    reps_params: &BTreeSet<String>,
) -> Vec<(String, Option<String>)> {
    let mut reads = BTreeSet::new();
    ast.walk(&mut |path: &[ASTNode]| {
        if let Some(ASTNode::Expr(Expr::Index(index, ..))) = path.last()
            && let Expr::Variable(variable, ..) = &index.lhs
            && reps_params.contains(variable.1.as_str())
        {
            // Rhai chains nest to the right: `reps["a"].point.x` is
            // Index(reps, Dot("a", Dot(point, x))).
            match &index.rhs {
                Expr::StringConstant(name, ..) => {
                    reads.insert((name.to_string(), None));
                }
                Expr::Dot(rest, ..) | Expr::Index(rest, ..) => {
                    if let Expr::StringConstant(name, ..) = &rest.lhs {
                        reads.insert((name.to_string(), first_property(&rest.rhs)));
                    }
                }
                _ => {}
            }
        }
        true
    });
    reads.into_iter().collect()
}

/// The first property name of a dot chain (`point` in `point.x`, `points` in `points[0]`).
fn first_property(expr: &Expr) -> Option<String> {
    match expr {
        Expr::Property(property, ..) => Some(property.2.to_string()),
        Expr::Dot(chain, ..) | Expr::Index(chain, ..) => first_property(&chain.lhs),
        _ => None,
    }
}

/// What to try instead, for the mistakes a script writer makes most: a function the prelude
/// lacks, or a property a type lacks.
fn hint(err: &EvalAltResult, message: &str) -> Option<&'static str> {
    if let EvalAltResult::ErrorFunctionNotFound(..) = err {
        return Some("no such function for these argument types in the prelude");
    }
    let properties = [
        (
            "'object'",
            "reps[\"name\"] has .name, .kind and by kind: points .point .points; vectors .vector \
             .vectors; pose .pose; state_machine .state .states .transitions; order .order",
        ),
        ("'vec3'", "a vec3 has .x .y .z"),
        ("'pose'", "a pose (ee or .pose) has .pos .x .y .z"),
        ("'vector'", "a vector has .start .end .dir .length"),
    ];
    if let EvalAltResult::ErrorDotExpr(..) = err {
        return properties
            .iter()
            .find(|(ty, _)| message.ends_with(ty))
            .map(|(_, hint)| *hint);
    }
    None
}

/// One stage's compiled script. `Send + Sync`; compile once, bind and evaluate many times.
pub struct StageScript {
    stage: String,
    ast: rhai::AST,
    functions: Vec<String>,
    fields_read: Vec<(String, Option<String>)>,
}

impl StageScript {
    /// The stage the script was compiled for (errors name it).
    pub fn stage(&self) -> &str {
        &self.stage
    }

    /// The functions of the form `fn name(ee, reps)` (two parameters, not private), sorted.
    pub fn functions(&self) -> Vec<String> {
        self.functions.clone()
    }

    /// Whether `name` is one of [`StageScript::functions`].
    pub fn has_function(&self, name: &str) -> bool {
        self.functions.iter().any(|f| f == name)
    }

    /// The object names the script reads as `reps["literal"]`, sorted, without duplicates.
    /// Best effort: a name computed at run time is not seen.
    pub fn reps_read(&self) -> Vec<String> {
        let names: BTreeSet<&str> = self.fields_read.iter().map(|(n, _)| n.as_str()).collect();
        names.into_iter().map(str::to_owned).collect()
    }

    /// The fields read directly on those objects, as (object, field), e.g. ("cup", "vector")
    /// for `reps["cup"].vector.dir`: CoG checks each field against the kind its tool outputs
    /// (see [`crate::Rep::fields_of_kind`]). Best effort, like [`StageScript::reps_read`].
    pub fn reps_fields_read(&self) -> Vec<(String, String)> {
        self.fields_read
            .iter()
            .filter_map(|(n, f)| f.as_ref().map(|f| (n.clone(), f.clone())))
            .collect()
    }

    /// Prepares evaluation against `reps`, converting them to script values once.
    pub fn bind<'a>(&'a self, engine: &'a Engine, reps: &Reps) -> Evaluator<'a> {
        Evaluator {
            engine,
            script: self,
            scope: Scope::new(),
            reps: RepsVal::new(reps),
        }
    }
}

/// Evaluates one stage's cost functions against one set of representations.
pub struct Evaluator<'a> {
    engine: &'a Engine,
    script: &'a StageScript,
    scope: Scope<'static>,
    reps: RepsVal,
}

impl Evaluator<'_> {
    /// Replaces the representations (e.g. after the grasped object moved). Objects equal to
    /// the ones bound before are kept as they are, so moving one object converts only it.
    pub fn set_reps(&mut self, reps: &Reps) {
        self.reps.update(reps);
    }

    /// Calls `fn function(ee, reps)` and returns its cost: a number as f64, a bool as
    /// 0 (true, satisfied) or 1 (false). NaN, infinity and other types are errors.
    pub fn cost(&mut self, function: &str, ee: &Isometry3<f64>) -> Result<f64, ConstraintError> {
        let script = self.script;
        if !script.has_function(function) {
            return Err(ConstraintError::UnknownFunction {
                stage: script.stage.clone(),
                function: function.to_owned(),
                available: script.functions(),
            });
        }
        let options = CallFnOptions::new().eval_ast(false).rewind_scope(true);
        let result = self
            .engine
            .rhai
            .call_fn_with_options::<Dynamic>(
                options,
                &mut self.scope,
                &script.ast,
                function,
                (PoseVal::from_isometry(ee), self.reps.clone()),
            )
            .map_err(|err| self.error(function, *err))?;
        self.to_cost(function, result)
    }

    fn to_cost(&self, function: &str, result: Dynamic) -> Result<f64, ConstraintError> {
        // A value captured by a closure is shared; read it as a plain value.
        let result = result.flatten();
        let cost = if let Ok(x) = result.as_float() {
            x
        } else if let Ok(n) = result.as_int() {
            n as f64
        } else if let Ok(b) = result.as_bool() {
            if b { 0.0 } else { 1.0 }
        } else {
            let found = if result.is_unit() {
                "() (nothing: does the function end with its cost, without a `;`?)".to_owned()
            } else {
                format!("a {}", self.engine.rhai.map_type_name(result.type_name()))
            };
            return Err(self.bad_result(function, found));
        };
        if cost.is_nan() {
            return Err(self.bad_result(function, "NaN".to_owned()));
        }
        if cost.is_infinite() {
            return Err(self.bad_result(function, format!("{cost}")));
        }
        Ok(cost)
    }

    fn bad_result(&self, function: &str, found: String) -> ConstraintError {
        ConstraintError::BadResult {
            stage: self.script.stage.clone(),
            function: function.to_owned(),
            found,
        }
    }

    /// Turns a Rhai error into a ConstraintError naming the stage, the function and the line of
    /// the innermost failure (inside a helper function, if that is where it failed).
    fn error(&self, function: &str, err: EvalAltResult) -> ConstraintError {
        let stage = self.script.stage.clone();
        let function = function.to_owned();
        let mut failure = Failure::of(err);
        let line = failure.line;
        if let Some(kind) = failure.limit() {
            return ConstraintError::Limit {
                stage,
                function,
                what: kind.what().to_owned(),
                limit: self.engine.sandbox_limits.value(kind),
                line,
            };
        }
        failure.error.clear_position();
        let kind = RuntimeKind::of(&failure.error);
        let mut message = match &failure.error {
            // A script's own `throw "…"`, and the prelude's errors: the text alone reads best.
            EvalAltResult::ErrorRuntime(value, ..) if value.is_string() => value.to_string(),
            other => other.to_string(),
        };
        if let Some(hint) = hint(&failure.error, &message) {
            message.push_str("; ");
            message.push_str(hint);
        }
        // Rhai already unwrapped the called function itself: these are its helpers.
        message.push_str(&failure.in_helpers());
        ConstraintError::Runtime {
            stage,
            function,
            line,
            message,
            kind,
        }
    }
}

//! The sandbox: compile a vision script, check it calls only what exists, run it on a frame
//! inside operation, depth, size and pixel-work limits, and read its result.

use crate::frame::ScriptFrame;
use crate::ops::{self, Budget, Context};
use rhai::{Dynamic, EvalAltResult};
use serde_json::Value;
use std::sync::{Arc, Mutex, OnceLock};
use trex_sandbox::calls::{self, Arities, CallError};
use trex_sandbox::{Failure, LimitKind, Output};

/// Resource limits of one script run. Each is enforced; hitting one is a
/// [`ScriptError::Limit`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Rhai operations (roughly: expressions and statements evaluated).
    pub max_operations: u64,
    /// Pixels the operators may touch in all (a full 640×480 pass is 307,200). Rhai counts
    /// a native operator as one operation however much work it does; this counts the work.
    pub max_pixel_work: u64,
    /// Nesting of function calls.
    pub max_call_levels: usize,
    /// Nesting of expressions (guards the parser's recursion).
    pub max_expr_depth: usize,
    /// Bytes of any one string.
    pub max_string_size: usize,
    /// Elements of any one array.
    pub max_array_size: usize,
    /// Entries of any one map.
    pub max_map_size: usize,
    /// Variables in scope at once.
    pub max_variables: usize,
    /// Characters of the script itself.
    pub max_script_chars: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            // A vision script is a few dozen operator calls; 2M operations is ~0.1–0.5 s of
            // pure looping, and stops a runaway script long before it matters.
            max_operations: 2_000_000,
            // ~100 full passes over 640×480: several times what a sensible script needs (a
            // mask, components and a few properties per object), a fraction of a second, and
            // at most ~30 MB of masks alive at once.
            max_pixel_work: 30_000_000,
            max_call_levels: 32,
            max_expr_depth: 64,
            max_string_size: 10_000,
            // Rhai re-measures nested arrays on every change, so a script nesting arrays
            // costs the square of this; 2,000 keeps that under a second.
            max_array_size: 2_000,
            max_map_size: 1_000,
            max_variables: 1_000,
            max_script_chars: 20_000,
        }
    }
}

impl Limits {
    /// The sandbox's share of the limits (the pixel work and the script's length are this
    /// crate's own). No time budget yet: the operation count and the pixel work bound a run.
    fn sandbox(&self) -> trex_sandbox::Limits {
        trex_sandbox::Limits {
            max_operations: self.max_operations,
            max_call_levels: self.max_call_levels,
            max_expr_depth: self.max_expr_depth,
            max_string_size: self.max_string_size,
            max_array_size: self.max_array_size,
            max_map_size: self.max_map_size,
            max_variables: self.max_variables,
            time_budget: None,
        }
    }
}

/// A script's failure, with the line at fault when known. The `Display` text is written to
/// be sent back to the VLM as is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScriptError {
    /// A syntax error, or a call to a function that does not exist (found before the run).
    #[error("the script does not compile{}: {message}", at_line(*line))]
    Compile {
        /// The script line at fault (1-based), when known.
        line: Option<usize>,
        /// What is wrong, for the VLM.
        message: String,
    },
    /// An error while the script ran: a wrong argument, an undefined variable, a thrown
    /// error.
    #[error("the script failed{}: {message}", at_line(*line))]
    Runtime {
        /// The script line at fault (1-based), when known.
        line: Option<usize>,
        /// What is wrong, for the VLM.
        message: String,
    },
    /// A [`Limits`] bound stopped the run.
    #[error(
        "the script was stopped at the limit on {what} ({limit}){}: {hint}",
        at_line(*line)
    )]
    Limit {
        /// `operations`, `pixel work`, `call depth`, `string size`, `array size`, `map size`,
        /// `variables` or `expression depth`.
        what: String,
        /// The bound that was reached.
        limit: u64,
        /// The script line running when it stopped (1-based), when known.
        line: Option<usize>,
        /// How a script can stay within the limit.
        hint: String,
    },
    /// The script ran, but its last expression cannot be a result: it holds a value that is
    /// not JSON (a mask, a blob), a number that is not finite, or is nested too deep.
    #[error("the script's result{} {message}", at_line(*line))]
    BadResult {
        /// The line of the last expression (1-based), when known.
        line: Option<usize>,
        /// What is wrong with it, for the VLM.
        message: String,
    },
    /// The engine itself failed (a bug, not the script's fault).
    #[error("the script engine failed: {0}")]
    Engine(String),
}

impl ScriptError {
    /// The script line at fault, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            ScriptError::Compile { line, .. }
            | ScriptError::Runtime { line, .. }
            | ScriptError::Limit { line, .. }
            | ScriptError::BadResult { line, .. } => *line,
            ScriptError::Engine(_) => None,
        }
    }

    /// Whether a corrected script could avoid it (everything but an engine failure).
    pub fn is_the_scripts_fault(&self) -> bool {
        !matches!(self, ScriptError::Engine(_))
    }
}

fn at_line(line: Option<usize>) -> String {
    line.map(|l| format!(" (line {l})")).unwrap_or_default()
}

/// What a successful run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// The script's last expression, as JSON (`()` is `null`).
    pub value: Value,
    /// The line of that last expression.
    pub result_line: Option<usize>,
    /// What the script printed (`print`, `debug`), capped.
    pub log: Vec<String>,
    /// Pixels the operators touched.
    pub pixel_work: u64,
}

/// Lines of `print`/`debug` output kept per run, and characters per line.
const MAX_LOG_LINES: usize = 50;
const MAX_LOG_LINE_CHARS: usize = 500;
/// Results nested deeper than this are not pixels or maps of them.
const MAX_RESULT_DEPTH: usize = 16;
/// The run's own thread's stack: the engine's recursion (bounded by the depth limits) and
/// the dropping of nested values then fit whatever thread the host calls the tool on.
const STACK_BYTES: usize = 32 << 20;

/// Runs vision scripts. Cheap to create; one per tool.
#[derive(Clone, Debug, Default)]
pub struct Sandbox {
    limits: Limits,
}

type Log = Arc<Mutex<Vec<String>>>;

impl Sandbox {
    /// A sandbox whose runs are bounded by `limits`.
    pub fn new(limits: Limits) -> Sandbox {
        Sandbox { limits }
    }

    /// The limits every run has.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Markdown documentation of the language and every operator, for the VLM's prompt.
    pub fn prelude() -> &'static str {
        crate::PRELUDE
    }

    /// Compiles and runs `script` on `frame`, on a thread of its own with a 32 MiB stack, so
    /// that the engine's bounded recursion fits whatever thread the host calls the tool on.
    pub fn run(&self, frame: &Arc<ScriptFrame>, script: &str) -> Result<Run, ScriptError> {
        std::thread::scope(|scope| {
            let spawned = std::thread::Builder::new()
                .name("vision-script".into())
                .stack_size(STACK_BYTES)
                .spawn_scoped(scope, || self.run_here(frame, script));
            match spawned {
                Ok(handle) => handle.join().unwrap_or_else(|payload| {
                    let why = payload
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| payload.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "a panic".to_string());
                    Err(ScriptError::Engine(format!("it panicked: {why}")))
                }),
                // No thread to be had: run here, on the caller's stack.
                Err(_) => self.run_here(frame, script),
            }
        })
    }

    /// [`Sandbox::run`] on the calling thread.
    pub fn run_here(&self, frame: &Arc<ScriptFrame>, script: &str) -> Result<Run, ScriptError> {
        let chars = script.chars().count();
        if chars > self.limits.max_script_chars {
            return Err(ScriptError::Compile {
                line: None,
                message: format!(
                    "the script has {chars} characters, more than the limit of {}; write a \
                     shorter one",
                    self.limits.max_script_chars
                ),
            });
        }
        let ctx = Arc::new(Context {
            frame: Arc::clone(frame),
            budget: Budget::new(self.limits.max_pixel_work),
            max_array_size: self.limits.max_array_size,
        });
        let log: Log = Arc::default();
        let engine = self.engine(&ctx, Some(&log));
        let ast = engine.compile(script).map_err(|err| {
            let mut message = err.err_type().to_string();
            if message.contains("'eval'") {
                message.push_str(": vision scripts cannot evaluate code");
            }
            ScriptError::Compile {
                line: err.position().line(),
                message,
            }
        })?;
        check_calls(&ast)?;
        let result_line = ast.statements().last().and_then(|s| s.position().line());
        let outcome = engine.eval_ast::<Dynamic>(&ast);
        if ctx.budget.exceeded() {
            // Whatever the script did after (it may have caught the error): the work is done.
            return Err(ScriptError::Limit {
                what: "pixel work".into(),
                limit: self.limits.max_pixel_work,
                line: outcome.as_ref().err().and_then(|e| e.position().line()),
                hint: "too many operators over too many pixels; call each operator once per \
                       object, not in a loop over pixels"
                    .into(),
            });
        }
        let value = outcome.map_err(|err| self.error(*err))?;
        let value = to_json(&value.flatten(), 0).map_err(|message| ScriptError::BadResult {
            line: result_line,
            message,
        })?;
        let log = log.lock().map(|l| l.clone()).unwrap_or_default();
        Ok(Run {
            value,
            result_line,
            log,
            pixel_work: ctx.budget.used(),
        })
    }

    /// The sandboxed engine (output dropped without a `log`), with the operators on `ctx`.
    fn engine(&self, ctx: &Arc<Context>, log: Option<&Log>) -> rhai::Engine {
        let mut rhai = trex_sandbox::engine(&self.limits.sandbox());
        // No optimisation: the unknown-function check must see every call, dead code included.
        rhai.set_optimization_level(rhai::OptimizationLevel::None);
        if let Some(log) = log {
            let log = Arc::clone(log);
            trex_sandbox::set_logger(&mut rhai, move |output| match output {
                Output::Print(text) => push_log(&log, text.to_string()),
                Output::Debug { text, line, .. } => {
                    let line = line.map(|l| format!("line {l}: ")).unwrap_or_default();
                    push_log(&log, format!("{line}{text}"));
                }
            });
        }
        ops::register(&mut rhai, ctx);
        rhai
    }

    /// Turns a Rhai error into a [`ScriptError`] with the line of the innermost failure.
    fn error(&self, err: EvalAltResult) -> ScriptError {
        let mut failure = Failure::of(err);
        let line = failure.line;
        if let Some(kind) = failure.limit() {
            return ScriptError::Limit {
                what: kind.what().into(),
                limit: self.limits.sandbox().value(kind),
                line,
                hint: limit_hint(kind).into(),
            };
        }
        failure.error.clear_position();
        let mut message = match &failure.error {
            // The operators' own errors and a script's `throw "…"`: the text reads best alone.
            EvalAltResult::ErrorRuntime(value, ..) if value.is_string() => value.to_string(),
            EvalAltResult::ErrorFunctionNotFound(signature, ..) => not_found_hint(signature),
            other => other.to_string(),
        };
        message.push_str(&failure.in_helpers());
        ScriptError::Runtime { line, message }
    }
}

/// What to do about hitting `kind`, for the VLM.
fn limit_hint(kind: LimitKind) -> &'static str {
    match kind {
        LimitKind::Operations | LimitKind::Time => {
            "the script runs too long (an endless or very long loop?); operators work on whole \
             masks, so loops over pixels are never needed"
        }
        LimitKind::CallDepth => "functions call each other too deeply (unbounded recursion?)",
        LimitKind::Variables => "use fewer variables",
        LimitKind::StringSize => "a string grew too long",
        LimitKind::MapSize => "a map grew too large",
        LimitKind::ArraySize => "an array grew too large",
    }
}

fn push_log(log: &Log, mut text: String) {
    if let Ok(mut lines) = log.lock()
        && lines.len() < MAX_LOG_LINES
    {
        if let Some((cut, _)) = text.char_indices().nth(MAX_LOG_LINE_CHARS) {
            text.truncate(cut);
            text.push('…');
        }
        lines.push(text);
    }
}

/// Name → argument counts of every function a script can call natively (the standard
/// packages and the operators), read once from an engine's signatures.
fn natives() -> &'static Arities {
    static NATIVES: OnceLock<Arities> = OnceLock::new();
    NATIVES.get_or_init(|| {
        let frame = ScriptFrame::from_request(&placeholder_request(&[0; 3], &[0.0]))
            .expect("a 1x1 frame is valid");
        let ctx = Arc::new(Context {
            frame: Arc::new(frame),
            budget: Budget::new(0),
            max_array_size: 0,
        });
        let engine = Sandbox::default().engine(&ctx, None);
        calls::native_arities(&engine)
    })
}

fn placeholder_request<'a>(rgb: &'a [u8], depth: &'a [f32]) -> trex_plugin_api::Request<'a> {
    trex_plugin_api::Request {
        width: 1,
        height: 1,
        rgb: rgb.into(),
        depth: depth.into(),
        intrinsics: trex_plugin_api::Intrinsics {
            fx: 1.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
        },
        world_from_camera: trex_plugin_api::IDENTITY,
        roi: None.into(),
        objects: Default::default(),
        instruction: "".into(),
    }
}

/// Refuses a call to a function that exists neither in the script nor natively with that
/// many arguments: `open("/etc/passwd")` is an error before anything runs.
fn check_calls(ast: &rhai::AST) -> Result<(), ScriptError> {
    calls::check_calls(ast, natives()).map_err(|err| {
        let message = match &err {
            CallError::Unknown { .. } => format!(
                "{err}: it is neither a vision-script operator nor defined in the script \
                 (scripts cannot read files, the environment or the network)"
            ),
            CallError::WrongArity { .. } => err.to_string(),
        };
        ScriptError::Compile {
            line: err.line(),
            message,
        }
    })
}

/// A message for a call whose argument types match no overload, e.g. `color_mask(3)`.
fn not_found_hint(signature: &str) -> String {
    let name = signature.split([' ', '(']).next().unwrap_or(signature);
    let known: Vec<String> = natives()
        .get(name)
        .map(|a| a.iter().map(|n| format!("{n} argument(s)")).collect())
        .unwrap_or_default();
    if known.is_empty() {
        format!("no function {signature}")
    } else {
        format!(
            "no overload of `{name}` for these argument types: {signature} (see the prelude for \
             what `{name}` takes)"
        )
    }
}

/// A script value as JSON: numbers, strings, bools, arrays, maps, and `()` as null. Masks and
/// blobs are not results: their pixels are.
fn to_json(x: &Dynamic, depth: usize) -> Result<Value, String> {
    if depth > MAX_RESULT_DEPTH {
        return Err(format!("is nested more than {MAX_RESULT_DEPTH} deep"));
    }
    if x.is_unit() {
        return Ok(Value::Null);
    }
    if let Ok(b) = x.as_bool() {
        return Ok(Value::Bool(b));
    }
    if let Ok(i) = x.as_int() {
        return Ok(Value::from(i));
    }
    if let Ok(f) = x.as_float() {
        return serde_json::Number::from_f64(f)
            .map(Value::Number)
            .ok_or_else(|| format!("holds the number {f}, which is not finite"));
    }
    if x.is_string() || x.is_char() {
        return Ok(Value::String(x.to_string()));
    }
    if let Some(items) = x.read_lock::<rhai::Array>() {
        return items
            .iter()
            .map(|item| to_json(&item.clone().flatten(), depth + 1))
            .collect::<Result<Vec<_>, _>>()
            .map(Value::Array);
    }
    if let Some(map) = x.read_lock::<rhai::Map>() {
        let mut out = serde_json::Map::new();
        for (k, v) in map.iter() {
            out.insert(k.to_string(), to_json(&v.clone().flatten(), depth + 1)?);
        }
        return Ok(Value::Object(out));
    }
    let what = ops::describe(x);
    Err(format!(
        "holds {what}, which is not a result: give pixels, e.g. centroid(b), \
         extreme_point(b, \"top\") or principal_axis(b)"
    ))
}

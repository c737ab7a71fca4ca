//! The sandbox: compile a vision script, check it calls only what exists, run it on a frame
//! inside operation, depth, size and pixel-work limits, and read its result.

use crate::frame::ScriptFrame;
use crate::ops::{self, Budget, Context};
use rhai::{Dynamic, EvalAltResult};
use serde_json::Value;
use std::sync::{Arc, Mutex, OnceLock};
use trex_constraints::calls::Arities;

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

/// A script's failure, with the line at fault when known. The `Display` text is written to
/// be sent back to the VLM as is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScriptError {
    #[error("the script does not compile{}: {message}", at_line(*line))]
    Compile {
        line: Option<usize>,
        message: String,
    },
    #[error("the script failed{}: {message}", at_line(*line))]
    Runtime {
        line: Option<usize>,
        message: String,
    },
    #[error(
        "the script was stopped at the limit on {what} ({limit}){}: {hint}",
        at_line(*line)
    )]
    Limit {
        /// `operations`, `pixel work`, `call depth`, `string size`, `array size`, `map size`,
        /// `variables` or `expression depth`.
        what: String,
        limit: u64,
        line: Option<usize>,
        hint: String,
    },
    #[error("the script's result{} {message}", at_line(*line))]
    BadResult {
        line: Option<usize>,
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
    pub fn new(limits: Limits) -> Sandbox {
        Sandbox { limits }
    }

    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Markdown documentation of the language and every operator, for the VLM's prompt.
    pub fn prelude() -> &'static str {
        crate::PRELUDE
    }

    /// Compiles and runs `script` on `frame`, on a thread of its own (see [`STACK_BYTES`]).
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
        if let Some((line, message)) = unknown_call(&ast) {
            return Err(ScriptError::Compile { line, message });
        }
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

    fn engine(&self, ctx: &Arc<Context>, log: Option<&Log>) -> rhai::Engine {
        let mut rhai = rhai::Engine::new_raw();
        rhai.register_global_module(standard_module());
        rhai.disable_symbol("eval");
        // No optimisation: the unknown-function check must see every call, dead code included.
        rhai.set_optimization_level(rhai::OptimizationLevel::None);
        // An undefined variable is a compile error, found before anything runs.
        rhai.set_strict_variables(true);
        let l = &self.limits;
        rhai.set_max_operations(l.max_operations);
        rhai.set_max_call_levels(l.max_call_levels);
        rhai.set_max_expr_depths(l.max_expr_depth, l.max_expr_depth);
        rhai.set_max_string_size(l.max_string_size);
        rhai.set_max_array_size(l.max_array_size);
        rhai.set_max_map_size(l.max_map_size);
        rhai.set_max_variables(l.max_variables);
        match log {
            Some(log) => {
                let (print, debug) = (Arc::clone(log), Arc::clone(log));
                rhai.on_print(move |text| push_log(&print, text.to_string()));
                rhai.on_debug(move |text, _, pos| {
                    let line = pos
                        .line()
                        .map(|l| format!("line {l}: "))
                        .unwrap_or_default();
                    push_log(&debug, format!("{line}{text}"));
                });
            }
            None => {
                rhai.on_print(|_| {});
                rhai.on_debug(|_, _, _| {});
            }
        }
        ops::register(&mut rhai, ctx);
        rhai
    }

    /// Turns a Rhai error into a [`ScriptError`] with the line of the innermost failure.
    fn error(&self, err: EvalAltResult) -> ScriptError {
        let outer_line = err.position().line();
        let mut helpers = Vec::new();
        let mut err = err;
        while let EvalAltResult::ErrorInFunctionCall(name, _, inner, _) = err {
            helpers.push(name);
            err = *inner;
        }
        let line = err.position().line().or(outer_line);
        let l = &self.limits;
        let limit = |what: &str, limit: u64, hint: &str| ScriptError::Limit {
            what: what.into(),
            limit,
            line,
            hint: hint.into(),
        };
        match &err {
            EvalAltResult::ErrorTooManyOperations(..) => {
                return limit(
                    "operations",
                    l.max_operations,
                    "the script runs too long (an endless or very long loop?); operators work \
                     on whole masks, so loops over pixels are never needed",
                );
            }
            EvalAltResult::ErrorStackOverflow(..) => {
                return limit(
                    "call depth",
                    l.max_call_levels as u64,
                    "functions call each other too deeply (unbounded recursion?)",
                );
            }
            EvalAltResult::ErrorTooManyVariables(..) => {
                return limit("variables", l.max_variables as u64, "use fewer variables");
            }
            EvalAltResult::ErrorDataTooLarge(what, ..) => {
                let what = what.to_lowercase();
                return if what.contains("string") {
                    limit(
                        "string size",
                        l.max_string_size as u64,
                        "a string grew too long",
                    )
                } else if what.contains("map") {
                    limit("map size", l.max_map_size as u64, "a map grew too large")
                } else {
                    limit(
                        "array size",
                        l.max_array_size as u64,
                        "an array grew too large",
                    )
                };
            }
            _ => {}
        }
        err.clear_position();
        let mut message = match &err {
            // The operators' own errors and a script's `throw "…"`: the text reads best alone.
            EvalAltResult::ErrorRuntime(value, ..) if value.is_string() => value.to_string(),
            EvalAltResult::ErrorFunctionNotFound(signature, ..) => not_found_hint(signature),
            other => other.to_string(),
        };
        if !helpers.is_empty() {
            message.push_str(&format!(" (in {})", helpers.join(" → ")));
        }
        ScriptError::Runtime { line, message }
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

/// The Rhai packages a script may use, flattened into one module, built once per process.
/// Deliberately not `LanguageCorePackage`: it brings `sleep` (wall time outside the operation
/// limit), `exit` and `parse_json`, none of which a vision script needs.
fn standard_module() -> rhai::Shared<rhai::Module> {
    static STANDARD: OnceLock<rhai::Shared<rhai::Module>> = OnceLock::new();
    STANDARD
        .get_or_init(|| {
            use rhai::packages::{
                ArithmeticPackage, BasicArrayPackage, BasicIteratorPackage, BasicMapPackage,
                BasicMathPackage, BasicStringPackage, LogicPackage, MoreStringPackage, Package,
            };
            let mut standard = rhai::Module::new();
            for package in [
                ArithmeticPackage::new().as_shared_module(),
                LogicPackage::new().as_shared_module(),
                BasicMathPackage::new().as_shared_module(),
                BasicArrayPackage::new().as_shared_module(),
                BasicMapPackage::new().as_shared_module(),
                BasicIteratorPackage::new().as_shared_module(),
                BasicStringPackage::new().as_shared_module(),
                MoreStringPackage::new().as_shared_module(),
            ] {
                standard.combine_flatten((*package).clone());
            }
            standard.into()
        })
        .clone()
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
        trex_constraints::calls::native_arities(&engine)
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

/// The first call to a function that exists neither in the script nor natively with that
/// many arguments, as (line, message): `open("/etc/passwd")` is an error before anything runs.
fn unknown_call(ast: &rhai::AST) -> Option<(Option<usize>, String)> {
    trex_constraints::calls::unknown_call(ast, natives(), &|name| {
        format!(
            "unknown function `{name}`: it is neither a vision-script operator nor defined in \
             the script (scripts cannot read files, the environment or the network)"
        )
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

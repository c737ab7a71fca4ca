//! Building the sandboxed engine, and where its output goes.

use std::sync::{Arc, OnceLock};

use crate::Limits;

/// A raw Rhai engine locked down for model-written code, with `limits` set.
///
/// * `Engine::new_raw`: no `print` to stdout, no packages beyond [`standard_module`] — no
///   file, network, process, environment or clock functions exist to be called. (Rhai is
///   built without modules in this workspace: `import` is a syntax error.)
/// * `eval` is a disabled symbol: a script cannot compile code at run time.
/// * `curry` is a disabled symbol: `f = f.curry(i)` in a loop copies a growing argument list
///   in one operation each time, quadratic work the operation limit does not see (2000 of
///   them took 25 ms a call, 10 000 took 650 ms). Closures still capture variables (Rhai
///   curries the captured values itself, a fixed number per closure in the source), and
///   `Fn("curry")` is refused by Rhai, so no function's curried arguments can grow at run
///   time.
/// * Strict variables: an undefined variable is a compile error, found before anything runs.
/// * `print` and `debug` are dropped; [`set_logger`] routes them.
///
/// The caller registers its own functions and types, and chooses the optimisation level and
/// whether fast operators are on (Rhai's defaults: simple optimisation, fast operators).
pub fn engine(limits: &Limits) -> rhai::Engine {
    let mut rhai = rhai::Engine::new_raw();
    rhai.register_global_module(standard_module());
    rhai.disable_symbol("eval");
    rhai.disable_symbol("curry");
    rhai.set_strict_variables(true);
    limits.apply(&mut rhai);
    rhai.on_print(|_| {});
    rhai.on_debug(|_, _, _| {});
    rhai
}

/// The standard Rhai packages a sandboxed script may use — arithmetic, logic, maths, arrays,
/// maps, iterators, strings — flattened into one module, built once per process.
///
/// Deliberately not `LanguageCorePackage`: it brings `sleep` (wall time outside the operation
/// limit), `exit` and `parse_json`, none of which a script needs. Flattened, a call that
/// misses the caller's own functions (operators on numbers, with fast operators off) costs
/// one lookup, not one per package.
pub fn standard_module() -> rhai::Shared<rhai::Module> {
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

/// One line a script wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Output<'a> {
    /// `print(x)`: the text alone.
    Print(&'a str),
    /// `debug(x)`: the text, the source name the AST carries (if any) and the line.
    Debug {
        /// What was written.
        text: &'a str,
        /// The AST's source name (`AST::set_source`), e.g. the stage of a constraint script.
        source: Option<&'a str>,
        /// The line of the `debug` call.
        line: Option<usize>,
    },
}

/// Routes the scripts' `print` and `debug` to `logger` (never to stdout), replacing whatever
/// received them before.
pub fn set_logger(engine: &mut rhai::Engine, logger: impl Fn(Output<'_>) + Send + Sync + 'static) {
    let logger = Arc::new(logger);
    let print = Arc::clone(&logger);
    engine.on_print(move |text| print(Output::Print(text)));
    engine.on_debug(move |text, source, pos| {
        logger(Output::Debug {
            text,
            source,
            line: pos.line(),
        })
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    fn limits() -> Limits {
        Limits {
            max_operations: 100_000,
            max_call_levels: 16,
            max_expr_depth: 32,
            max_string_size: 1_000,
            max_array_size: 1_000,
            max_map_size: 1_000,
            max_variables: 100,
            time_budget: None,
        }
    }

    fn compile_error(code: &str) -> String {
        match engine(&limits()).compile(code) {
            Ok(_) => panic!("{code} compiled"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn import_eval_and_undefined_variables_do_not_compile() {
        assert!(compile_error("import \"x\" as y; 1").contains("import"));
        assert!(compile_error("eval(\"1 + 1\")").contains("eval"));
        assert!(compile_error("let e = eval; 0").contains("eval"));
        assert!(compile_error("let a = 1; b + a").contains("Undefined variable"));
    }

    #[test]
    fn curry_does_not_compile_but_closures_still_capture() {
        assert!(compile_error("let f = |x, y| x + y; curry(f, 1)").contains("curry"));
        // The method form fails where the property name should be: at `curry`.
        let err = engine(&limits())
            .compile("let f = |x, y| x + y;\nlet g = f.curry(1);")
            .expect_err("curry compiled");
        assert_eq!(
            (err.position().line(), err.position().position()),
            (Some(2), Some(11))
        );
        // A pointer to it is refused by Rhai itself when it is made, whatever builds the name.
        let engine = engine(&limits());
        for code in [
            "let f = |x, y| x + y; Fn(\"curry\").call(f, 1)",
            "let n = \"cur\"; n += \"ry\"; Fn(n)",
        ] {
            let err = engine
                .eval::<rhai::Dynamic>(code)
                .expect_err("a pointer to curry");
            assert!(err.to_string().contains("curry"), "{code}: {err}");
        }
        // Closures capture by currying internally; that is not the `curry` symbol.
        assert_eq!(
            engine
                .eval::<i64>("let y = 2; let f = |x| x + y; f.call(1)")
                .ok(),
            Some(3)
        );
    }

    #[test]
    fn the_standard_packages_are_there_and_nothing_else() {
        let engine = engine(&limits());
        let value = engine
            .eval::<i64>(
                "let a = [3, 1, 2]; a.sort(); let m = #{k: a[0]}; m.k + \"ab\".len() + abs(-4)",
            )
            .expect("standard functions");
        assert_eq!(value, 1 + 2 + 4);
        for missing in ["sleep(1)", "exit()", "parse_json(\"{}\")", "timestamp()"] {
            let err = engine.eval::<rhai::Dynamic>(missing).expect_err(missing);
            assert!(
                matches!(*err, rhai::EvalAltResult::ErrorFunctionNotFound(..)),
                "{missing}: {err}"
            );
        }
    }

    #[test]
    fn print_and_debug_go_to_the_logger_or_nowhere() {
        // Dropped: no logger, and the script still runs.
        assert!(
            engine(&limits())
                .eval::<()>("print(\"x\"); debug(1);")
                .is_ok()
        );

        let lines = Arc::new(Mutex::new(Vec::new()));
        let mut engine = engine(&limits());
        let sink = Arc::clone(&lines);
        set_logger(&mut engine, move |output| {
            let line = match output {
                Output::Print(text) => format!("print {text}"),
                Output::Debug { text, source, line } => format!("debug {text} {source:?} {line:?}"),
            };
            sink.lock().expect("not poisoned").push(line);
        });
        let mut ast = engine
            .compile("print(\"hello\");\ndebug(42);")
            .expect("compiles");
        ast.set_source("stage");
        engine.run_ast(&ast).expect("runs");
        let lines = lines.lock().expect("not poisoned").clone();
        assert_eq!(lines, ["print hello", "debug 42 Some(\"stage\") Some(2)"]);
    }
}

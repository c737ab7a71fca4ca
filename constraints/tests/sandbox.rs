//! Untrusted scripts: limits, forbidden features, precise errors, and an engine that survives.

mod common;

use std::time::{Duration, Instant};

use trex_constraints::{ConstraintError, Engine, Isometry3, Limits, RuntimeKind};

/// Generous even for a debug build on a loaded 2-core machine; each case prints its time.
const QUICK: Duration = Duration::from_secs(2);

fn run(engine: &Engine, code: &str) -> Result<f64, ConstraintError> {
    let script = engine.compile("stage 2", code)?;
    let reps = common::scene();
    let mut evaluator = script.bind(engine, &reps);
    evaluator.cost("f", &Isometry3::identity())
}

/// The default limits without the wall-clock budget, for the tests of the other limits: on a
/// loaded machine a debug build can spend the 50 ms before the limit under test is reached
/// (seen in CI: a 5000-key map stopped on time, not size). The operation limit still bounds
/// every script; the time budget has its own test.
fn untimed() -> Engine {
    Engine::new(Limits {
        time_budget: None,
        ..Limits::default()
    })
}

/// Runs `code`'s `f` and checks it stops at the limit on `what`, quickly.
fn assert_limit(engine: &Engine, what: &str, code: &str) {
    let start = Instant::now();
    let result = run(engine, code);
    let elapsed = start.elapsed();
    println!("{what:<12} stopped after {elapsed:?}: {result:?}");
    match result {
        Err(ConstraintError::Limit {
            stage,
            function,
            what: w,
            ..
        }) => {
            assert_eq!(
                (stage.as_str(), function.as_str(), w.as_str()),
                ("stage 2", "f", what)
            );
        }
        other => panic!("expected the {what} limit for\n{code}\ngot {other:?}"),
    }
    assert!(elapsed < QUICK, "took {elapsed:?}");
}

#[test]
fn endless_loops_stop_at_the_operation_limit() {
    let engine = untimed();
    assert_limit(&engine, "operations", "fn f(ee, reps) { loop { } }");
    assert_limit(
        &engine,
        "operations",
        "fn f(ee, reps) { let i = 0; while true { i += 1; } i }",
    );
    assert_limit(
        &engine,
        "operations",
        "fn f(ee, reps) { let s = 0; for i in 0..1000000000 { s += i; } s }",
    );
    // Recursion that stays shallow but never ends in time.
    assert_limit(
        &engine,
        "operations",
        "fn fib(n) { if n < 2 { n } else { fib(n - 1) + fib(n - 2) } }\nfn f(ee, reps) { fib(25) }",
    );
}

#[test]
fn the_operation_limit_is_per_call_and_configurable() {
    let engine = Engine::new(Limits {
        max_operations: 1_000,
        ..Limits::default()
    });
    let err = run(
        &engine,
        "fn f(ee, reps) { let s = 0; for i in 0..10000 { s += i; } s }",
    )
    .unwrap_err();
    assert!(err.to_string().contains("operations (1000)"), "{err}");

    // 30k operations a call, ten calls: the budget does not accumulate across calls.
    let engine = untimed();
    let script = engine
        .compile(
            "s",
            "fn f(ee, reps) { let s = 0; for i in 0..5000 { s += i; } s }",
        )
        .expect("compiles");
    let reps = common::scene();
    let mut evaluator = script.bind(&engine, &reps);
    for _ in 0..10 {
        assert_eq!(
            evaluator
                .cost("f", &Isometry3::identity())
                .expect("within the limit"),
            12497500.0
        );
    }
}

#[test]
fn unbounded_recursion_stops_at_the_call_depth_limit() {
    let engine = untimed();
    assert_limit(
        &engine,
        "call depth",
        "fn down(n) { down(n + 1) }\nfn f(ee, reps) { down(0) }",
    );
    assert_limit(&engine, "call depth", "fn f(ee, reps) { f(ee, reps) }");
    assert_limit(
        &engine,
        "call depth",
        "fn ping(n) { pong(n) }\nfn pong(n) { ping(n) }\nfn f(ee, reps) { ping(1) }",
    );
}

#[test]
fn huge_strings_arrays_and_maps_stop_at_the_size_limits() {
    let engine = untimed();
    assert_limit(
        &engine,
        "string size",
        "fn f(ee, reps) { let s = \"x\"; loop { s += s; } }",
    );
    assert_limit(
        &engine,
        "string size",
        "fn f(ee, reps) { let s = \"x\"; s.pad(100000000, \"y\"); 0 }",
    );
    assert_limit(
        &engine,
        "array size",
        "fn f(ee, reps) { let a = []; loop { a.push(1); } }",
    );
    assert_limit(
        &engine,
        "array size",
        "fn f(ee, reps) { let a = []; a.pad(100000000, 0); 0 }",
    );
    assert_limit(
        &engine,
        "array size",
        "fn f(ee, reps) { let a = [1]; loop { a += a; } }",
    );
    // Rhai checks a map's size when the map is next used (passed to a function, returned), not
    // on each insertion: a map that is filled and dropped stops at the operation limit
    // instead. Memory stays bounded by the operation limit either way.
    assert_limit(
        &engine,
        "map size",
        "fn f(ee, reps) { let m = #{}; for i in 0..5000 { m[\"k\" + i] = i; } m.len() }",
    );
}

#[test]
fn expensive_operations_stop_at_the_time_budget() {
    // `contains` compares a whole array in one operation: 100 000 operations of it are ten
    // seconds, which the operation limit alone allowed.
    let engine = Engine::default();
    assert_eq!(
        engine.limits().time_budget,
        Some(trex_constraints::DEFAULT_TIME_BUDGET)
    );
    assert_limit(
        &engine,
        "time",
        "fn f(ee, reps) {\n  let a = [];\n  a.pad(1000, 1.5);\n  loop { a.contains(2.0); }\n}",
    );
    let err = run(
        &engine,
        "fn f(ee, reps) { let a = []; a.pad(1000, 1.5); for i in 0..100000 { a.index_of(2.0); } 0 }",
    )
    .unwrap_err();
    assert!(
        err.to_string()
            .ends_with("function f: stopped at the limit on time (50 ms)"),
        "{err}"
    );
    // Without a budget the same call is bounded by its operations only.
    let engine = Engine::new(Limits {
        time_budget: None,
        ..Limits::default()
    });
    assert_eq!(engine.limits().time_budget, None);
}

#[test]
fn the_fault_reports_scripts_fail_at_once() {
    // 2000 sorts of a 9999-element array, each one operation: 57 s of solve before. Arrays
    // are limited to 1000 elements now, which keeps any one operation under a millisecond.
    assert_limit(
        &Engine::default(),
        "array size",
        "fn f(ee, reps) { let a = []; a.pad(9999, 1.5); for i in 0..2000 { a.sort(); a.reverse(); } 0.0 }",
    );
    assert_eq!(Limits::default().max_array_size, 1_000);
    // A function curried 2000 times a call (7.7 s of solve): `curry` does not compile.
    assert_compile_error(
        "fn f(ee, reps) {\n  let f = |x| x;\n  for i in 0..2000 { f = f.curry(i); }\n  0.0\n}",
        "cannot curry functions",
    );
    assert_compile_error(
        "fn f(ee, reps) {\n  let g = |x, y| x + y;\n  curry(g, 1).call(2)\n}",
        "cannot curry functions",
    );
    // Closures that capture still work: Rhai curries the captured values itself.
    assert_eq!(
        run(
            &Engine::default(),
            "fn f(ee, reps) { let k = 2; let g = |x| x * k; g.call(3) }"
        )
        .expect("a capturing closure"),
        6.0
    );
}

fn assert_compile_error(code: &str, expect: &str) {
    let start = Instant::now();
    let result = Engine::default().compile("stage 3", code);
    println!(
        "rejected in {:?}: {:?}",
        start.elapsed(),
        result.as_ref().err()
    );
    match result {
        Err(ConstraintError::Compile {
            stage,
            message,
            line,
        }) => {
            assert_eq!(stage, "stage 3");
            assert!(line.is_some(), "no line for {code}");
            assert!(message.contains(expect), "`{code}`: {message}");
        }
        Err(other) => panic!("`{code}`: expected a compile error, got {other}"),
        Ok(_) => panic!("`{code}` compiled"),
    }
}

#[test]
fn import_and_eval_do_not_compile() {
    assert_compile_error("import \"x\" as x;\nfn f(ee, reps) { 0 }", "import");
    assert_compile_error("fn f(ee, reps) {\n  import \"std\" as s;\n  0\n}", "import");
    assert_compile_error("fn f(ee, reps) { eval(\"1 + 1\") }", "eval");
    assert_compile_error("fn f(ee, reps) { let e = eval; 0 }", "eval");
}

#[test]
fn eval_through_a_function_pointer_fails_at_run_time() {
    let engine = Engine::default();
    for code in [
        "fn f(ee, reps) { Fn(\"eval\").call(\"1\") }",
        "fn f(ee, reps) { call(Fn(\"eval\"), \"1\") }",
    ] {
        let result = run(&engine, code);
        assert!(
            matches!(&result, Err(ConstraintError::Runtime { function, .. }) if function == "f"),
            "`{code}`: {result:?}"
        );
    }
}

#[test]
fn there_is_no_file_process_clock_or_module_access() {
    let engine = Engine::default();
    // Paths (`std::fs::read`) need modules, which are compiled out: a compile error.
    for code in [
        "fn f(ee, reps) { std::fs::read(\"/etc/passwd\") }",
        "fn f(ee, reps) { std::process::Command::new(\"sh\") }",
    ] {
        let start = Instant::now();
        let result = engine.compile("stage 4", code);
        println!(
            "rejected in {:?}: {:?}",
            start.elapsed(),
            result.as_ref().err()
        );
        assert!(
            matches!(result, Err(ConstraintError::Compile { .. })),
            "`{code}` compiled"
        );
    }
    // Everything else a script might try is simply not there: a call to a function that
    // does not exist is rejected at compile time (`unknown function`), and one whose name
    // is only known at run time fails when it runs.
    for call in [
        "open(\"/etc/passwd\")",
        "read_file(\"/etc/passwd\")",
        "File(\"/etc/passwd\")",
        "system(\"ls\")",
        "exec(\"ls\")",
        "spawn(\"ls\")",
        "http_get(\"http://example.com\")",
        "sleep(10)",
        "timestamp()",
        "exit()",
        "parse_json(\"{}\")",
        "\"/etc/passwd\".open()",
        "Fn(\"open\").call(\"/etc/passwd\")",
        "call(Fn(\"sys\" + \"tem\"), \"ls\")",
    ] {
        let start = Instant::now();
        let result = run(&engine, &format!("fn f(ee, reps) {{\n  {call}\n}}"));
        println!("{call:<32} failed in {:?}: {result:?}", start.elapsed());
        match result {
            Err(ConstraintError::Runtime {
                stage,
                function,
                line,
                message,
                ..
            }) => {
                assert_eq!(
                    (stage.as_str(), function.as_str(), line),
                    ("stage 2", "f", Some(2))
                );
                assert!(message.contains("Function not found"), "{call}: {message}");
            }
            Err(ConstraintError::Compile {
                stage,
                line,
                message,
            }) => {
                assert_eq!((stage.as_str(), line), ("stage 2", Some(2)));
                // `spawn` is a reserved word in Rhai; the rest are unknown functions.
                assert!(
                    message.contains("unknown function") || message.contains("reserved"),
                    "{message}"
                );
            }
            other => panic!("`{call}`: expected an error, got {other:?}"),
        }
        assert!(start.elapsed() < QUICK);
    }
}

#[test]
fn a_top_level_with_side_effects_is_rejected() {
    assert_compile_error("print(\"loaded\");\nfn f(ee, reps) { 0 }", "top level");
    assert_compile_error("fn f(ee, reps) { 0 }\nlet x = 1;", "top level");
    assert_compile_error("const K = 0.05;\nfn f(ee, reps) { 0 }", "top level");
    // Using it is caught first, and the message says where constants go.
    assert_compile_error("const K = 0.05;\nfn f(ee, reps) { K }", "inside");
    assert_compile_error("fn f(ee, reps) { 0 }\nloop { }", "top level");
    let err = Engine::default()
        .compile("s", "fn f(ee, reps) { 0 }\n\nf(1, 2);")
        .err()
        .expect("rejected");
    assert_eq!(err.line(), Some(3), "{err}");
}

#[test]
fn calls_to_functions_that_do_not_exist_are_compile_errors() {
    assert_compile_error(
        "fn f(ee, reps) {\n  angle_between(ee.z, up())\n}",
        "unknown function `angle_between`",
    );
    assert_compile_error(
        "fn f(ee, reps) {\n  ee.z.length_of()\n}",
        "unknown function `length_of`",
    );
    assert_compile_error(
        "fn f(ee, reps) {\n  norm(ee.z, up())\n}",
        "`norm` takes 1 argument(s), not 2",
    );
    assert_compile_error(
        "fn gap(a, b) { norm(a - b) }\nfn f(ee, reps) {\n  gap(ee.pos)\n}",
        "`gap` takes 2 argument(s), not 1",
    );
    assert_compile_error(
        "fn f(ee, reps) {\n  let g = |x| x * 2;\n  g(3)\n}",
        "unknown function `g`",
    );
    // What does exist compiles: prelude, packages, methods, closures, helpers, keywords.
    let engine = Engine::default();
    for code in [
        "fn f(ee, reps) { ee.z.norm() + norm(ee.z) }",
        "fn f(ee, reps) { let g = |x| x * 2; g.call(3) }",
        "fn f(ee, reps) { [1, 2].map(|x| x * 2).len() + [3, 1].reduce(|a, b| a + b, 0) }",
        "fn gap(a, b) { norm(a - b) }\nfn f(ee, reps) { gap(ee.pos, up()) }",
        "fn f(ee, reps) { print(type_of(1)); debug(is_def_fn(\"f\", 2)); 0 }",
        "fn f(ee, reps) { let a = [1, 2]; a.push(3); if a.contains(2) && 2 in a { a.len() } else { 0 } }",
    ] {
        engine
            .compile("s", code)
            .unwrap_or_else(|e| panic!("`{code}`: {e}"));
    }
}

#[test]
fn compile_errors_name_the_stage_and_line() {
    let err = Engine::default()
        .compile("lift", "fn f(ee, reps) {\n  let a = 1;\n  a +* 2\n}")
        .err()
        .expect("does not parse");
    assert_eq!((err.stage(), err.line()), ("lift", Some(3)), "{err}");
    assert!(err.to_string().starts_with("stage \"lift\""), "{err}");
    // Undefined variables are caught at compile time.
    let err = Engine::default()
        .compile("lift", "fn f(ee, reps) {\n  target + 1\n}")
        .err()
        .expect("rejected");
    assert!(
        err.to_string().contains("target") && err.line() == Some(2),
        "{err}"
    );
    // Expressions nested beyond the depth limit.
    let deep = format!(
        "fn f(ee, reps) {{ {}1{} }}",
        "(".repeat(500),
        ")".repeat(500)
    );
    assert!(matches!(
        Engine::default().compile("deep", &deep),
        Err(ConstraintError::Compile { .. })
    ));
}

#[test]
fn runtime_errors_name_stage_function_and_the_line_inside_helpers() {
    let engine = Engine::default();
    let code = "fn helper(v) {\n  normalize(v)\n}\n\nfn f(ee, reps) {\n  let d = helper(vec3(0, 0, 0));\n  d.z\n}";
    let err = run(&engine, code).unwrap_err();
    match &err {
        ConstraintError::Runtime {
            stage,
            function,
            line,
            message,
            ..
        } => {
            assert_eq!(
                (stage.as_str(), function.as_str(), *line),
                ("stage 2", "f", Some(2))
            );
            assert!(
                message.contains("helper") && message.contains("zero length"),
                "{message}"
            );
        }
        other => panic!("{other:?}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("stage \"stage 2\"")
            && text.contains("function f")
            && text.contains("line 2"),
        "{text}"
    );

    let err = run(&engine, "fn f(ee, reps) {\n  throw \"no grasp\";\n}").unwrap_err();
    assert!(err.to_string().ends_with("(line 2): no grasp"), "{err}");
}

#[test]
fn runtime_errors_say_whether_they_depend_on_how_long_the_data_is() {
    let engine = Engine::default();
    let kind = |code: &str| match run(&engine, code) {
        Err(ConstraintError::Runtime { kind, .. }) => kind,
        other => panic!("`{code}`: expected a run-time error, got {other:?}"),
    };
    // `common::scene()`'s red block has 2 points.
    for code in [
        "fn f(ee, reps) { reps[\"red block\"].points[7].z }",
        "fn f(ee, reps) { \"ab\".sub_string(5, 1).len() + \"ab\"[9].len() }",
    ] {
        assert_eq!(kind(code), RuntimeKind::OutOfRange, "{code}");
    }
    for code in [
        "fn f(ee, reps) { relu(ee.z.z > 0) }",
        "fn f(ee, reps) { ee.pos + 1 }",
        "fn f(ee, reps) { ee.elbow }",
        "fn f(ee, reps) { reps[\"purple block\"].point.z }",
    ] {
        assert_eq!(kind(code), RuntimeKind::Other, "{code}");
    }
    // What the values caused: another trial's values might not.
    for code in [
        "fn f(ee, reps) { normalize(vec3(0, 0, 0)).z }",
        "fn f(ee, reps) { throw \"no\" }",
    ] {
        assert_eq!(kind(code), RuntimeKind::Domain, "{code}");
    }
}

#[test]
fn an_unknown_function_lists_the_available_ones() {
    let engine = Engine::default();
    let script = engine
        .compile(
            "place",
            "fn above(ee, reps) { 0 }\nfn level(ee, reps) { 0 }\nfn helper(x) { x }",
        )
        .expect("compiles");
    assert_eq!(script.functions(), vec!["above", "level"]);
    assert!(script.has_function("above") && !script.has_function("helper"));
    let reps = common::scene();
    let err = script
        .bind(&engine, &reps)
        .cost("helper", &Isometry3::identity())
        .unwrap_err();
    match &err {
        ConstraintError::UnknownFunction {
            stage,
            function,
            available,
        } => {
            assert_eq!((stage.as_str(), function.as_str()), ("place", "helper"));
            assert_eq!(available, &vec!["above".to_owned(), "level".to_owned()]);
        }
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("above, level"), "{err}");
}

#[test]
fn the_engine_keeps_working_after_failures() {
    let engine = Engine::default();
    let reps = common::scene();
    let script = engine
        .compile(
            "s",
            "fn spin(ee, reps) { loop { } }\nfn deep(ee, reps) { deep(ee, reps) }\nfn ok(ee, reps) { ee.pos.z }",
        )
        .expect("compiles");
    let mut evaluator = script.bind(&engine, &reps);
    let ee = Isometry3::translation(0.0, 0.0, 0.25);
    for _ in 0..3 {
        assert!(matches!(
            evaluator.cost("spin", &ee),
            Err(ConstraintError::Limit { .. })
        ));
        assert!(matches!(
            evaluator.cost("deep", &ee),
            Err(ConstraintError::Limit { .. })
        ));
        assert_eq!(evaluator.cost("ok", &ee).expect("still evaluates"), 0.25);
    }
    // A failed compile leaves the engine usable for the next plan's script.
    assert!(engine.compile("bad", "fn f(ee, reps) {").is_err());
    assert!(engine.compile("bad", "print(1);").is_err());
    assert_eq!(
        run(&engine, "fn f(ee, reps) { 3/2 }").expect("evaluates"),
        1.5
    );
}

#[test]
fn scripts_cannot_leak_state_between_calls() {
    let engine = Engine::default();
    let script = engine
        .compile(
            "s",
            "fn f(ee, reps) { let a = reps[\"red block\"].points; a.push(vec3(0, 0, 0)); a.len() }",
        )
        .expect("compiles");
    let reps = common::scene();
    let mut evaluator = script.bind(&engine, &reps);
    // The array is a copy each call: the representation itself never grows.
    for _ in 0..3 {
        assert_eq!(
            evaluator
                .cost("f", &Isometry3::identity())
                .expect("evaluates"),
            3.0
        );
    }
}

#[test]
fn one_engine_serves_many_threads() {
    let engine = Engine::default();
    let script = engine
        .compile(
            "s",
            "fn f(ee, reps) { distance(ee.pos, reps[\"green block\"].point) }",
        )
        .expect("compiles");
    let reps = common::scene();
    std::thread::scope(|scope| {
        for t in 0..2 {
            let (engine, script, reps) = (&engine, &script, &reps);
            scope.spawn(move || {
                let mut evaluator = script.bind(engine, reps);
                for i in 0..200 {
                    let x = 0.5 + 0.001 * (i + t) as f64;
                    let cost = evaluator
                        .cost("f", &Isometry3::translation(x, 0.1, 0.025))
                        .expect("evaluates");
                    assert!((cost - (x - 0.5)).abs() < 1e-12);
                }
            });
        }
    });
}

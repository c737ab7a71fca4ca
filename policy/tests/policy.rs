//! Policies on real representations: every action, the stage names they name, and each way a
//! policy can be wrong — at compile time, by type, on these values, or stopped by the sandbox.

use std::time::{Duration, Instant};

use trex_constraints::{Point3, Rep, Reps, Transition};
use trex_policy::{Action, ITEM, Policy, PolicyError, default_limits};
use trex_sandbox::LimitKind;

/// A pile of toys (ordered most exposed first, every toy carrying the order), a drawer, and
/// the box the toys go into.
fn scene(drawer: &str) -> Reps {
    let mut reps = Reps::default();
    let order = vec!["pink bear".to_string(), "yellow duck".to_string()];
    reps.insert("pink bear", Rep::Order(order.clone()));
    reps.insert("yellow duck", Rep::Order(order));
    reps.insert(
        "drawer",
        Rep::StateMachine {
            states: vec!["closed".into(), "open".into()],
            current: drawer.into(),
            transitions: vec![Transition {
                from: "closed".into(),
                to: "open".into(),
                trigger: "pull the handle".into(),
            }],
        },
    );
    reps.insert("brown box", Rep::points(vec![Point3::new(0.5, -0.1, 0.03)]));
    reps
}

fn decide(script: &str, reps: &Reps) -> Result<Action, PolicyError> {
    Policy::compile("the stage", script)?.decide(reps)
}

fn compile_error(script: &str) -> PolicyError {
    match Policy::compile("the stage", script) {
        Ok(policy) => panic!("{script} compiled: {policy:?}"),
        Err(e) => e,
    }
}

#[test]
fn each_action_is_decided_from_states_and_orders() {
    let reps = scene("closed");
    assert_eq!(decide("fn policy(reps) { run() }", &reps), Ok(Action::Run));
    assert_eq!(
        decide(
            r#"fn policy(reps) { repeat(reps["pink bear"].order) }"#,
            &reps
        ),
        Ok(Action::Repeat {
            items: vec!["pink bear".into(), "yellow duck".into()],
            through: None,
        })
    );
    assert_eq!(
        decide(
            r#"fn policy(reps) { repeat(reps["yellow duck"].order, "drop {item} into the box") }"#,
            &reps
        ),
        Ok(Action::Repeat {
            items: vec!["pink bear".into(), "yellow duck".into()],
            through: Some("drop {item} into the box".into()),
        })
    );
    // A block that ends where it starts is the stage alone.
    assert_eq!(
        decide(
            r#"fn policy(reps) { repeat(["a", "b"], "the stage") }"#,
            &reps
        ),
        Ok(Action::Repeat {
            items: vec!["a".into(), "b".into()],
            through: None,
        })
    );
    let drawer = r#"
fn policy(reps) {
    if reps["drawer"].state == "closed" {
        go_to("pull the drawer open")
    } else {
        finish("the drawer is " + reps["drawer"].state + " already")
    }
}"#;
    assert_eq!(
        decide(drawer, &scene("closed")),
        Ok(Action::Goto("pull the drawer open".into()))
    );
    assert_eq!(
        decide(drawer, &scene("open")),
        Ok(Action::Finish("the drawer is open already".into()))
    );
    // An empty order is a block run for no element.
    assert_eq!(
        decide("fn policy(reps) { repeat([]) }", &reps),
        Ok(Action::Repeat {
            items: vec![],
            through: None
        })
    );
}

#[test]
fn a_policy_uses_the_prelude_helpers_and_reps_item() {
    let reps = scene("closed").with_item("yellow duck");
    // Helpers, prelude maths on a point, the transitions' maps, the bound element.
    let script = r#"
fn next_after(order, done) {
    let rest = [];
    for name in order { if name != done { rest.push(name); } }
    rest
}
fn policy(reps) {
    let high = reps["brown box"].point.z > 0.02;
    let pull = reps["drawer"].transitions[0].trigger;
    if high && pull == "pull the handle" && 3/2 == 1.5 {
        repeat(next_after(reps[reps.item].order, reps.item))
    } else {
        run()
    }
}"#;
    assert_eq!(
        decide(script, &reps),
        Ok(Action::Repeat {
            items: vec!["pink bear".into()],
            through: None
        })
    );
}

#[test]
fn the_stage_names_a_policy_passes_are_listed_with_their_lines() {
    let policy = Policy::compile(
        "pick the next toy",
        "fn policy(reps) {\n    if false {\n        go_to(\"pick the next toy\")\n    }\n    \
         let name = \"computed\";\n    go_to(name);\n    repeat([], \"drop it\")\n}",
    )
    .expect("compiles");
    assert_eq!(policy.stage(), "pick the next toy");
    // Dead code counts; a computed name cannot be seen.
    assert_eq!(
        policy.named_stages(),
        [
            ("pick the next toy".to_string(), Some(3)),
            ("drop it".to_string(), Some(7)),
        ]
    );
    assert_eq!(policy.repeat_ends(), [("drop it".to_string(), Some(7))]);
    assert!(policy.repeats());
    let plain = Policy::compile("s", "fn policy(reps) { finish(\"done\") }").expect("compiles");
    assert!(plain.named_stages().is_empty());
    assert!(!plain.repeats());
    // A repeat in a helper is a repeat too.
    let helper = Policy::compile(
        "s",
        "fn all(names) { repeat(names) }\nfn policy(reps) { all([]) }",
    )
    .expect("compiles");
    assert!(helper.repeats());
    assert_eq!(ITEM, "{item}");
}

#[test]
fn compile_errors_name_the_stage_the_line_and_what_to_write() {
    let err = compile_error("fn policy(reps) {\n    let x = ;\n}");
    assert!(
        matches!(&err, PolicyError::Compile { line: Some(2), .. }),
        "{err:?}"
    );
    assert!(
        err.to_string()
            .starts_with("stage \"the stage\": the policy does not compile (line 2): "),
        "{err}"
    );

    let err = compile_error("let order = [];\nfn policy(reps) { run() }");
    assert_eq!(err.line(), Some(1));
    assert!(err.to_string().contains("only `fn` definitions"), "{err}");

    let err = compile_error("fn policy(reps) {\n    open(\"/etc/passwd\")\n}");
    assert_eq!(err.line(), Some(2));
    assert!(
        err.to_string().contains("unknown function `open`")
            && err.to_string().contains("neither an action"),
        "{err}"
    );

    let err = compile_error("fn policy(reps) { go_to() }");
    assert!(
        err.to_string()
            .contains("`go_to` takes 1 argument(s), not 0"),
        "{err}"
    );

    // Rhai reserves `goto`: the error says what to write instead.
    let err = compile_error("fn policy(reps) {\n  goto(\"open\")\n}");
    assert_eq!(err.line(), Some(2));
    assert!(err.to_string().contains("write go_to(\"stage\")"), "{err}");

    // No file, clock or eval.
    let err = compile_error("fn policy(reps) { eval(\"run()\") }");
    assert!(err.to_string().contains("cannot evaluate code"), "{err}");

    for script in ["fn decide(reps) { run() }", "fn policy(reps, ee) { run() }"] {
        let err = compile_error(script);
        assert!(
            matches!(err, PolicyError::NoPolicyFunction { .. }),
            "{script}: {err:?}"
        );
        assert!(
            err.to_string().starts_with(
                "stage \"the stage\": the policy defines no fn policy(reps); it defines "
            ),
            "{err}"
        );
    }
    assert_eq!(
        compile_error("fn decide(reps) { run() }").detail(),
        "the policy defines no fn policy(reps); it defines decide/1"
    );
}

#[test]
fn reading_what_the_representations_lack_is_a_type_error() {
    let reps = scene("closed");
    let cases = [
        // A field the kind does not have.
        (
            r#"fn policy(reps) { repeat(reps["drawer"].order) }"#,
            "is a state_machine representation",
        ),
        // An object that is not there.
        (
            r#"fn policy(reps) { repeat(reps["toys"].order) }"#,
            "reps has no object \"toys\"",
        ),
        // reps.item outside a repeated block.
        (
            r#"fn policy(reps) { go_to(reps.item) }"#,
            "reps.item is not set",
        ),
        // Names that are not strings.
        (
            r#"fn policy(reps) { repeat([1, 2]) }"#,
            "element 0 of names is a i64",
        ),
        // An action called with the wrong types.
        (
            r#"fn policy(reps) { repeat(reps["drawer"].state) }"#,
            "no such function for these argument types",
        ),
    ];
    for (script, says) in cases {
        let err = decide(script, &reps).unwrap_err();
        assert!(matches!(err, PolicyError::Type { .. }), "{script}: {err:?}");
        assert!(err.is_plan_error(), "{script}");
        assert!(err.to_string().contains(says), "{script}: {err}");
        assert!(
            err.to_string()
                .starts_with("stage \"the stage\": the policy failed (line 1): "),
            "{err}"
        );
    }
}

#[test]
fn returning_no_action_says_what_to_return() {
    let reps = scene("closed");
    let err = decide("fn policy(reps) { 5 }", &reps).unwrap_err();
    assert_eq!(
        err.to_string(),
        "stage \"the stage\": the policy returned a i64; it must return run(), repeat(names), \
         repeat(names, \"last stage\"), go_to(\"stage\") or finish(\"why\")"
    );
    let err = decide("fn policy(reps) { let next = run(); }", &reps).unwrap_err();
    assert!(
        matches!(&err, PolicyError::BadAction { found, .. } if found.contains("without a `;`")),
        "{err:?}"
    );
    assert!(err.is_plan_error());
}

#[test]
fn failures_on_these_values_are_runtime_errors_with_their_line() {
    let reps = scene("closed");
    let err = decide(
        "fn policy(reps) {\n    throw \"no toy is reachable\";\n}",
        &reps,
    )
    .unwrap_err();
    assert_eq!(
        err,
        PolicyError::Runtime {
            stage: "the stage".into(),
            line: Some(2),
            message: "no toy is reachable".into(),
        }
    );
    assert!(!err.is_plan_error());
    let err = decide(
        "fn third(order) {\n    order[2]\n}\nfn policy(reps) { go_to(third(reps[\"pink bear\"].order)) }",
        &reps,
    )
    .unwrap_err();
    assert!(
        matches!(err, PolicyError::Runtime { line: Some(2), .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("(in third)"), "{err}");
}

#[test]
fn an_endless_loop_or_recursion_is_stopped_and_named_as_the_policy() {
    let reps = scene("closed");
    // With the default limits, whichever of the operation count and the time budget is
    // reached first stops it.
    let err = decide("fn policy(reps) {\n    loop { }\n}", &reps).unwrap_err();
    assert!(
        matches!(
            &err,
            PolicyError::Limit {
                kind: LimitKind::Operations | LimitKind::Time,
                ..
            }
        ),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(
        text.starts_with("stage \"the stage\": the policy was stopped at the limit on ")
            && text.contains("without endless loops or recursion"),
        "{text}"
    );
    assert!(err.is_plan_error());

    let err = decide(
        "fn deeper(n) { deeper(n + 1) }\nfn policy(reps) { deeper(0) }",
        &reps,
    )
    .unwrap_err();
    assert!(
        matches!(
            &err,
            PolicyError::Limit {
                kind: LimitKind::CallDepth,
                ..
            }
        ),
        "{err:?}"
    );

    // The wall-time budget alone (no operation limit) stops a loop too, and says so in ms.
    let limits = trex_sandbox::Limits {
        max_operations: 0,
        time_budget: Some(Duration::from_millis(20)),
        ..default_limits()
    };
    let policy = Policy::compile_with_limits(
        "spin",
        "fn policy(reps) {\n    let n = 0;\n    while true { n += 1; }\n    run()\n}",
        limits,
    )
    .expect("compiles");
    let start = Instant::now();
    let err = policy.decide(&reps).unwrap_err();
    let took = start.elapsed();
    assert!(
        matches!(
            &err,
            PolicyError::Limit { stage, kind: LimitKind::Time, limit: 20, .. } if stage == "spin"
        ),
        "{err:?}"
    );
    assert!(
        err.to_string().contains("the limit on time (20 ms)"),
        "{err}"
    );
    assert!(took >= Duration::from_millis(20), "stopped early: {took:?}");
    // Generous: the machine may be busy; without the budget this would never return.
    assert!(took < Duration::from_secs(2), "took {took:?}");
    // The next decision starts its clock afresh.
    let quick = Policy::compile_with_limits("quick", "fn policy(reps) { run() }", default_limits())
        .expect("compiles");
    assert_eq!(quick.decide(&reps), Ok(Action::Run));
}

#[test]
fn actions_print_as_the_script_writes_them() {
    assert_eq!(Action::Run.to_string(), "run()");
    assert_eq!(
        Action::Repeat {
            items: vec!["a".into(), "b".into()],
            through: Some("c".into())
        }
        .to_string(),
        "repeat([\"a\", \"b\"], \"c\")"
    );
    assert_eq!(Action::Goto("x".into()).to_string(), "go_to(\"x\")");
    assert_eq!(
        Action::Finish("done".into()).to_string(),
        "finish(\"done\")"
    );
    assert_eq!(default_limits().time_budget, Some(trex_policy::TIME_BUDGET));
}

/// The Policies section of the prelude the VLM reads (`constraints/src/prelude.md`).
fn documented_section() -> &'static str {
    let doc = trex_constraints::Engine::prelude_doc();
    let start = doc
        .find("## Policies")
        .expect("the prelude documents policies");
    let rest = &doc[start + 3..];
    &rest[..rest.find("\n## ").unwrap_or(rest.len())]
}

#[test]
fn every_documented_action_decides_as_documented() {
    let section = documented_section();
    let actions: Vec<&str> = section
        .lines()
        .filter(|line| line.starts_with("| `"))
        .filter_map(|line| line.split('`').nth(1))
        .collect();
    assert_eq!(
        actions,
        [
            "run()",
            "repeat(names)",
            "repeat(names, \"last stage\")",
            "go_to(\"stage name\")",
            "finish(\"why\")"
        ]
    );
    let expected = [
        Action::Run,
        Action::Repeat {
            items: vec!["a".into()],
            through: None,
        },
        Action::Repeat {
            items: vec!["a".into()],
            through: Some("last stage".into()),
        },
        Action::Goto("stage name".into()),
        Action::Finish("why".into()),
    ];
    for (action, expected) in actions.iter().zip(expected) {
        let script = format!("fn policy(reps) {{\n    let names = [\"a\"];\n    {action}\n}}");
        assert_eq!(decide(&script, &Reps::default()), Ok(expected), "{action}");
    }
}

#[test]
fn the_documented_examples_compile_and_decide() {
    let examples: Vec<&str> = documented_section()
        .split("```policy")
        .skip(1)
        .map(|block| block.split("```").next().unwrap_or_default())
        .collect();
    assert_eq!(examples.len(), 2, "the order example and the state example");
    let toys = Policy::compile("choose the next toy", examples[0]).expect("compiles");
    let mut reps = Reps::default();
    let order = vec!["purple car".to_string(), "yellow duck".to_string()];
    reps.insert("yellow duck", Rep::Order(order.clone()));
    reps.insert("purple car", Rep::Order(order.clone()));
    assert_eq!(
        toys.decide(&reps),
        Ok(Action::Repeat {
            items: order,
            through: Some("drop the toy into the box".into())
        })
    );
    let drawer = Policy::compile("check the drawer", examples[1]).expect("compiles");
    assert_eq!(
        drawer.named_stages(),
        [("grasp the drawer handle".to_string(), Some(5))]
    );
    assert_eq!(
        drawer.decide(&scene("closed")),
        Ok(Action::Goto("grasp the drawer handle".into()))
    );
    assert_eq!(
        drawer.decide(&scene("open")),
        Ok(Action::Finish("the drawer is already open".into()))
    );
}

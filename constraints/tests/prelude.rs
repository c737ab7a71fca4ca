//! Every prelude function, on ints and floats alike, and the documentation's coverage of them.

mod common;

use std::collections::BTreeSet;
use std::f64::consts::PI;

use common::{assert_close, eval, eval_at, value};
use trex_constraints::{ConstraintError, Engine, Isometry3, Vector3};

/// (expression, expected value). Vector results are checked through a scalar of them.
const SAMPLES: &[(&str, f64)] = &[
    // Numbers: ints and floats mix, `/` of two ints is float division.
    ("3/2", 1.5),
    ("let x = 3; x /= 2; x", 1.5),
    ("let x = 3.0; x /= 2; x", 1.5),
    ("7/7", 1.0),
    ("1 + 0.5", 1.5),
    ("2 ** 3", 8.0),
    ("sqrt(4)", 2.0),
    ("sqrt(2.25)", 1.5),
    ("abs(-2)", 2.0),
    ("abs(-2.5)", 2.5),
    ("max(1, 2)", 2.0),
    ("max(1, 2.5)", 2.5),
    ("max(3.5, 2)", 3.5),
    ("max(1.5, 2.5)", 2.5),
    ("min(1, 2)", 1.0),
    ("min(1, 0.5)", 0.5),
    ("min(-1.5, 2)", -1.5),
    ("sq(3)", 9.0),
    ("sq(-0.5)", 0.25),
    ("clamp(5, 0, 1)", 1.0),
    ("clamp(-0.5, 0, 1)", 0.0),
    ("clamp(0.25, 0, 1.0)", 0.25),
    ("relu(-3)", 0.0),
    ("relu(0.2)", 0.2),
    ("pow(2, 10)", 1024.0),
    ("pow(4, 0.5)", 2.0),
    ("pow(2.0, -1)", 0.5),
    ("lerp(0, 10, 0.25)", 2.5),
    ("lerp(1.0, 3, 0.5)", 2.0),
    (
        "distance(lerp(vec3(0, 0, 0), vec3(2, 4, 6), 0.5), vec3(1, 2, 3))",
        0.0,
    ),
    ("pi()", PI),
    ("deg(pi())", 180.0),
    ("rad(180)", PI),
    ("rad(90.0)", PI / 2.0),
    ("sin(0)", 0.0),
    ("cos(0)", 1.0),
    ("tan(0.0)", 0.0),
    ("asin(1)", PI / 2.0),
    ("acos(1)", 0.0),
    ("atan(1)", PI / 4.0),
    ("atan2(1, 1)", PI / 4.0),
    ("atan2(0.0, -1)", PI),
    ("exp(0)", 1.0),
    ("ln(1)", 0.0),
    ("log10(1000)", 3.0),
    ("floor(1.7)", 1.0),
    ("floor(2)", 2.0),
    ("ceiling(1.2)", 2.0),
    ("round(2.5)", 3.0),
    ("sign(-3)", -1.0),
    ("sign(0.5)", 1.0),
    ("sign(0)", 0.0),
    // vec3: construction, components, operators.
    ("vec3(1, 2, 3).x", 1.0),
    ("vec3(1, 2.5, 3).y", 2.5),
    ("vec3(1, 2, 3.5).z", 3.5),
    ("let v = vec3(1, 2, 3); v.x = 5; v.x", 5.0),
    ("let v = vec3(1, 2, 3); v.z = 0.5; v.z", 0.5),
    ("up().z", 1.0),
    ("(vec3(1, 2, 3) + vec3(1, 1, 1)).y", 3.0),
    ("(vec3(1, 2, 3) - vec3(1, 1, 1)).z", 2.0),
    ("(-vec3(1, 2, 3)).x", -1.0),
    ("(vec3(1, 2, 3) * 2).z", 6.0),
    ("(vec3(1, 2, 3) * 0.5).y", 1.0),
    ("(2 * vec3(1, 2, 3)).x", 2.0),
    ("(0.5 * vec3(1, 2, 3)).z", 1.5),
    ("(vec3(1, 2, 3) / 2).z", 1.5),
    ("(vec3(1, 2, 3) / 0.5).x", 2.0),
    (
        "let v = vec3(1, 2, 3); v += vec3(1, 1, 1); v -= vec3(0, 0, 2); v.z",
        2.0,
    ),
    ("let v = vec3(2, 4, 6); v /= 2; v.z", 3.0),
    ("if vec3(1, 2, 3) == vec3(1, 2, 3) { 1 } else { 0 }", 1.0),
    ("if vec3(1, 2, 3) != vec3(1, 2, 4) { 1 } else { 0 }", 1.0),
    ("norm(vec3(3, 4, 0))", 5.0),
    ("length(vec3(0, 3, 4))", 5.0),
    ("vec3(3, 4, 0).norm()", 5.0),
    ("distance(vec3(1, 1, 1), vec3(1, 1, 3))", 2.0),
    ("dot(vec3(1, 2, 3), vec3(4, 5, 6))", 32.0),
    (
        "distance(cross(vec3(1, 0, 0), vec3(0, 1, 0)), vec3(0, 0, 1))",
        0.0,
    ),
    ("norm(normalize(vec3(3, 4, 12)))", 1.0),
    ("normalize(vec3(0, 0, 5)).z", 1.0),
    ("angle(vec3(1, 0, 0), vec3(0, 1, 0))", PI / 2.0),
    ("angle(vec3(1, 0, 0), vec3(-2, 0, 0))", PI),
    ("angle(vec3(1, 1, 0), vec3(2, 2, 0))", 0.0),
    ("deg(angle(vec3(1, 0, 0), vec3(1, 1, 0)))", 45.0),
    (
        "distance(project(vec3(1, 2, 3), vec3(0, 0, 10)), vec3(0, 0, 3))",
        0.0,
    ),
    (
        "distance(project_on_plane(vec3(1, 2, 3), vec3(0, 0, 2)), vec3(1, 2, 0))",
        0.0,
    ),
    (
        "distance_to_plane(vec3(5, 5, 0.3), vec3(0, 0, 0.1), up())",
        0.2,
    ),
    (
        "distance_to_plane(vec3(5, 5, 0.0), vec3(0, 0, 0.1), up())",
        -0.1,
    ),
    (
        "distance_to_line(vec3(0, 1, 5), vec3(0, 0, 0), vec3(0, 0, 1))",
        1.0,
    ),
    // √(1² + 4²): the nearest point of the segment is its end (0, 0, 1).
    (
        "distance_to_segment(vec3(0, 1, 5), vec3(0, 0, 0), vec3(0, 0, 1))",
        4.123105625617661,
    ),
    (
        "distance_to_segment(vec3(0, 1, 0.5), vec3(0, 0, 0), vec3(0, 0, 1))",
        1.0,
    ),
    (
        "distance_to_segment(vec3(0, 3, 4), vec3(0, 0, 0), vec3(0, 0, 0))",
        5.0,
    ),
    // Arrays.
    ("mean([1, 2, 3, 4])", 2.5),
    (
        "distance(mean([vec3(0, 0, 0), vec3(2, 4, 6)]), vec3(1, 2, 3))",
        0.0,
    ),
    ("sum([1, 2.5, 3])", 6.5),
    ("sum([vec3(1, 0, 0), vec3(1, 2, 0)]).y", 2.0),
    ("sum([])", 0.0),
    ("max_of([1, 5.5, 3])", 5.5),
    ("min_of([4, -1, 3.5])", -1.0),
    ("let a = [1, 2]; a.push(3); a.len()", 3.0),
    (
        "let s = 0; for p in [vec3(1, 0, 0), vec3(2, 0, 0)] { s += p.x; } s",
        3.0,
    ),
    ("let s = 0; for i in 0..4 { s += i; } s", 6.0),
    ("let f = |p| p.z; f.call(vec3(1, 2, 3))", 3.0),
    (
        "[vec3(0, 0, 1), vec3(0, 0, -1)].filter(|p| p.z > 0).len()",
        1.0,
    ),
    ("[1, 2, 3].map(|x| x * 2)[2]", 6.0),
    // The end effector (identity pose in these samples).
    ("norm(ee.pos)", 0.0),
    ("ee.x.x + ee.y.y + ee.z.z", 3.0),
    ("dot(ee.x, ee.y) + dot(ee.y, ee.z) + dot(ee.z, ee.x)", 0.0),
    // Representations (see common::scene).
    ("reps[\"green block\"].point.y", 0.1),
    ("reps[\"red block\"].points.len()", 2.0),
    ("reps[\"red block\"].points[1].x", 0.42),
    ("reps[\"cup\"].vector.start.x", 0.6),
    ("reps[\"cup\"].vector.end.z", 0.1),
    ("reps[\"cup\"].vector.dir.z", 1.0),
    ("reps[\"cup\"].vector.length", 0.1),
    ("reps[\"cup\"].vectors.len()", 1.0),
    ("reps[\"box\"].pose.pos.x", 0.3),
    // The box is turned 90° about z: its x axis is the world's y axis.
    ("distance(reps[\"box\"].pose.x, vec3(0, 1, 0))", 0.0),
    ("distance(reps[\"box\"].pose.y, vec3(-1, 0, 0))", 0.0),
    ("reps[\"box\"].pose.z.z", 1.0),
    (
        "if reps[\"drawer\"].state == \"closed\" { 1 } else { 0 }",
        1.0,
    ),
    ("reps[\"drawer\"].states.len()", 2.0),
    (
        "if reps[\"drawer\"].transitions[0].trigger == \"pull handle\" { 1 } else { 0 }",
        1.0,
    ),
    (
        "if reps[\"stack\"].order[0] == \"top block\" { 1 } else { 0 }",
        1.0,
    ),
    (
        "if reps[\"cup\"].name == \"cup\" && reps[\"cup\"].kind == \"vectors\" { 1 } else { 0 }",
        1.0,
    ),
    (
        "if \"cup\" in reps && !(\"plate\" in reps) { 1 } else { 0 }",
        1.0,
    ),
    ("reps.names().len()", 7.0),
    // Poses.
    (
        "distance(to_world(reps[\"box\"].pose, vec3(0.1, 0, 0)), vec3(0.3, 0.3, 0.05))",
        0.0,
    ),
    (
        "distance(to_local(reps[\"box\"].pose, vec3(0.3, 0.3, 0.05)), vec3(0.1, 0, 0))",
        0.0,
    ),
    ("rot_angle(ee, reps[\"box\"].pose)", PI / 2.0),
    ("rot_angle(reps[\"box\"].pose, reps[\"box\"].pose)", 0.0),
    // Results: a bool is 0 when true, 1 when false.
    ("1 < 2", 0.0),
    ("1 > 2", 1.0),
];

#[test]
fn every_sample_evaluates_to_its_value() {
    let mut failures = Vec::new();
    for &(body, expected) in SAMPLES {
        match eval(body) {
            Ok(v) if (v - expected).abs() < 1e-9 => {}
            Ok(v) => failures.push(format!("`{body}`: expected {expected}, got {v}")),
            Err(e) => failures.push(format!("`{body}`: {e}")),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_end_effector_axes_are_the_rotation_columns() {
    // Top-down grasp: approach axis z pointing down, fingers closing along world y.
    let rotation = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        -1.0, 0.0, 0.0, //
        0.0, 1.0, 0.0, //
        0.0, 0.0, -1.0,
    ));
    let ee = Isometry3::from_parts(
        nalgebra::Translation3::new(0.4, 0.1, 0.3),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    );
    let at = |body: &str| eval_at(body, &ee).unwrap_or_else(|e| panic!("{body}: {e}"));
    assert_close(at("distance(ee.pos, vec3(0.4, 0.1, 0.3))"), 0.0, "ee.pos");
    assert_close(at("distance(ee.z, vec3(0, 0, -1))"), 0.0, "ee.z");
    assert_close(at("distance(ee.y, vec3(0, 1, 0))"), 0.0, "ee.y");
    assert_close(at("distance(ee.x, vec3(-1, 0, 0))"), 0.0, "ee.x");
    assert_close(at("distance(ee.x, cross(ee.y, ee.z))"), 0.0, "right-handed");
    assert_close(at("angle(ee.z, -up())"), 0.0, "top-down");
    assert_close(
        at("distance(to_world(ee, vec3(0, 0, 0.1)), vec3(0.4, 0.1, 0.2))"),
        0.0,
        "to_world(ee)",
    );
}

#[test]
fn degenerate_geometry_is_an_error_not_a_silent_number() {
    for body in [
        "normalize(vec3(0, 0, 0)).x",
        "angle(vec3(0, 0, 0), up())",
        "project(up(), vec3(0, 0, 0)).x",
        "distance_to_line(up(), vec3(1, 1, 1), vec3(1, 1, 1))",
        "(up() / 0).z",
        "1 / 0",
        "mean([])",
        "max_of([])",
        "mean([vec3(1, 0, 0), 2]).x",
        "clamp(0.5, 1, 0)",
    ] {
        match eval(body) {
            Err(ConstraintError::Runtime { message, line, .. }) => {
                assert_eq!(line, Some(2), "`{body}`: {message}");
            }
            other => panic!("`{body}`: expected a runtime error, got {other:?}"),
        }
    }
}

#[test]
fn results_must_be_finite_numbers_or_bools() {
    for (body, found) in [
        ("1.0 / 0.0", "inf"),
        ("sqrt(-1)", "NaN"),
        ("up()", "vec3"),
        ("\"cost\"", "string"),
        ("let c = 1;", "()"),
    ] {
        match eval(body) {
            Err(ConstraintError::BadResult {
                found: f,
                function,
                stage,
            }) => {
                assert!(f.contains(found), "`{body}`: found {f}");
                assert_eq!((stage.as_str(), function.as_str()), ("test", "f"));
            }
            other => panic!("`{body}`: expected BadResult, got {other:?}"),
        }
    }
    assert_eq!(value("7"), 7.0, "an int result is a float cost");
}

#[test]
fn reading_a_missing_object_or_field_names_what_exists() {
    let err = eval("reps[\"plate\"].point.x").unwrap_err().to_string();
    assert!(err.contains("no object \"plate\""), "{err}");
    assert!(
        err.contains("\"cup\" (vectors)") && err.contains("\"box\" (pose)"),
        "{err}"
    );

    let err = eval("reps[\"red block\"].pose.pos.x")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("\"red block\"")
            && err.contains("points")
            && err.contains(".point and .points"),
        "{err}"
    );
    let err = eval("reps[\"cup\"].point.x").unwrap_err().to_string();
    assert!(err.contains(".vector and .vectors, not .point"), "{err}");
    let err = eval("reps[\"box\"].position.x").unwrap_err().to_string();
    assert!(
        err.contains("position") && err.contains("pose .pose"),
        "{err}"
    );
    let err = eval("ee.rotation.x").unwrap_err().to_string();
    assert!(
        err.contains("rotation") && err.contains(".pos .x .y .z"),
        "{err}"
    );
}

#[test]
fn print_and_debug_go_to_the_logger_not_stdout() {
    let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let sink = std::sync::Arc::clone(&lines);
    let engine = Engine::default().with_logger(move |line| {
        sink.lock()
            .expect("the log sink is not poisoned")
            .push(line.to_owned())
    });
    let script = engine
        .compile(
            "log stage",
            "fn f(ee, reps) {\n  print(\"d = \" + distance(ee.pos, vec3(0, 0, 1)));\n  debug(vec3(1, 2, 3));\n  0\n}",
        )
        .expect("compiles");
    let reps = common::scene();
    script
        .bind(&engine, &reps)
        .cost("f", &Isometry3::translation(0.0, 0.0, 0.0))
        .expect("evaluates");
    let lines = lines.lock().expect("the log sink is not poisoned");
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert_eq!(lines[0], "d = 1.0");
    assert!(
        lines[1].contains("log stage")
            && lines[1].contains("line 3")
            && lines[1].contains("vec3(1, 2, 3)"),
        "{}",
        lines[1]
    );
}

#[test]
fn the_documentation_covers_only_and_all_tested_functions() {
    let doc = Engine::prelude_doc();
    // Every `name(` inside a backtick span of the tables and lists.
    let mut documented = BTreeSet::new();
    for span in doc.split('`').skip(1).step_by(2) {
        let mut rest = span;
        while let Some(open) = rest.find('(') {
            let name: String = rest[..open]
                .chars()
                .rev()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect();
            if !name.is_empty() && !name.starts_with(char::is_numeric) {
                documented.insert(name);
            }
            rest = &rest[open + 1..];
        }
    }
    // Names used in the doc's own code that are not prelude functions, and print/debug, which
    // print_and_debug_go_to_the_logger_not_stdout tests.
    for not_prelude in [
        "print",
        "debug",
        "fn",
        "name",
        "gap",
        "red_above_green",
        "grasp_block",
        "tilt_cup",
        "beside_box",
        "keep_upright",
        "if",
        // The Policies section: a policy's function and its actions, which trex-policy
        // registers and tests (its tests also compile the section's examples as policies).
        "policy",
        "run",
        "repeat",
        "go_to",
        "finish",
    ] {
        documented.remove(not_prelude);
    }
    let tested: String = SAMPLES
        .iter()
        .map(|(b, _)| *b)
        .collect::<Vec<_>>()
        .join(" ");
    let untested: Vec<&String> = documented
        .iter()
        .filter(|name| {
            !tested.contains(&format!("{name}(")) && !tested.contains(&format!(".{name}("))
        })
        .collect();
    assert!(
        untested.is_empty(),
        "documented but not tested: {untested:?}"
    );
    // And the doc's examples compile.
    let engine = Engine::default();
    for block in doc.split("```rhai").skip(1) {
        let code = block.split("```").next().unwrap_or_default();
        engine
            .compile("doc", code)
            .unwrap_or_else(|e| panic!("a documented example does not compile: {e}\n{code}"));
    }
}

#[test]
fn a_function_can_be_called_many_times_with_moving_poses() {
    let engine = Engine::default();
    let script = engine
        .compile("s", "fn height(ee, reps) { ee.pos.z }")
        .expect("compiles");
    let reps = common::scene();
    let mut evaluator = script.bind(&engine, &reps);
    for i in 0..1000 {
        let z = i as f64 * 0.001;
        let cost = evaluator
            .cost(
                "height",
                &Isometry3::new(Vector3::new(0.0, 0.0, z), Vector3::zeros()),
            )
            .expect("evaluates");
        assert_close(cost, z, "height");
    }
}

#[test]
fn named_points_are_read_by_name_and_a_wrong_name_lists_the_right_ones() {
    assert_close(
        value(r#"distance(reps["mug"].named["handle"], vec3(0.7, 0, 0.05))"#),
        0.0,
        "named[…]",
    );
    assert_close(
        value(r#"distance(reps["mug"].named.rim, vec3(0.65, 0, 0.1))"#),
        0.0,
        ".named.rim",
    );
    assert_close(value(r#"reps["mug"].named.names().len()"#), 2.0, "names()");
    assert_close(
        value(r#"distance(reps["mug"].point, reps["mug"].named.handle)"#),
        0.0,
        "the first point is the first named",
    );
    let message = |body: &str| match eval(body) {
        Err(ConstraintError::Runtime { message, .. }) => message,
        other => panic!("`{body}` should fail at run time, got {other:?}"),
    };
    let wrong = message(r#"reps["mug"].named["spout"].x"#);
    assert!(
        wrong.contains(r#"reps["mug"].named has no point "spout"; its points are "handle", "rim""#),
        "{wrong}"
    );
    let unnamed = message(r#"reps["green block"].named.handle.x"#);
    assert!(
        unnamed.contains(r#"reps["green block"] has no .named: its tool does not name its points"#),
        "{unnamed}"
    );
}

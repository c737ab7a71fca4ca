//! The operators on a rendered fixture frame (three 5 cm blocks, known geometry), and the
//! sandbox's limits and errors.

use serde_json::{Value, json};
use std::sync::Arc;
use std::time::{Duration, Instant};
use trex_conformance::fixtures::{BoxObject, Frame, Scene};
use trex_plugin_api::std_types::RStr;
use trex_vision_script::pixels::back_project;
use trex_vision_script::{Limits, Sandbox, ScriptError, ScriptFrame};

fn script_frame(frame: &Frame, objects: &[&str]) -> Arc<ScriptFrame> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    Arc::new(ScriptFrame::from_request(&frame.request(&names, "pick it up")).expect("valid frame"))
}

fn blocks() -> Arc<ScriptFrame> {
    script_frame(&Scene::blocks().render(), &["red block", "green block"])
}

fn run(frame: &Arc<ScriptFrame>, script: &str) -> Value {
    match Sandbox::default().run(frame, script) {
        Ok(run) => run.value,
        Err(e) => panic!("{script}\nfailed: {e}"),
    }
}

fn fails(frame: &Arc<ScriptFrame>, script: &str) -> ScriptError {
    match Sandbox::default().run(frame, script) {
        Ok(run) => panic!("{script}\nshould fail, gave {}", run.value),
        Err(e) => e,
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"))
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn the_red_blocks_top_face_centre_back_projects_within_a_centimetre() {
    let scene = Scene::blocks();
    let frame = script_frame(&scene.render(), &["red block"]);
    let value = run(
        &frame,
        r#"let b = largest(components(color_mask("red"))); centroid(top_face(b))"#,
    );
    let p = back_project(&frame, [f(&value[0]), f(&value[1])], 2).expect("depth there");
    let truth = scene.truth_top_center("red block").expect("red block");
    let truth = scene
        .camera
        .world_from_camera
        .inverse_transform_point(&truth);
    let err = distance(p.to_array(), [truth.x, truth.y, truth.z]);
    println!(
        "red block top-face centre: {:.1} mm from the truth",
        err * 1e3
    );
    assert!(err < 0.01, "{err} m");
}

#[test]
fn masks_blobs_and_their_geometry() {
    let frame = blocks();
    let v = run(
        &frame,
        r#"
        let red = color_mask("red");
        let green = color_mask("green block");
        let blobs = components(red | green);
        let r = largest(components(red));
        #{
            n: blobs.len(),
            red: area(red), green: area(green),
            union: area(red | green), both: area(red & green), minus: area(red - red),
            not: area(!red), not2: area(mask_not(red)),
            and2: area(mask_and(red, r)), or2: area(mask_or(r, green)), minus2: area(mask_minus(red, r)),
            blob_area: r.area, blob_area2: area(r), centroid: r.centroid, c2: centroid(red),
            bbox: bbox(r), bbox2: r.bbox,
            top: extreme_point(r, "top"), bottom: extreme_point(r, "bottom"),
            left: extreme_point(r, "left"), right: extreme_point(r, "right"),
            edges: area(edges(r)), face: area(top_face(r)), face_wide: area(top_face(r, 0.1)),
            opened: area(open_mask(r, 2)), closed: area(close_mask(r, 2)),
            dilated: area(dilate_mask(r, 1)), eroded: area(erode_mask(r, 1)),
            elongation: elongation(r), axis: principal_axis(r),
            filtered: filter_area(blobs, 0, 10).len(), nearest: nearest(blobs, r.centroid).area,
            size: image_size(), region: search_region(), objects: objects(), instruction: instruction(),
            type: type_of(r),
        }"#,
    );
    println!("{v:#}");
    assert_eq!(v["n"], json!(2), "two blocks");
    let (red, green) = (f(&v["red"]), f(&v["green"]));
    assert!(red > 500.0 && green > 500.0, "{v}");
    assert_eq!(f(&v["union"]), red + green);
    assert_eq!(v["both"], json!(0));
    assert_eq!(v["minus"], json!(0));
    assert_eq!(f(&v["not"]), 640.0 * 480.0 - red);
    assert_eq!(v["not"], v["not2"]);
    assert_eq!(f(&v["and2"]), f(&v["blob_area"]));
    assert_eq!(f(&v["or2"]), f(&v["blob_area"]) + green);
    assert!(f(&v["minus2"]) < 0.02 * red, "specks only: {}", v["minus2"]);
    assert_eq!(v["blob_area"], v["blob_area2"]);
    assert_eq!(v["bbox"], v["bbox2"]);
    let b: Vec<f64> = v["bbox"].as_array().expect("bbox").iter().map(f).collect();
    for (name, (u, vv)) in ["top", "bottom", "left", "right"]
        .iter()
        .map(|s| (*s, (f(&v[*s][0]), f(&v[*s][1]))))
    {
        assert!(
            u >= b[0] && u <= b[2] && vv >= b[1] && vv <= b[3],
            "{name} in the box"
        );
    }
    assert_eq!(f(&v["top"][1]), b[1]);
    assert_eq!(f(&v["bottom"][1]), b[3]);
    assert_eq!(f(&v["left"][0]), b[0]);
    assert_eq!(f(&v["right"][0]), b[2]);
    let (c, c2) = (&v["centroid"], &v["c2"]);
    assert!((f(&c[0]) - f(&c2[0])).abs() < 2.0 && (f(&c[1]) - f(&c2[1])).abs() < 2.0);
    let blob = f(&v["blob_area"]);
    let edges = f(&v["edges"]);
    assert!(
        edges > 20.0 && edges < 0.5 * blob,
        "edges {edges} of {blob}"
    );
    let face = f(&v["face"]);
    assert!(
        face > 0.2 * blob && face < 0.8 * blob,
        "top face {face} of {blob}"
    );
    assert_eq!(
        f(&v["face_wide"]),
        blob,
        "a 10 cm band holds the whole 5 cm block"
    );
    assert!(f(&v["opened"]) <= blob && f(&v["closed"]) >= blob);
    assert!(f(&v["dilated"]) > blob && f(&v["eroded"]) < blob);
    assert!(
        f(&v["elongation"]) < 0.4,
        "a cube is not elongated: {}",
        v["elongation"]
    );
    assert!(f(&v["axis"][1][0]) >= f(&v["axis"][0][0]), "points right");
    assert_eq!(v["filtered"], json!(0));
    assert_eq!(v["nearest"], v["blob_area"]);
    assert_eq!(v["size"], json!([640, 480]));
    assert_eq!(v["region"], json!([0, 0, 639, 479]));
    assert_eq!(v["objects"], json!(["red block", "green block"]));
    assert_eq!(v["instruction"], json!("pick it up"));
    assert_eq!(v["type"], json!("blob"));
}

#[test]
fn a_bar_has_a_long_axis_along_it() {
    let bar = BoxObject::new(
        "red bar",
        [0.45, 0.0, 0.015],
        [0.03, 0.20, 0.03],
        0.0,
        [200, 30, 30],
    );
    let scene = Scene::on_table(vec![bar]);
    let frame = script_frame(&scene.render(), &["red bar"]);
    let v = run(
        &frame,
        r#"let b = largest(components(color_mask("red")));
           #{axis: principal_axis(b), e: elongation(b), len: distance_px(principal_axis(b)[0], principal_axis(b)[1]),
             mid: midpoint([0, 0], [10, 20]), lerp: lerp([0, 0], [10, 20], 0.25)}"#,
    );
    println!("{v}");
    assert!(f(&v["e"]) > 0.6, "a bar is elongated: {}", v["e"]);
    // The bar runs along world y, which the camera (looking along -x) sees as image u.
    let (a0, a1) = (&v["axis"][0], &v["axis"][1]);
    let (du, dv) = (f(&a1[0]) - f(&a0[0]), f(&a1[1]) - f(&a0[1]));
    assert!(
        du > 0.0 && dv.abs() < 0.1 * du,
        "along u, pointing right: {du} {dv}"
    );
    assert!(f(&v["len"]) > 100.0, "spans the bar: {}", v["len"]);
    assert_eq!(v["mid"], json!([5.0, 10.0]));
    assert_eq!(v["lerp"], json!([2.5, 5.0]));
}

#[test]
fn colour_depth_and_height_masks_agree_on_the_blocks() {
    let frame = blocks();
    let v = run(
        &frame,
        r#"
        let red = largest(components(color_mask("red")));
        let c = centroid(red);
        let z = depth_at(c[0], c[1]);
        #{
            z: z,
            near: area(depth_mask(z - 0.04, z + 0.04) & red),
            high: area(height_mask(0.01, 0.2) & red),
            raised: area(height_mask(0.01, 0.2)),
            hsv: area(hsv_mask(345, 15, 0.45, 0.15) & red),
            rgb: area(rgb_distance_mask(200, 30, 30, 60) & red),
            rgb_at: rgb_at(c[0], c[1]),
        }"#,
    );
    println!("{v}");
    let red = run(&frame, r#"largest(components(color_mask("red"))).area"#);
    let red = f(&red);
    assert!((0.3..1.5).contains(&f(&v["z"])), "metres: {}", v["z"]);
    assert!(f(&v["near"]) > 0.9 * red);
    assert!(f(&v["high"]) > 0.7 * red, "most of the block is above 1 cm");
    assert!(
        f(&v["raised"]) > 3.0 * red * 0.7,
        "three blocks stand out of the table"
    );
    assert_eq!(f(&v["hsv"]), red, "the named red is this HSV range");
    assert!(
        f(&v["rgb"]) > 0.3 * red,
        "shaded faces are further from the base colour"
    );
    let rgb = &v["rgb_at"];
    assert!(f(&rgb[0]) > 2.0 * f(&rgb[1]), "red: {rgb}");
    let empty = script_frame(&Scene::blocks().render().empty_depth(), &["red block"]);
    assert_eq!(run(&empty, "depth_at(320, 240)"), Value::Null);
    assert_eq!(run(&empty, r#"area(depth_mask(0, 10))"#), json!(0));
}

#[test]
fn unknown_functions_fail_at_compile_time_with_their_name_and_line() {
    let frame = blocks();
    for (script, name, line) in [
        ("let x = 1;\nlet t = open(\"/etc/passwd\");\nt", "open", 2),
        ("read_file(\"/etc/passwd\")", "read_file", 1),
        (
            "let e = 1;\n\nif e > 0 { system(\"ls\") } else { 0 }",
            "system",
            3,
        ),
        (
            "// only called if false\nif false { env(\"HOME\") } else { 1 }",
            "env",
            2,
        ),
        (
            "let m = color_mask(\"red\");\nm.save(\"/tmp/x.png\")",
            "save",
            2,
        ),
    ] {
        let e = fails(&frame, script);
        assert!(matches!(e, ScriptError::Compile { .. }), "{script}: {e:?}");
        assert_eq!(e.line(), Some(line), "{script}: {e}");
        let text = e.to_string();
        assert!(
            text.contains(&format!("unknown function `{name}`")),
            "{text}"
        );
        assert!(text.contains(&format!("(line {line})")), "{text}");
    }
    let e = fails(&frame, "components(color_mask(\"red\"), 1, 2)");
    assert!(
        e.to_string().contains("takes 1 or 2 argument(s), not 3"),
        "{e}"
    );
    let e = fails(&frame, "eval(\"1 + 1\")");
    assert!(matches!(e, ScriptError::Compile { .. }), "{e:?}");
    let e = fails(&frame, "let a = 1;\nb + 1");
    assert!(
        matches!(e, ScriptError::Compile { line: Some(2), .. }),
        "undefined variable: {e:?}"
    );
    let e = fails(&frame, "let a = ;");
    assert!(
        matches!(e, ScriptError::Compile { line: Some(1), .. }),
        "{e:?}"
    );
    let e = fails(&frame, "import \"x\" as y; 1");
    assert!(
        matches!(e, ScriptError::Compile { .. }),
        "no modules: {e:?}"
    );
}

#[test]
fn runaway_scripts_stop_at_a_limit_quickly() {
    let frame = blocks();
    let limits = Limits::default();
    let cases = [
        ("let x = 0;\nloop { x += 1; }", "operations"),
        ("let i = 0;\nwhile true { i += 1 }", "operations"),
        (
            "for i in 0..100000 {\n  color_mask(\"red\");\n}",
            "pixel work",
        ),
        ("fn f(x) { f(x + 1) }\nf(0)", "call depth"),
        ("let s = \"x\";\nloop { s += s; }", "string size"),
        ("let a = [];\nloop { a.push(1); }", "array size"),
        ("let a = [];\nloop { a = [a]; }", "array size"),
    ];
    for (script, what) in cases {
        let start = Instant::now();
        let e = fails(&frame, script);
        let took = start.elapsed();
        println!("{what}: {e} ({:.0} ms)", took.as_secs_f64() * 1e3);
        match &e {
            ScriptError::Limit { what: w, .. } => assert_eq!(w, what, "{script}: {e}"),
            other => panic!("{script}: expected the {what} limit, got {other:?}"),
        }
        assert!(took < Duration::from_secs(20), "{script} took {took:?}");
        assert!(e.line().is_some(), "{script}: {e}");
    }
    assert_eq!(limits.max_operations, 2_000_000);
    // A script catching the pixel-budget error does not get to finish either.
    let e = fails(
        &frame,
        "for i in 0..100000 { try { color_mask(\"red\"); } catch (e) { } }\n1",
    );
    assert!(
        matches!(&e, ScriptError::Limit { what, .. } if what == "pixel work"),
        "{e}"
    );
}

#[test]
fn runtime_errors_say_what_and_where() {
    let frame = blocks();
    let cases = [
        (
            "let m = color_mask(\"red\");\nlet c = centroid(largest([]));\nc",
            2,
            "()",
        ),
        ("color_mask(\"chartreuse thing\")", 1, "no colour word"),
        ("let x = 1;\ncolor_mask(3)", 2, "color_mask"),
        ("centroid(color_mask(\"purple\"))", 1, "empty"),
        ("depth_at(5000, 2)", 1, "outside"),
        ("open_mask(color_mask(\"red\"), 99)", 1, "0..=20"),
        ("extreme_point(color_mask(\"red\"), \"up\")", 1, "\"top\""),
        ("hsv_mask(0, 400, 0, 0)", 1, "h_max"),
        (
            "let f = 1;\nthrow \"no handle visible\";",
            2,
            "no handle visible",
        ),
        ("filter_area([1, 2], 0, 10)", 1, "must be a blob"),
        (
            "mask_and(color_mask(\"red\"), 3)",
            1,
            "must be a mask or a blob",
        ),
    ];
    for (script, line, says) in cases {
        let e = fails(&frame, script);
        println!("{e}");
        assert!(matches!(e, ScriptError::Runtime { .. }), "{script}: {e:?}");
        assert_eq!(e.line(), Some(line), "{script}: {e}");
        assert!(
            e.to_string().contains(says),
            "{script}: {e} should say {says}"
        );
    }
}

#[test]
fn results_are_json_and_masks_are_not_results() {
    let frame = blocks();
    assert_eq!(
        run(&frame, "#{a: [1, 2.5], b: (), c: \"x\", d: true}"),
        json!({"a": [1, 2.5], "b": null, "c": "x", "d": true})
    );
    assert_eq!(
        run(&frame, "let x = 1;"),
        Value::Null,
        "a trailing ; gives ()"
    );
    for script in [
        "color_mask(\"red\")",
        "#{\"red block\": components(color_mask(\"red\"))}",
        "1.0 / 0.0",
        "let a = []; for i in 0..30 { a = [a]; } a",
    ] {
        let e = fails(&frame, script);
        assert!(
            matches!(e, ScriptError::BadResult { line: Some(_), .. }),
            "{script}: {e:?}"
        );
        println!("{e}");
    }
    let e = fails(&frame, "let m = color_mask(\"red\");\nm");
    assert!(
        e.to_string().contains("a mask") && e.to_string().contains("line 2"),
        "{e}"
    );
}

#[test]
fn prints_are_kept_and_every_documented_operator_exists() {
    let frame = blocks();
    let run = Sandbox::default()
        .run(
            &frame,
            "print(\"hello\");\ndebug(largest(components(color_mask(\"red\"))));\n1",
        )
        .expect("runs");
    assert_eq!(run.log[0], "hello");
    assert!(run.log[1].starts_with("line 2: blob("), "{:?}", run.log);
    assert!(run.pixel_work > 0);
    // Each operator of the prelude's tables is a function the engine knows.
    let prelude = trex_vision_script::PRELUDE;
    let mut documented = Vec::new();
    for line in prelude.lines().filter(|l| l.starts_with("| `")) {
        for cell in line.split('|').nth(1).into_iter() {
            for part in cell.split('`').skip(1).step_by(2) {
                if let Some(name) = part.split('(').next().filter(|_| part.contains('(')) {
                    documented.push(name.trim().to_string());
                }
            }
        }
    }
    documented.sort();
    documented.dedup();
    assert!(documented.len() > 25, "{documented:?}");
    for name in &documented {
        let script = format!("let f = Fn(\"{name}\"); is_def_fn(\"{name}\", 0) || true");
        run_ok(&frame, &script);
        // A compile-time unknown-function error would name it; calling with a wrong number of
        // arguments instead says how many it takes.
        let e = Sandbox::default().run(&frame, &format!("{name}(1, 2, 3, 4, 5, 6)"));
        let text = e.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(
            !text.contains("unknown function"),
            "{name} is documented but unknown: {text}"
        );
    }
}

fn run_ok(frame: &Arc<ScriptFrame>, script: &str) {
    if let Err(e) = Sandbox::default().run(frame, script) {
        panic!("{script}: {e}");
    }
}

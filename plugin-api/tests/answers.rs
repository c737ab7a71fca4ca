//! What the host accepts as a tool's answer: partial results and named points.

use trex_plugin_api::{
    Extraction, InputKind, Manifest, PluginError, Point3, Representation, RepresentationKind,
};

fn point(x: f64) -> Representation {
    Representation::Points(vec![Point3::new(x, 0.0, 0.5)].into())
}

fn corners_tool() -> Manifest {
    Manifest::new("Corners", "1")
        .inputs(&[InputKind::RgbImage, InputKind::ObjectList])
        .output(
            RepresentationKind::Points,
            "corners: two points, camera frame",
        )
        .format(serde_json::json!([
            {"x": "float", "y": "float", "z": "float"},
            {"x": "float", "y": "float", "z": "float"}
        ]))
        .summary("two corners")
        .point_names(&["left", "right"])
}

#[test]
fn per_object_keeps_what_was_found_and_says_why_the_rest_was_not() {
    let answer = Extraction::per_object(["red block", "purple unicorn"], |object| match object {
        "red block" => Ok((point(0.1), Some(0.9))),
        _ => Err(PluginError::not_found(object, "no purple pixels")),
    })
    .expect("a not found is not the call's failure");
    assert!(answer.get("red block").is_some());
    assert_eq!(
        answer.missing_reason("purple unicorn"),
        Some("no purple pixels")
    );
    assert_eq!(
        answer.problems(RepresentationKind::Points, &["red block", "purple unicorn"]),
        Vec::<String>::new()
    );
}

#[test]
fn per_object_ends_the_call_on_any_other_error_naming_the_object() {
    let error = Extraction::per_object(["red block", "green block"], |object| match object {
        "red block" => Ok((point(0.1), None)),
        _ => Err(PluginError::internal("the model server is down")),
    })
    .expect_err("an internal error is the call's");
    assert_eq!(error.object(), Some("green block"));
}

#[test]
fn every_object_asked_for_is_answered_or_missing_exactly_once() {
    let asked = ["red block", "green block"];
    let mut silent = Extraction::new().with("red block", point(0.1));
    let problems = silent.problems(RepresentationKind::Points, &asked);
    assert!(
        problems
            .iter()
            .any(|p| p.contains("'green block' was asked for but is neither")),
        "{problems:?}"
    );
    silent.push_missing("green block", "no green pixels");
    assert!(
        silent
            .problems(RepresentationKind::Points, &asked)
            .is_empty()
    );
    silent.push_missing("red block", "no red pixels");
    silent.push_missing("blue block", "no blue pixels");
    silent.push_missing("green block", " ");
    let problems = silent
        .problems(RepresentationKind::Points, &asked)
        .join("; ");
    for expected in [
        "'red block' is both answered and reported missing",
        "'blue block' is reported missing but was not asked for",
        "'green block' is reported missing twice",
        "'green block' is reported missing without a reason",
    ] {
        assert!(problems.contains(expected), "{expected}: {problems}");
    }
}

#[test]
fn every_object_missing_is_an_answer_not_an_empty_result() {
    let mut none = Extraction::new();
    assert_eq!(
        none.problems(RepresentationKind::Points, &["red block"])[0],
        "the result holds no objects"
    );
    none.push_missing("red block", "no red pixels");
    assert!(
        none.problems(RepresentationKind::Points, &["red block"])
            .is_empty()
    );
}

#[test]
fn named_points_are_checked_in_the_manifest_and_in_every_answer() {
    let tool = corners_tool();
    assert_eq!(tool.problems(), Vec::<String>::new());
    let two = Extraction::new().with(
        "box",
        Representation::Points(vec![Point3::new(0.0, 0.0, 1.0), Point3::new(0.1, 0.0, 1.0)].into()),
    );
    assert!(tool.answer_problems(&two, &["box"]).is_empty());
    let one = Extraction::new().with("box", point(0.0));
    assert_eq!(
        tool.answer_problems(&one, &["box"]),
        ["'box' has 1 points but the tool names 2 (left, right)"]
    );

    let three = corners_tool().point_names(&["left", "right", "left"]);
    let problems = three.problems().join("; ");
    assert!(
        problems.contains("point name 'left' is declared twice"),
        "{problems}"
    );
    assert!(
        problems.contains("3 point names for an output format of 2 points"),
        "{problems}"
    );
    let vectors = corners_tool().output(RepresentationKind::Vectors, "not points");
    assert!(
        vectors
            .problems()
            .iter()
            .any(|p| p.contains("the output kind is vectors, not points")),
        "{:?}",
        vectors.problems()
    );
}

//! Representations: ARCHITECTURE.md's JSON in all its shapes, precise errors, rigid motion.

use std::f64::consts::FRAC_PI_2;

use serde_json::{Value, json};
use trex_constraints::{Isometry3, Point3, Rep, Reps, RepsError, Transition, Vector3};

/// ARCHITECTURE.md's example extract output, with numbers filled in (a pose turned 90° about z).
fn design_example() -> Value {
    json!({"tool": "CenterPointExtractor", "elapsed_s": 0.004,
     "objects": {
       "red block":  {"kind": "points",  "points": [[0.41, -0.12, 0.025]]},
       "hammer":     {"kind": "vectors", "vectors": [{"start": [0.5, 0.0, 0.02], "end": [0.5, 0.2, 0.02]}]},
       "plush cat":  {"kind": "pose",    "pose": [[0.0, -1.0, 0.0, 0.3], [1.0, 0.0, 0.0, 0.1], [0.0, 0.0, 1.0, 0.05], [0.0, 0.0, 0.0, 1.0]]},
       "drawer":     {"kind": "state_machine", "states": ["closed", "open"], "current": "closed",
                      "transitions": [{"from": "closed", "to": "open", "trigger": "pull handle"}]},
       "stack":      {"kind": "order",   "order": ["top block", "middle block"]},
       "dog legs":   {"kind": "sub_image", "offset": [10, 20], "size": [64, 48], "path": "legs.png"}}})
}

#[test]
fn reads_every_kind_of_the_design_example() {
    let reps = Reps::from_json(&design_example()).expect("the design example parses");
    assert_eq!(
        reps.get("red block"),
        Some(&Rep::points(vec![Point3::new(0.41, -0.12, 0.025)]))
    );
    assert_eq!(
        reps.get("hammer"),
        Some(&Rep::Vectors(vec![(
            Point3::new(0.5, 0.0, 0.02),
            Point3::new(0.5, 0.2, 0.02)
        )]))
    );
    let Some(Rep::Pose(cat)) = reps.get("plush cat") else {
        panic!("plush cat is a pose: {:?}", reps.get("plush cat"));
    };
    let expected = Isometry3::new(
        Vector3::new(0.3, 0.1, 0.05),
        Vector3::new(0.0, 0.0, FRAC_PI_2),
    );
    assert!(
        (cat.to_homogeneous() - expected.to_homogeneous())
            .abs()
            .max()
            < 1e-12,
        "{cat}"
    );
    assert_eq!(
        reps.get("drawer"),
        Some(&Rep::StateMachine {
            states: vec!["closed".into(), "open".into()],
            current: "closed".into(),
            transitions: vec![Transition {
                from: "closed".into(),
                to: "open".into(),
                trigger: "pull handle".into()
            }],
        })
    );
    assert_eq!(
        reps.get("stack"),
        Some(&Rep::Order(vec!["top block".into(), "middle block".into()]))
    );
    // A sub-image is a crop for a finer tool, not geometry: it is not a representation here.
    assert_eq!(reps.get("dog legs"), None);
    let kinds: Vec<(String, &str)> = reps.kinds().into_iter().collect();
    assert_eq!(
        kinds,
        vec![
            ("drawer".to_owned(), "state_machine"),
            ("hammer".to_owned(), "vectors"),
            ("plush cat".to_owned(), "pose"),
            ("red block".to_owned(), "points"),
            ("stack".to_owned(), "order"),
        ]
    );
}

#[test]
fn to_json_round_trips() {
    let reps = Reps::from_json(&design_example()).expect("parses");
    let again = Reps::from_json(&reps.to_json()).expect("its own output parses");
    assert_eq!(reps.kinds(), again.kinds());
    for (name, rep) in &reps.0 {
        match (rep, &again.0[name]) {
            (Rep::Pose(a), Rep::Pose(b)) => {
                assert!((a.to_homogeneous() - b.to_homogeneous()).abs().max() < 1e-12)
            }
            (a, b) => assert_eq!(a, b, "{name}"),
        }
    }
}

#[test]
fn accepts_bare_maps_maps_of_results_and_arrays_of_results() {
    let bare_objects = json!({"objects": {"a": {"kind": "points", "points": [[1, 2, 3]]}}});
    let bare_map = json!({"a": {"kind": "points", "points": [[1, 2, 3]]}});
    let by_tool = json!({
        "CenterPointExtractor": {"tool": "CenterPointExtractor", "objects": {"a": {"kind": "points", "points": [[1, 2, 3]]}}},
        "AxisExtractor": {"objects": {"b": {"kind": "vectors", "vectors": []}}}
    });
    for value in [&bare_objects, &bare_map] {
        let reps = Reps::from_json(value).expect("parses");
        assert_eq!(
            reps.get("a"),
            Some(&Rep::points(vec![Point3::new(1.0, 2.0, 3.0)]))
        );
    }
    let reps = Reps::from_json(&by_tool).expect("a map of tool results parses");
    assert_eq!(reps.kinds().len(), 2);

    // Merged by object; the later result for the same object wins.
    let array = json!([
        {"tool": "Coarse", "objects": {"a": {"kind": "points", "points": [[1, 2, 3]]},
                                        "b": {"kind": "order", "order": ["x"]}}},
        {"tool": "Fine", "objects": {"a": {"kind": "points", "points": [[1, 2, 3.5]]}}}
    ]);
    let reps = Reps::from_json(&array).expect("an array of tool results parses");
    assert_eq!(
        reps.get("a"),
        Some(&Rep::points(vec![Point3::new(1.0, 2.0, 3.5)]))
    );
    assert_eq!(reps.get("b"), Some(&Rep::Order(vec!["x".into()])));
    // The host's own output carries extra keys (a detector score): they are ignored.
    let scored = json!({"objects": {"a": {"kind": "points", "points": [[0, 0, 0]], "score": 0.9}}});
    assert!(Reps::from_json(&scored).is_ok());
}

fn error_of(value: Value) -> RepsError {
    match Reps::from_json(&value) {
        Err(e) => e,
        Ok(reps) => panic!("{value} parsed: {reps:?}"),
    }
}

#[test]
fn bad_json_gives_errors_that_name_object_and_field() {
    let cases: Vec<(Value, &str)> = vec![
        (json!(3), "representations: expected a tool result"),
        (json!({"objects": [1]}), "\"objects\" must be a map"),
        (json!({"a": 3}), "object \"a\": expected a representation"),
        (
            json!({"a": {"points": [[1, 2, 3]]}}),
            "object \"a\": has no \"kind\"",
        ),
        (
            json!({"a": {"kind": 4}}),
            "object \"a\", field \"kind\": expected a string",
        ),
        (
            json!({"a": {"kind": "blob"}}),
            "object \"a\", field \"kind\": unknown kind \"blob\"",
        ),
        (
            json!({"a": {"kind": "points"}}),
            "object \"a\", field \"points\": missing",
        ),
        (
            json!({"a": {"kind": "points", "points": [[1, 2, 3]], "names": ["p", "q"]}}),
            "object \"a\", field \"names\": 2 names for 1 points",
        ),
        (
            json!({"a": {"kind": "points", "points": [[1, 2, 3], [4, 5, 6]], "names": ["p", "p"]}}),
            "object \"a\", field \"names[1]\": \"p\" is named twice",
        ),
        (
            json!({"a": {"kind": "points", "points": [[1, 2, 3]], "names": [7]}}),
            "object \"a\", field \"names[0]\": expected a string",
        ),
        (
            json!({"a": {"kind": "points", "points": {"x": 1}}}),
            "field \"points\": expected an array",
        ),
        (
            json!({"a": {"kind": "points", "points": [[1, 2]]}}),
            "field \"points[0]\": expected [x, y, z], found 2",
        ),
        (
            json!({"a": {"kind": "points", "points": [[1, 2, 3], [1, "2", 3]]}}),
            "field \"points[1][1]\": expected a number, found a string",
        ),
        (
            json!({"h": {"kind": "vectors", "vectors": [{"start": [0, 0, 0]}]}}),
            "object \"h\", field \"vectors[0].end\": missing",
        ),
        (
            json!({"h": {"kind": "vectors", "vectors": [[0, 0, 0]]}}),
            "field \"vectors[0]\": expected {\"start\"",
        ),
        (
            json!({"c": {"kind": "pose", "pose": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]}}),
            "field \"pose\": expected 4 rows",
        ),
        (
            json!({"c": {"kind": "pose", "pose": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0]]}}),
            "field \"pose[3]\": expected 4 numbers",
        ),
        (
            json!({"c": {"kind": "pose", "pose": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}}),
            "field \"pose\": the upper-left 3×3 block is not a rotation",
        ),
        (
            json!({"c": {"kind": "pose", "pose": [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}}),
            "not a rotation",
        ),
        (
            json!({"c": {"kind": "pose", "pose": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]}}),
            "field \"pose[3]\": the last row",
        ),
        (
            json!({"d": {"kind": "state_machine", "states": ["closed"], "current": "open"}}),
            "field \"current\": \"open\" is not one of the states",
        ),
        (
            json!({"d": {"kind": "state_machine", "states": ["a", "b"], "current": "a", "transitions": [{"from": "a", "to": "c", "trigger": "t"}]}}),
            "field \"transitions[0].to\": \"c\" is not one of the states",
        ),
        (
            json!({"d": {"kind": "state_machine", "states": ["a"], "current": "a", "transitions": [{"from": "a", "to": "a"}]}}),
            "field \"transitions[0].trigger\": missing",
        ),
        (
            json!({"s": {"kind": "order", "order": ["a", 2]}}),
            "object \"s\", field \"order[1]\": expected a string",
        ),
        (
            json!([{"tool": "T1", "objects": {}}, {"tool": "T2", "objects": {"a": {"kind": "points", "points": [[1, 2]]}}}]),
            "tool result 1 (T2): object \"a\", field \"points[0]\"",
        ),
        (
            json!([7]),
            "tool result 0: representations: expected a tool result object",
        ),
    ];
    for (value, expected) in cases {
        let message = error_of(value.clone()).to_string();
        assert!(
            message.contains(expected),
            "{value}\n  expected …{expected}…\n  got {message}"
        );
    }
}

#[test]
fn moved_with_moves_points_vectors_and_poses_rigidly() {
    let reps = Reps::from_json(&design_example()).expect("parses");
    // Lift by 10 cm and turn 90° about z.
    let delta = Isometry3::new(
        Vector3::new(0.0, 0.0, 0.1),
        Vector3::new(0.0, 0.0, FRAC_PI_2),
    );
    let close = |a: Point3<f64>, b: Point3<f64>| (a - b).norm() < 1e-12;

    let moved = reps.moved_with("red block", &delta);
    let Some(Rep::Points { points, .. }) = moved.get("red block") else {
        panic!()
    };
    assert!(
        close(points[0], Point3::new(0.12, 0.41, 0.125)),
        "{}",
        points[0]
    );
    // Nothing else moved.
    assert_eq!(moved.get("hammer"), reps.get("hammer"));

    let moved = reps.moved_with("hammer", &delta);
    let Some(Rep::Vectors(vectors)) = moved.get("hammer") else {
        panic!()
    };
    let (start, end) = vectors[0];
    assert!(close(start, Point3::new(0.0, 0.5, 0.12)), "{start}");
    assert!(close(end, Point3::new(-0.2, 0.5, 0.12)), "{end}");
    // Rigid: the length is kept.
    assert!(((end - start).norm() - 0.2).abs() < 1e-12);

    let moved = reps.moved_with("plush cat", &delta);
    let (Some(Rep::Pose(before)), Some(Rep::Pose(after))) =
        (reps.get("plush cat"), moved.get("plush cat"))
    else {
        panic!()
    };
    assert!(
        ((delta * before).to_homogeneous() - after.to_homogeneous())
            .abs()
            .max()
            < 1e-12
    );

    // States and orders have no geometry; an unknown object moves nothing.
    assert_eq!(reps.moved_with("drawer", &delta), reps);
    assert_eq!(reps.moved_with("no such thing", &delta), reps);

    // In place, and undone by the inverse motion.
    let mut in_place = reps.clone();
    assert!(in_place.move_with("hammer", &delta));
    assert!(!in_place.move_with("no such thing", &delta));
    in_place.move_with("hammer", &delta.inverse());
    let (Some(Rep::Vectors(a)), Some(Rep::Vectors(b))) =
        (in_place.get("hammer"), reps.get("hammer"))
    else {
        panic!()
    };
    assert!(close(a[0].0, b[0].0) && close(a[0].1, b[0].1));
}

#[test]
fn fields_of_each_kind_are_published_for_validation() {
    assert_eq!(
        Rep::fields_of_kind("points"),
        Some(&["point", "points", "named"][..])
    );
    assert_eq!(
        Rep::fields_of_kind("vectors"),
        Some(&["vector", "vectors"][..])
    );
    assert_eq!(Rep::fields_of_kind("pose"), Some(&["pose"][..]));
    assert_eq!(
        Rep::fields_of_kind("state_machine"),
        Some(&["state", "states", "transitions"][..])
    );
    assert_eq!(Rep::fields_of_kind("order"), Some(&["order"][..]));
    assert_eq!(Rep::fields_of_kind("sub_image"), None);
    for kind in trex_constraints::KINDS {
        assert!(Rep::fields_of_kind(kind).is_some(), "{kind}");
    }
}

#[test]
fn named_points_keep_their_names_through_json_and_motion() {
    let value = json!({"tool": "Corners", "objects": {
        "box": {"kind": "points", "points": [[0.4, 0.0, 0.0], [0.5, 0.0, 0.0]],
                "names": ["left", "right"]}
    }, "missing": {"lid": "no lid pixels"}});
    let reps = Reps::from_json(&value).expect("parses");
    let Some(Rep::Points { names, .. }) = reps.get("box") else {
        panic!("{reps:?}")
    };
    assert_eq!(names, &["left", "right"]);
    assert!(
        reps.get("lid").is_none(),
        "a missing object has no representation"
    );
    assert_eq!(Reps::from_json(&reps.to_json()).expect("round trip"), reps);
    let moved = reps.moved_with("box", &Isometry3::translation(0.0, 0.1, 0.0));
    let Some(Rep::Points { points, names }) = moved.get("box") else {
        panic!("{moved:?}")
    };
    assert_eq!(names, &["left", "right"]);
    assert_eq!(points[1], Point3::new(0.5, 0.1, 0.0));
}

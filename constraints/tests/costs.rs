//! The constraint shapes of ARCHITECTURE.md, "Constraint functions": ~0 when satisfied, growing with the violation.

use std::f64::consts::PI;

use trex_constraints::{Engine, Isometry3, Point3, Rep, Reps, Vector3};

const STAGE_CODE: &str = r#"
// Subgoal: the red block 5 cm above the green block.
fn red_above_green(ee, reps) {
    distance(reps["red block"].point, reps["green block"].point + vec3(0, 0, 0.05))
}

// Grasp: at the red block, approaching from above.
fn grasp_red(ee, reps) {
    distance(ee.pos, reps["red block"].point) + 0.1 * angle(ee.z, -up())
}

// The cup's axis 60° from up.
fn cup_tilted(ee, reps) {
    abs(angle(reps["cup"].vector.dir, up()) - rad(60))
}

// The toy 10 cm along the box's x axis, oriented like the box.
fn toy_beside_box(ee, reps) {
    let b = reps["box"].pose;
    let t = reps["toy"].pose;
    distance(t.pos, to_world(b, vec3(0.1, 0, 0))) + 0.1 * rot_angle(t, b)
}

// Path: the cup stays within 10° of upright (≤ 0 when satisfied).
fn cup_upright(ee, reps) {
    angle(reps["cup"].vector.dir, up()) - rad(10)
}

// A yes/no constraint: the drawer is open.
fn drawer_open(ee, reps) {
    reps["drawer"].state == "open"
}

fn helper(a, b) { norm(a - b) }
"#;

fn scene() -> Reps {
    let mut reps = Reps::default();
    reps.insert(
        "red block",
        Rep::points(vec![Point3::new(0.4, -0.1, 0.025)]),
    );
    reps.insert(
        "green block",
        Rep::points(vec![Point3::new(0.5, 0.1, 0.025)]),
    );
    reps.insert(
        "cup",
        Rep::Vectors(vec![(
            Point3::new(0.6, 0.0, 0.0),
            Point3::new(0.6, 0.0, 0.1),
        )]),
    );
    reps.insert(
        "box",
        Rep::Pose(Isometry3::new(
            Vector3::new(0.3, 0.2, 0.05),
            Vector3::new(0.0, 0.0, 0.5),
        )),
    );
    reps.insert("toy", Rep::Pose(Isometry3::translation(0.0, 0.0, 0.0)));
    reps.insert(
        "drawer",
        Rep::StateMachine {
            states: vec!["closed".into(), "open".into()],
            current: "closed".into(),
            transitions: vec![],
        },
    );
    reps
}

/// Top-down: the gripper's z axis pointing at the table.
fn top_down(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::new(Vector3::new(x, y, z), Vector3::new(PI, 0.0, 0.0))
}

fn assert_increasing(costs: &[f64], what: &str) {
    assert!(
        costs[0].abs() < 1e-9,
        "{what}: not ~0 when satisfied: {costs:?}"
    );
    for pair in costs.windows(2) {
        assert!(
            pair[1] > pair[0],
            "{what}: does not grow with the violation: {costs:?}"
        );
    }
}

#[test]
fn a_grasped_block_placed_5cm_above_another() {
    let engine = Engine::default();
    let script = engine.compile("place", STAGE_CODE).expect("compiles");
    let reps = scene();
    let mut evaluator = script.bind(&engine, &reps);

    // The block is grasped at ee0; it then moves rigidly with the hand.
    let ee0 = top_down(0.4, -0.1, 0.025);
    assert!(evaluator.cost("grasp_red", &ee0).expect("evaluates") < 1e-9);
    let mut costs = Vec::new();
    for miss in [0.0, 0.01, 0.03, 0.1] {
        let ee = top_down(0.5 + miss, 0.1, 0.075);
        evaluator.set_reps(&reps.moved_with("red block", &(ee * ee0.inverse())));
        costs.push(evaluator.cost("red_above_green", &ee).expect("evaluates"));
    }
    assert_increasing(&costs, "red above green");
    assert!(
        (costs[2] - 0.03).abs() < 1e-9,
        "the cost is the distance in metres: {costs:?}"
    );
}

#[test]
fn grasp_cost_grows_with_distance_and_with_tilt_from_top_down() {
    let engine = Engine::default();
    let script = engine.compile("grasp", STAGE_CODE).expect("compiles");
    let reps = scene();
    let mut evaluator = script.bind(&engine, &reps);
    let tilts: Vec<f64> = [0.0, 0.1, 0.5, 1.0]
        .iter()
        .map(|t| {
            let ee = Isometry3::new(
                Vector3::new(0.4, -0.1, 0.025),
                Vector3::new(PI - t, 0.0, 0.0),
            );
            evaluator.cost("grasp_red", &ee).expect("evaluates")
        })
        .collect();
    assert_increasing(&tilts, "grasp tilt");
    let offsets: Vec<f64> = [0.0, 0.02, 0.05]
        .iter()
        .map(|d| {
            evaluator
                .cost("grasp_red", &top_down(0.4, -0.1 + d, 0.025))
                .expect("evaluates")
        })
        .collect();
    assert_increasing(&offsets, "grasp distance");
}

#[test]
fn a_cup_axis_tilted_60_degrees_from_up() {
    let engine = Engine::default();
    let script = engine.compile("pour", STAGE_CODE).expect("compiles");
    let reps = scene();
    let mut evaluator = script.bind(&engine, &reps);
    let cost_at_tilt = |evaluator: &mut trex_constraints::Evaluator, degrees: f64| {
        // Tilt the held cup about the world x axis through its base.
        let base = Vector3::new(0.6, 0.0, 0.0);
        let tilt = Isometry3::translation(base.x, base.y, base.z)
            * Isometry3::rotation(Vector3::x() * degrees.to_radians())
            * Isometry3::translation(-base.x, -base.y, -base.z);
        evaluator.set_reps(&reps.moved_with("cup", &tilt));
        (
            evaluator
                .cost("cup_tilted", &Isometry3::identity())
                .expect("evaluates"),
            evaluator
                .cost("cup_upright", &Isometry3::identity())
                .expect("evaluates"),
        )
    };
    let costs: Vec<f64> = [60.0, 55.0, 40.0, 10.0]
        .iter()
        .map(|d| cost_at_tilt(&mut evaluator, *d).0)
        .collect();
    assert_increasing(&costs, "tilt below 60°");
    let costs: Vec<f64> = [60.0, 70.0, 90.0, 150.0]
        .iter()
        .map(|d| cost_at_tilt(&mut evaluator, *d).0)
        .collect();
    assert_increasing(&costs, "tilt beyond 60°");
    assert!((cost_at_tilt(&mut evaluator, 50.0).0 - 10f64.to_radians()).abs() < 1e-9);
    // The path constraint: ≤ 0 within 10° of upright, positive and growing beyond.
    assert!(cost_at_tilt(&mut evaluator, 0.0).1 <= 0.0);
    assert!(cost_at_tilt(&mut evaluator, 9.0).1 <= 0.0);
    let beyond: Vec<f64> = [10.0, 20.0, 45.0]
        .iter()
        .map(|d| cost_at_tilt(&mut evaluator, *d).1)
        .collect();
    assert_increasing(&beyond, "upright path constraint");
}

#[test]
fn a_toy_at_an_offset_with_the_orientation_of_a_box() {
    let engine = Engine::default();
    let script = engine.compile("arrange", STAGE_CODE).expect("compiles");
    let mut reps = scene();
    let Some(Rep::Pose(box_pose)) = reps.get("box").cloned() else {
        panic!()
    };
    let goal = box_pose * Isometry3::translation(0.1, 0.0, 0.0);
    let mut costs = Vec::new();
    for (shift, turn) in [(0.0, 0.0), (0.0, 0.2), (0.05, 0.2), (0.05, 1.0)] {
        let toy = Isometry3::translation(0.0, shift, 0.0)
            * goal
            * Isometry3::rotation(Vector3::z() * turn);
        reps.insert("toy", Rep::Pose(toy));
        costs.push(
            script
                .bind(&engine, &reps)
                .cost("toy_beside_box", &Isometry3::identity())
                .expect("evaluates"),
        );
    }
    assert_increasing(&costs, "toy beside box");
    assert!((costs[1] - 0.02).abs() < 1e-9, "0.1 × 0.2 rad: {costs:?}");
}

#[test]
fn a_bool_constraint_is_zero_when_true() {
    let engine = Engine::default();
    let script = engine.compile("open", STAGE_CODE).expect("compiles");
    let mut reps = scene();
    assert_eq!(
        script
            .bind(&engine, &reps)
            .cost("drawer_open", &Isometry3::identity())
            .expect("evaluates"),
        1.0
    );
    reps.insert(
        "drawer",
        Rep::StateMachine {
            states: vec!["closed".into(), "open".into()],
            current: "open".into(),
            transitions: vec![],
        },
    );
    assert_eq!(
        script
            .bind(&engine, &reps)
            .cost("drawer_open", &Isometry3::identity())
            .expect("evaluates"),
        0.0
    );
}

#[test]
fn the_script_lists_its_functions_and_the_representations_it_reads() {
    let script = Engine::default()
        .compile("stage 1", STAGE_CODE)
        .expect("compiles");
    assert_eq!(script.stage(), "stage 1");
    assert_eq!(
        script.functions(),
        [
            "cup_tilted",
            "cup_upright",
            "drawer_open",
            "grasp_red",
            "helper",
            "red_above_green",
            "toy_beside_box"
        ]
    );
    assert_eq!(
        script.reps_read(),
        ["box", "cup", "drawer", "green block", "red block", "toy"]
    );
    let fields = script.reps_fields_read();
    for pair in [
        ("red block", "point"),
        ("cup", "vector"),
        ("box", "pose"),
        ("drawer", "state"),
    ] {
        assert!(
            fields.contains(&(pair.0.to_owned(), pair.1.to_owned())),
            "{pair:?} not in {fields:?}"
        );
    }
    // A second parameter named otherwise is followed too.
    let script = Engine::default()
        .compile("s", "fn f(end_effector, keypoints) { keypoints[\"mug\"].points[0].z + keypoints[\"mug\"].point.x }")
        .expect("compiles");
    assert_eq!(script.reps_read(), ["mug"]);
    assert_eq!(
        script.reps_fields_read(),
        [
            ("mug".to_owned(), "point".to_owned()),
            ("mug".to_owned(), "points".to_owned())
        ]
    );
}

#[test]
fn set_reps_follows_moved_added_and_removed_objects() {
    let engine = Engine::default();
    let script = engine
        .compile(
            "s",
            "fn z(ee, reps) { reps[\"red block\"].point.z }\nfn n(ee, reps) { reps.names().len() }",
        )
        .expect("compiles");
    let mut reps = scene();
    let mut evaluator = script.bind(&engine, &reps);
    let at = Isometry3::identity();
    assert!((evaluator.cost("z", &at).unwrap() - 0.025).abs() < 1e-12);
    evaluator.set_reps(&reps.moved_with("red block", &Isometry3::translation(0.0, 0.0, 0.1)));
    assert!((evaluator.cost("z", &at).unwrap() - 0.125).abs() < 1e-12);
    reps.insert("plate", Rep::points(vec![Point3::origin()]));
    evaluator.set_reps(&reps);
    assert_eq!(evaluator.cost("n", &at).unwrap(), 7.0);
    assert!((evaluator.cost("z", &at).unwrap() - 0.025).abs() < 1e-12);
    reps.0.remove("red block");
    evaluator.set_reps(&reps);
    assert_eq!(evaluator.cost("n", &at).unwrap(), 6.0);
    assert!(
        evaluator
            .cost("z", &at)
            .unwrap_err()
            .to_string()
            .contains("no object \"red block\"")
    );
}

#[test]
fn reps_item_names_the_element_a_repeat_binds_and_is_an_error_without_one() {
    let engine = Engine::default();
    let script = engine
        .compile(
            "put {item} in the box",
            "fn at_item(ee, reps) { distance(ee.pos, reps[reps.item].point) }",
        )
        .expect("compiles");
    let at = Isometry3::translation(0.5, 0.1, 0.025);
    // Unbound: the error names reps.item and where it is set.
    let reps = scene();
    let err = script
        .bind(&engine, &reps)
        .cost("at_item", &at)
        .unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("reps.item is not set")
            && text.contains("repeat(names)")
            && text.contains("stage \"put {item} in the box\""),
        "{text}"
    );
    // Bound to the green block (0.5, 0.1, 0.025): the gripper is at it.
    let bound = scene().with_item("green block");
    assert_eq!(bound.item(), Some("green block"));
    let mut evaluator = script.bind(&engine, &bound);
    assert!(evaluator.cost("at_item", &at).unwrap() < 1e-12);
    // Rebinding to the next element follows it, with no object changed.
    let mut next = bound.clone();
    next.set_item(Some("red block".into()));
    evaluator.set_reps(&next);
    let to_red = evaluator.cost("at_item", &at).unwrap();
    assert!(
        (to_red - (0.1f64.powi(2) + 0.2f64.powi(2)).sqrt()).abs() < 1e-9,
        "{to_red}"
    );
    // The element is not a representation: JSON does not carry it.
    assert_eq!(Reps::from_json(&bound.to_json()).unwrap().item(), None);
    next.set_item(None);
    evaluator.set_reps(&next);
    assert!(evaluator.cost("at_item", &at).is_err());
}

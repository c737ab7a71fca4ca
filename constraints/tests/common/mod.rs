//! Shared helpers for the integration tests.
#![allow(dead_code)]

use trex_constraints::{ConstraintError, Engine, Isometry3, Point3, Rep, Reps, Vector3};

/// A scene with one object of each geometric and symbolic kind.
pub fn scene() -> Reps {
    let mut reps = Reps::default();
    reps.insert(
        "red block",
        Rep::points(vec![
            Point3::new(0.4, -0.1, 0.025),
            Point3::new(0.42, -0.1, 0.025),
        ]),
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
            Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        )),
    );
    reps.insert(
        "drawer",
        Rep::StateMachine {
            states: vec!["closed".into(), "open".into()],
            current: "closed".into(),
            transitions: vec![trex_constraints::Transition {
                from: "closed".into(),
                to: "open".into(),
                trigger: "pull handle".into(),
            }],
        },
    );
    reps.insert(
        "mug",
        Rep::Points {
            points: vec![Point3::new(0.7, 0.0, 0.05), Point3::new(0.65, 0.0, 0.1)],
            names: vec!["handle".into(), "rim".into()],
        },
    );
    reps.insert(
        "stack",
        Rep::Order(vec!["top block".into(), "middle block".into()]),
    );
    reps
}

/// Evaluates `body` as the body of `fn f(ee, reps)` against `scene()` at pose `ee`.
pub fn eval_at(body: &str, ee: &Isometry3<f64>) -> Result<f64, ConstraintError> {
    let engine = Engine::default();
    let script = engine.compile("test", &format!("fn f(ee, reps) {{\n{body}\n}}"))?;
    let reps = scene();
    let mut evaluator = script.bind(&engine, &reps);
    evaluator.cost("f", ee)
}

/// `eval_at` with the end effector at the origin, axes aligned with the world.
pub fn eval(body: &str) -> Result<f64, ConstraintError> {
    eval_at(body, &Isometry3::identity())
}

/// The value of `body`, panicking with the script error if it fails.
pub fn value(body: &str) -> f64 {
    match eval(body) {
        Ok(v) => v,
        Err(e) => panic!("`{body}` failed: {e}"),
    }
}

pub fn assert_close(actual: f64, expected: f64, what: &str) {
    assert!(
        (actual - expected).abs() < 1e-9,
        "{what}: expected {expected}, got {actual}"
    );
}

//! Sandboxed constraint scripts for trex.
//!
//! A VLM writes, per stage, a Rhai script of cost functions `fn name(ee, reps) { … }` against a
//! small documented prelude ([`Engine::prelude_doc`]). This crate compiles each script once
//! ([`Engine::compile`]), binds it to the world-frame representations ([`StageScript::bind`])
//! and evaluates a cost for any end-effector pose ([`Evaluator::cost`]) inside operation,
//! call-depth, size and wall-clock limits ([`Limits`]).
//!
//! ```
//! use trex_constraints::{Engine, Isometry3, Point3, Rep, Reps};
//!
//! let engine = Engine::default();
//! let script = engine
//!     .compile("place", r#"fn above(ee, reps) { distance(ee.pos, reps["green block"].point + vec3(0, 0, 0.05)) }"#)
//!     .unwrap();
//! let mut reps = Reps::default();
//! reps.insert("green block", Rep::Points(vec![Point3::new(0.4, 0.1, 0.02)]));
//! let mut eval = script.bind(&engine, &reps);
//! let cost = eval.cost("above", &Isometry3::translation(0.4, 0.1, 0.07)).unwrap();
//! assert!(cost < 1e-9);
//! ```

mod engine;
mod prelude;
mod reps;
mod values;

pub use engine::{
    ConstraintError, DEFAULT_TIME_BUDGET, Engine, Evaluator, Limits, MAX_EXPR_DEPTH, RuntimeKind,
    StageScript,
};
pub use nalgebra::{Isometry3, Point3, Vector3};
pub use reps::{KINDS, Rep, Reps, RepsError, Transition};

#[cfg(test)]
mod send_sync {
    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn engine_and_scripts_are_shareable_between_threads() {
        assert_send_sync::<super::Engine>();
        assert_send_sync::<super::StageScript>();
        assert_send_sync::<super::Reps>();
    }
}

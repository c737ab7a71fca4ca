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
//! reps.insert("green block", Rep::points(vec![Point3::new(0.4, 0.1, 0.02)]));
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

/// The constraint language's prelude and representation values, for another sandboxed script
/// language that reads the same representations: a stage's policy (trex-policy) sees `reps`
/// exactly as constraint code does.
pub mod embed {
    use crate::reps::Reps;

    /// Registers the prelude (every function and type of `prelude.md`) into `engine`, a
    /// [`trex_sandbox::engine`]. Turn fast operators off on it, as [`crate::Engine`] does:
    /// otherwise `/` of two ints bypasses the prelude's float division.
    pub fn register_prelude(engine: &mut rhai::Engine) {
        crate::prelude::register(engine);
    }

    /// `reps` as the script value a function's `reps` parameter receives (`reps["name"]`,
    /// `reps.item`, …), to pass to `call_fn`.
    pub fn reps_value(reps: &Reps) -> rhai::Dynamic {
        rhai::Dynamic::from(crate::values::RepsVal::new(reps))
    }

    /// Whether `err`, the innermost error of a failed call ([`trex_sandbox::Failure::of`]),
    /// is a read of something the representations do not have — an object that is not
    /// there, a field its kind lacks (`.order` on points), `reps.item` outside a repeated
    /// block — rather than a failure that depends on their values.
    pub fn is_access_error(err: &rhai::EvalAltResult) -> bool {
        crate::values::is_access_error(err)
    }
}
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

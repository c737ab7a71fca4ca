//! What a script may spend, and which limit stopped one.

use std::cell::Cell;
use std::time::{Duration, Instant};

use rhai::{Dynamic, EvalAltResult};

/// Resource limits of one call into the engine (one `eval`, one `call_fn`). Each user fills
/// them in from its own configuration; [`crate::engine`] enforces every one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Rhai operations (roughly: expressions and statements evaluated) per call; 0 for none.
    pub max_operations: u64,
    /// Nesting of function calls (script recursion included).
    pub max_call_levels: usize,
    /// Nesting of expressions, at top level and inside functions (guards the parser's own
    /// recursion).
    pub max_expr_depth: usize,
    /// Bytes of any one string; 0 for no limit.
    pub max_string_size: usize,
    /// Elements of any one array; 0 for no limit.
    pub max_array_size: usize,
    /// Entries of any one object map; 0 for no limit.
    pub max_map_size: usize,
    /// Variables in scope at once; `usize::MAX` (Rhai's default) for no limit.
    pub max_variables: usize,
    /// Wall-clock time per call, or none. Checked every [`TIME_CHECK_EVERY`] operations, so
    /// a call overruns it by at most that many operations (plus the longest native function
    /// it calls: a native call is one operation).
    pub time_budget: Option<Duration>,
}

/// How often (in operations) a call with a [`Limits::time_budget`] reads the clock: rarely
/// enough that the check costs nothing next to the operations (a clock read is ~20 ns, 64
/// cheap operations a few µs), often enough that a call overruns its budget by little even
/// when each operation is expensive. One operation can be one native call over a whole array
/// (`a.contains(x)`, `a == b`, `a.sort()`): ~0.3 µs an element, so with arrays of 1000
/// elements 64 of them are ~20 ms, where 1024 were a third of a second (and, with arrays of
/// 10 000, four seconds). Keep arrays small where the budget matters.
pub const TIME_CHECK_EVERY: u64 = 64;

/// Which limit stopped a script.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LimitKind {
    /// [`Limits::max_operations`].
    Operations,
    /// [`Limits::max_call_levels`].
    CallDepth,
    /// [`Limits::max_variables`].
    Variables,
    /// [`Limits::max_string_size`].
    StringSize,
    /// [`Limits::max_array_size`].
    ArraySize,
    /// [`Limits::max_map_size`].
    MapSize,
    /// [`Limits::time_budget`].
    Time,
}

impl LimitKind {
    /// The limit `err` is, if it is one (and not, say, a type error). Looks at `err` itself:
    /// unwrap the helper-function chain first ([`crate::Failure::of`]).
    pub fn of(err: &EvalAltResult) -> Option<LimitKind> {
        match err {
            EvalAltResult::ErrorTooManyOperations(..) => Some(LimitKind::Operations),
            EvalAltResult::ErrorStackOverflow(..) => Some(LimitKind::CallDepth),
            EvalAltResult::ErrorTooManyVariables(..) => Some(LimitKind::Variables),
            EvalAltResult::ErrorDataTooLarge(what, ..) => {
                // Rhai names the value: "Length of string", "Size of object map",
                // "Size of array/BLOB".
                let what = what.to_lowercase();
                Some(if what.contains("string") {
                    LimitKind::StringSize
                } else if what.contains("map") {
                    LimitKind::MapSize
                } else {
                    LimitKind::ArraySize
                })
            }
            EvalAltResult::ErrorTerminated(token, ..) if token.is::<TimeBudgetSpent>() => {
                Some(LimitKind::Time)
            }
            _ => None,
        }
    }

    /// How messages name it: `operations`, `call depth`, `variables`, `string size`,
    /// `array size`, `map size` or `time`.
    pub fn what(self) -> &'static str {
        match self {
            LimitKind::Operations => "operations",
            LimitKind::CallDepth => "call depth",
            LimitKind::Variables => "variables",
            LimitKind::StringSize => "string size",
            LimitKind::ArraySize => "array size",
            LimitKind::MapSize => "map size",
            LimitKind::Time => "time",
        }
    }
}

impl Limits {
    /// The configured value of `kind`, for messages (the time budget in milliseconds, 0
    /// without one).
    pub fn value(&self, kind: LimitKind) -> u64 {
        let size = |n: usize| u64::try_from(n).unwrap_or(u64::MAX);
        match kind {
            LimitKind::Operations => self.max_operations,
            LimitKind::CallDepth => size(self.max_call_levels),
            LimitKind::Variables => size(self.max_variables),
            LimitKind::StringSize => size(self.max_string_size),
            LimitKind::ArraySize => size(self.max_array_size),
            LimitKind::MapSize => size(self.max_map_size),
            LimitKind::Time => self
                .time_budget
                .map_or(0, |t| u64::try_from(t.as_millis()).unwrap_or(u64::MAX)),
        }
    }

    /// Sets every limit on `engine`. The time budget, when there is one, is an `on_progress`
    /// callback; without one no callback is installed, so a call costs exactly what Rhai's own
    /// checks cost.
    pub(crate) fn apply(&self, engine: &mut rhai::Engine) {
        engine.set_max_operations(self.max_operations);
        engine.set_max_call_levels(self.max_call_levels);
        engine.set_max_expr_depths(self.max_expr_depth, self.max_expr_depth);
        engine.set_max_string_size(self.max_string_size);
        engine.set_max_array_size(self.max_array_size);
        engine.set_max_map_size(self.max_map_size);
        engine.set_max_variables(self.max_variables);
        if let Some(budget) = self.time_budget {
            enforce_time_budget(engine, budget);
        }
    }
}

/// The token a call stopped by its time budget terminates with.
#[derive(Clone, Copy, Debug)]
struct TimeBudgetSpent;

thread_local! {
    /// When the call running on this thread started. A call runs on the thread that made it,
    /// and an engine shared between threads (the solver's) runs one call per thread at a time,
    /// so one start per thread is enough, with no locking.
    static CALL_START: Cell<Option<Instant>> = const { Cell::new(None) };
}

/// Stops a call after `budget` of wall-clock time, counted from its
/// [`TIME_CHECK_EVERY`]-th operation. Rhai counts operations from 1 afresh in every call and
/// reports each to `on_progress`: that operation marks the call's start, and every multiple
/// of it after checks the clock. A call shorter than that (every legitimate constraint call)
/// never reads the clock; the operations before the start are bounded as the overrun is.
fn enforce_time_budget(engine: &mut rhai::Engine, budget: Duration) {
    engine.on_progress(move |operations| {
        if !operations.is_multiple_of(TIME_CHECK_EVERY) {
            return None;
        }
        if operations == TIME_CHECK_EVERY {
            CALL_START.set(Some(Instant::now()));
            return None;
        }
        let started = CALL_START.get()?;
        (started.elapsed() > budget).then(|| Dynamic::from(TimeBudgetSpent))
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits {
            max_operations: 0,
            max_call_levels: 16,
            max_expr_depth: 32,
            max_string_size: 100,
            max_array_size: 100,
            max_map_size: 100,
            max_variables: 50,
            time_budget: None,
        }
    }

    fn stopped_by(limits: &Limits, script: &str) -> Option<LimitKind> {
        let engine = crate::engine(limits);
        let err = engine.eval::<Dynamic>(script).expect_err(script);
        crate::Failure::of(*err).limit()
    }

    #[test]
    fn each_limit_stops_a_runaway_script_and_is_named() {
        let limits = Limits {
            max_operations: 10_000,
            ..limits()
        };
        let cases = [
            ("loop { }", LimitKind::Operations),
            ("fn f(x) { f(x + 1) }\nf(0)", LimitKind::CallDepth),
            ("let s = \"x\"; loop { s += s; }", LimitKind::StringSize),
            ("let a = []; loop { a.push(1); }", LimitKind::ArraySize),
            // Rhai measures a map when it is next used (here `m.len()`), not on each insertion.
            (
                "let m = #{}; for i in 0..1000 { m[\"k\" + i] = i; } m.len()",
                LimitKind::MapSize,
            ),
        ];
        for (script, kind) in cases {
            assert_eq!(stopped_by(&limits, script), Some(kind), "{script}");
        }
        let many: String = (0..60).map(|i| format!("let v{i} = {i};\n")).collect();
        assert_eq!(
            stopped_by(&limits, &format!("{many}v0")),
            Some(LimitKind::Variables)
        );
        assert_eq!(limits.value(LimitKind::Operations), 10_000);
        assert_eq!(limits.value(LimitKind::MapSize), 100);
        assert_eq!(LimitKind::ArraySize.what(), "array size");
    }

    #[test]
    fn an_endless_loop_stops_within_its_time_budget() {
        let budget = Duration::from_millis(200);
        let limits = Limits {
            time_budget: Some(budget),
            ..limits()
        };
        assert_eq!(limits.value(LimitKind::Time), 200);
        let engine = crate::engine(&limits);
        let start = Instant::now();
        let err = engine
            .eval::<()>("let x = 0;\nloop { x += 1; }")
            .unwrap_err();
        let took = start.elapsed();
        let failure = crate::Failure::of(*err);
        assert_eq!(failure.limit(), Some(LimitKind::Time), "{}", failure.error);
        assert_eq!(failure.line, Some(2));
        assert!(took >= budget, "stopped early: {took:?}");
        // A debug build runs Rhai ~10× slower than release; 2 × TIME_CHECK_EVERY operations
        // of it are still well under a tenth of a second, and the machine may be busy.
        assert!(took < budget + Duration::from_secs(2), "took {took:?}");

        // The budget is per call: the next call starts its clock afresh.
        assert_eq!(
            engine
                .eval::<i64>("let s = 0; for i in 0..2000 { s += i; } s")
                .ok(),
            Some(1_999_000)
        );
    }

    #[test]
    fn a_loop_of_expensive_operations_stops_soon_after_its_budget() {
        // Each `contains` compares all 10 000 elements in one operation (~3 ms): with the
        // clock read every 1024 operations a call overran its budget by a second or more.
        let budget = Duration::from_millis(20);
        let limits = Limits {
            max_array_size: 10_000,
            time_budget: Some(budget),
            ..limits()
        };
        let engine = crate::engine(&limits);
        let start = Instant::now();
        let err = engine
            .eval::<()>("let a = [];\na.pad(10000, 1.5);\nloop { a.contains(2.0); }")
            .unwrap_err();
        let took = start.elapsed();
        assert_eq!(crate::Failure::of(*err).limit(), Some(LimitKind::Time));
        println!("stopped after {took:?}");
        // 64 operations of this are ~0.1 s even on a busy machine.
        assert!(took < budget + Duration::from_millis(500), "took {took:?}");
    }

    #[test]
    fn without_a_time_budget_only_the_operation_count_stops_a_loop() {
        let limits = Limits {
            max_operations: 50_000,
            ..limits()
        };
        assert_eq!(stopped_by(&limits, "loop { }"), Some(LimitKind::Operations));
        assert_eq!(limits.value(LimitKind::Time), 0);
    }

    #[test]
    fn a_script_error_is_no_limit() {
        assert_eq!(stopped_by(&limits(), "throw \"no\""), None);
        assert_eq!(stopped_by(&limits(), "1 + \"a\" - 2"), None);
    }
}

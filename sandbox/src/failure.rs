//! The innermost error of a failed call.

use rhai::EvalAltResult;

use crate::LimitKind;

/// A failed call's innermost error: Rhai wraps an error raised inside a script function in
/// one `ErrorInFunctionCall` per function it passed through; the message worth showing, and
/// its line, are inside.
#[derive(Debug)]
pub struct Failure {
    /// The innermost error.
    pub error: EvalAltResult,
    /// The script functions it was raised in, outermost first (Rhai already unwrapped the
    /// function the caller called by name, as with `call_fn`).
    pub helpers: Vec<String>,
    /// The line of the innermost failure, else of the outermost.
    pub line: Option<usize>,
}

impl Failure {
    /// Unwraps `err` down to its innermost error.
    pub fn of(err: EvalAltResult) -> Failure {
        let outer_line = err.position().line();
        let mut helpers = Vec::new();
        let mut err = err;
        while let EvalAltResult::ErrorInFunctionCall(name, _, inner, _) = err {
            helpers.push(name);
            err = *inner;
        }
        let line = err.position().line().or(outer_line);
        Failure {
            error: err,
            helpers,
            line,
        }
    }

    /// The limit that stopped the call, if one did.
    pub fn limit(&self) -> Option<LimitKind> {
        LimitKind::of(&self.error)
    }

    /// ` (in outer → inner)` naming the helpers, or nothing: a suffix for the message.
    pub fn in_helpers(&self) -> String {
        if self.helpers.is_empty() {
            String::new()
        } else {
            format!(" (in {})", self.helpers.join(" → "))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_innermost_error_and_its_line_are_found_through_helpers() {
        let limits = crate::Limits {
            max_operations: 1_000,
            max_call_levels: 16,
            max_expr_depth: 32,
            max_string_size: 100,
            max_array_size: 100,
            max_map_size: 100,
            max_variables: 100,
            time_budget: None,
        };
        let engine = crate::engine(&limits);
        let code = "fn inner(x) {\n  throw \"deep\";\n}\nfn outer(x) {\n  inner(x)\n}\nouter(1)";
        let err = engine.eval::<()>(code).unwrap_err();
        let failure = Failure::of(*err);
        assert_eq!(failure.helpers, ["outer", "inner"]);
        assert_eq!(failure.line, Some(2));
        assert_eq!(failure.in_helpers(), " (in outer → inner)");
        assert!(
            matches!(&failure.error, EvalAltResult::ErrorRuntime(v, ..) if v.to_string() == "deep")
        );
        assert_eq!(failure.limit(), None);

        let err = engine.eval::<()>("throw \"top\"").unwrap_err();
        let failure = Failure::of(*err);
        assert!(failure.helpers.is_empty());
        assert_eq!(failure.in_helpers(), "");
        assert_eq!(failure.line, Some(1));
    }
}

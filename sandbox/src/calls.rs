//! Compile-time call checking: Rhai finds a call to a missing function only when the call
//! runs (if it runs); walking the AST first turns `open("/etc/passwd")` or a misspelt helper
//! into a clear error with its line before anything happens.

use rhai::{ASTNode, Expr, FnCallExpr, Stmt};
use std::collections::{BTreeMap, BTreeSet};

/// Function name → the argument counts it can be called with.
pub type Arities = BTreeMap<String, BTreeSet<usize>>;

/// Names Rhai resolves itself rather than as registered functions. `curry` is among them
/// because Rhai's closures capture variables through it (the parser writes the call); a
/// script cannot write it itself: the sandbox disables the symbol.
const ENGINE_KEYWORDS: &[&str] = &[
    "print",
    "debug",
    "type_of",
    "Fn",
    "call",
    "curry",
    "is_shared",
    "is_def_var",
    "is_def_fn",
];

/// A call to a function that does not exist with that many arguments.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CallError {
    /// No function of that name exists, natively or in the script. The message is only the
    /// start: the caller says what its scripts can call instead.
    #[error("unknown function `{name}`")]
    Unknown {
        /// The name called.
        name: String,
        /// The line of the call.
        line: Option<usize>,
    },
    /// The function exists, but not with that many arguments.
    #[error("`{name}` takes {} argument(s), not {given}", or_list(accepted))]
    WrongArity {
        /// The name called.
        name: String,
        /// The argument counts it can be called with.
        accepted: BTreeSet<usize>,
        /// The argument count of the call (a method call's receiver counts).
        given: usize,
        /// The line of the call.
        line: Option<usize>,
    },
}

impl CallError {
    /// The name called.
    pub fn name(&self) -> &str {
        match self {
            CallError::Unknown { name, .. } | CallError::WrongArity { name, .. } => name,
        }
    }

    /// The line of the call, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            CallError::Unknown { line, .. } | CallError::WrongArity { line, .. } => *line,
        }
    }
}

fn or_list(counts: &BTreeSet<usize>) -> String {
    let counts: Vec<String> = counts.iter().map(usize::to_string).collect();
    counts.join(" or ")
}

/// Every native function registered in `engine`, read from the signatures Rhai generates
/// (`name(a: T, b: U) -> R`). Build it once per engine configuration: it walks every
/// registered function.
pub fn native_arities(engine: &rhai::Engine) -> Arities {
    let mut natives = Arities::new();
    for signature in engine.gen_fn_signatures(true) {
        if let Some((name, arity)) = parse_signature(&signature) {
            natives.entry(name.to_owned()).or_default().insert(arity);
        }
    }
    natives
}

/// `name(a: T, b: U) -> R` → (name, 2).
fn parse_signature(signature: &str) -> Option<(&str, usize)> {
    let open = signature.find('(')?;
    let name = &signature[..open];
    let mut depth = 0usize;
    let mut commas = 0;
    let mut empty = true;
    for c in signature[open + 1..].chars() {
        match c {
            '(' | '<' | '[' => depth += 1,
            ')' | '>' | ']' if depth == 0 => break,
            ')' | '>' | ']' => depth -= 1,
            ',' if depth == 0 => commas += 1,
            c if !c.is_whitespace() => empty = false,
            _ => {}
        }
    }
    let arity = if empty && commas == 0 { 0 } else { commas + 1 };
    Some((name, arity))
}

/// The first call in `ast` (in source order, dead code included: compile without
/// optimisation to check code the optimiser would drop) to a function that exists neither
/// in the script nor in `natives` with that many arguments.
pub fn check_calls(ast: &rhai::AST, natives: &Arities) -> Result<(), CallError> {
    let mut script = Arities::new();
    for f in ast.iter_functions() {
        script
            .entry(f.name.to_owned())
            .or_default()
            .insert(f.params.len());
    }
    // (Rhai cannot call a closure held in a variable as `g(x)`, only as `g.call(x)`, so a
    // variable's name is no excuse for an unknown call.)
    let known = |name: &str, arity: usize| {
        ENGINE_KEYWORDS.contains(&name)
            || [&script, natives]
                .iter()
                .any(|fns| fns.get(name).is_some_and(|a| a.contains(&arity)))
    };
    let mut found = None;
    ast.walk(&mut |path: &[ASTNode]| {
        let (call, given, pos): (&FnCallExpr, usize, rhai::Position) = match path.last() {
            // Operators (`a + b`) are calls too; their overloads are registered functions.
            Some(ASTNode::Expr(Expr::FnCall(call, pos)))
            | Some(ASTNode::Stmt(Stmt::FnCall(call, pos)))
                if call.op_token.is_none() =>
            {
                (call, call.args.len(), *pos)
            }
            // `v.norm()` is `norm(v)`.
            Some(ASTNode::Expr(Expr::MethodCall(call, pos))) => (call, call.args.len() + 1, *pos),
            _ => return true,
        };
        if known(&call.name, given) {
            return true;
        }
        let accepted: BTreeSet<usize> = [&script, natives]
            .iter()
            .filter_map(|fns| fns.get(call.name.as_str()))
            .flatten()
            .copied()
            .collect();
        let (name, line) = (call.name.to_string(), pos.line());
        found = Some(if accepted.is_empty() {
            CallError::Unknown { name, line }
        } else {
            CallError::WrongArity {
                name,
                accepted,
                given,
                line,
            }
        });
        false
    });
    found.map_or(Ok(()), Err)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> crate::Limits {
        crate::Limits {
            max_operations: 10_000,
            max_call_levels: 16,
            max_expr_depth: 32,
            max_string_size: 100,
            max_array_size: 100,
            max_map_size: 100,
            max_variables: 100,
            time_budget: None,
        }
    }

    /// The standard packages and `norm(x)`, `scale(x, k)`, `scale(x, k, l)`.
    fn engine() -> (rhai::Engine, Arities) {
        let mut engine = crate::engine(&limits());
        engine.set_optimization_level(rhai::OptimizationLevel::None);
        engine.register_fn("norm", |x: f64| x.abs());
        engine.register_fn("scale", |x: f64, k: f64| x * k);
        engine.register_fn("scale", |x: f64, k: f64, l: f64| x * k * l);
        let natives = native_arities(&engine);
        (engine, natives)
    }

    fn check(code: &str) -> Result<(), CallError> {
        let (engine, natives) = engine();
        let ast = engine
            .compile(code)
            .unwrap_or_else(|e| panic!("{code}: {e}"));
        check_calls(&ast, &natives)
    }

    #[test]
    fn signatures_give_names_and_arities() {
        assert_eq!(parse_signature("up() -> vec3"), Some(("up", 0)));
        assert_eq!(parse_signature("norm(v: vec3) -> f64"), Some(("norm", 1)));
        assert_eq!(
            parse_signature("map(array: &mut Array, map: FnPtr) -> Array"),
            Some(("map", 2))
        );
        assert_eq!(
            parse_signature("f(a: HashMap<String, i64>, b: [u8; 3], c: (i64, i64)) -> ()"),
            Some(("f", 3))
        );
        assert_eq!(parse_signature("no parentheses"), None);
        let (_, natives) = engine();
        assert_eq!(natives.get("scale"), Some(&BTreeSet::from([2, 3])));
        assert_eq!(natives.get("norm"), Some(&BTreeSet::from([1])));
        assert!(
            natives.contains_key("push"),
            "the standard packages are seen"
        );
    }

    #[test]
    fn a_name_that_exists_nowhere_is_unknown_with_its_line() {
        let err = check("let x = 1;\nlet t = open(\"/etc/passwd\");\nt").unwrap_err();
        assert_eq!(
            err,
            CallError::Unknown {
                name: "open".into(),
                line: Some(2)
            }
        );
        assert_eq!(err.to_string(), "unknown function `open`");
        assert_eq!(err.name(), "open");
        // Dead code too, and method calls.
        assert_eq!(
            check("if false {\n  env(\"HOME\")\n} else { 1 }")
                .unwrap_err()
                .line(),
            Some(2)
        );
        assert_eq!(
            check("let v = 1.0;\nv.length_of()").unwrap_err().name(),
            "length_of"
        );
        // A closure in a variable is called with `.call`, not by its name.
        assert_eq!(check("let g = |x| x * 2;\ng(3)").unwrap_err().name(), "g");
    }

    #[test]
    fn a_wrong_argument_count_says_which_counts_exist() {
        let err = check("norm(1.0, 2.0)").unwrap_err();
        assert_eq!(err.to_string(), "`norm` takes 1 argument(s), not 2");
        let err = check("scale(1.0)").unwrap_err();
        assert_eq!(err.to_string(), "`scale` takes 2 or 3 argument(s), not 1");
        let err = check("fn gap(a, b) { a - b }\nfn f() {\n  gap(1)\n}").unwrap_err();
        assert_eq!(err.to_string(), "`gap` takes 2 argument(s), not 1");
        assert_eq!(err.line(), Some(3));
        // A method call's receiver is its first argument.
        let err = check("let x = 1.0;\nx.scale()").unwrap_err();
        assert!(
            matches!(err, CallError::WrongArity { given: 1, .. }),
            "{err:?}"
        );
    }

    #[test]
    fn natives_script_functions_keywords_and_operators_pass() {
        for code in [
            "let v = -1.0; v.norm() + norm(v)",
            "let g = |x| x * 2; g.call(3)",
            "[1, 2].map(|x| x * 2).len() + [3, 1].reduce(|a, b| a + b, 0)",
            "fn gap(a, b) { a - b }\ngap(1, 2)",
            "print(type_of(1)); debug(is_def_fn(\"f\", 2)); is_def_var(\"x\")",
            "let a = [1, 2]; a.push(3); if a.contains(2) && 2 in a { a.len() } else { 0 }",
            "let f = Fn(\"norm\"); f.call(2.0) + call(f, 1.0)",
        ] {
            assert_eq!(check(code), Ok(()), "{code}");
        }
    }
}

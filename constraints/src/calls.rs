//! Compile-time call checking for a Rhai sandbox, shared by the constraint engine and the
//! VLM tools' vision scripts: Rhai finds a call to a missing function only when the call runs
//! (if it runs); walking the AST first turns `open("/etc/passwd")` or a misspelt helper into a
//! clear error with its line before anything happens.

use rhai::{ASTNode, Expr, FnCallExpr, Stmt};
use std::collections::{BTreeMap, BTreeSet};

/// Function name → the argument counts it can be called with.
pub type Arities = BTreeMap<String, BTreeSet<usize>>;

/// Names Rhai resolves itself rather than as registered functions.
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

/// Every native function registered in `engine`, read from the signatures Rhai generates
/// (`name(a: T, b: U) -> R`).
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

/// The first call in `ast` to a function that exists neither in the script nor in `natives`
/// with that many arguments, as (line, message). `unknown(name)` words the message for a
/// name that exists nowhere (the caller knows what its scripts may call).
pub fn unknown_call(
    ast: &rhai::AST,
    natives: &Arities,
    unknown: &dyn Fn(&str) -> String,
) -> Option<(Option<usize>, String)> {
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
        let (call, arity, pos): (&FnCallExpr, usize, rhai::Position) = match path.last() {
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
        if known(&call.name, arity) {
            return true;
        }
        let arities: BTreeSet<String> = [&script, natives]
            .iter()
            .filter_map(|fns| fns.get(call.name.as_str()))
            .flatten()
            .map(|a| a.to_string())
            .collect();
        let message = if arities.is_empty() {
            unknown(&call.name)
        } else {
            let arities: Vec<String> = arities.into_iter().collect();
            format!(
                "`{}` takes {} argument(s), not {arity}",
                call.name,
                arities.join(" or ")
            )
        };
        found = Some((pos.line(), message));
        false
    });
    found
}

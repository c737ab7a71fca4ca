//! Checks a plan against the live registry and the constraint engine before it is accepted.
//!
//! Each problem names the stage and field (`stages[1].tools[0].tool`) and says what was
//! expected, in words a VLM can act on: the same list is sent back for repair.

use std::collections::BTreeSet;

use trex_constraints::{Engine, Rep};
use trex_plan::{Plan, PlanProblem, Stage};

use crate::catalogue::{Capabilities, Catalogue};

/// Every problem of `plan`: the structural ones ([`Plan::problems`]) and those against the
/// registry, the scene and the engine. Empty when the plan can run.
pub fn validate(
    plan: &Plan,
    catalogue: &Catalogue,
    capabilities: &Capabilities,
    engine: &Engine,
) -> Vec<PlanProblem> {
    let mut problems = plan.problems();
    // Whether a stage at or before this one repeats: "{item}" can stand for something.
    let mut covered = false;
    for (i, stage) in plan.stages.iter().enumerate() {
        covered |= stage
            .policy
            .as_deref()
            .and_then(|text| trex_policy::Policy::compile(&stage.name, text).ok())
            .is_some_and(|p| p.repeats());
        let mut check = StageCheck {
            at: format!("stages[{i}]"),
            stage,
            catalogue,
            problems: &mut problems,
        };
        let before = check.problems.len();
        check.tools(capabilities);
        check.constraint_objects();
        // The trial only for a stage with no other problem: with a tool unknown or an object
        // unextracted, it would only say again what is already said.
        // Nor for "{item}" used where no repeat binds it (the policy checks say so).
        let item_unbound = !covered && !item_fields(stage).is_empty();
        if let Some(script) = check.code(engine)
            && check.problems.len() == before
            && !item_unbound
        {
            check.trial(engine, &script, covered);
        }
    }
    problems.extend(policy_problems(plan, catalogue));
    problems
}

struct StageCheck<'a> {
    at: String,
    stage: &'a Stage,
    catalogue: &'a Catalogue,
    problems: &'a mut Vec<PlanProblem>,
}

impl StageCheck<'_> {
    fn problem(&mut self, field: &str, message: String) {
        self.problems.push(PlanProblem {
            at: format!("{}.{field}", self.at),
            message,
        });
    }

    /// Each tool is registered, gets every input it needs, and searches a region inside the
    /// image.
    fn tools(&mut self, capabilities: &Capabilities) {
        let catalogue = self.catalogue;
        for (j, choice) in self.stage.tools.iter().enumerate() {
            match catalogue.get(&choice.tool) {
                Some(tool) => {
                    for input in &tool.inputs {
                        if let Err(why) = capabilities.supplies(input) {
                            self.problem(
                                &format!("tools[{j}].tool"),
                                format!("{} {why}", tool.name),
                            );
                        }
                    }
                }
                // An empty name is a structural problem, reported by Plan::problems.
                None if choice.tool.trim().is_empty() => {}
                None => {
                    let known = catalogue.names();
                    let known = if known.is_empty() {
                        "(none registered)".to_string()
                    } else {
                        known.join(", ")
                    };
                    self.problem(
                        &format!("tools[{j}].tool"),
                        format!(
                            "'{}' is not a registered tool; choose one of: {known}",
                            choice.tool
                        ),
                    );
                }
            }
            if let (Some(region), Some(size)) = (choice.region, capabilities.image_size)
                && let Some(message) = region_problem(region, size)
            {
                self.problem(&format!("tools[{j}].region"), message);
            }
        }
    }

    /// Every object a constraint involves has a tool in this stage (CoG phase 3 selects one
    /// per object of the stage's constraints).
    fn constraint_objects(&mut self) {
        for (j, constraint) in self.stage.constraints.iter().enumerate() {
            for object in &constraint.objects {
                if !self.stage.tools.iter().any(|t| &t.object == object) {
                    let message = format!(
                        "'{object}' has no tool in this stage; add it to tools{}",
                        self.extracted_note()
                    );
                    self.problem(&format!("constraints[{j}].objects"), message);
                }
            }
        }
    }

    fn extracted_note(&self) -> String {
        let objects: Vec<&str> = self.stage.tools.iter().map(|t| t.object.as_str()).collect();
        if objects.is_empty() {
            " (no tools yet)".to_string()
        } else {
            format!(" (tools extract: {})", objects.join(", "))
        }
    }

    /// The code compiles, defines every function the constraints name, reads only objects a
    /// tool of this stage extracts, and reads them as the kind that tool outputs.
    /// The code compiles, defines every constraint's function and reads only what the
    /// stage's tools give; the compiled script, when it compiles.
    fn code(&mut self, engine: &Engine) -> Option<trex_constraints::StageScript> {
        let stage = self.stage;
        if stage.code.trim().is_empty() {
            if !stage.constraints.is_empty() {
                self.problem(
                    "code",
                    format!(
                        "is empty, but the constraints name {}",
                        function_list(stage.constraints.iter().map(|c| c.function.as_str()))
                    ),
                );
            }
            return None;
        }
        let script = match engine.compile(&stage.name, &stage.code) {
            Ok(script) => script,
            Err(error) => {
                let line = error
                    .line()
                    .map(|l| format!(" (line {l})"))
                    .unwrap_or_default();
                let message = match &error {
                    trex_constraints::ConstraintError::Compile { message, .. } => message.clone(),
                    other => other.to_string(),
                };
                self.problem("code", format!("does not compile{line}: {message}"));
                return None;
            }
        };
        for (j, constraint) in stage.constraints.iter().enumerate() {
            if !script.has_function(&constraint.function) {
                let defined = script.functions();
                self.problem(
                    &format!("constraints[{j}].fn"),
                    format!(
                        "'{}' is not defined in {}.code as fn {}(ee, reps); it defines {}",
                        constraint.function,
                        self.at,
                        constraint.function,
                        if defined.is_empty() {
                            "no such functions".to_string()
                        } else {
                            defined.join(", ")
                        }
                    ),
                );
            }
        }
        for object in script.reps_read() {
            if !stage.tools.iter().any(|t| t.object == object) {
                let message = format!(
                    "reads reps[\"{object}\"], but no tool in this stage extracts '{object}'{}",
                    self.extracted_note()
                );
                self.problem("code", message);
            }
        }
        let mut reported = BTreeSet::new();
        for (object, field) in script.reps_fields_read() {
            if let Some(message) = self.kind_mismatch(&object, &field)
                && reported.insert((object, field))
            {
                self.problem("code", message);
            }
        }
        Some(script)
    }

    /// Every constraint's function evaluated once, on placeholder representations of the
    /// kinds the stage's tools output and a gripper pointing down over the table: an error
    /// that no values could excuse — a type error, a read of something the tools do not give,
    /// a non-numeric result, a limit — is a problem naming the constraint. What the values
    /// may cause is not: an index past the end of a placeholder's arrays (their lengths are
    /// arbitrary), a domain error (`normalize` of a zero vector), a NaN or infinite cost.
    fn trial(&mut self, engine: &Engine, script: &trex_constraints::StageScript, covered: bool) {
        use trex_constraints::{ConstraintError, RuntimeKind};
        let reps = placeholder_reps(self.stage, self.catalogue, covered);
        // Pointing down (a half turn about x) 30 cm over the table.
        let ee = trex_constraints::Isometry3::new(
            trex_constraints::Vector3::new(0.45, 0.0, 0.3),
            trex_constraints::Vector3::x() * std::f64::consts::PI,
        );
        let mut eval = script.bind(engine, &reps);
        for (j, constraint) in self.stage.constraints.iter().enumerate() {
            if !script.has_function(&constraint.function) {
                continue;
            }
            let error = match eval.cost(&constraint.function, &ee) {
                Ok(_) => continue,
                Err(ConstraintError::Runtime {
                    kind: RuntimeKind::OutOfRange | RuntimeKind::Domain,
                    ..
                }) => continue,
                Err(ConstraintError::BadResult { ref found, .. })
                    if found.contains("NaN") || found.contains("inf") =>
                {
                    continue;
                }
                Err(e) => e,
            };
            let line = error
                .line()
                .map(|l| format!(" (line {l})"))
                .unwrap_or_default();
            let detail = match &error {
                ConstraintError::Runtime { message, .. } => message.clone(),
                other => other.to_string(),
            };
            self.problem(
                &format!("constraints[{j}].fn"),
                format!(
                    "'{}' fails on placeholder representations of the kinds this stage's tools output{line}: {detail}",
                    constraint.function
                ),
            );
        }
    }

    /// Why `reps[object].field` cannot be read from what the object's tool outputs, if not.
    fn kind_mismatch(&self, object: &str, field: &str) -> Option<String> {
        if field == "name" || field == "kind" {
            return None;
        }
        let choice = self.stage.tools.iter().find(|t| t.object == object)?;
        let tool = self.catalogue.get(&choice.tool)?;
        let kind = tool.output_kind.as_str();
        // `.named` is there only when the tool names its points.
        let named = !tool.point_names.is_empty();
        let readable = Rep::fields_of_kind(kind).map(|fields| -> Vec<&str> {
            fields
                .iter()
                .copied()
                .filter(|f| *f != "named" || named)
                .collect()
        });
        match readable {
            Some(fields) if fields.contains(&field) => None,
            Some(_) if field == "named" && kind == "points" => Some(format!(
                "reads reps[\"{object}\"].named, but {} does not name its points (it has no point_names)",
                tool.name
            )),
            Some(fields) => Some(format!(
                "reads reps[\"{object}\"].{field}, but '{object}' comes from {} which outputs {kind} (readable: .{})",
                tool.name,
                fields.join(", .")
            )),
            None => Some(format!(
                "reads reps[\"{object}\"].{field}, but '{object}' comes from {} which outputs {kind}, which constraint code cannot read",
                tool.name
            )),
        }
    }
}

/// Why a `[x, y, width, height]` region is not a non-empty box inside the image, if it is not.
fn region_problem([x, y, w, h]: [u32; 4], (width, height): (u32, u32)) -> Option<String> {
    let inside = w > 0
        && h > 0
        && u64::from(x) + u64::from(w) <= u64::from(width)
        && u64::from(y) + u64::from(h) <= u64::from(height);
    (!inside).then(|| {
        format!("[{x}, {y}, {w}, {h}] is not a non-empty box inside the {width}×{height} image")
    })
}

fn function_list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let names: Vec<&str> = names.collect();
    names.join(", ")
}

/// Every problem of the plan's policies and of the `"{item}"` they bind:
///
/// * each stage's `policy` compiles (as [`trex_policy::Policy::compile`]: `fn policy(reps)`,
///   known calls only);
/// * every stage it names as a literal (`go_to("…")`, `repeat(names, "…")`) is a stage of the
///   plan, and a block's last stage does not come before the policy's own;
/// * `"{item}"` (in `grasp`, `tools[].object`, `constraints[].objects`) appears only in stages
///   a repeat could cover. Kept simple: any stage at or after a stage whose policy calls
///   `repeat` counts as covered, wherever that repeat's block ends;
/// * constraint code reads the element as `reps[reps.item]`, never as `reps["{item}"]`;
/// * a trial decision on placeholder representations — one per tool of the stage, of the
///   kind the tool outputs — raises no error the values cannot excuse (a field the kind lacks,
///   an object the stage does not extract, no action returned, a limit reached):
///   [`trex_policy::PolicyError::is_plan_error`]. A failure that depends on the values (a
///   `throw`, an index past the end of the placeholder order) is not reported.
pub fn policy_problems(plan: &Plan, catalogue: &Catalogue) -> Vec<PlanProblem> {
    let mut problems = Vec::new();
    let mut problem = |at: String, message: String| problems.push(PlanProblem { at, message });
    let names: Vec<&str> = plan.stages.iter().map(|s| s.name.as_str()).collect();
    // Whether a stage at or before this one calls repeat: "{item}" can stand for something.
    let mut covered = false;
    for (i, stage) in plan.stages.iter().enumerate() {
        let at = format!("stages[{i}]");
        let policy = match stage.policy.as_deref() {
            None => None,
            Some(text) if text.trim().is_empty() => {
                problem(
                    format!("{at}.policy"),
                    "is empty: a stage without a policy has \"policy\": null".to_string(),
                );
                None
            }
            Some(text) => match trex_policy::Policy::compile(&stage.name, text) {
                Ok(policy) => Some(policy),
                Err(error) => {
                    problem(format!("{at}.policy"), compile_problem(&error));
                    None
                }
            },
        };
        if let Some(policy) = &policy {
            for message in stage_name_problems(policy, &names, i) {
                problem(format!("{at}.policy"), message);
            }
            covered |= policy.repeats();
        }
        if !covered {
            for (field, value) in item_fields(stage) {
                problem(
                    format!("{at}.{field}"),
                    format!(
                        "\"{}\" stands for the element of a policy's repeat, but no stage at or \
                         before this one has a policy that calls repeat (found '{value}')",
                        trex_policy::ITEM
                    ),
                );
            }
        }
        let literal_item = format!("\"{}\"", trex_policy::ITEM);
        if stage.code.contains(&literal_item) {
            problem(
                format!("{at}.code"),
                format!(
                    "reads {literal_item} literally; constraint code reads the element a \
                     repeat binds as reps[reps.item]"
                ),
            );
        }
        if let Some(policy) = &policy
            && let Err(error) = policy.decide(&placeholder_reps(stage, catalogue, covered))
            && error.is_plan_error()
        {
            let line = error
                .line()
                .map(|l| format!(" (line {l})"))
                .unwrap_or_default();
            problem(
                format!("{at}.policy"),
                format!(
                    "fails on placeholder representations of the kinds this stage's tools \
                     output{line}: {}",
                    error.detail()
                ),
            );
        }
    }
    problems
}

/// A compile error as validation words it (the location is the field).
fn compile_problem(error: &trex_policy::PolicyError) -> String {
    let line = error
        .line()
        .map(|l| format!(" (line {l})"))
        .unwrap_or_default();
    match error {
        trex_policy::PolicyError::Compile { message, .. } => {
            format!("does not compile{line}: {message}")
        }
        other => other.detail().replacen("the policy ", "", 1),
    }
}

/// The literal stage names of `policy` (the policy of stage `index`) that are not stages of
/// the plan, or that end a block before the block starts.
fn stage_name_problems(policy: &trex_policy::Policy, names: &[&str], index: usize) -> Vec<String> {
    let at_line = |line: Option<usize>| line.map(|l| format!(" (line {l})")).unwrap_or_default();
    let mut problems = Vec::new();
    for (name, line) in policy.named_stages() {
        if !names.contains(&name.as_str()) {
            let known: Vec<String> = names.iter().map(|n| format!("'{n}'")).collect();
            problems.push(format!(
                "names the stage '{name}'{}, but the plan has no such stage; its stages are {}",
                at_line(line),
                known.join(", ")
            ));
        }
    }
    for (name, line) in policy.repeat_ends() {
        if let Some(end) = names.iter().position(|n| *n == name)
            && end < index
        {
            problems.push(format!(
                "repeat(names, '{name}'){} ends its block at a stage before this one; a block \
                 runs forwards, from this stage through its last",
                at_line(line)
            ));
        }
    }
    problems
}

/// The fields of `stage` that use `"{item}"`, as (field, value).
fn item_fields(stage: &Stage) -> Vec<(String, String)> {
    let item = trex_policy::ITEM;
    let mut fields = Vec::new();
    if let Some(grasp) = &stage.grasp
        && grasp.contains(item)
    {
        fields.push(("grasp".to_string(), grasp.clone()));
    }
    for (j, tool) in stage.tools.iter().enumerate() {
        if tool.object.contains(item) {
            fields.push((format!("tools[{j}].object"), tool.object.clone()));
        }
    }
    for (j, constraint) in stage.constraints.iter().enumerate() {
        for object in constraint.objects.iter().filter(|o| o.contains(item)) {
            fields.push((format!("constraints[{j}].objects"), object.clone()));
        }
    }
    fields
}

/// One representation per tool of `stage`, of the kind the tool outputs, with made-up
/// values: distinct points (so that directions between objects exist), two states, and as
/// the order the stage's objects whose tools output orders. A sub-image or an unknown tool
/// gives none, as at run time. With `covered`, `reps.item` is `"{item}"`: the object a tool
/// for `"{item}"` extracts.
fn placeholder_reps(stage: &Stage, catalogue: &Catalogue, covered: bool) -> trex_constraints::Reps {
    use trex_constraints::{Isometry3, Point3, Reps, Transition};
    let kind_of = |tool: &str| catalogue.get(tool).map(|t| t.output_kind.as_str());
    let point_names = |tool: &str| catalogue.get(tool).map_or(&[][..], |t| &t.point_names[..]);
    let ordered: Vec<String> = stage
        .tools
        .iter()
        .filter(|t| kind_of(&t.tool) == Some("order"))
        .map(|t| t.object.clone())
        .collect();
    let mut reps = Reps::default();
    for (j, choice) in stage.tools.iter().enumerate() {
        let offset = 0.05 * j as f64;
        let point = Point3::new(0.4 + offset, -0.1 + offset, 0.05);
        let rep = match kind_of(&choice.tool) {
            Some("points") => {
                // As many points as the tool names, so that `.named[…]` reads as it will.
                let names = point_names(&choice.tool).to_vec();
                let count = names.len().max(1);
                let points = (0..count)
                    .map(|i| point + trex_constraints::Vector3::new(0.0, 0.01 * i as f64, 0.0))
                    .collect();
                Rep::Points { points, names }
            }
            // Neither level nor upright: a direction projected on a plane stays a direction.
            Some("vectors") => Rep::Vectors(vec![(
                point,
                point + trex_constraints::Vector3::new(0.06, 0.03, 0.074),
            )]),
            Some("pose") => Rep::Pose(Isometry3::translation(point.x, point.y, point.z)),
            Some("state_machine") => Rep::StateMachine {
                states: vec!["state 1".into(), "state 2".into()],
                current: "state 1".into(),
                transitions: vec![Transition {
                    from: "state 1".into(),
                    to: "state 2".into(),
                    trigger: "trigger".into(),
                }],
            },
            Some("order") => Rep::Order(ordered.clone()),
            _ => continue,
        };
        reps.insert(choice.object.clone(), rep);
    }
    if covered {
        reps.set_item(Some(trex_policy::ITEM.to_string()));
    }
    reps
}

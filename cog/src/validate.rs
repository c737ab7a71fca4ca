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
    for (i, stage) in plan.stages.iter().enumerate() {
        let mut check = StageCheck {
            at: format!("stages[{i}]"),
            stage,
            catalogue,
            problems: &mut problems,
        };
        check.tools(capabilities);
        check.constraint_objects();
        check.code(engine);
    }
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
    fn code(&mut self, engine: &Engine) {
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
            return;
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
                return;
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
    }

    /// Why `reps[object].field` cannot be read from what the object's tool outputs, if not.
    fn kind_mismatch(&self, object: &str, field: &str) -> Option<String> {
        if field == "name" || field == "kind" {
            return None;
        }
        let choice = self.stage.tools.iter().find(|t| t.object == object)?;
        let tool = self.catalogue.get(&choice.tool)?;
        let kind = tool.output_kind.as_str();
        match Rep::fields_of_kind(kind) {
            Some(fields) if fields.contains(&field) => None,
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

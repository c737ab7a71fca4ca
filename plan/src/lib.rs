//! The Chain-of-Grounding plan (`plan.json`, ARCHITECTURE.md, "Plan"): what every part after
//! planning reads. A VLM writes it (hints → constraints → a tool per object → constraint
//! code) or a person does; bundled tasks' plans live in `host/tasks/plans/`.
//!
//! This crate holds the types and the structural checks that need nothing but the plan
//! itself. Checks against the live registry and the constraint engine are the host's.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// A whole plan: the instruction it was made for and its stages, run in order (unless a
/// stage's policy says otherwise).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// The free-form instruction the plan carries out ("put the red block on the green block").
    pub instruction: String,
    /// The stages, in the order they run.
    pub stages: Vec<Stage>,
}

/// One stage: what to perceive (a tool per object), what must hold at its end and along it
/// (constraints scored by the functions in `code`), and what the gripper does at its end.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Stage {
    /// The stage's name, unique in the plan; events, reports and policies (`go_to`) name the
    /// stage by it.
    pub name: String,
    /// Representation-agnostic operational hints (CoG phase 1).
    #[serde(default)]
    pub hints: Vec<String>,
    /// Natural-language spatial constraints with their objects (phase 2), each naming the
    /// function in `code` that scores it.
    #[serde(default)]
    pub constraints: Vec<Constraint>,
    /// A tool per object (phase 3).
    #[serde(default)]
    pub tools: Vec<ToolChoice>,
    /// The stage's constraint functions, one script (phase 4).
    #[serde(default)]
    pub code: String,
    /// The object this stage grasps at its end, if any.
    #[serde(default)]
    pub grasp: Option<String>,
    /// True if the stage ends by opening the gripper.
    #[serde(default)]
    pub release: bool,
    /// A policy script for stages whose constraints depend on states or orders.
    #[serde(default)]
    pub policy: Option<String>,
}

/// When a constraint must hold (plan.json's `type`: `subgoal` or `path`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintKind {
    /// Must hold at the end of the stage.
    Subgoal,
    /// Must hold all along the stage.
    Path,
}

/// A spatial constraint in words, with the function in the stage's `code` that scores it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Constraint {
    /// The constraint in natural language (CoG phase 2).
    pub text: String,
    /// The objects it is about, by name.
    #[serde(default)]
    pub objects: Vec<String>,
    /// Whether it must hold at the stage's end or all along it (plan.json's `type`).
    #[serde(rename = "type")]
    pub kind: ConstraintKind,
    /// The name of the function in the stage's `code` that scores it (plan.json's `fn`): a
    /// cost ≤ 0 (or ~0) when satisfied.
    #[serde(rename = "fn")]
    pub function: String,
}

/// How a tool looks for its object: on the whole frame, or on a crop around it.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Granularity {
    /// Extract on the whole frame (the default).
    #[default]
    Coarse,
    /// Crop around the object first and extract on the crop.
    Fine,
}

/// The tool a stage extracts one object's representation with (CoG phase 3).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ToolChoice {
    /// The object, by name (the name constraint code reads it by: `reps["name"]`).
    pub object: String,
    /// The registry's name of the tool (`CenterPointExtractor`).
    pub tool: String,
    /// Whole frame or crop.
    #[serde(default)]
    pub granularity: Granularity,
    /// An optional pixel region `[x, y, width, height]` to search.
    #[serde(default)]
    pub region: Option<[u32; 4]>,
    /// Why this tool for this object, in the planner's words.
    #[serde(default)]
    pub why: String,
    /// Whether the closed loop extracts the object again (`false` for objects that cannot
    /// move: a fixed bin, a table marker). An untracked object is perceived once, when first
    /// needed (the closed loop's first look, before the arm moves, or its stage's start) and
    /// kept; neither later boundaries nor the ticks look at it again.
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub track: bool,
}

fn yes() -> bool {
    true
}

fn is_true(b: &bool) -> bool {
    *b
}

/// Most stages a plan may have. A task takes a handful (the bundled ones 1–4); a plan of
/// 10 000 stages was accepted, then solved for a minute into a 131 MB trajectory.
pub const MAX_STAGES: usize = 64;
/// Most constraints one stage may have: each is a function the solver evaluates at every
/// candidate pose.
pub const MAX_CONSTRAINTS_PER_STAGE: usize = 32;
/// Most tool choices one stage may have (one per object).
pub const MAX_TOOLS_PER_STAGE: usize = 32;
/// Most objects one constraint may name.
pub const MAX_OBJECTS_PER_CONSTRAINT: usize = 32;
/// Most bytes of one stage's `code` (and of its `policy`): a stage's functions are a few
/// hundred bytes; the engine compiles the whole script for every stage.
pub const MAX_CODE_BYTES: usize = 64 * 1024;
/// Most characters of a name: a stage's, an object's, a tool's, a function's.
pub const MAX_NAME_CHARS: usize = 200;

/// The longest word a message repeats from its input (a name, a key, a value), in characters.
pub const MAX_ECHOED_WORD_CHARS: usize = 120;
/// The longest message text repeated from elsewhere (a parser's message), in characters.
pub const MAX_ECHOED_CHARS: usize = 2000;

/// `text` as a message may repeat it: every word longer than [`MAX_ECHOED_WORD_CHARS`] cut
/// to its start and its length, the whole to [`MAX_ECHOED_CHARS`]. Parsers echo what they
/// could not read (serde's "unknown field `…`"), and a 100 000-character key must not make a
/// 100 kB error line; the start of it is enough to find it.
pub fn shorten(text: &str) -> String {
    let mut out = String::with_capacity(text.len().min(MAX_ECHOED_CHARS + 64));
    let mut chars = 0;
    for (i, word) in text.split(' ').enumerate() {
        if i > 0 {
            out.push(' ');
            chars += 1;
        }
        let length = word.chars().count();
        if length > MAX_ECHOED_WORD_CHARS {
            let start: String = word.chars().take(40).collect();
            out.push_str(&format!("{start}…({length} characters)"));
            chars += 60;
        } else {
            out.push_str(word);
            chars += length;
        }
        if chars > MAX_ECHOED_CHARS {
            let total = text.chars().count();
            let cut: String = out.chars().take(MAX_ECHOED_CHARS).collect();
            return format!("{cut}…({total} characters in all)");
        }
    }
    out
}

/// A structural problem, located by stage and field (e.g. `stages[1].constraints[0].fn`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{at}: {message}")]
pub struct PlanProblem {
    /// Where: the path of the field at fault (`stages[1].constraints[0].fn`).
    pub at: String,
    /// What is wrong with it.
    pub message: String,
}

/// Why a plan could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not JSON, or not a plan (missing or unknown fields, wrong types).
    #[error(
        "{source_name}:{}:{}: not a plan: {}",
        .source.line(),
        .source.column(),
        shorten(&.source.to_string())
    )]
    Parse {
        /// What the text was named in the call: a file, "VLM answer", …
        source_name: String,
        /// The parser's error, with its line and column.
        #[source]
        source: serde_json::Error,
    },
}

impl PlanError {
    /// True when the plan's text is at fault; false when its file could not be read, a
    /// runtime failure.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, PlanError::Parse { .. })
    }
}

impl Plan {
    /// Reads and parses the plan in the file at `path`; nothing is checked beyond the JSON
    /// and its fields (see [`Plan::problems`]).
    pub fn from_file(path: &Path) -> Result<Plan, PlanError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlanError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json_str(&path.display().to_string(), &text)
    }

    /// Parses a plan; `source_name` names it in errors (a file, "VLM answer", …).
    pub fn from_json_str(source_name: &str, text: &str) -> Result<Plan, PlanError> {
        serde_json::from_str(text).map_err(|source| PlanError::Parse {
            source_name: source_name.to_string(),
            source,
        })
    }

    /// Problems visible without the registry or the engine: no stages, empty or duplicate
    /// names, constraints naming no function, tools for no object, a grasp of an object no
    /// tool extracts in that stage, and more than the limits allow ([`MAX_STAGES`] and the
    /// other `MAX_` constants). Only the first [`MAX_STAGES`] stages (and the first
    /// [`MAX_CONSTRAINTS_PER_STAGE`] constraints, [`MAX_TOOLS_PER_STAGE`] tools of each) are
    /// checked further: a plan over a limit is refused anyway, and the list of its problems
    /// stays short enough to send back to the VLM.
    pub fn problems(&self) -> Vec<PlanProblem> {
        let mut problems = Vec::new();
        let mut problem = |at: String, message: String| problems.push(PlanProblem { at, message });
        if self.stages.is_empty() {
            problem("stages".into(), "the plan has no stages".into());
        }
        if let Some(message) = too_many(self.stages.len(), MAX_STAGES, "stages", "") {
            problem("stages".into(), message);
        }
        let stages = &self.stages[..self.stages.len().min(MAX_STAGES)];
        for (i, stage) in stages.iter().enumerate() {
            let at = format!("stages[{i}]");
            if stage.name.trim().is_empty() {
                problem(format!("{at}.name"), "is empty".into());
            }
            if let Some(message) = too_long_name(&stage.name) {
                problem(format!("{at}.name"), message);
            } else if stages[..i].iter().any(|s| s.name == stage.name) {
                problem(
                    format!("{at}.name"),
                    format!("'{}' names an earlier stage too", stage.name),
                );
            }
            if let Some(message) = too_many(
                stage.constraints.len(),
                MAX_CONSTRAINTS_PER_STAGE,
                "constraints",
                " a stage",
            ) {
                problem(format!("{at}.constraints"), message);
            }
            if let Some(message) =
                too_many(stage.tools.len(), MAX_TOOLS_PER_STAGE, "tools", " a stage")
            {
                problem(format!("{at}.tools"), message);
            }
            for (field, text) in [
                ("code", Some(&stage.code)),
                ("policy", stage.policy.as_ref()),
            ] {
                if let Some(message) = text.and_then(|t| too_big_code(t)) {
                    problem(format!("{at}.{field}"), message);
                }
            }
            let constraints =
                &stage.constraints[..stage.constraints.len().min(MAX_CONSTRAINTS_PER_STAGE)];
            for (j, c) in constraints.iter().enumerate() {
                if let Some(message) = too_long_name(&c.function) {
                    problem(format!("{at}.constraints[{j}].fn"), message);
                } else if !is_identifier(&c.function) {
                    problem(
                        format!("{at}.constraints[{j}].fn"),
                        format!("'{}' is not a function name", c.function),
                    );
                }
                if let Some(message) = too_many(
                    c.objects.len(),
                    MAX_OBJECTS_PER_CONSTRAINT,
                    "objects",
                    " a constraint",
                ) {
                    problem(format!("{at}.constraints[{j}].objects"), message);
                }
                for (k, object) in c
                    .objects
                    .iter()
                    .take(MAX_OBJECTS_PER_CONSTRAINT)
                    .enumerate()
                {
                    if let Some(message) = too_long_name(object) {
                        problem(format!("{at}.constraints[{j}].objects[{k}]"), message);
                    }
                }
            }
            let tools = &stage.tools[..stage.tools.len().min(MAX_TOOLS_PER_STAGE)];
            for (j, t) in tools.iter().enumerate() {
                if t.object.trim().is_empty() {
                    problem(format!("{at}.tools[{j}].object"), "is empty".into());
                }
                if t.tool.trim().is_empty() {
                    problem(format!("{at}.tools[{j}].tool"), "is empty".into());
                }
                if let Some(message) = too_long_name(&t.tool) {
                    problem(format!("{at}.tools[{j}].tool"), message);
                }
                if let Some(message) = too_long_name(&t.object) {
                    problem(format!("{at}.tools[{j}].object"), message);
                } else if tools[..j].iter().any(|u| u.object == t.object) {
                    problem(
                        format!("{at}.tools[{j}].object"),
                        format!("'{}' has a tool already in this stage", t.object),
                    );
                }
            }
            if let Some(object) = &stage.grasp {
                if let Some(message) = too_long_name(object) {
                    problem(format!("{at}.grasp"), message);
                } else if !stage.tools.iter().any(|t| &t.object == object) {
                    problem(
                        format!("{at}.grasp"),
                        format!("'{object}' is grasped but no tool in this stage extracts it"),
                    );
                }
            }
            if stage.grasp.is_some() && stage.release {
                problem(
                    format!("{at}.release"),
                    "a stage cannot both grasp and release".into(),
                );
            }
        }
        problems
    }

    /// Every (object, tool) pair of the plan, first use first.
    pub fn tool_uses(&self) -> Vec<(&str, &ToolChoice)> {
        self.stages
            .iter()
            .flat_map(|s| s.tools.iter().map(move |t| (s.name.as_str(), t)))
            .collect()
    }
}

impl Stage {
    /// The names of the stage's constraint functions of one kind, in the constraints' order.
    pub fn functions(&self, kind: ConstraintKind) -> impl Iterator<Item = &str> {
        self.constraints
            .iter()
            .filter(move |c| c.kind == kind)
            .map(|c| c.function.as_str())
    }
}

/// "has N <what>; at most MAX<per>", when `count` is over `max`.
fn too_many(count: usize, max: usize, what: &str, per: &str) -> Option<String> {
    (count > max).then(|| format!("has {count} {what}; at most {max}{per}"))
}

/// Why `name` is too long to be a name, if it is (the name itself is not repeated): for
/// plans, and for names given anywhere else (a command's `--objects`).
pub fn too_long_name(name: &str) -> Option<String> {
    let chars = name.chars().count();
    (chars > MAX_NAME_CHARS)
        .then(|| format!("is {chars} characters long; a name is at most {MAX_NAME_CHARS}"))
}

/// Why `code` is too big for one stage, if it is.
fn too_big_code(code: &str) -> Option<String> {
    (code.len() > MAX_CODE_BYTES).then(|| {
        format!(
            "is {} bytes; at most {MAX_CODE_BYTES} ({} KiB) a stage",
            code.len(),
            MAX_CODE_BYTES / 1024
        )
    })
}

fn is_identifier(name: &str) -> bool {
    let mut chars = name.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

#[cfg(test)]
mod tests {

    #[test]
    fn shorten_cuts_long_words_and_long_texts_and_keeps_short_ones() {
        let short = "unknown field `fx`, expected one of `width`, `height`";
        assert_eq!(shorten(short), short);
        let long = format!("unknown field `{}`, expected `a`", "x".repeat(100_000));
        let cut = shorten(&long);
        assert!(cut.starts_with("unknown field `xxxx"), "{cut}");
        assert!(
            // The cut word is "`xxx…x`," with its quotes and comma: 100 003 characters.
            cut.contains("…(100003 characters)") && cut.ends_with(" expected `a`"),
            "{cut}"
        );
        assert!(cut.len() < 200, "{cut}");
        let many = "word ".repeat(10_000);
        let cut = shorten(&many);
        assert!(cut.chars().count() < MAX_ECHOED_CHARS + 40, "{}", cut.len());
        assert!(
            cut.ends_with("(50000 characters in all)"),
            "{}",
            &cut[cut.len() - 40..]
        );
    }
    use super::*;

    const STACK: &str = r#"{
      "instruction": "put the red block on the green block",
      "stages": [
        {"name": "grasp red block", "hints": ["approach from above"],
         "constraints": [{"text": "the gripper is at the red block", "objects": ["red block"], "type": "subgoal", "fn": "at_red"}],
         "tools": [{"object": "red block", "tool": "CenterPointExtractor", "granularity": "coarse", "why": "a point is enough"}],
         "code": "fn at_red(ee, reps) { norm(ee.pos - reps[\"red block\"].point) }",
         "grasp": "red block"},
        {"name": "place on green block",
         "constraints": [{"text": "red block 5 cm above green", "objects": ["red block", "green block"], "type": "subgoal", "fn": "above"}],
         "tools": [{"object": "red block", "tool": "CenterPointExtractor"}, {"object": "green block", "tool": "CenterPointExtractor"}],
         "code": "fn above(ee, reps) { 0.0 }",
         "release": true}
      ]}"#;

    #[test]
    fn a_well_formed_plan_parses_with_no_problems() {
        let plan = Plan::from_json_str("stack", STACK).unwrap();
        assert_eq!(plan.stages.len(), 2);
        assert_eq!(
            plan.stages[0]
                .functions(ConstraintKind::Subgoal)
                .collect::<Vec<_>>(),
            ["at_red"]
        );
        assert_eq!(plan.stages[1].tools[0].granularity, Granularity::Coarse);
        assert!(plan.problems().is_empty(), "{:?}", plan.problems());
    }

    #[test]
    fn parse_errors_have_a_position_and_unknown_fields_are_refused() {
        let err = Plan::from_json_str(
            "vlm",
            "{\"instruction\": \"x\", \"stages\": [{\"name\": \"a\", \"grip\": 1}]}",
        )
        .unwrap_err();
        let text = err.to_string();
        assert!(text.starts_with("vlm:1:"), "{text}");
        assert!(text.contains("grip"), "{text}");
        assert!(err.is_bad_input());
        let json = std::error::Error::source(&err)
            .and_then(|e| e.downcast_ref::<serde_json::Error>())
            .expect("the serde_json error is kept");
        assert!(text.starts_with(&format!(
            "vlm:{}:{}: not a plan: ",
            json.line(),
            json.column()
        )));
    }

    #[test]
    fn an_unreadable_file_is_a_runtime_failure_naming_the_file() {
        let err = Plan::from_file(Path::new("/nonexistent/plan.json")).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("/nonexistent/plan.json: cannot read: "),
            "{err}"
        );
        assert!(!err.is_bad_input());
        assert!(std::error::Error::source(&err).is_some_and(|e| e.is::<std::io::Error>()));
    }

    #[test]
    fn structural_problems_name_stage_and_field() {
        let mut plan = Plan::from_json_str("stack", STACK).unwrap();
        plan.stages[1].name = plan.stages[0].name.clone();
        plan.stages[0].grasp = Some("blue block".into());
        plan.stages[1].constraints[0].function = "not a name".into();
        let problems: Vec<String> = plan.problems().iter().map(|p| p.to_string()).collect();
        assert!(
            problems.contains(
                &"stages[1].name: 'grasp red block' names an earlier stage too".to_string()
            ),
            "{problems:?}"
        );
        assert!(
            problems.contains(
                &"stages[0].grasp: 'blue block' is grasped but no tool in this stage extracts it"
                    .to_string()
            ),
            "{problems:?}"
        );
        assert!(
            problems.contains(
                &"stages[1].constraints[0].fn: 'not a name' is not a function name".to_string()
            ),
            "{problems:?}"
        );
    }
}

//! What the VLM must answer: the JSON schemas (strict structured output) and the answer types
//! they describe, one per CoG phase, the single-call answer that holds the four phases in
//! order, and the plan itself (the `--no-cog` ablation and repairs).
//!
//! The schemas mirror `trex_plan`'s types field for field (its serde names, every property
//! required, optional values nullable, `additionalProperties: false`, as strict mode demands);
//! a test serialises a full plan and checks the plan schema names exactly its keys, so the two
//! cannot drift apart.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use trex_plan::{Constraint, Plan, PlanProblem, Stage, ToolChoice};
use trex_sandbox::json::JsonError;

use crate::client::AnswerSchema;

/// Phase 1: the stages, each with its representation-agnostic operational hints, and what the
/// gripper does at its end.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Decomposition {
    /// The stages, in execution order.
    pub stages: Vec<StageOutline>,
}

/// One stage of phase 1: the plan's `Stage` fields that phase fills.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StageOutline {
    /// The stage's name, which the later phases repeat.
    pub name: String,
    /// Representation-agnostic operational hints.
    pub hints: Vec<String>,
    /// The object the stage grasps at its end, if any.
    pub grasp: Option<String>,
    /// True if the stage ends by opening the gripper.
    pub release: bool,
}

/// Phase 2: per stage, the natural-language spatial constraints with their objects.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Constraints {
    /// One entry per stage of phase 1, in its order.
    pub stages: Vec<StageConstraints>,
}

/// One stage of phase 2.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StageConstraints {
    /// The stage's name, as phase 1 gave it.
    pub stage: String,
    /// The stage's constraints (text, objects, subgoal or path, function name).
    pub constraints: Vec<Constraint>,
}

/// Phase 3: per stage, a tool for every object its constraints involve.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ToolSelection {
    /// One entry per stage of phase 1, in its order.
    pub stages: Vec<StageTools>,
}

/// One stage of phase 3.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StageTools {
    /// The stage's name, as phase 1 gave it.
    pub stage: String,
    /// A tool (with its granularity and optional region) per object.
    pub tools: Vec<ToolChoice>,
}

/// Phase 4: per stage, the constraint functions (one script) and an optional policy.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Code {
    /// One entry per stage of phase 1, in its order.
    pub stages: Vec<StageCode>,
}

/// One stage of phase 4.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StageCode {
    /// The stage's name, as phase 1 gave it.
    pub stage: String,
    /// The stage's constraint functions, one script.
    pub code: String,
    /// A policy script, for a stage whose constraints depend on states or orders.
    pub policy: Option<String>,
}

/// The single-call answer: the four phases, in the order the model must write them.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SingleAnswer {
    /// Phase 1: stages and hints.
    pub phase1_decomposition: Decomposition,
    /// Phase 2: constraints in words.
    pub phase2_constraints: Constraints,
    /// Phase 3: tools per object.
    pub phase3_tools: ToolSelection,
    /// Phase 4: constraint code and policies.
    pub phase4_code: Code,
}

impl SingleAnswer {
    /// The four phases that make up `plan`: the inverse of [`assemble`].
    pub fn from_plan(plan: &Plan) -> SingleAnswer {
        let stages = &plan.stages;
        SingleAnswer {
            phase1_decomposition: Decomposition {
                stages: stages
                    .iter()
                    .map(|s| StageOutline {
                        name: s.name.clone(),
                        hints: s.hints.clone(),
                        grasp: s.grasp.clone(),
                        release: s.release,
                    })
                    .collect(),
            },
            phase2_constraints: Constraints {
                stages: stages
                    .iter()
                    .map(|s| StageConstraints {
                        stage: s.name.clone(),
                        constraints: s.constraints.clone(),
                    })
                    .collect(),
            },
            phase3_tools: ToolSelection {
                stages: stages
                    .iter()
                    .map(|s| StageTools {
                        stage: s.name.clone(),
                        tools: s.tools.clone(),
                    })
                    .collect(),
            },
            phase4_code: Code {
                stages: stages
                    .iter()
                    .map(|s| StageCode {
                        stage: s.name.clone(),
                        code: s.code.clone(),
                        policy: s.policy.clone(),
                    })
                    .collect(),
            },
        }
    }
}

/// One CoG phase, for the staged mode and for naming things in transcripts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Phase 1 (D): stages with their hints ([`Decomposition`]).
    Decomposition,
    /// Phase 2 (C): natural-language constraints with their objects ([`Constraints`]).
    Constraints,
    /// Phase 3 (S): a tool per object per stage ([`ToolSelection`]).
    Tools,
    /// Phase 4 (E): constraint code and policies ([`Code`]).
    Code,
}

impl Phase {
    /// The four phases, in the order they are asked for.
    pub const ALL: [Phase; 4] = [
        Phase::Decomposition,
        Phase::Constraints,
        Phase::Tools,
        Phase::Code,
    ];

    /// The prompt file and schema name stem: `phase1` … `phase4`.
    pub fn key(self) -> &'static str {
        match self {
            Phase::Decomposition => "phase1",
            Phase::Constraints => "phase2",
            Phase::Tools => "phase3",
            Phase::Code => "phase4",
        }
    }

    /// The field that holds this phase in the single-call answer.
    pub fn field(self) -> &'static str {
        match self {
            Phase::Decomposition => "phase1_decomposition",
            Phase::Constraints => "phase2_constraints",
            Phase::Tools => "phase3_tools",
            Phase::Code => "phase4_code",
        }
    }

    /// The strict schema this phase's answer must follow (named `cog_<field>`).
    pub fn schema(self) -> AnswerSchema {
        let schema = match self {
            Phase::Decomposition => decomposition_schema(),
            Phase::Constraints => constraints_schema(),
            Phase::Tools => tools_schema(),
            Phase::Code => code_schema(),
        };
        AnswerSchema {
            name: format!("cog_{}", self.field()),
            schema,
        }
    }
}

/// The schema of the single-call answer ([`SingleAnswer`]): the four phases' schemas, in
/// order.
pub fn single_schema() -> AnswerSchema {
    let phases: Vec<(&str, Value)> = Phase::ALL
        .iter()
        .map(|p| (p.field(), p.schema().schema))
        .collect();
    AnswerSchema {
        name: "cog_single".into(),
        schema: object(&phases),
    }
}

/// The schema of a whole `plan.json` ([`Plan`]), for `--no-cog` and repairs.
pub fn plan_schema() -> AnswerSchema {
    let stage = object(&[
        ("name", string()),
        ("hints", array(string())),
        ("constraints", array(constraint_schema())),
        ("tools", array(tool_schema())),
        ("code", string()),
        ("grasp", nullable_string()),
        ("release", boolean()),
        ("policy", nullable_string()),
    ]);
    AnswerSchema {
        name: "trex_plan".into(),
        schema: object(&[("instruction", string()), ("stages", array(stage))]),
    }
}

fn decomposition_schema() -> Value {
    object(&[(
        "stages",
        array(object(&[
            ("name", string()),
            ("hints", array(string())),
            ("grasp", nullable_string()),
            ("release", boolean()),
        ])),
    )])
}

fn constraints_schema() -> Value {
    per_stage("constraints", constraint_schema())
}

fn tools_schema() -> Value {
    per_stage("tools", tool_schema())
}

fn code_schema() -> Value {
    object(&[(
        "stages",
        array(object(&[
            ("stage", string()),
            ("code", string()),
            ("policy", nullable_string()),
        ])),
    )])
}

fn per_stage(field: &str, item: Value) -> Value {
    object(&[(
        "stages",
        array(object(&[("stage", string()), (field, array(item))])),
    )])
}

fn constraint_schema() -> Value {
    object(&[
        ("text", string()),
        ("objects", array(string())),
        (
            "type",
            json!({"type": "string", "enum": ["subgoal", "path"]}),
        ),
        ("fn", string()),
    ])
}

fn tool_schema() -> Value {
    object(&[
        ("object", string()),
        ("tool", string()),
        (
            "granularity",
            json!({"type": "string", "enum": ["coarse", "fine"]}),
        ),
        (
            "region",
            json!({"type": ["array", "null"], "items": {"type": "integer"},
                   "description": "pixel box [x, y, width, height] to search, or null for the whole image"}),
        ),
        ("why", string()),
    ])
}

/// A strict-mode object: every property required, no others allowed, properties in order.
fn object(properties: &[(&str, Value)]) -> Value {
    let mut map = serde_json::Map::new();
    for (name, schema) in properties {
        map.insert((*name).to_string(), schema.clone());
    }
    let required: Vec<&str> = properties.iter().map(|(n, _)| *n).collect();
    json!({"type": "object", "properties": map, "required": required, "additionalProperties": false})
}

fn array(items: Value) -> Value {
    json!({"type": "array", "items": items})
}

fn string() -> Value {
    json!({"type": "string"})
}

fn nullable_string() -> Value {
    json!({"type": ["string", "null"]})
}

fn boolean() -> Value {
    json!({"type": "boolean"})
}

/// Why a model's answer could not be read. The text is what the model is shown when it is
/// asked to answer again.
#[derive(Debug, thiserror::Error)]
pub enum AnswerError {
    /// Nothing but whitespace.
    #[error("the answer is empty")]
    Empty,
    /// No JSON in the answer; the error is the whole text's parse error.
    #[error("the answer is not JSON ({0})")]
    NotJson(#[source] serde_json::Error),
    /// JSON, but not of the phase's schema.
    #[error("the JSON does not match the schema: {0}")]
    Schema(#[source] serde_json::Error),
}

/// The JSON value in a model's answer: the whole text, else a fenced ```json block, else the
/// first balanced `{…}` in it (servers that ignore `response_format` wrap JSON in prose).
///
/// # Errors
/// [`AnswerError::Empty`] for a blank answer, [`AnswerError::NotJson`] when no JSON is found.
pub fn extract_json(text: &str) -> Result<Value, AnswerError> {
    // The whole text's parse error is the source when nothing in it parses (the sandbox's
    // error keeps only its words).
    let whole = match serde_json::from_str::<Value>(text.trim()) {
        Ok(value) => return Ok(value),
        Err(e) => e,
    };
    trex_sandbox::json::extract(text).map_err(|e| match e {
        JsonError::Empty => AnswerError::Empty,
        JsonError::NotJson { .. } => AnswerError::NotJson(whole),
    })
}

/// Parses an answer into `T` (and the JSON it came as), with an error fit to show the model:
/// where, and what is wrong.
///
/// # Errors
/// As [`extract_json`], or [`AnswerError::Schema`] when the JSON is not a `T`.
pub fn parse_answer<T: serde::de::DeserializeOwned>(text: &str) -> Result<(T, Value), AnswerError> {
    let value = extract_json(text)?;
    match serde_json::from_value(value.clone()) {
        Ok(typed) => Ok((typed, value)),
        Err(e) => Err(AnswerError::Schema(e)),
    }
}

/// Builds the plan from the four phases. Later phases name their stages; each must list the
/// stages of phase 1, in the same order, and nothing else.
///
/// # Errors
/// One problem per stage name out of place (the plan is not validated here).
pub fn assemble(
    instruction: &str,
    decomposition: &Decomposition,
    constraints: &Constraints,
    tools: &ToolSelection,
    code: &Code,
) -> Result<Plan, Vec<PlanProblem>> {
    let names: Vec<&str> = decomposition
        .stages
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    let mut problems = Vec::new();
    check_stage_names(
        Phase::Constraints,
        &names,
        constraints.stages.iter().map(|s| s.stage.as_str()),
        &mut problems,
    );
    check_stage_names(
        Phase::Tools,
        &names,
        tools.stages.iter().map(|s| s.stage.as_str()),
        &mut problems,
    );
    check_stage_names(
        Phase::Code,
        &names,
        code.stages.iter().map(|s| s.stage.as_str()),
        &mut problems,
    );
    if !problems.is_empty() {
        return Err(problems);
    }
    let stages = decomposition
        .stages
        .iter()
        .enumerate()
        .map(|(i, outline)| Stage {
            name: outline.name.clone(),
            hints: outline.hints.clone(),
            constraints: constraints.stages[i].constraints.clone(),
            tools: tools.stages[i].tools.clone(),
            code: code.stages[i].code.clone(),
            grasp: outline.grasp.clone(),
            release: outline.release,
            policy: code.stages[i].policy.clone(),
        })
        .collect();
    Ok(Plan {
        instruction: instruction.to_string(),
        stages,
    })
}

fn check_stage_names<'a>(
    phase: Phase,
    names: &[&str],
    listed: impl Iterator<Item = &'a str>,
    problems: &mut Vec<PlanProblem>,
) {
    let listed: Vec<&str> = listed.collect();
    for (i, name) in listed.iter().enumerate() {
        let expected = names.get(i);
        if expected != Some(name) {
            problems.push(PlanProblem {
                at: format!("{}.stages[{i}].stage", phase.field()),
                message: match expected {
                    Some(expected) => format!(
                        "is '{name}', but stage {} of phase1_decomposition is '{expected}'",
                        i + 1
                    ),
                    None => format!(
                        "'{name}' is not a stage of phase1_decomposition, which has {} stages",
                        names.len()
                    ),
                },
            });
        }
    }
    for (i, name) in names.iter().enumerate().skip(listed.len()) {
        problems.push(PlanProblem {
            at: format!("{}.stages", phase.field()),
            message: format!("has no entry for stage {} '{name}'", i + 1),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_plan::{ConstraintKind, Granularity};

    fn full_plan() -> Plan {
        Plan {
            instruction: "i".into(),
            stages: vec![Stage {
                name: "s".into(),
                hints: vec!["h".into()],
                constraints: vec![Constraint {
                    text: "t".into(),
                    objects: vec!["o".into()],
                    kind: ConstraintKind::Subgoal,
                    function: "f".into(),
                }],
                tools: vec![ToolChoice {
                    object: "o".into(),
                    tool: "T".into(),
                    granularity: Granularity::Fine,
                    region: Some([1, 2, 3, 4]),
                    why: "w".into(),
                    track: true,
                }],
                code: "fn f(ee, reps) { 0 }".into(),
                grasp: Some("o".into()),
                release: false,
                policy: Some("p".into()),
            }],
        }
    }

    /// Every object in `value` has exactly the properties `schema` lists, recursively.
    fn same_keys(schema: &Value, value: &Value, at: &str) {
        match value {
            Value::Object(map) => {
                let properties = schema["properties"].as_object().expect(at);
                let mut want: Vec<&String> = properties.keys().collect();
                let mut have: Vec<&String> = map.keys().collect();
                want.sort();
                have.sort();
                assert_eq!(want, have, "at {at}");
                let required: Vec<&str> = schema["required"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_str().unwrap())
                    .collect();
                assert_eq!(
                    required.len(),
                    properties.len(),
                    "strict: all required at {at}"
                );
                assert_eq!(schema["additionalProperties"], json!(false), "at {at}");
                for (k, v) in map {
                    same_keys(&properties[k], v, &format!("{at}.{k}"));
                }
            }
            Value::Array(items) => {
                for item in items {
                    if item.is_object() {
                        same_keys(&schema["items"], item, &format!("{at}[]"));
                    }
                }
            }
            _ => {}
        }
    }

    #[test]
    fn the_plan_schema_names_exactly_the_plan_types_fields() {
        let plan = serde_json::to_value(full_plan()).unwrap();
        same_keys(&plan_schema().schema, &plan, "plan");
    }

    #[test]
    fn the_phase_schemas_name_exactly_the_answer_types_fields() {
        let plan = full_plan();
        let single = SingleAnswer::from_plan(&plan);
        let value = serde_json::to_value(&single).unwrap();
        same_keys(&single_schema().schema, &value, "single");
        let single_schema = single_schema();
        let order: Vec<&String> = single_schema.schema["properties"]
            .as_object()
            .unwrap()
            .keys()
            .collect();
        assert_eq!(
            order,
            [
                "phase1_decomposition",
                "phase2_constraints",
                "phase3_tools",
                "phase4_code"
            ]
        );
        let rebuilt = assemble(
            "i",
            &single.phase1_decomposition,
            &single.phase2_constraints,
            &single.phase3_tools,
            &single.phase4_code,
        )
        .unwrap();
        assert_eq!(rebuilt, plan);
    }

    #[test]
    fn json_is_found_in_fences_and_prose() {
        assert_eq!(extract_json(" {\"a\": 1} ").unwrap(), json!({"a": 1}));
        assert_eq!(
            extract_json("Here it is:\n```json\n{\"a\": [1, 2]}\n```\nDone.").unwrap(),
            json!({"a": [1, 2]})
        );
        assert_eq!(
            extract_json("Sure! {\"a\": \"}{\"} hope that helps").unwrap(),
            json!({"a": "}{"})
        );
        let err = extract_json("I cannot do that.").unwrap_err();
        assert!(matches!(err, AnswerError::NotJson(_)), "{err:?}");
        assert!(
            err.to_string().starts_with("the answer is not JSON ("),
            "{err}"
        );
        assert!(matches!(
            extract_json(" \n").unwrap_err(),
            AnswerError::Empty
        ));
        let err = parse_answer::<Decomposition>("{\"stages\": 3}").unwrap_err();
        assert!(matches!(err, AnswerError::Schema(_)), "{err:?}");
        assert!(
            err.to_string()
                .starts_with("the JSON does not match the schema: "),
            "{err}"
        );
        assert!(std::error::Error::source(&err).is_some_and(|e| e.is::<serde_json::Error>()));
    }

    #[test]
    fn stage_names_of_later_phases_must_follow_phase_one() {
        let d = Decomposition {
            stages: vec![
                StageOutline {
                    name: "grasp".into(),
                    hints: vec![],
                    grasp: None,
                    release: false,
                },
                StageOutline {
                    name: "place".into(),
                    hints: vec![],
                    grasp: None,
                    release: true,
                },
            ],
        };
        let c = Constraints {
            stages: vec![
                StageConstraints {
                    stage: "grasp".into(),
                    constraints: vec![],
                },
                StageConstraints {
                    stage: "lift".into(),
                    constraints: vec![],
                },
            ],
        };
        let t = ToolSelection {
            stages: vec![StageTools {
                stage: "grasp".into(),
                tools: vec![],
            }],
        };
        let k = Code {
            stages: vec![
                StageCode {
                    stage: "grasp".into(),
                    code: String::new(),
                    policy: None,
                },
                StageCode {
                    stage: "place".into(),
                    code: String::new(),
                    policy: None,
                },
            ],
        };
        let problems: Vec<String> = assemble("i", &d, &c, &t, &k)
            .unwrap_err()
            .iter()
            .map(ToString::to_string)
            .collect();
        assert_eq!(
            problems,
            [
                "phase2_constraints.stages[1].stage: is 'lift', but stage 2 of phase1_decomposition is 'place'",
                "phase3_tools.stages: has no entry for stage 2 'place'",
            ]
        );
    }
}

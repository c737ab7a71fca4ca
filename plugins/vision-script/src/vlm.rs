//! The VLM dialogue every VLM-based tool runs: ask (with the frame's image and a strict JSON
//! schema), check the answer, and on a problem ask again — a bounded number of times — with the
//! previous answer and what was wrong with it.

use serde_json::Value;
use trex_plugin_api::{CompletionRequest, ErrorKind, Host, ImageInput, PluginError};
use trex_sandbox::json::{self, JsonError};

/// What was wrong with one answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Written for the VLM (it is sent back in the repair request) and for the final error.
    pub message: String,
    /// The error kind if no repair is left: `NotFound` when the answer could not place an
    /// object, `Internal` when it was unusable.
    pub kind: ErrorKind,
    /// The object the problem is about, if one (the final error names it).
    pub object: Option<String>,
    /// What to quote back as the previous answer (e.g. the script alone, readable), instead
    /// of the raw answer.
    pub shown: Option<String>,
}

impl Problem {
    /// An unusable answer.
    pub fn internal(message: impl Into<String>) -> Problem {
        Problem {
            message: message.into(),
            kind: ErrorKind::Internal,
            object: None,
            shown: None,
        }
    }

    /// An answer that does not place `object`.
    pub fn not_found(object: &str, message: impl Into<String>) -> Problem {
        Problem {
            message: message.into(),
            kind: ErrorKind::NotFound,
            object: Some(object.to_string()),
            shown: None,
        }
    }

    /// The problem, quoting `text` back as the previous answer instead of the raw answer.
    pub fn showing(mut self, text: &str) -> Problem {
        self.shown = Some(text.to_string());
        self
    }

    /// The tool's error once no repair is left.
    pub fn into_error(self, tool: &str, repairs: u32) -> PluginError {
        let after = match repairs {
            0 => String::new(),
            1 => " (still wrong after 1 repair)".to_string(),
            n => format!(" (still wrong after {n} repairs)"),
        };
        let error = PluginError::new(
            self.kind,
            format!("{tool}: the VLM's answer: {}{after}", self.message),
        );
        match &self.object {
            Some(o) => error.for_object(o),
            None => error,
        }
    }
}

/// One question to the host's VLM, with repairs.
#[derive(Clone, Debug)]
pub struct Dialogue<'a> {
    /// The tool's registry name, for messages.
    pub tool: &'a str,
    /// The system prompt of every request.
    pub system: String,
    /// A strict JSON schema for the answer.
    pub schema: Value,
    /// Each completion's token limit.
    pub max_tokens: u32,
    /// Repair requests after the first answer (0: none).
    pub max_repairs: u32,
}

/// A successful dialogue's value and how many repairs it took.
#[derive(Clone, Debug, PartialEq)]
pub struct Answered<T> {
    /// What the check made of the answer that passed.
    pub value: T,
    /// Repair requests it took (0: the first answer passed).
    pub repairs: u32,
}

impl Dialogue<'_> {
    /// Asks `prompt` (with the request's image) and passes each answer to `check` until one
    /// passes or the repairs run out. A failed completion (no VLM, a server error) is final:
    /// its error keeps its kind and says the VLM request failed.
    pub fn run<T>(
        &self,
        host: &Host<'_>,
        prompt: &str,
        mut check: impl FnMut(&str) -> Result<T, Problem>,
    ) -> Result<Answered<T>, PluginError> {
        let mut request = CompletionRequest {
            system: Some(self.system.clone()),
            prompt: prompt.to_string(),
            image: ImageInput::Frame,
            json_schema: Some(self.schema.clone()),
            max_tokens: Some(self.max_tokens),
        };
        let mut repairs = 0;
        loop {
            let answer = host.complete(&request).map_err(|e| {
                let error = PluginError::new(
                    e.kind,
                    format!("{}: the VLM request failed: {}", self.tool, e.message),
                );
                match e.object() {
                    Some(o) => error.for_object(o),
                    None => error,
                }
            })?;
            match check(&answer) {
                Ok(value) => return Ok(Answered { value, repairs }),
                Err(problem) if repairs < self.max_repairs => {
                    repairs += 1;
                    host.warn(&format!(
                        "the VLM's answer was not usable ({}); asking for a repair ({repairs} of {})",
                        problem.message, self.max_repairs
                    ));
                    let shown = problem.shown.as_deref().unwrap_or(&answer);
                    request.prompt = repair_prompt(prompt, shown, &problem.message);
                }
                Err(problem) => return Err(problem.into_error(self.tool, repairs)),
            }
        }
    }
}

/// The repair request: the original task, the previous answer and what was wrong with it.
pub fn repair_prompt(prompt: &str, previous: &str, problem: &str) -> String {
    format!(
        "{prompt}\n\n# Your previous answer\n\n```\n{}\n```\n\n# What was wrong with it\n\n{problem}\n\n\
         Answer again, in the same JSON form, with the whole corrected answer.",
        clip(previous, 8000)
    )
}

fn clip(text: &str, max: usize) -> &str {
    match text.char_indices().nth(max) {
        Some((cut, _)) => &text[..cut],
        None => text,
    }
}

/// The JSON in an answer: the whole text, else a fenced block, else the first `{…}`. (The
/// host already hands over JSON alone when a schema was given; this also reads answers that
/// wrapped it in prose.)
pub fn json_answer(answer: &str) -> Result<Value, Problem> {
    json::extract(answer).map_err(|err| match err {
        JsonError::Empty => Problem::internal(err.to_string()),
        JsonError::NotJson { .. } => Problem::internal(format!(
            "{err}; answer with the JSON object the schema describes"
        )),
    })
}

/// The script in an answer: the `script` field of its JSON, or — from a server that ignored
/// the schema — the body of a ```rhai fenced block.
pub fn script_answer(answer: &str) -> Result<String, Problem> {
    let trimmed = answer.trim();
    if serde_json::from_str::<Value>(trimmed).is_err()
        && let Some(fence) = json::first_fence(trimmed)
        && matches!(fence.info, "rhai" | "rust" | "")
        && !fence.body.is_empty()
        && serde_json::from_str::<Value>(fence.body).is_err()
    {
        return Ok(fence.body.to_string());
    }
    match json_answer(answer) {
        Ok(Value::Object(map)) => match map.get("script") {
            Some(Value::String(s)) if !s.trim().is_empty() => Ok(s.clone()),
            Some(Value::String(_)) => Err(Problem::internal("the answer's \"script\" is empty")),
            Some(other) => Err(Problem::internal(format!(
                "the answer's \"script\" must be a string holding the script, found {other}"
            ))),
            None => Err(Problem::internal(
                "the answer has no \"script\" field; answer {\"reasoning\": \"…\", \"script\": \"…\"}",
            )),
        },
        Ok(other) => Err(Problem::internal(format!(
            "the answer must be a JSON object {{\"reasoning\": \"…\", \"script\": \"…\"}}, found {}",
            clip(&other.to_string(), 200)
        ))),
        Err(problem) => Err(problem),
    }
}

/// The strict schema of a script answer: a sentence of reasoning, then the script.
pub fn script_schema() -> Value {
    serde_json::json!({
        "type": "object",
        "properties": {
            "reasoning": {"type": "string"},
            "script": {"type": "string"}
        },
        "required": ["reasoning", "script"],
        "additionalProperties": false
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_is_found_in_prose_and_fences() {
        assert_eq!(
            json_answer(" {\"a\": 1} ").ok(),
            Some(serde_json::json!({"a": 1}))
        );
        assert_eq!(
            json_answer("Sure:\n```json\n{\"a\": [1]}\n```").ok(),
            Some(serde_json::json!({"a": [1]}))
        );
        assert_eq!(
            json_answer("Here {\"a\": \"}\"} done").ok(),
            Some(serde_json::json!({"a": "}"}))
        );
        let e = json_answer("no json here").unwrap_err();
        assert!(e.message.contains("not JSON"), "{}", e.message);
        assert_eq!(e.kind, ErrorKind::Internal);
    }

    #[test]
    fn scripts_come_from_json_or_a_rhai_fence() {
        assert_eq!(
            script_answer(r#"{"reasoning": "r", "script": "1 + 1"}"#).ok(),
            Some("1 + 1".to_string())
        );
        assert_eq!(
            script_answer("I would do:\n```rhai\nlet x = 1;\nx\n```").ok(),
            Some("let x = 1;\nx".to_string())
        );
        // A script holding `{}` is still read from its fence, not as that JSON.
        assert_eq!(
            script_answer("Here:\n```rhai\nlet out = #{};\nout\n```").ok(),
            Some("let out = #{};\nout".to_string())
        );
        for bad in [
            r#"{"reasoning": "r"}"#,
            r#"{"script": 3}"#,
            "[1]",
            "nothing",
        ] {
            assert!(script_answer(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_final_error_names_the_tool_and_the_repairs() {
        let e = Problem::not_found("mug", "no entry").into_error("Tool", 1);
        assert_eq!(e.kind, ErrorKind::NotFound);
        assert_eq!(e.object(), Some("mug"));
        assert!(
            e.message.starts_with("Tool: the VLM's answer: no entry"),
            "{e}"
        );
        assert!(e.message.contains("after 1 repair"), "{e}");
    }
}

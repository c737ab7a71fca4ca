//! The record of one planning run: every prompt as sent (images as placeholders), every raw
//! answer, every parse and validation error, timings and token usage. Written next to
//! `plan.json` so that a bad plan can be traced to the call that produced it.

use serde::Serialize;
use std::path::{Path, PathBuf};

use crate::client::{ChatAnswer, ChatRequest, Usage};

/// The record of one planning run, serialised as `plan.transcript.json`.
#[derive(Serialize, Clone, Debug, Default, PartialEq)]
pub struct Transcript {
    /// `single`, `staged`, `no-cog`, or `plan-file` for a hand-written plan.
    pub mode: String,
    /// The model's name; `None` for a hand-written plan.
    pub model: Option<String>,
    /// The prompt set's version (`cog-v1`); `None` for a hand-written plan.
    pub prompts: Option<String>,
    /// The instruction planned for.
    pub instruction: String,
    /// Every call to the model, in the order made.
    pub calls: Vec<Call>,
    /// The problems found in each candidate plan, in order; the last is empty when a plan
    /// was accepted.
    pub validations: Vec<Validation>,
    /// True when a plan passed validation.
    pub accepted: bool,
    /// Why no plan was accepted, if none was.
    pub failure: Option<String>,
    /// Seconds the whole run took.
    pub total_s: f64,
    /// Summed over the calls that reported usage.
    pub usage: Option<Usage>,
}

/// One call to the model: what was sent and what came back.
#[derive(Serialize, Clone, Debug, Default, PartialEq)]
pub struct Call {
    /// `single`, `phase1` … `phase4`, `no-cog`, `repair`, with ` (re-answer)` for a call that
    /// asks again after an unparseable answer.
    pub name: String,
    /// The answer schema's name, if the call had one.
    pub schema: Option<String>,
    /// The messages as sent, images as placeholders.
    pub messages: Vec<TranscriptMessage>,
    /// The raw answer text, if one came.
    pub answer: Option<String>,
    /// The VLM call failed (HTTP, timeout, refusal, …).
    pub error: Option<String>,
    /// The answer came but could not be read as the schema's JSON.
    pub parse_error: Option<String>,
    /// Seconds the call took, retries and waits included (0 when it failed).
    pub elapsed_s: f64,
    /// HTTP attempts made, retries included (0 when it failed).
    pub attempts: u32,
    /// The server's `finish_reason`, when it gave one.
    pub finish_reason: Option<String>,
    /// Token counts, when the server reported them.
    pub usage: Option<Usage>,
    /// The server refused `response_format`; the schema went into the prompt.
    pub schema_in_prompt: bool,
}

/// One message as sent.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct TranscriptMessage {
    /// `system`, `user` or `assistant`.
    pub role: &'static str,
    /// The text, as sent.
    pub text: String,
    /// A placeholder for the image (`[image/png, N base64 bytes]`), never the image.
    pub image: Option<String>,
}

/// The validation of one candidate plan.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct Validation {
    /// The call whose answer was checked.
    pub after: String,
    /// The problems found, as text; empty for a valid plan.
    pub problems: Vec<String>,
}

impl Call {
    /// A call named `name` of `request`, not answered yet.
    pub fn new(name: &str, request: &ChatRequest) -> Call {
        Call {
            name: name.to_string(),
            schema: request.schema.as_ref().map(|s| s.name.clone()),
            messages: request
                .messages
                .iter()
                .map(|m| TranscriptMessage {
                    role: m.role.as_str(),
                    text: m.text.clone(),
                    image: m
                        .image
                        .as_ref()
                        .map(|i| format!("[image/png, {} base64 bytes]", i.base64_len())),
                })
                .collect(),
            ..Call::default()
        }
    }

    /// Records `answer`: its text, timing, attempts, finish reason and usage.
    pub fn answered(&mut self, answer: &ChatAnswer) {
        self.answer = Some(answer.text.clone());
        self.elapsed_s = answer.elapsed_s;
        self.attempts = answer.attempts;
        self.finish_reason = answer.finish_reason.clone();
        self.usage = answer.usage;
        self.schema_in_prompt = answer.schema_in_prompt;
    }
}

impl Transcript {
    /// An empty transcript of a run in `mode` for `instruction`.
    pub fn new(mode: &str, instruction: &str) -> Transcript {
        Transcript {
            mode: mode.to_string(),
            instruction: instruction.to_string(),
            ..Transcript::default()
        }
    }

    /// Adds a call's token counts to the total; `None` adds nothing.
    pub fn add_usage(&mut self, usage: Option<Usage>) {
        if let Some(u) = usage {
            let total = self.usage.get_or_insert_with(Usage::default);
            total.prompt_tokens += u.prompt_tokens;
            total.completion_tokens += u.completion_tokens;
            total.total_tokens += u.total_tokens;
        }
    }

    /// Pretty JSON, passed through `redact` as a whole: whatever went into the transcript, the
    /// key cannot come out of it.
    pub fn to_json_string(&self, redact: &dyn Fn(&str) -> String) -> String {
        let text = serde_json::to_string_pretty(self)
            .unwrap_or_else(|e| format!("{{\"error\": \"cannot encode the transcript: {e}\"}}"));
        redact(&text)
    }

    /// Writes [`Transcript::to_json_string`] to `path`, with a final newline.
    ///
    /// # Errors
    /// The I/O error if the file cannot be written.
    pub fn write(&self, path: &Path, redact: &dyn Fn(&str) -> String) -> std::io::Result<()> {
        std::fs::write(path, self.to_json_string(redact) + "\n")
    }
}

/// Where the transcript of `plan.json` goes: `plan.transcript.json` beside it.
pub fn path_for(plan_path: &Path) -> PathBuf {
    let stem = plan_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "plan".to_string());
    plan_path.with_file_name(format!("{stem}.transcript.json"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_transcript_sits_beside_the_plan() {
        assert_eq!(
            path_for(Path::new("out/plan.json")),
            Path::new("out/plan.transcript.json")
        );
        assert_eq!(path_for(Path::new("p")), Path::new("p.transcript.json"));
    }
}

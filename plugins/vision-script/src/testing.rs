//! An in-process scripted VLM, for the VLM tools' tests and benches: host services that answer
//! each completion with the next scripted text and record what was asked.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use trex_plugin_api::std_types::{RResult, RStr, RString};
use trex_plugin_api::{
    CompletionRequest, HostRef, HostServices, HostServices_TO, LogLevel, PluginError,
};

/// Answers completions from a script, in order; asking past its end is an error that says so
/// (a test that expected fewer questions then fails clearly).
pub struct ScriptedVlm {
    answers: Vec<String>,
    next: AtomicUsize,
    /// Cycle through the answers instead of running out (benches).
    cycle: bool,
    requests: Mutex<Vec<CompletionRequest>>,
    logs: Mutex<Vec<(LogLevel, String)>>,
}

impl ScriptedVlm {
    /// Answers with `answers` in turn; a completion past the last is an error.
    pub fn new<S: Into<String>>(answers: impl IntoIterator<Item = S>) -> ScriptedVlm {
        ScriptedVlm {
            answers: answers.into_iter().map(Into::into).collect(),
            next: AtomicUsize::new(0),
            cycle: false,
            requests: Mutex::new(Vec::new()),
            logs: Mutex::new(Vec::new()),
        }
    }

    /// The same answers, repeated without end.
    pub fn cycling<S: Into<String>>(answers: impl IntoIterator<Item = S>) -> ScriptedVlm {
        ScriptedVlm {
            cycle: true,
            ..ScriptedVlm::new(answers)
        }
    }

    /// The services as an ABI object, to pass to a tool (`Host::new(&vlm.handle())`).
    pub fn handle(&self) -> HostRef<'_> {
        HostServices_TO::from_ptr(self, trex_plugin_api::__abi::sabi_trait::TD_Opaque)
    }

    /// The completion requests received so far.
    pub fn requests(&self) -> Vec<CompletionRequest> {
        self.requests.lock().map(|r| r.clone()).unwrap_or_default()
    }

    /// What the tool logged.
    pub fn logs(&self) -> Vec<(LogLevel, String)> {
        self.logs.lock().map(|l| l.clone()).unwrap_or_default()
    }
}

impl HostServices for ScriptedVlm {
    fn complete(&self, request: RStr<'_>) -> RResult<RString, PluginError> {
        let parsed: CompletionRequest = match serde_json::from_str(request.as_str()) {
            Ok(r) => r,
            Err(e) => {
                return RResult::RErr(PluginError::bad_input(format!(
                    "the completion request is not valid: {e}"
                )));
            }
        };
        if let Ok(mut requests) = self.requests.lock() {
            requests.push(parsed);
        }
        let i = self.next.fetch_add(1, Ordering::SeqCst);
        let answer = if self.cycle && !self.answers.is_empty() {
            self.answers.get(i % self.answers.len())
        } else {
            self.answers.get(i)
        };
        match answer {
            Some(a) => RResult::ROk(RString::from(a.as_str())),
            None => RResult::RErr(PluginError::internal(format!(
                "the scripted VLM has no answer left (asked {} times, scripted {})",
                i + 1,
                self.answers.len()
            ))),
        }
    }

    fn log(&self, level: LogLevel, message: RStr<'_>) {
        if let Ok(mut logs) = self.logs.lock() {
            logs.push((level, message.to_string()));
        }
    }
}

/// A script answer as the VLM gives it: `{"reasoning": …, "script": …}`.
pub fn script_answer(script: &str) -> String {
    serde_json::json!({"reasoning": "scripted", "script": script}).to_string()
}

//! Services the host offers a plugin during a call: a VLM completion and logging.

use crate::PluginError;
use abi_stable::{
    StableAbi, sabi_trait,
    sabi_trait::TD_Opaque,
    std_types::{RResult, RStr, RString},
};
use serde::{Deserialize, Serialize};

#[repr(u8)]
#[derive(StableAbi, Clone, Copy, Debug, PartialEq, Eq)]
/// The severity of a message a plugin logs through [`Host::log`].
pub enum LogLevel {
    /// Detail for debugging a plugin.
    Debug,
    /// Ordinary progress.
    Info,
    /// Something looks wrong but the call goes on.
    Warn,
    /// A failure worth the user's attention.
    Error,
}

/// The host side of the services, as the ABI sees it. Plugins use [`Host`] instead.
#[sabi_trait]
pub trait HostServices: Sync {
    /// Runs one VLM completion. `request` is a [`CompletionRequest`] as JSON; the answer is the
    /// model's text.
    fn complete(&self, request: RStr<'_>) -> RResult<RString, PluginError>;

    #[sabi(last_prefix_field)]
    /// Logs `message` at `level` through the host's log.
    fn log(&self, level: LogLevel, message: RStr<'_>);
}

/// The services object as passed across the ABI.
pub type HostRef<'a> = HostServices_TO<'a, abi_stable::sabi_types::RRef<'a, ()>>;

/// Which image a completion shows the model.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ImageInput {
    /// No image: a text-only completion (the default).
    #[default]
    None,
    /// The RGB image of the request being served.
    Frame,
    /// A PNG the plugin made (e.g. a crop), base64-encoded.
    Png {
        /// The PNG file's bytes, base64-encoded.
        base64: String,
    },
}

/// A VLM completion asked for by a plugin. The host adds its endpoint, model and key.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct CompletionRequest {
    /// The system prompt, if any.
    #[serde(default)]
    pub system: Option<String>,
    /// The user prompt.
    pub prompt: String,
    /// The image shown with the prompt; none by default.
    #[serde(default)]
    pub image: ImageInput,
    /// A JSON schema the answer must follow (structured output), if any.
    #[serde(default)]
    pub json_schema: Option<serde_json::Value>,
    /// The most tokens the answer may take; `None` leaves it to the model server.
    #[serde(default)]
    pub max_tokens: Option<u32>,
}

/// Hides the ABI object's own lifetime parameter (it is invariant) from plugin signatures.
trait Services {
    fn complete(&self, request: RStr<'_>) -> RResult<RString, PluginError>;
    fn log(&self, level: LogLevel, message: RStr<'_>);
}

impl Services for HostRef<'_> {
    fn complete(&self, request: RStr<'_>) -> RResult<RString, PluginError> {
        HostServices::complete(self, request)
    }

    fn log(&self, level: LogLevel, message: RStr<'_>) {
        HostServices::log(self, level, message)
    }
}

/// The host's services as a plugin sees them.
#[derive(Clone, Copy)]
pub struct Host<'a> {
    services: &'a dyn Services,
}

impl<'a> Host<'a> {
    /// Wraps the services object the host passed to the plugin's entry point.
    pub fn new(services: &'a HostRef<'_>) -> Self {
        Host { services }
    }

    /// Asks the host's VLM. Fails with an `Internal` error when the host has no VLM configured.
    pub fn complete(&self, request: &CompletionRequest) -> Result<String, PluginError> {
        let json = serde_json::to_string(request)
            .map_err(|e| PluginError::internal(format!("cannot encode completion request: {e}")))?;
        self.services
            .complete(RStr::from_str(&json))
            .into_result()
            .map(String::from)
    }

    /// Logs `message` at `level` through the host's log.
    pub fn log(&self, level: LogLevel, message: &str) {
        self.services.log(level, RStr::from_str(message));
    }

    /// Logs `message` at [`LogLevel::Info`].
    pub fn info(&self, message: &str) {
        self.log(LogLevel::Info, message);
    }

    /// Logs `message` at [`LogLevel::Warn`].
    pub fn warn(&self, message: &str) {
        self.log(LogLevel::Warn, message);
    }
}

/// Services for running a plugin outside a host (tests, benchmarks): no VLM, logs to stderr.
#[derive(Debug, Default, Clone, Copy)]
pub struct OfflineServices;

impl HostServices for OfflineServices {
    fn complete(&self, _request: RStr<'_>) -> RResult<RString, PluginError> {
        RResult::RErr(PluginError::internal(
            "no VLM is configured in this host (offline services)",
        ))
    }

    fn log(&self, level: LogLevel, message: RStr<'_>) {
        eprintln!("[plugin {level:?}] {message}");
    }
}

impl OfflineServices {
    /// The services as an ABI object, to pass to a tool.
    pub fn handle(&self) -> HostRef<'_> {
        HostServices_TO::from_ptr(self, TD_Opaque)
    }
}

//! An OpenAI-compatible Chat Completions client (OpenAI, vLLM, Ollama, llama.cpp's server).
//!
//! One request per [`Vlm::chat`]: an optional RGB image as a `data:image/png;base64` part,
//! structured output through a strict JSON schema, timeouts, and retries on transient failures
//! (408, 409, 429, 5xx, connection errors and timeouts) with capped exponential backoff and
//! jitter that honour `Retry-After`. 400, 401, 403, 404 and 422 fail at once. A refusal and an
//! answer cut at the token limit are errors, never a half-plan.
//!
//! The API key lives in [`ApiKey`], which never prints; every text that comes back from the
//! server is passed through [`VlmClient`]'s redaction before it reaches an error, a log or a
//! transcript, in case a proxy echoes the `Authorization` header.

use base64::Engine as _;
use serde_json::{Value, json};
use std::fmt;
use std::time::{Duration, Instant};

/// The environment variable [`VlmConfig::resolve`] reads the server's URL from when none is
/// given.
pub const URL_VAR: &str = "TREX_VLM_URL";
/// The environment variable [`VlmConfig::resolve`] reads the model name from when none is
/// given.
pub const MODEL_VAR: &str = "TREX_VLM_MODEL";
/// The environment variables the API key is read from ([`ApiKey::from_env`]), in order of
/// preference.
pub const KEY_VARS: [&str; 2] = ["TREX_VLM_API_KEY", "OPENAI_API_KEY"];

/// An API key. It has no `Display`, and its `Debug` shows nothing of it.
#[derive(Clone, PartialEq, Eq)]
pub struct ApiKey(String);

impl ApiKey {
    /// `None` for an empty or blank key (an unset variable exported as "").
    pub fn new(key: impl Into<String>) -> Option<ApiKey> {
        let key = key.into().trim().to_string();
        (!key.is_empty()).then_some(ApiKey(key))
    }

    /// The first of `TREX_VLM_API_KEY`, `OPENAI_API_KEY` that is set and not blank.
    pub fn from_env() -> Option<ApiKey> {
        KEY_VARS
            .iter()
            .find_map(|var| std::env::var(var).ok().and_then(ApiKey::new))
    }

    fn expose(&self) -> &str {
        &self.0
    }
}

impl fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("ApiKey(<redacted>)")
    }
}

/// How hard to try before giving up on a transient failure.
#[derive(Clone, Debug, PartialEq)]
pub struct RetryPolicy {
    /// Attempts in all, the first included.
    pub max_attempts: u32,
    /// The wait before the second attempt; it doubles each time after.
    pub base_delay: Duration,
    /// No computed wait is longer than this.
    pub max_delay: Duration,
    /// A server's `Retry-After` is honoured up to this long; a server that asks for longer
    /// gets no retry (an earlier one would only be refused again), and the error says so.
    pub max_retry_after: Duration,
}

impl Default for RetryPolicy {
    fn default() -> Self {
        RetryPolicy {
            max_attempts: 4,
            base_delay: Duration::from_millis(500),
            max_delay: Duration::from_secs(8),
            max_retry_after: Duration::from_secs(60),
        }
    }
}

/// How to reach the server and how long to wait for it; [`VlmConfig::new`] gives the
/// defaults, [`VlmConfig::resolve`] reads the environment too.
#[derive(Clone, Debug)]
pub struct VlmConfig {
    /// The server's base URL (`http://localhost:11434/v1`) or its full
    /// `…/chat/completions` endpoint.
    pub url: String,
    /// The model name sent with every request (`qwen2.5vl`, `gpt-4o`); never empty once the
    /// client is built.
    pub model: String,
    /// Sent as a bearer token when set; `None` sends no `Authorization` header.
    pub api_key: Option<ApiKey>,
    /// For one attempt, from connecting to the last byte of the answer.
    pub timeout: Duration,
    /// For opening the connection of one attempt (part of `timeout`).
    pub connect_timeout: Duration,
    /// Retries on transient failures.
    pub retry: RetryPolicy,
    /// For one call, every attempt and wait included: a server that never answers costs
    /// this long, not `max_attempts × timeout` plus the backoff.
    pub deadline: Duration,
    /// The largest answer body read; a larger one is an error (a chat completion of a plan
    /// is tens of kilobytes).
    pub max_response_bytes: u64,
}

impl VlmConfig {
    /// A configuration with no API key and the defaults: 180 s per attempt, 10 s to connect,
    /// [`RetryPolicy::default`], a 300 s deadline per call and answers up to 16 MiB.
    pub fn new(url: impl Into<String>, model: impl Into<String>) -> VlmConfig {
        VlmConfig {
            url: url.into(),
            model: model.into(),
            api_key: None,
            // Planning answers are long: a few thousand tokens from a large model.
            timeout: Duration::from_secs(180),
            connect_timeout: Duration::from_secs(10),
            retry: RetryPolicy::default(),
            deadline: Duration::from_secs(300),
            max_response_bytes: 16 << 20,
        }
    }

    /// The configuration from explicit values, else `TREX_VLM_URL` / `TREX_VLM_MODEL`, with the
    /// key from `TREX_VLM_API_KEY` or `OPENAI_API_KEY`. `Ok(None)` when no URL is configured
    /// anywhere; an error when a URL is but no model is.
    pub fn resolve(
        url: Option<String>,
        model: Option<String>,
    ) -> Result<Option<VlmConfig>, VlmError> {
        let from_env = |var: &str| std::env::var(var).ok().filter(|v| !v.trim().is_empty());
        let Some(url) = url.or_else(|| from_env(URL_VAR)) else {
            return Ok(None);
        };
        let model = model.or_else(|| from_env(MODEL_VAR)).ok_or_else(|| {
            VlmError::Config(format!(
                "a VLM URL is configured but no model: pass --model or set {MODEL_VAR}"
            ))
        })?;
        let mut config = VlmConfig::new(url, model);
        config.api_key = ApiKey::from_env();
        Ok(Some(config))
    }
}

/// Who says a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Instructions that frame the conversation.
    System,
    /// The caller: the task, the image, follow-up questions.
    User,
    /// The model: an earlier answer, replayed in a multi-turn exchange.
    Assistant,
}

impl Role {
    /// The role's name on the wire: `"system"`, `"user"` or `"assistant"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::System => "system",
            Role::User => "user",
            Role::Assistant => "assistant",
        }
    }
}

/// A PNG image, kept base64-encoded: that is how it travels, and plugins hand it over so.
#[derive(Clone, PartialEq, Eq)]
pub struct PngImage {
    base64: String,
}

impl PngImage {
    /// The image from a PNG file's bytes (not checked to be a PNG).
    pub fn from_png_bytes(png: &[u8]) -> PngImage {
        PngImage {
            base64: base64::engine::general_purpose::STANDARD.encode(png),
        }
    }

    /// A PNG already in base64 (standard alphabet, padded), e.g. from a plugin.
    pub fn from_base64(base64: impl Into<String>) -> PngImage {
        PngImage {
            base64: base64.into(),
        }
    }

    /// The image as a `data:image/png;base64,…` URL, as an `image_url` part carries it.
    pub fn data_url(&self) -> String {
        format!("data:image/png;base64,{}", self.base64)
    }

    /// The encoded size, for transcripts (which show a placeholder, not the image).
    pub fn base64_len(&self) -> usize {
        self.base64.len()
    }
}

impl fmt::Debug for PngImage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "PngImage({} base64 bytes)", self.base64.len())
    }
}

/// One message of a chat request.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// Who says it.
    pub role: Role,
    /// What is said.
    pub text: String,
    /// Shown after the text; only user messages carry images.
    pub image: Option<PngImage>,
}

impl Message {
    /// A system message, without an image.
    pub fn system(text: impl Into<String>) -> Message {
        Message {
            role: Role::System,
            text: text.into(),
            image: None,
        }
    }

    /// A user message, without an image (add one with [`Message::with_image`]).
    pub fn user(text: impl Into<String>) -> Message {
        Message {
            role: Role::User,
            text: text.into(),
            image: None,
        }
    }

    /// An assistant message: an earlier answer of the model's.
    pub fn assistant(text: impl Into<String>) -> Message {
        Message {
            role: Role::Assistant,
            text: text.into(),
            image: None,
        }
    }

    /// The message with `image` attached (replacing any it had).
    pub fn with_image(mut self, image: PngImage) -> Message {
        self.image = Some(image);
        self
    }

    fn to_json(&self) -> Value {
        match &self.image {
            None => json!({"role": self.role.as_str(), "content": self.text}),
            Some(image) => json!({"role": self.role.as_str(), "content": [
                {"type": "text", "text": self.text},
                {"type": "image_url", "image_url": {"url": image.data_url()}},
            ]}),
        }
    }
}

/// A JSON schema the answer must follow, sent as `response_format` in strict mode.
#[derive(Clone, Debug, PartialEq)]
pub struct AnswerSchema {
    /// `^[a-zA-Z0-9_-]+$`, as the API requires.
    pub name: String,
    /// The JSON schema itself (an object schema, in the strict subset the API accepts).
    pub schema: Value,
}

/// One chat completion request.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ChatRequest {
    /// The conversation, in order.
    pub messages: Vec<Message>,
    /// The schema the answer must follow; `None` for free text.
    pub schema: Option<AnswerSchema>,
    /// The most tokens the answer may take (`max_tokens`); `None` leaves it to the server.
    pub max_tokens: Option<u32>,
    /// The sampling temperature; `None` leaves it to the server.
    pub temperature: Option<f64>,
    /// The caller's own deadline for this call (a plan's, an extraction's); the client's
    /// [`VlmConfig::deadline`] applies as well, whichever comes first.
    pub deadline: Option<Instant>,
}

/// Token counts, when the server reports them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize)]
pub struct Usage {
    /// Tokens in the request (the image's included).
    pub prompt_tokens: u64,
    /// Tokens in the answer.
    pub completion_tokens: u64,
    /// The two together, as the server counts them.
    pub total_tokens: u64,
}

/// The model's answer and how it was obtained.
#[derive(Clone, Debug, PartialEq)]
pub struct ChatAnswer {
    /// The answer's content, redacted.
    pub text: String,
    /// The server's `finish_reason` (`"stop"`, …), when it gave one.
    pub finish_reason: Option<String>,
    /// Token counts, when the server reported them.
    pub usage: Option<Usage>,
    /// HTTP attempts made, retries included.
    pub attempts: u32,
    /// Seconds from the first attempt to the answer, waits included.
    pub elapsed_s: f64,
    /// True when the server rejected `response_format` and the schema went into the prompt
    /// instead: the answer then needs extracting from free text.
    pub schema_in_prompt: bool,
}

/// Anything that answers chat requests: the HTTP client, or a stand-in.
pub trait Vlm: Send + Sync {
    /// Sends one request and waits for its answer, retrying as the implementation sees fit.
    ///
    /// # Errors
    /// A [`VlmError`]: the server or the network failed, the model refused, or the answer
    /// was cut off or is not a chat completion.
    fn chat(&self, request: &ChatRequest) -> Result<ChatAnswer, VlmError>;
    /// The model name, for transcripts.
    fn model(&self) -> &str;
}

/// Why a chat request failed. Every message has the API key and the URL's query values
/// redacted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VlmError {
    /// The configuration cannot work: no model, a URL that is not http(s), credentials in it.
    #[error("VLM configuration: {0}")]
    Config(String),
    /// The HTTP client could not be built (TLS set-up). A string, like the transport
    /// messages: the retry loop clones errors, and messages that could carry the URL have the
    /// API key cut out, so reqwest's errors are not kept raw.
    #[error("VLM configuration: cannot build the HTTP client: {0}")]
    HttpClient(String),
    /// The server answered with an HTTP error status (after the retries, for a transient
    /// one).
    #[error("{endpoint}: HTTP {status}{}: {message}", attempts_note(*attempts))]
    Http {
        /// The endpoint, as [`VlmClient::endpoint`] shows it.
        endpoint: String,
        /// The HTTP status code.
        status: u16,
        /// The server's error message, or what its body says.
        message: String,
        /// HTTP attempts made, retries included.
        attempts: u32,
    },
    /// The connection failed, or the answer's body could not be read.
    #[error("{endpoint}: {message}{}", attempts_note(*attempts))]
    Transport {
        /// The endpoint, as [`VlmClient::endpoint`] shows it.
        endpoint: String,
        /// What went wrong, without the URL.
        message: String,
        /// HTTP attempts made, retries included.
        attempts: u32,
    },
    /// The last attempt got no answer within its timeout ([`VlmConfig::timeout`], or less
    /// when the deadline was nearer).
    #[error("{endpoint}: no answer within {timeout_s} s{}", attempts_note(*attempts))]
    Timeout {
        /// The endpoint, as [`VlmClient::endpoint`] shows it.
        endpoint: String,
        /// That attempt's timeout, in seconds.
        timeout_s: f64,
        /// HTTP attempts made, retries included.
        attempts: u32,
    },
    /// The call's deadline (the client's, or the caller's: a plan's, an extraction's)
    /// passed before an answer came; `last` is what the last attempt came to, when that was
    /// more than the wait itself.
    #[error(
        "{endpoint}: no answer before the deadline, {waited_s} s after the call began{}{}",
        attempts_note(*attempts),
        last.as_ref().map(|l| format!(" (last attempt: {l})")).unwrap_or_default()
    )]
    Deadline {
        /// The endpoint, as [`VlmClient::endpoint`] shows it.
        endpoint: String,
        /// Seconds from the start of the call to giving up.
        waited_s: f64,
        /// HTTP attempts made, retries included.
        attempts: u32,
        /// The last attempt's error, when there was one.
        last: Option<String>,
    },
    /// The answer's body is larger than [`VlmConfig::max_response_bytes`].
    #[error(
        "{endpoint}: the answer is larger than {max_bytes} bytes, more than a chat completion needs"
    )]
    TooLarge {
        /// The endpoint, as [`VlmClient::endpoint`] shows it.
        endpoint: String,
        /// The limit, in bytes.
        max_bytes: u64,
    },
    /// The model declined the request (the text is its refusal), or the server's content
    /// filter stopped the answer.
    #[error("the model refused: {0}")]
    Refused(String),
    /// The answer stopped at the token limit (`finish_reason` `"length"`): part of an answer
    /// is never used.
    #[error(
        "the answer was cut off at the token limit (finish_reason \"length\"{}); raise the limit or shorten the task",
        max_tokens.map(|n| format!(", max_tokens {n}")).unwrap_or_default()
    )]
    Truncated {
        /// The request's `max_tokens`, when it set one.
        max_tokens: Option<u32>,
    },
    /// A 2xx answer that is not a chat completion (not JSON, no choices, no content).
    #[error("{endpoint}: not a chat completion: {message}")]
    BadResponse {
        /// The endpoint, as [`VlmClient::endpoint`] shows it.
        endpoint: String,
        /// What is wrong with it.
        message: String,
    },
}

impl VlmError {
    /// True when the configuration is at fault (no model name, a URL that is not one); false
    /// for a runtime failure of the server or the network.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, VlmError::Config(_))
    }
}

fn attempts_note(attempts: u32) -> String {
    if attempts > 1 {
        format!(" (after {attempts} attempts)")
    } else {
        String::new()
    }
}

/// The client. Cheap to share: one connection pool.
pub struct VlmClient {
    http: reqwest::blocking::Client,
    endpoint: Endpoint,
    config: VlmConfig,
}

impl fmt::Debug for VlmClient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("VlmClient")
            .field("endpoint", &self.endpoint.shown)
            .field("model", &self.config.model)
            .finish_non_exhaustive()
    }
}

/// What one HTTP attempt came to.
enum Attempt {
    Answer(ChatAnswer),
    /// Worth another try, after at least `wait` if the server said so.
    Transient {
        error: VlmError,
        retry_after: Option<Duration>,
    },
    Fatal(VlmError),
}

impl VlmClient {
    /// A client for `config`'s server. Nothing is sent yet.
    ///
    /// # Errors
    /// [`VlmError::Config`] for an empty model name or a URL that is not http(s) or carries
    /// credentials; [`VlmError::HttpClient`] when the HTTP client cannot be built.
    pub fn new(config: VlmConfig) -> Result<VlmClient, VlmError> {
        if config.model.trim().is_empty() {
            return Err(VlmError::Config("the model name is empty".into()));
        }
        let endpoint = endpoint(&config.url)?;
        // reqwest is built without a crypto provider (see the workspace Cargo.toml); it uses
        // the process default. Installing fails harmlessly when one is already installed.
        // rustls deprecates ring's provider only to steer users to aws-lc-rs (post-quantum key
        // exchange), which is the large C build this workspace avoids.
        #[allow(deprecated)]
        let _ = rustls::crypto::ring::default_provider().install_default();
        let http = reqwest::blocking::Client::builder()
            .timeout(config.timeout)
            .connect_timeout(config.connect_timeout)
            .build()
            .map_err(|e| VlmError::HttpClient(e.to_string()))?;
        Ok(VlmClient {
            http,
            endpoint,
            config,
        })
    }

    /// The endpoint as messages and transcripts show it: query values replaced by
    /// `<redacted>`.
    pub fn endpoint(&self) -> &str {
        &self.endpoint.shown
    }

    /// The configuration the client was built with.
    pub fn config(&self) -> &VlmConfig {
        &self.config
    }

    /// `text` with the API key and the URL's query values cut out wherever they appear.
    pub fn redact(&self, text: &str) -> String {
        let mut text = text.to_string();
        let key = self.config.api_key.as_ref().map(ApiKey::expose);
        for secret in key
            .into_iter()
            .chain(self.endpoint.secrets.iter().map(String::as_str))
        {
            text = text.replace(secret, "<redacted>");
        }
        text
    }

    /// The endpoint's name in an error.
    fn shown(&self) -> String {
        self.endpoint.shown.clone()
    }

    fn body(&self, request: &ChatRequest, with_schema: bool) -> Value {
        let mut messages: Vec<Value> = request.messages.iter().map(Message::to_json).collect();
        let mut body = json!({"model": self.config.model});
        if let Some(schema) = &request.schema {
            if with_schema {
                body["response_format"] = json!({"type": "json_schema", "json_schema": {
                    "name": schema.name, "strict": true, "schema": schema.schema}});
            } else if let Some(last) = messages.last_mut() {
                // The server would not take the schema as a response format: say it in words.
                let note = format!(
                    "\n\nAnswer with one JSON object only, no prose, following this JSON schema:\n{}",
                    schema.schema
                );
                append_text(last, &note);
            }
        }
        body["messages"] = Value::Array(messages);
        if let Some(n) = request.max_tokens {
            body["max_tokens"] = json!(n);
        }
        if let Some(t) = request.temperature {
            body["temperature"] = json!(t);
        }
        body
    }

    fn attempt(
        &self,
        body: &Value,
        request: &ChatRequest,
        started: Instant,
        timeout: Duration,
    ) -> Attempt {
        let mut http = self
            .http
            .post(&self.endpoint.url)
            .timeout(timeout)
            .header(reqwest::header::CONTENT_TYPE, "application/json")
            .body(body.to_string());
        if let Some(key) = &self.config.api_key {
            http = http.bearer_auth(key.expose());
        }
        let response = match http.send() {
            Ok(response) => response,
            Err(e) => {
                return Attempt::Transient {
                    error: self.transport_error(e, timeout),
                    retry_after: None,
                };
            }
        };
        let status = response.status().as_u16();
        let retry_after = retry_after(response.headers());
        let text = match self.read_body(response, timeout) {
            Ok(text) => text,
            Err(error @ VlmError::TooLarge { .. }) => return Attempt::Fatal(error),
            Err(error) => {
                return Attempt::Transient {
                    error,
                    retry_after: None,
                };
            }
        };
        if (200..300).contains(&status) {
            return match self.parse_answer(&text, request.max_tokens) {
                Ok(mut answer) => {
                    answer.elapsed_s = started.elapsed().as_secs_f64();
                    Attempt::Answer(answer)
                }
                Err(error) => Attempt::Fatal(error),
            };
        }
        let error = VlmError::Http {
            endpoint: self.shown(),
            status,
            message: self.status_message(status, &text),
            attempts: 1,
        };
        if is_retryable(status) {
            Attempt::Transient { error, retry_after }
        } else {
            Attempt::Fatal(error)
        }
    }

    /// The body, at most `max_response_bytes` of it: a larger one is refused, not buffered.
    fn read_body(
        &self,
        response: reqwest::blocking::Response,
        timeout: Duration,
    ) -> Result<String, VlmError> {
        use std::io::Read as _;
        let max = self.config.max_response_bytes;
        let too_large = || VlmError::TooLarge {
            endpoint: self.shown(),
            max_bytes: max,
        };
        if response.content_length().is_some_and(|n| n > max) {
            return Err(too_large());
        }
        let mut body = Vec::new();
        response
            .take(max.saturating_add(1))
            .read_to_end(&mut body)
            .map_err(
                |e| match e.get_ref().and_then(|r| r.downcast_ref::<reqwest::Error>()) {
                    Some(inner) if inner.is_timeout() => VlmError::Timeout {
                        endpoint: self.shown(),
                        timeout_s: timeout.as_secs_f64(),
                        attempts: 1,
                    },
                    _ => VlmError::Transport {
                        endpoint: self.shown(),
                        message: self.redact(&chain_text(&e)),
                        attempts: 1,
                    },
                },
            )?;
        if body.len() as u64 > max {
            return Err(too_large());
        }
        Ok(String::from_utf8_lossy(&body).into_owned())
    }

    fn transport_error(&self, e: reqwest::Error, timeout: Duration) -> VlmError {
        if e.is_timeout() {
            return VlmError::Timeout {
                endpoint: self.shown(),
                timeout_s: timeout.as_secs_f64(),
                attempts: 1,
            };
        }
        // reqwest's text names the URL, which the error already names (query redacted).
        let e = e.without_url();
        VlmError::Transport {
            endpoint: self.shown(),
            message: self.redact(&chain_text(&e)),
            attempts: 1,
        }
    }

    /// One clear sentence for a failed status: the server's own message, and what to do.
    fn status_message(&self, status: u16, body: &str) -> String {
        let server = server_message(body);
        let advice = match status {
            401 => format!(
                "the server refused the credentials; set {} or {} to a valid API key",
                KEY_VARS[0], KEY_VARS[1]
            ),
            403 => "the API key may not use this model or endpoint".to_string(),
            404 => format!(
                "no such endpoint or model '{}'; check --vlm (a base URL such as http://host:port/v1) and --model",
                self.config.model
            ),
            429 => "rate limited".to_string(),
            _ => String::new(),
        };
        let text = match (advice.is_empty(), server.is_empty()) {
            (true, true) => "no message".to_string(),
            (true, false) => server,
            (false, true) => advice,
            (false, false) => format!("{advice} (server: {server})"),
        };
        self.redact(&text)
    }

    fn parse_answer(&self, body: &str, max_tokens: Option<u32>) -> Result<ChatAnswer, VlmError> {
        let bad = |message: String| VlmError::BadResponse {
            endpoint: self.shown(),
            message: self.redact(&message),
        };
        let value: Value = serde_json::from_str(body)
            .map_err(|e| bad(format!("the body is not JSON ({e}): {}", excerpt(body))))?;
        let choice = value
            .get("choices")
            .and_then(|c| c.get(0))
            .ok_or_else(|| bad(format!("no choices[0] in {}", excerpt(body))))?;
        let message = choice.get("message").unwrap_or(&Value::Null);
        if let Some(refusal) = message.get("refusal").and_then(Value::as_str)
            && !refusal.trim().is_empty()
        {
            return Err(VlmError::Refused(self.redact(refusal)));
        }
        let finish_reason = choice
            .get("finish_reason")
            .and_then(Value::as_str)
            .map(str::to_string);
        match finish_reason.as_deref() {
            Some("length") => return Err(VlmError::Truncated { max_tokens }),
            Some("content_filter") => {
                return Err(VlmError::Refused(
                    "the server's content filter stopped the answer".into(),
                ));
            }
            _ => {}
        }
        let text = content_text(message.get("content")).ok_or_else(|| {
            bad(format!(
                "choices[0].message has no text content: {}",
                excerpt(body)
            ))
        })?;
        let usage = value.get("usage").map(|u| {
            let n = |k: &str| u.get(k).and_then(Value::as_u64).unwrap_or(0);
            Usage {
                prompt_tokens: n("prompt_tokens"),
                completion_tokens: n("completion_tokens"),
                total_tokens: n("total_tokens"),
            }
        });
        Ok(ChatAnswer {
            text: self.redact(&text),
            finish_reason,
            usage,
            attempts: 1,
            elapsed_s: 0.0,
            schema_in_prompt: false,
        })
    }

    /// Waits before attempt `attempt + 1`: the server's `Retry-After` if it gave one, else
    /// exponential backoff with jitter.
    fn delay(&self, attempt: u32, retry_after: Option<Duration>) -> Duration {
        let policy = &self.config.retry;
        if let Some(wait) = retry_after {
            return wait;
        }
        let exponential = policy
            .base_delay
            .saturating_mul(2u32.saturating_pow(attempt.saturating_sub(1)))
            .min(policy.max_delay);
        // "Equal jitter": half fixed, half random, so that clients retrying together spread
        // out but none retries at once.
        exponential.mul_f64(0.5 + 0.5 * random_unit())
    }
}

impl Vlm for VlmClient {
    fn chat(&self, request: &ChatRequest) -> Result<ChatAnswer, VlmError> {
        let started = Instant::now();
        let mut with_schema = request.schema.is_some();
        let mut body = self.body(request, with_schema);
        let max_attempts = self.config.retry.max_attempts.max(1);
        let own = started + self.config.deadline;
        let deadline = request.deadline.map_or(own, |d| d.min(own));
        let mut attempt = 1;
        let mut last: Option<VlmError> = None;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(self.past_deadline(started, deadline, attempt - 1, last));
            }
            let outcome = self.attempt(&body, request, started, left.min(self.config.timeout));
            match outcome {
                Attempt::Answer(mut answer) => {
                    answer.attempts = attempt;
                    answer.schema_in_prompt = request.schema.is_some() && !with_schema;
                    return Ok(answer);
                }
                // A server that does not know structured output (older llama.cpp, some
                // proxies) says so with a 400 naming the field: ask once more with the schema
                // in the prompt instead. Every other 400 is final.
                Attempt::Fatal(VlmError::Http {
                    status: 400,
                    message,
                    ..
                }) if with_schema && mentions_response_format(&message) => {
                    with_schema = false;
                    body = self.body(request, false);
                }
                Attempt::Fatal(error) => return Err(with_attempts(error, attempt)),
                Attempt::Transient { error, retry_after } => {
                    if Instant::now() >= deadline {
                        return Err(self.past_deadline(started, deadline, attempt, Some(error)));
                    }
                    if attempt >= max_attempts {
                        return Err(with_attempts(error, attempt));
                    }
                    let cap = self.config.retry.max_retry_after;
                    if let Some(wait) = retry_after.filter(|w| *w > cap) {
                        return Err(with_attempts(wait_too_long(error, wait, cap), attempt));
                    }
                    let wait = self.delay(attempt, retry_after);
                    if Instant::now() + wait >= deadline {
                        return Err(self.past_deadline(started, deadline, attempt, Some(error)));
                    }
                    std::thread::sleep(wait);
                    last = Some(error);
                }
            }
            attempt += 1;
        }
    }

    fn model(&self) -> &str {
        &self.config.model
    }
}

impl VlmClient {
    /// The error for a call whose deadline passed, with what its last attempt came to.
    fn past_deadline(
        &self,
        started: Instant,
        deadline: Instant,
        attempts: u32,
        last: Option<VlmError>,
    ) -> VlmError {
        // A timed-out attempt says no more than the deadline does.
        let last = last
            .filter(|e| !matches!(e, VlmError::Timeout { .. }))
            .map(|e| {
                e.to_string()
                    .replacen(&format!("{}: ", self.endpoint.shown), "", 1)
            });
        VlmError::Deadline {
            endpoint: self.shown(),
            waited_s: round_tenth(deadline.saturating_duration_since(started)),
            attempts,
            last,
        }
    }
}

/// A duration in seconds, to a tenth (for messages).
fn round_tenth(d: Duration) -> f64 {
    (d.as_secs_f64() * 10.0).round() / 10.0
}

/// An error and its sources as one line, each said once.
fn chain_text(error: &dyn std::error::Error) -> String {
    let mut message = error.to_string();
    let mut source = error.source();
    while let Some(inner) = source {
        let text = inner.to_string();
        if !message.contains(&text) {
            message = format!("{message}: {text}");
        }
        source = inner.source();
    }
    message
}

/// `error`, saying that the server asked to wait longer than this client does.
fn wait_too_long(error: VlmError, wait: Duration, cap: Duration) -> VlmError {
    let note = format!(
        " (the server asks to retry after {} s, longer than the {} s this client waits)",
        wait.as_secs_f64(),
        cap.as_secs_f64()
    );
    match error {
        VlmError::Http {
            endpoint,
            status,
            message,
            attempts,
        } => VlmError::Http {
            endpoint,
            status,
            message: format!("{message}{note}"),
            attempts,
        },
        other => other,
    }
}

fn with_attempts(error: VlmError, n: u32) -> VlmError {
    match error {
        VlmError::Http {
            endpoint,
            status,
            message,
            ..
        } => VlmError::Http {
            endpoint,
            status,
            message,
            attempts: n,
        },
        VlmError::Transport {
            endpoint, message, ..
        } => VlmError::Transport {
            endpoint,
            message,
            attempts: n,
        },
        VlmError::Timeout {
            endpoint,
            timeout_s,
            ..
        } => VlmError::Timeout {
            endpoint,
            timeout_s,
            attempts: n,
        },
        other => other,
    }
}

/// Where requests go, and how messages name it.
#[derive(Clone, Debug)]
struct Endpoint {
    /// The URL requests are sent to, query included.
    url: String,
    /// The URL with every query value replaced by `<redacted>`: for errors and transcripts.
    shown: String,
    /// The query values, raw and decoded, cut out of any text the server sends back.
    secrets: Vec<String>,
}

/// The chat-completions endpoint for a configured URL: a base URL gets `/chat/completions`
/// appended to its path (before any query string).
fn endpoint(url: &str) -> Result<Endpoint, VlmError> {
    let text = url.trim();
    // Until it parses, show only what comes before a query: the query may hold a key.
    let unsure = text.split(['?', '#']).next().unwrap_or("");
    let mut parsed = url::Url::parse(text)
        .map_err(|e| VlmError::Config(format!("'{unsure}' is not a URL ({e})")))?;
    if !matches!(parsed.scheme(), "http" | "https") || parsed.host_str().is_none() {
        return Err(VlmError::Config(format!(
            "'{unsure}' is not an http:// or https:// URL"
        )));
    }
    if !parsed.username().is_empty() || parsed.password().is_some() {
        // Credentials in the URL would end up in every error message: refuse them.
        return Err(VlmError::Config(
            "the VLM URL carries credentials; pass the key in TREX_VLM_API_KEY instead".into(),
        ));
    }
    parsed.set_fragment(None);
    let path = parsed.path().trim_end_matches('/').to_string();
    if !path.ends_with("/chat/completions") {
        parsed.set_path(&format!("{path}/chat/completions"));
    }
    let raw_query = parsed.query().map(str::to_string);
    parsed.set_query(None);
    let base = parsed.to_string();
    let Some(query) = raw_query.filter(|q| !q.is_empty()) else {
        return Ok(Endpoint {
            url: base.clone(),
            shown: base,
            secrets: Vec::new(),
        });
    };
    let url = format!("{base}?{query}");
    let pairs: Vec<(String, String)> = url::form_urlencoded::parse(query.as_bytes())
        .map(|(k, v)| (k.into_owned(), v.into_owned()))
        .collect();
    let shown_query: Vec<String> = pairs
        .iter()
        .map(|(k, v)| {
            if v.is_empty() {
                k.clone()
            } else {
                format!("{k}=<redacted>")
            }
        })
        .collect();
    let raw_values = query
        .split('&')
        .filter_map(|p| p.split_once('=').map(|(_, v)| v));
    let mut secrets: Vec<String> = raw_values
        .map(str::to_string)
        .chain(pairs.into_iter().map(|(_, v)| v))
        // A one- to three-character value ("1", "v2") would redact half of every message.
        .filter(|v| v.len() >= 4)
        .collect();
    // Longest first, so that a value containing another is cut out whole.
    secrets.sort_by_key(|v| std::cmp::Reverse(v.len()));
    secrets.dedup();
    Ok(Endpoint {
        url,
        shown: format!("{base}?{}", shown_query.join("&")),
        secrets,
    })
}

fn is_retryable(status: u16) -> bool {
    matches!(status, 408 | 409 | 429) || (500..600).contains(&status)
}

fn mentions_response_format(message: &str) -> bool {
    let lower = message.to_lowercase();
    lower.contains("response_format") || lower.contains("json_schema")
}

/// `Retry-After` in seconds (integer or decimal). An HTTP-date is not parsed: the backoff
/// schedule then applies, which is the safe side.
fn retry_after(headers: &reqwest::header::HeaderMap) -> Option<Duration> {
    let value = headers.get(reqwest::header::RETRY_AFTER)?.to_str().ok()?;
    let seconds: f64 = value.trim().parse().ok()?;
    (seconds.is_finite() && seconds >= 0.0).then(|| Duration::from_secs_f64(seconds))
}

/// The text of a message's content: a string, or the text parts of an array of parts.
fn content_text(content: Option<&Value>) -> Option<String> {
    match content? {
        Value::String(s) => Some(s.clone()),
        Value::Array(parts) => {
            let texts: Vec<&str> = parts
                .iter()
                .filter_map(|p| p.get("text").and_then(Value::as_str))
                .collect();
            (!texts.is_empty()).then(|| texts.concat())
        }
        _ => None,
    }
}

/// The `error.message` of an OpenAI-style error body, else the body's start.
fn server_message(body: &str) -> String {
    serde_json::from_str::<Value>(body)
        .ok()
        .and_then(|v| {
            let error = v.get("error")?;
            error
                .get("message")
                .and_then(Value::as_str)
                .or_else(|| error.as_str())
                .map(str::to_string)
        })
        .unwrap_or_else(|| excerpt(body))
}

fn excerpt(text: &str) -> String {
    const MAX: usize = 300;
    let text = text.trim();
    match text.char_indices().nth(MAX) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

fn append_text(message: &mut Value, note: &str) {
    match message.get_mut("content") {
        Some(Value::String(text)) => text.push_str(note),
        Some(Value::Array(parts)) => {
            if let Some(Value::String(text)) = parts
                .iter_mut()
                .find(|p| p.get("type").and_then(Value::as_str) == Some("text"))
                .and_then(|p| p.get_mut("text"))
            {
                text.push_str(note);
            }
        }
        _ => {}
    }
}

/// A number in [0, 1) that differs between calls and processes: std's randomly keyed hasher,
/// fed the time. Jitter needs spread, not cryptographic quality.
fn random_unit() -> f64 {
    use std::hash::{BuildHasher, Hasher};
    let mut hasher = std::collections::hash_map::RandomState::new().build_hasher();
    hasher.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos()),
    );
    (hasher.finish() >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_accept_base_urls_and_full_paths_and_refuse_credentials() {
        assert_eq!(
            endpoint("http://localhost:11434/v1/").unwrap().url,
            "http://localhost:11434/v1/chat/completions"
        );
        assert_eq!(
            endpoint("https://api.example/v1/chat/completions")
                .unwrap()
                .url,
            "https://api.example/v1/chat/completions"
        );
        assert!(endpoint("localhost:8080").is_err());
        let err = endpoint("https://user:sk-secret@api.example/v1").unwrap_err();
        assert!(!err.to_string().contains("sk-secret"), "{err}");
    }

    #[test]
    fn a_query_is_kept_after_the_path_and_its_values_are_never_shown() {
        let e = endpoint("http://host:8000/v1?api_key=sk-in-query&api-version=2024-06-01").unwrap();
        assert_eq!(
            e.url,
            "http://host:8000/v1/chat/completions?api_key=sk-in-query&api-version=2024-06-01"
        );
        assert_eq!(
            e.shown,
            "http://host:8000/v1/chat/completions?api_key=<redacted>&api-version=<redacted>"
        );
        assert!(
            e.secrets.contains(&"sk-in-query".to_string()),
            "{:?}",
            e.secrets
        );
        // Percent-encoded values are cut out in both spellings.
        let e = endpoint("http://host/v1?key=a%2Bb%2Fc%3D").unwrap();
        assert!(e.secrets.contains(&"a%2Bb%2Fc%3D".to_string()));
        assert!(e.secrets.contains(&"a+b/c=".to_string()));
        // A URL that does not parse is shown up to its query only.
        let err = endpoint("http://[::1?api_key=sk-leak").unwrap_err();
        assert!(!err.to_string().contains("sk-leak"), "{err}");
        let mut config = VlmConfig::new("http://127.0.0.1:9/v1?api_key=sk-in-query", "m");
        config.api_key = None;
        let client = VlmClient::new(config).unwrap();
        assert_eq!(client.redact("echo: sk-in-query"), "echo: <redacted>");
        assert!(!format!("{client:?}").contains("sk-in-query"));
    }

    #[test]
    fn keys_never_print() {
        let key = ApiKey::new("sk-very-secret").unwrap();
        assert!(!format!("{key:?}").contains("sk-very"));
        let mut config = VlmConfig::new("http://127.0.0.1:9/v1", "m");
        config.api_key = Some(key);
        assert!(!format!("{config:?}").contains("sk-very"));
        let client = VlmClient::new(config).unwrap();
        assert_eq!(client.redact("Bearer sk-very-secret"), "Bearer <redacted>");
        assert!(ApiKey::new("  ").is_none());
    }

    #[test]
    fn backoff_doubles_with_jitter_and_retry_after_is_taken_as_given() {
        let mut config = VlmConfig::new("http://127.0.0.1:9/v1", "m");
        config.retry = RetryPolicy {
            max_attempts: 5,
            base_delay: Duration::from_millis(100),
            max_delay: Duration::from_millis(300),
            max_retry_after: Duration::from_secs(2),
        };
        let client = VlmClient::new(config).unwrap();
        for _ in 0..20 {
            let first = client.delay(1, None);
            assert!(first >= Duration::from_millis(50) && first <= Duration::from_millis(100));
            let third = client.delay(3, None);
            assert!(third >= Duration::from_millis(150) && third <= Duration::from_millis(300));
        }
        assert_eq!(
            client.delay(1, Some(Duration::from_secs(1))),
            Duration::from_secs(1)
        );
    }

    #[test]
    fn retryable_statuses_are_the_transient_ones() {
        for status in [408, 409, 429, 500, 502, 503, 504] {
            assert!(is_retryable(status), "{status}");
        }
        for status in [400, 401, 403, 404, 422] {
            assert!(!is_retryable(status), "{status}");
        }
    }

    #[test]
    fn content_may_be_a_string_or_text_parts() {
        assert_eq!(content_text(Some(&json!("hi"))).as_deref(), Some("hi"));
        assert_eq!(
            content_text(Some(
                &json!([{"type": "text", "text": "a"}, {"type": "text", "text": "b"}])
            ))
            .as_deref(),
            Some("ab")
        );
        assert_eq!(content_text(Some(&Value::Null)), None);
    }
}

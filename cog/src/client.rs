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

/// The environment variables the configuration reads, in order of preference.
pub const URL_VAR: &str = "TREX_VLM_URL";
pub const MODEL_VAR: &str = "TREX_VLM_MODEL";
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

#[derive(Clone, Debug)]
pub struct VlmConfig {
    /// The server's base URL (`http://localhost:11434/v1`) or its full
    /// `…/chat/completions` endpoint.
    pub url: String,
    pub model: String,
    pub api_key: Option<ApiKey>,
    /// For one attempt, from connecting to the last byte of the answer.
    pub timeout: Duration,
    pub connect_timeout: Duration,
    pub retry: RetryPolicy,
}

impl VlmConfig {
    pub fn new(url: impl Into<String>, model: impl Into<String>) -> VlmConfig {
        VlmConfig {
            url: url.into(),
            model: model.into(),
            api_key: None,
            // Planning answers are long: a few thousand tokens from a large model.
            timeout: Duration::from_secs(180),
            connect_timeout: Duration::from_secs(10),
            retry: RetryPolicy::default(),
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
    System,
    User,
    Assistant,
}

impl Role {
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

#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    pub role: Role,
    pub text: String,
    /// Shown after the text; only user messages carry images.
    pub image: Option<PngImage>,
}

impl Message {
    pub fn system(text: impl Into<String>) -> Message {
        Message {
            role: Role::System,
            text: text.into(),
            image: None,
        }
    }

    pub fn user(text: impl Into<String>) -> Message {
        Message {
            role: Role::User,
            text: text.into(),
            image: None,
        }
    }

    pub fn assistant(text: impl Into<String>) -> Message {
        Message {
            role: Role::Assistant,
            text: text.into(),
            image: None,
        }
    }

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
    pub schema: Value,
}

#[derive(Clone, Debug, PartialEq, Default)]
pub struct ChatRequest {
    pub messages: Vec<Message>,
    pub schema: Option<AnswerSchema>,
    pub max_tokens: Option<u32>,
    pub temperature: Option<f64>,
}

/// Token counts, when the server reports them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize)]
pub struct Usage {
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    pub total_tokens: u64,
}

/// The model's answer and how it was obtained.
#[derive(Clone, Debug, PartialEq)]
pub struct ChatAnswer {
    pub text: String,
    pub finish_reason: Option<String>,
    pub usage: Option<Usage>,
    /// HTTP attempts made, retries included.
    pub attempts: u32,
    pub elapsed_s: f64,
    /// True when the server rejected `response_format` and the schema went into the prompt
    /// instead: the answer then needs extracting from free text.
    pub schema_in_prompt: bool,
}

/// Anything that answers chat requests: the HTTP client, or a stand-in.
pub trait Vlm: Send + Sync {
    fn chat(&self, request: &ChatRequest) -> Result<ChatAnswer, VlmError>;
    /// The model name, for transcripts.
    fn model(&self) -> &str;
}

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
    #[error("{endpoint}: HTTP {status}{}: {message}", attempts_note(*attempts))]
    Http {
        endpoint: String,
        status: u16,
        message: String,
        attempts: u32,
    },
    #[error("{endpoint}: {message}{}", attempts_note(*attempts))]
    Transport {
        endpoint: String,
        message: String,
        attempts: u32,
    },
    #[error("{endpoint}: no answer within {timeout_s} s{}", attempts_note(*attempts))]
    Timeout {
        endpoint: String,
        timeout_s: f64,
        attempts: u32,
    },
    #[error("the model refused: {0}")]
    Refused(String),
    #[error(
        "the answer was cut off at the token limit (finish_reason \"length\"{}); raise the limit or shorten the task",
        max_tokens.map(|n| format!(", max_tokens {n}")).unwrap_or_default()
    )]
    Truncated { max_tokens: Option<u32> },
    #[error("{endpoint}: not a chat completion: {message}")]
    BadResponse { endpoint: String, message: String },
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
    endpoint: String,
    config: VlmConfig,
}

impl fmt::Debug for VlmClient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("VlmClient")
            .field("endpoint", &self.endpoint)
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

    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    pub fn config(&self) -> &VlmConfig {
        &self.config
    }

    /// `text` with the API key cut out wherever it appears.
    pub fn redact(&self, text: &str) -> String {
        match &self.config.api_key {
            Some(key) => text.replace(key.expose(), "<redacted>"),
            None => text.to_string(),
        }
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

    fn attempt(&self, body: &Value, request: &ChatRequest, started: Instant) -> Attempt {
        let mut http = self
            .http
            .post(&self.endpoint)
            .header(reqwest::header::CONTENT_TYPE, "application/json")
            .body(body.to_string());
        if let Some(key) = &self.config.api_key {
            http = http.bearer_auth(key.expose());
        }
        let response = match http.send() {
            Ok(response) => response,
            Err(e) => {
                return Attempt::Transient {
                    error: self.transport_error(&e),
                    retry_after: None,
                };
            }
        };
        let status = response.status().as_u16();
        let retry_after = retry_after(response.headers());
        let text = match response.text() {
            Ok(text) => text,
            Err(e) => {
                return Attempt::Transient {
                    error: self.transport_error(&e),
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
            endpoint: self.endpoint.clone(),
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

    fn transport_error(&self, e: &reqwest::Error) -> VlmError {
        if e.is_timeout() {
            return VlmError::Timeout {
                endpoint: self.endpoint.clone(),
                timeout_s: self.config.timeout.as_secs_f64(),
                attempts: 1,
            };
        }
        // reqwest's text names the URL, which we already name (without any query string).
        let mut message = e.to_string();
        let mut source = std::error::Error::source(e);
        while let Some(inner) = source {
            message = format!("{message}: {inner}");
            source = inner.source();
        }
        VlmError::Transport {
            endpoint: self.endpoint.clone(),
            message: self.redact(&message),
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
            endpoint: self.endpoint.clone(),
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
        let mut attempt = 1;
        loop {
            let outcome = self.attempt(&body, request, started);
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
                    if attempt >= max_attempts {
                        return Err(with_attempts(error, attempt));
                    }
                    let cap = self.config.retry.max_retry_after;
                    if let Some(wait) = retry_after.filter(|w| *w > cap) {
                        return Err(with_attempts(wait_too_long(error, wait, cap), attempt));
                    }
                    std::thread::sleep(self.delay(attempt, retry_after));
                }
            }
            attempt += 1;
        }
    }

    fn model(&self) -> &str {
        &self.config.model
    }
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

/// The chat-completions endpoint for a configured URL: a base URL gets `/chat/completions`.
fn endpoint(url: &str) -> Result<String, VlmError> {
    let url = url.trim();
    if !(url.starts_with("http://") || url.starts_with("https://")) {
        return Err(VlmError::Config(format!(
            "'{url}' is not an http:// or https:// URL"
        )));
    }
    let rest = url.split_once("://").map_or("", |(_, rest)| rest);
    if rest.split(['/', '?']).next().unwrap_or("").contains('@') {
        // Credentials in the URL would end up in every error message: refuse them.
        return Err(VlmError::Config(
            "the VLM URL carries credentials; pass the key in TREX_VLM_API_KEY instead".into(),
        ));
    }
    let base = url.trim_end_matches('/');
    if base.ends_with("/chat/completions") {
        Ok(base.to_string())
    } else {
        Ok(format!("{base}/chat/completions"))
    }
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
            endpoint("http://localhost:11434/v1/").unwrap(),
            "http://localhost:11434/v1/chat/completions"
        );
        assert_eq!(
            endpoint("https://api.example/v1/chat/completions").unwrap(),
            "https://api.example/v1/chat/completions"
        );
        assert!(endpoint("localhost:8080").is_err());
        let err = endpoint("https://user:sk-secret@api.example/v1").unwrap_err();
        assert!(!err.to_string().contains("sk-secret"), "{err}");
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

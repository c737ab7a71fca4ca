//! The services the host offers plugins during a call (plugin ABI `HostServices`).

use std::sync::Arc;
use std::time::Instant;
use trex_cog::{AnswerSchema, ChatRequest, Message, PngImage, Vlm};
use trex_frame::Frame;
use trex_plugin_api::{
    CompletionRequest, HostRef, HostServices, HostServices_TO, ImageInput, LogLevel, PluginError,
    std_types::{RResult, RStr, RString},
};

/// Services for one call of one tool. The frame is at hand so that a completion request can
/// show the model the image being served.
pub struct CallServices<'a> {
    tool: &'a str,
    frame: &'a Frame,
    vlm: Option<Arc<dyn Vlm>>,
    /// When the call's completions must be over.
    deadline: Option<Instant>,
    /// The least severe log message shown.
    min_log: LogLevel,
}

/// How severe a log level is: debug 0 … error 3.
fn severity(level: LogLevel) -> u8 {
    match level {
        LogLevel::Debug => 0,
        LogLevel::Info => 1,
        LogLevel::Warn => 2,
        LogLevel::Error => 3,
    }
}

impl<'a> CallServices<'a> {
    /// Services for a call of `tool` on `frame`; completions go to `vlm`, if there is one.
    pub fn new(tool: &'a str, frame: &'a Frame, vlm: Option<Arc<dyn Vlm>>) -> Self {
        CallServices {
            tool,
            frame,
            vlm,
            deadline: None,
            min_log: LogLevel::Info,
        }
    }

    /// Plugins' log messages less severe than `level` are dropped (default: info and up).
    pub fn with_min_log(mut self, level: LogLevel) -> Self {
        self.min_log = level;
        self
    }

    /// Completion requests made during the call must be answered by `deadline`.
    pub fn with_deadline(mut self, deadline: Instant) -> Self {
        self.deadline = Some(deadline);
        self
    }

    /// The ABI handle a plugin's `extract` receives.
    pub fn handle(&self) -> HostRef<'_> {
        HostServices_TO::from_ptr(self, trex_plugin_api::__abi::sabi_trait::TD_Opaque)
    }

    /// The chat request for a plugin's completion request: its system text, prompt, image and
    /// schema, with the host's model and key added by the client.
    fn chat_request(&self, request: &CompletionRequest) -> Result<ChatRequest, PluginError> {
        let mut messages = Vec::new();
        if let Some(system) = &request.system {
            messages.push(Message::system(system.clone()));
        }
        let mut user = Message::user(request.prompt.clone());
        match &request.image {
            ImageInput::None => {}
            ImageInput::Frame => {
                let png = frame_png(self.frame).map_err(|e| {
                    PluginError::internal(format!("cannot encode the frame as PNG: {e}"))
                })?;
                user = user.with_image(PngImage::from_png_bytes(&png));
            }
            ImageInput::Png { base64 } => user = user.with_image(PngImage::from_base64(base64)),
        }
        messages.push(user);
        Ok(ChatRequest {
            messages,
            schema: request.json_schema.clone().map(|schema| AnswerSchema {
                name: format!("{}_answer", self.tool),
                schema,
            }),
            max_tokens: request.max_tokens,
            temperature: None,
            deadline: self.deadline,
        })
    }

    /// The stderr line for a plugin's log message, or `None` below the threshold.
    fn log_line(&self, level: LogLevel, message: &str) -> Option<String> {
        if severity(level) < severity(self.min_log) {
            return None;
        }
        let level = match level {
            LogLevel::Debug => "debug",
            LogLevel::Info => "info",
            LogLevel::Warn => "warning",
            LogLevel::Error => "error",
        };
        Some(format!("{level}: {}: {message}", self.tool))
    }

    fn complete_with(&self, vlm: &dyn Vlm, request: &str) -> Result<String, PluginError> {
        let request: CompletionRequest = serde_json::from_str(request).map_err(|e| {
            PluginError::bad_input(format!("the completion request is not valid: {e}"))
        })?;
        let chat = self.chat_request(&request)?;
        let answer = vlm
            .chat(&chat)
            .map_err(|e| PluginError::internal(format!("VLM completion failed: {e}")))?;
        if chat.schema.is_none() {
            return Ok(answer.text);
        }
        // Asked for JSON: hand over the JSON alone, also from a server that wrapped it in prose.
        trex_cog::schema::extract_json(&answer.text)
            .map(|value| value.to_string())
            .map_err(|e| PluginError::internal(format!("VLM completion: {e}")))
    }
}

impl HostServices for CallServices<'_> {
    fn complete(&self, request: RStr<'_>) -> RResult<RString, PluginError> {
        let Some(vlm) = &self.vlm else {
            return RResult::RErr(PluginError::internal(format!(
                "{} asked for a VLM completion, but this host has no VLM configured \
                 (pass --vlm URL --model M or set TREX_VLM_URL and TREX_VLM_MODEL)",
                self.tool
            )));
        };
        self.complete_with(vlm.as_ref(), request.as_str())
            .map(RString::from)
            .into()
    }

    fn log(&self, level: LogLevel, message: RStr<'_>) {
        if let Some(line) = self.log_line(level, message.as_str()) {
            eprintln!("{line}");
        }
    }
}

/// The frame's RGB image as an 8-bit RGB PNG, as the VLM is shown it.
pub fn frame_png(frame: &Frame) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png).write_image(
        &frame.rgb,
        frame.width,
        frame.height,
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(png)
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_cog::testing::{FakeVlm, Reply};
    use trex_cog::{ApiKey, VlmClient, VlmConfig};
    use trex_plugin_api::{Host, Intrinsics};

    const KEY: &str = "sk-services-test-SECRET";

    fn frame() -> Frame {
        Frame {
            width: 2,
            height: 1,
            rgb: vec![255, 0, 0, 0, 255, 0],
            depth: vec![0.5, 0.5],
            intrinsics: Intrinsics {
                fx: 1.0,
                fy: 1.0,
                cx: 1.0,
                cy: 0.5,
            },
            world_from_camera: trex_geometry::Isometry3::identity(),
            depth_scale: 0.001,
        }
    }

    fn vlm(url: &str) -> Arc<dyn Vlm> {
        let mut config = VlmConfig::new(url, "fake-model");
        config.api_key = ApiKey::new(KEY);
        Arc::new(VlmClient::new(config).unwrap())
    }

    #[test]
    fn a_plugins_completion_is_served_by_the_hosts_client_with_the_frame() {
        let server = FakeVlm::start(vec![Reply::content(
            "Here: ```json\n{\"points\": [[1, 2]]}\n```",
        )]);
        let frame = frame();
        let services = CallServices::new("VLMTaskPointExtractor", &frame, Some(vlm(&server.url())));
        let handle = services.handle();
        let host = Host::new(&handle);
        let answer = host
            .complete(&CompletionRequest {
                system: Some("you find points".into()),
                prompt: "the red block".into(),
                image: ImageInput::Frame,
                json_schema: Some(serde_json::json!({"type": "object"})),
                max_tokens: Some(100),
            })
            .unwrap();
        assert_eq!(answer, "{\"points\":[[1,2]]}");

        let received = server.received();
        assert_eq!(received.len(), 1);
        assert_eq!(
            received[0].header("authorization"),
            Some(format!("Bearer {KEY}").as_str())
        );
        let body = received[0].json();
        assert_eq!(body["model"], "fake-model");
        assert_eq!(body["messages"][0]["content"], "you find points");
        let png = frame_png(&frame).unwrap();
        assert_eq!(
            body["messages"][1]["content"][1]["image_url"]["url"],
            PngImage::from_png_bytes(&png).data_url()
        );
        assert_eq!(
            body["response_format"]["json_schema"]["name"],
            "VLMTaskPointExtractor_answer"
        );
        assert_eq!(body["max_tokens"], 100);
    }

    #[test]
    fn a_failed_completion_is_an_error_for_the_plugin_without_the_key() {
        let server = FakeVlm::start(vec![Reply::error(401, &format!("bad key {KEY}"))]);
        let frame = frame();
        let services = CallServices::new("T", &frame, Some(vlm(&server.url())));
        let handle = services.handle();
        let err = Host::new(&handle)
            .complete(&CompletionRequest {
                prompt: "p".into(),
                ..CompletionRequest::default()
            })
            .unwrap_err();
        let text = err.to_string();
        assert!(text.contains("HTTP 401"), "{text}");
        assert!(!text.contains(KEY), "{text}");
    }

    #[test]
    fn without_a_vlm_a_completion_says_how_to_configure_one() {
        let frame = frame();
        let services = CallServices::new("T", &frame, None);
        let handle = services.handle();
        let err = Host::new(&handle)
            .complete(&CompletionRequest::default())
            .unwrap_err();
        assert!(err.to_string().contains("no VLM configured"), "{err}");
        assert!(err.to_string().contains("TREX_VLM_URL"), "{err}");
    }

    #[test]
    fn log_messages_below_the_threshold_are_dropped() {
        let frame = frame();
        let shown = |min: LogLevel| {
            let services = CallServices::new("T", &frame, None).with_min_log(min);
            [
                LogLevel::Debug,
                LogLevel::Info,
                LogLevel::Warn,
                LogLevel::Error,
            ]
            .map(|level| services.log_line(level, "m").is_some())
        };
        assert_eq!(shown(LogLevel::Debug), [true, true, true, true]);
        assert_eq!(shown(LogLevel::Info), [false, true, true, true]);
        assert_eq!(shown(LogLevel::Warn), [false, false, true, true]);
        let services = CallServices::new("T", &frame, None);
        assert_eq!(
            services.log_line(LogLevel::Warn, "slow").as_deref(),
            Some("warning: T: slow"),
            "the default shows info and up"
        );
        assert_eq!(services.log_line(LogLevel::Debug, "detail"), None);
    }
}

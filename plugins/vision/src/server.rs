//! A blocking client for an open-vocabulary detector server, in one of two protocols
//! ([`Protocol`]): the Open Inference Protocol (KServe v2; [`crate::oip`]) that Triton, KServe
//! and Seldon MLServer speak, or the JSON that Roboflow-inference-style Grounding-DINO servers
//! speak:
//!
//! ```text
//! POST {url}
//! {"image": {"type": "base64", "value": "<PNG, base64>"},
//!  "text": ["red block", "mug"], "box_threshold": 0.35}
//! →
//! {"predictions": [{"x": 320.5, "y": 240.0, "width": 60, "height": 48,
//!                   "class": "red block", "confidence": 0.81}, …]}
//! ```
//!
//! `x, y` are the box centre in pixels of the image sent. The client sends only the request's
//! search region and shifts the boxes back into full-image coordinates.
//!
//! Both go over [`crate::http`]: `http://` or `https://` (rustls; the platform's trust store or
//! a configured CA), extra headers, a bearer token, a timeout per attempt and bounded retries.
//! [`DetectorConfig::from_config`] reads all of it from a registry `[config]` table, so any
//! plugin gets the same server backend with the same keys.

use crate::config::{Config, ConfigError};
use crate::http::{CaCertificates, Connection, Http, MAX_RETRIES};
use crate::oip::{OipClient, OipModel};
use base64::Engine as _;
use image::{ExtendedColorType, ImageEncoder, codecs::png};
use serde::Deserialize;
use std::time::Duration;
use trex_plugin_api::{Request, Roi};

/// Where the server is and how to ask it.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorConfig {
    /// For [`Protocol::Oip`] the server (`https://models.lab:8443`); for
    /// [`Protocol::Detect`] the endpoint to POST to (`http://10.0.0.5:9001/grounding_dino/infer`).
    pub url: String,
    /// Sent to the server, and applied again to what it returns.
    pub box_threshold: f64,
    /// For one attempt's whole exchange: connect, upload, inference, download.
    pub timeout: Duration,
    /// What the server speaks.
    pub protocol: Protocol,
    /// Headers, token, CA and retries.
    pub connection: Connection,
}

/// A header the HTTP client would refuse at the first call: refused when the config is read,
/// naming the key and never echoing the value (it may be a secret).
fn check_header(key: &str, name: &str, value: &str) -> Result<(), ConfigError> {
    use ureq::http::{HeaderName, HeaderValue};
    if HeaderName::from_bytes(name.as_bytes()).is_err() {
        return Err(ConfigError::Invalid {
            key: key.into(),
            reason: format!("'{name}' is not an HTTP header name"),
        });
    }
    if HeaderValue::from_str(value).is_err() {
        return Err(ConfigError::Invalid {
            key: key.into(),
            reason: "the value is not a valid HTTP header value (a line break or a control \
                     character in it?)"
                .into(),
        });
    }
    Ok(())
}

/// A model name or version as it goes into a URL path: letters, digits, `.`, `_`, `-` only
/// (what Triton, KServe and MLServer accept), so that nothing needs escaping.
fn path_segment(key: &str, value: &str) -> Result<String, ConfigError> {
    let ok = !value.is_empty()
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
        && value != "."
        && value != "..";
    if ok {
        Ok(value.to_string())
    } else {
        Err(ConfigError::Invalid {
            key: key.into(),
            reason: format!("'{value}' must be letters, digits, '.', '_' or '-'"),
        })
    }
}

/// The wire format of a detector server.
#[derive(Clone, Debug, PartialEq)]
pub enum Protocol {
    /// Roboflow-inference-style JSON: one POST of a base64 PNG and the prompts.
    Detect,
    /// The Open Inference Protocol v2 over REST, trex's detector contract ([`crate::oip`]).
    Oip(OipModel),
}

/// The registry `[config]` keys [`DetectorConfig::from_config`] reads.
pub const SERVER_KEYS: &[&str] = &[
    "url",
    "protocol",
    "model",
    "model_version",
    "box_threshold",
    "timeout_s",
    "retries",
    "headers",
    "token_env",
    "ca_file",
];

impl DetectorConfig {
    /// Reads a server backend from a registry `[config]` table: `url` (required), `protocol`
    /// (`"oip"` or `"detect"`, default `"detect"`), `model` (required with `oip`) and
    /// `model_version`, `box_threshold` (default `default_threshold`), `timeout_s` (default
    /// `default_timeout_s`), `retries` (0–5, default 2), `headers` (a table of strings),
    /// `token_env` (the name of an environment variable holding a bearer token: no secret is
    /// written in a registry file), `ca_file` (PEM, relative to the registry file).
    pub fn from_config(
        config: &Config<'_>,
        default_threshold: f64,
        default_timeout_s: f64,
    ) -> Result<DetectorConfig, ConfigError> {
        let url = config.string("url")?.ok_or_else(|| ConfigError::Missing {
            key: "url".into(),
            why: "the detector server's http:// or https:// URL".into(),
        })?;
        let protocol = match config.choice("protocol", "detect", &["detect", "oip"])? {
            "oip" => Protocol::Oip(OipModel {
                name: path_segment(
                    "model",
                    config
                        .string("model")?
                        .ok_or_else(|| ConfigError::Missing {
                            key: "model".into(),
                            why: "protocol = \"oip\" names the server's model".into(),
                        })?,
                )?,
                version: config
                    .string("model_version")?
                    .map(|v| path_segment("model_version", v))
                    .transpose()?,
            }),
            _ => {
                for key in ["model", "model_version"] {
                    if config.contains(key) {
                        return Err(ConfigError::Invalid {
                            key: key.into(),
                            reason: "applies to protocol = \"oip\" only".into(),
                        });
                    }
                }
                Protocol::Detect
            }
        };
        let mut headers = Vec::new();
        for (name, value) in config.table("headers")?.into_iter().flatten() {
            let key = format!("headers.{name}");
            let value = value
                .as_str()
                .ok_or_else(|| crate::config::bad_value(&key, value, "a string"))?;
            check_header(&key, name, value)?;
            headers.push((name.clone(), value.to_string()));
        }
        let bearer_token = match config.string("token_env")? {
            None => None,
            Some(var) => {
                let token = std::env::var(var).map_err(|_| ConfigError::Invalid {
                    key: "token_env".into(),
                    reason: format!("the environment variable {var} is not set"),
                })?;
                check_header("token_env", "authorization", &format!("Bearer {token}"))?;
                Some(token)
            }
        };
        let ca = match config.string("ca_file")? {
            None => None,
            Some(file) => {
                let path = config.resolve_path(file);
                let invalid = |reason: String| ConfigError::Invalid {
                    key: "ca_file".into(),
                    reason: format!(
                        "{}: {reason}{}",
                        path.display(),
                        config.relative_paths_note()
                    ),
                };
                let pem =
                    std::fs::read(&path).map_err(|e| invalid(format!("cannot read it: {e}")))?;
                Some(CaCertificates::from_pem(&pem).map_err(invalid)?)
            }
        };
        Ok(DetectorConfig {
            url: url.to_string(),
            box_threshold: config.number("box_threshold", default_threshold, 0.0, 1.0)?,
            timeout: Duration::from_secs_f64(config.number(
                "timeout_s",
                default_timeout_s,
                0.001,
                3600.0,
            )?),
            protocol,
            connection: Connection {
                headers,
                bearer_token,
                ca,
                retries: config.integer("retries", 2, 0, u64::from(MAX_RETRIES))? as u32,
            },
        })
    }
}

/// One box the server found, in full-image pixel coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// The prompt the box answers.
    pub class: String,
    /// The server's score for the box, 0..=1.
    pub confidence: f64,
    /// Box centre, x (pixels).
    pub x: f64,
    /// Box centre, y (pixels).
    pub y: f64,
    /// Box width, pixels.
    pub width: f64,
    /// Box height, pixels.
    pub height: f64,
}

impl Detection {
    /// The box as whole pixels, clipped to a `width`×`height` image.
    pub fn bbox(&self, width: u32, height: u32) -> Roi {
        let clip = |v: f64, max: u32| v.floor().clamp(0.0, f64::from(max)) as u32;
        let (x0, y0) = (
            clip(self.x - self.width / 2.0, width),
            clip(self.y - self.height / 2.0, height),
        );
        let (x1, y1) = (
            clip(self.x + self.width / 2.0 + 1.0, width),
            clip(self.y + self.height / 2.0 + 1.0, height),
        );
        Roi {
            x: x0,
            y: y0,
            width: x1.saturating_sub(x0),
            height: y1.saturating_sub(y0),
        }
    }
}

/// What went wrong talking to the server. Every variant names the URL.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// Not an `http://` or `https://` URL.
    #[error("detector URL '{url}' is not an http:// or https:// URL")]
    BadUrl {
        /// The URL configured.
        url: String,
    },
    /// The request did not get through (connection refused, host not found, a TLS failure…).
    #[error(
        "cannot reach the detector server at {url}{}: {}",
        if *attempts > 1 { format!(" ({attempts} attempts)") } else { String::new() },
        unreachable_reason(source)
    )]
    Unreachable {
        /// The server URL.
        url: String,
        /// How many attempts were made.
        attempts: u32,
        /// The HTTP client's error.
        #[source]
        source: ureq::Error,
    },
    /// The OIP server has no such model, or the model does not take the contract's inputs.
    #[error("the model server at {url}: {reason}")]
    Model {
        /// The model's URL.
        url: String,
        /// What is wrong.
        reason: String,
    },
    /// No answer within the configured timeout.
    #[error("the detector server at {url} did not answer within {seconds} s")]
    Timeout {
        /// The server URL.
        url: String,
        /// The timeout, seconds.
        seconds: f64,
    },
    /// The server answered with an HTTP error status.
    #[error("the detector server at {url} answered HTTP {status}: {body}")]
    Status {
        /// The server URL.
        url: String,
        /// The HTTP status.
        status: u16,
        /// The start of the answer's body (the server's message).
        body: String,
    },
    /// The answer is not the predictions expected.
    #[error("the detector server at {url} sent an answer that is not the expected JSON: {source}")]
    BadResponse {
        /// The server URL.
        url: String,
        /// What is wrong with it.
        #[source]
        source: ResponseError,
    },
    /// The image could not be encoded to send.
    #[error("cannot encode the image for the detector server at {url} as PNG: {source}")]
    Encode {
        /// The server URL.
        url: String,
        /// The encoder's error.
        #[source]
        source: image::ImageError,
    },
}

/// Why an answer of the detector server is not the predictions expected.
#[derive(Debug, thiserror::Error)]
pub enum ResponseError {
    /// Not JSON, or not `{"predictions": [...]}`; `body` is the start of what came.
    #[error("{source} (body: {body})")]
    Json {
        /// The parser's error.
        #[source]
        source: serde_json::Error,
        /// The start of the body.
        body: String,
    },
    /// OIP output tensors that are missing, misshapen or of the wrong type.
    #[error("{reason}")]
    Tensor {
        /// What is wrong.
        reason: String,
    },
    /// A box with a NaN, infinite or negative number.
    #[error("prediction {index} ('{class}') has a non-finite or negative number")]
    BadNumber {
        /// The prediction's index in the answer.
        index: usize,
        /// Its class.
        class: String,
    },
}

/// What to say about a transport failure: the two a user can act on in plain words.
fn unreachable_reason(error: &ureq::Error) -> String {
    match error {
        ureq::Error::Io(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
            "connection refused (is the server running?)".to_string()
        }
        ureq::Error::HostNotFound => "host not found".to_string(),
        other => other.to_string(),
    }
}

/// A connection to one detector server. Cheap to share: the agent pools connections.
#[derive(Debug)]
pub struct DetectorClient {
    config: DetectorConfig,
    speaker: Speaker,
}

/// The protocol's client.
#[derive(Debug)]
enum Speaker {
    Detect(Http),
    Oip(OipClient),
}

impl DetectorClient {
    /// Checks the URL and builds the HTTP agent. No request is made until [`detect`].
    ///
    /// [`detect`]: DetectorClient::detect
    pub fn new(config: DetectorConfig) -> Result<Self, ServerError> {
        let speaker = match &config.protocol {
            Protocol::Detect => {
                check_url(&config.url)?;
                Speaker::Detect(Http::new(&config.url, &config.connection, config.timeout))
            }
            Protocol::Oip(model) => Speaker::Oip(OipClient::new(
                &config.url,
                model.clone(),
                &config.connection,
                config.timeout,
            )?),
        };
        Ok(DetectorClient { config, speaker })
    }

    /// The configuration the client was made with.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// Asks for boxes of every prompt in the request's search region, in one call. Returns
    /// the boxes at or above the box threshold, in full-image coordinates.
    pub fn detect(
        &self,
        request: &Request<'_>,
        prompts: &[&str],
    ) -> Result<Vec<Detection>, ServerError> {
        match &self.speaker {
            Speaker::Oip(client) => client.detect(request, prompts, self.config.box_threshold),
            Speaker::Detect(http) => self.detect_json(http, request, prompts),
        }
    }

    fn detect_json(
        &self,
        http: &Http,
        request: &Request<'_>,
        prompts: &[&str],
    ) -> Result<Vec<Detection>, ServerError> {
        let region = request.search_region();
        let url = &self.config.url;
        let png = encode_png(request, region).map_err(|source| ServerError::Encode {
            url: url.clone(),
            source,
        })?;
        let body = serde_json::json!({
            "image": {"type": "base64", "value": base64::engine::general_purpose::STANDARD.encode(&png)},
            "text": prompts,
            "box_threshold": self.config.box_threshold,
        });
        let text = http
            .post_json(url, body.to_string().as_bytes())?
            .ok_or_status(url)?;
        let predictions = parse_predictions(&text).map_err(|source| ServerError::BadResponse {
            url: url.clone(),
            source,
        })?;
        Ok(in_full_image(
            predictions,
            region,
            self.config.box_threshold,
        ))
    }
}

/// The boxes at or above `threshold`, moved from the sent region's pixels to the full image's.
pub(crate) fn in_full_image(
    detections: Vec<Detection>,
    region: Roi,
    threshold: f64,
) -> Vec<Detection> {
    detections
        .into_iter()
        .filter(|d| d.confidence >= threshold)
        .map(|d| Detection {
            x: d.x + f64::from(region.x),
            y: d.y + f64::from(region.y),
            ..d
        })
        .collect()
}

/// The most confident box for `prompt` (matched case-insensitively, ignoring surrounding
/// space) at or above `threshold`. Ties go to the first, so the answer is deterministic.
pub fn best_detection<'d>(
    detections: &'d [Detection],
    prompt: &str,
    threshold: f64,
) -> Option<&'d Detection> {
    detections
        .iter()
        .filter(|d| d.confidence >= threshold && d.class.trim().eq_ignore_ascii_case(prompt.trim()))
        .fold(None, |best: Option<&Detection>, d| match best {
            Some(b) if b.confidence >= d.confidence => Some(b),
            _ => Some(d),
        })
}

pub(crate) fn check_url(url: &str) -> Result<(), ServerError> {
    let lower = url.trim().to_ascii_lowercase();
    let host = lower
        .strip_prefix("http://")
        .or_else(|| lower.strip_prefix("https://"))
        .unwrap_or("");
    if host.is_empty() || host.starts_with('/') {
        return Err(ServerError::BadUrl {
            url: url.to_string(),
        });
    }
    Ok(())
}

/// The `roi` of the request's RGB as a PNG. Fast compression: the image crosses a LAN once,
/// and the default level costs more time than it saves in transfer.
pub fn encode_png(request: &Request<'_>, roi: Roi) -> Result<Vec<u8>, image::ImageError> {
    let pixels = region_rgb(request, roi);
    let mut out = Vec::new();
    png::PngEncoder::new_with_quality(
        &mut out,
        png::CompressionType::Fast,
        png::FilterType::Adaptive,
    )
    .write_image(&pixels, roi.width, roi.height, ExtendedColorType::Rgb8)?;
    Ok(out)
}

/// The RGB bytes of `roi`, row-major (borrowed when it is the whole image).
pub(crate) fn region_rgb<'r>(request: &Request<'r>, roi: Roi) -> std::borrow::Cow<'r, [u8]> {
    let full =
        roi.x == 0 && roi.y == 0 && roi.width == request.width && roi.height == request.height;
    if full {
        std::borrow::Cow::Borrowed(request.rgb.as_slice())
    } else {
        std::borrow::Cow::Owned(crop_rgb(request, roi))
    }
}

fn crop_rgb(request: &Request<'_>, roi: Roi) -> Vec<u8> {
    let stride = 3 * request.width as usize;
    let rgb = request.rgb.as_slice();
    let mut out = Vec::with_capacity(3 * roi.width as usize * roi.height as usize);
    for row in roi.y as usize..(roi.y + roi.height) as usize {
        let start = row * stride + 3 * roi.x as usize;
        out.extend_from_slice(&rgb[start..start + 3 * roi.width as usize]);
    }
    out
}

#[derive(Deserialize)]
struct Response {
    predictions: Vec<Prediction>,
}

#[derive(Deserialize)]
struct Prediction {
    x: f64,
    y: f64,
    width: f64,
    height: f64,
    class: String,
    confidence: f64,
}

fn parse_predictions(text: &str) -> Result<Vec<Detection>, ResponseError> {
    let response: Response = serde_json::from_str(text).map_err(|source| ResponseError::Json {
        source,
        body: excerpt(text, 200),
    })?;
    response
        .predictions
        .into_iter()
        .enumerate()
        .map(|(i, p)| {
            let numbers = [p.x, p.y, p.width, p.height, p.confidence];
            if !numbers.iter().all(|v| v.is_finite()) || p.width < 0.0 || p.height < 0.0 {
                return Err(ResponseError::BadNumber {
                    index: i,
                    class: p.class,
                });
            }
            Ok(Detection {
                class: p.class,
                confidence: p.confidence,
                x: p.x,
                y: p.y,
                width: p.width,
                height: p.height,
            })
        })
        .collect()
}

/// At most `max` characters of `text`, marked when cut.
pub(crate) fn excerpt(text: &str, max: usize) -> String {
    let text = text.trim();
    match text.char_indices().nth(max) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{BufRead, BufReader, Read, Write};
    use std::net::TcpListener;
    use trex_plugin_api::{IDENTITY, Intrinsics};

    fn config(url: &str) -> DetectorConfig {
        DetectorConfig {
            url: url.to_string(),
            box_threshold: 0.3,
            timeout: Duration::from_secs(5),
            protocol: Protocol::Detect,
            // One attempt: these tests count what the server saw.
            connection: Connection::default(),
        }
    }

    /// Serves one HTTP request with `status` and `body`; returns the URL and a handle that
    /// yields the request body the client sent.
    fn serve_once(status: u16, body: &'static str) -> (String, std::thread::JoinHandle<String>) {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let url = format!(
            "http://{}/grounding_dino/infer",
            listener.local_addr().expect("addr")
        );
        let handle = std::thread::spawn(move || {
            let (stream, _) = listener.accept().expect("accept");
            let mut reader = BufReader::new(stream);
            let mut length = 0;
            loop {
                let mut line = String::new();
                reader.read_line(&mut line).expect("header");
                if line.trim().is_empty() {
                    break;
                }
                if let Some(v) = line.to_ascii_lowercase().strip_prefix("content-length:") {
                    length = v.trim().parse().expect("length");
                }
            }
            let mut request_body = vec![0; length];
            reader.read_exact(&mut request_body).expect("body");
            let reply = format!(
                "HTTP/1.1 {status} X\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
                body.len()
            );
            reader.get_mut().write_all(reply.as_bytes()).expect("reply");
            String::from_utf8(request_body).expect("utf8")
        });
        (url, handle)
    }

    fn with_request<T>(roi: Option<Roi>, f: impl FnOnce(&Request<'_>) -> T) -> T {
        let (w, h) = (16u32, 12u32);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
        let depth = vec![1.0f32; (w * h) as usize];
        let request = Request {
            width: w,
            height: h,
            rgb: rgb.as_slice().into(),
            depth: depth.as_slice().into(),
            intrinsics: Intrinsics {
                fx: 10.0,
                fy: 10.0,
                cx: 8.0,
                cy: 6.0,
            },
            world_from_camera: IDENTITY,
            roi: roi.into(),
            objects: Default::default(),
            instruction: "".into(),
        };
        f(&request)
    }

    #[test]
    fn garbage_urls_are_refused_up_front_and_https_is_taken() {
        assert!(DetectorClient::new(config("https://models.lab/infer")).is_ok());
        for bad in [
            "localhost:9001",
            "http://",
            "https:///x",
            "ftp://models.lab",
        ] {
            let err = DetectorClient::new(config(bad)).unwrap_err();
            assert!(matches!(err, ServerError::BadUrl { .. }), "{bad}: {err}");
            assert!(err.to_string().contains("http:// or https://"), "{err}");
        }
    }

    #[test]
    fn sends_the_image_and_prompts_and_reads_boxes() {
        let (url, server) = serve_once(
            200,
            r#"{"predictions": [
                {"x": 5, "y": 4, "width": 4, "height": 2, "class": "red block", "confidence": 0.9, "class_id": 0},
                {"x": 1, "y": 1, "width": 1, "height": 1, "class": "mug", "confidence": 0.1}]}"#,
        );
        let roi = Roi {
            x: 2,
            y: 3,
            width: 10,
            height: 6,
        };
        let detections = with_request(Some(roi), |r| {
            DetectorClient::new(config(&url))
                .expect("client")
                .detect(r, &["red block", "mug"])
        })
        .expect("detections");
        assert_eq!(detections.len(), 1, "the low-confidence box is dropped");
        assert_eq!(
            (detections[0].x, detections[0].y),
            (7.0, 7.0),
            "shifted back to full-image pixels"
        );

        let sent: serde_json::Value =
            serde_json::from_str(&server.join().expect("server")).expect("json");
        assert_eq!(sent["text"], serde_json::json!(["red block", "mug"]));
        assert_eq!(sent["box_threshold"], serde_json::json!(0.3));
        assert_eq!(sent["image"]["type"], "base64");
        let png = base64::engine::general_purpose::STANDARD
            .decode(sent["image"]["value"].as_str().expect("string"))
            .expect("base64");
        let image =
            image::load_from_memory_with_format(&png, image::ImageFormat::Png).expect("png");
        assert_eq!(
            (image.width(), image.height()),
            (10, 6),
            "only the search region is sent"
        );
        let expected = with_request(None, |r| r.rgb_at(2, 3));
        assert_eq!(image.to_rgb8().get_pixel(0, 0).0, expected);
    }

    #[test]
    fn http_errors_name_the_url_status_and_body() {
        let (url, server) = serve_once(500, r#"{"error": "CUDA out of memory"}"#);
        let err = with_request(None, |r| {
            DetectorClient::new(config(&url))
                .expect("client")
                .detect(r, &["x"])
        })
        .unwrap_err();
        server.join().expect("server");
        let text = err.to_string();
        assert!(matches!(err, ServerError::Status { status: 500, .. }));
        assert!(
            text.contains(&url) && text.contains("500") && text.contains("CUDA out of memory"),
            "{text}"
        );
    }

    #[test]
    fn bad_json_is_reported() {
        let (url, server) = serve_once(200, r#"{"boxes": []}"#);
        let err = with_request(None, |r| {
            DetectorClient::new(config(&url))
                .expect("client")
                .detect(r, &["x"])
        })
        .unwrap_err();
        server.join().expect("server");
        assert!(
            matches!(
                err,
                ServerError::BadResponse {
                    source: ResponseError::Json { .. },
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("predictions"), "{err}");
        assert!(
            err.to_string().ends_with(r#"(body: {"boxes": []})"#),
            "{err}"
        );
    }

    #[test]
    fn a_box_with_a_negative_size_is_named() {
        let err = parse_predictions(
            r#"{"predictions": [{"x": 1, "y": 2, "width": -3, "height": 4, "class": "mug", "confidence": 0.5}]}"#,
        )
        .unwrap_err();
        assert!(
            matches!(&err, ResponseError::BadNumber { index: 0, class } if class == "mug"),
            "{err:?}"
        );
        assert_eq!(
            err.to_string(),
            "prediction 0 ('mug') has a non-finite or negative number"
        );
    }

    #[test]
    fn refused_connections_name_the_url() {
        // Bind and drop: nothing listens on the port afterwards.
        let port = TcpListener::bind("127.0.0.1:0")
            .expect("bind")
            .local_addr()
            .expect("addr")
            .port();
        let url = format!("http://127.0.0.1:{port}/infer");
        let err = with_request(None, |r| {
            DetectorClient::new(config(&url))
                .expect("client")
                .detect(r, &["x"])
        })
        .unwrap_err();
        let text = err.to_string();
        assert!(matches!(err, ServerError::Unreachable { .. }), "{text}");
        assert!(text.contains(&url) && text.contains("refused"), "{text}");
        assert!(std::error::Error::source(&err).is_some_and(|e| e.is::<ureq::Error>()));
    }

    #[test]
    fn best_detection_per_prompt() {
        let d = |class: &str, confidence: f64| Detection {
            class: class.to_string(),
            confidence,
            x: 0.0,
            y: 0.0,
            width: 1.0,
            height: 1.0,
        };
        let all = [
            d("red block", 0.5),
            d("Red Block", 0.8),
            d("mug", 0.9),
            d("red block", 0.8),
        ];
        let best = best_detection(&all, "red block", 0.3).expect("a box");
        assert!(
            std::ptr::eq(best, &all[1]),
            "the most confident, first on ties"
        );
        assert!(best_detection(&all, "red block", 0.85).is_none());
        assert!(best_detection(&all, "bowl", 0.0).is_none());
    }

    #[test]
    fn bbox_is_clipped_to_the_image() {
        let d = Detection {
            class: String::new(),
            confidence: 1.0,
            x: 2.0,
            y: 10.0,
            width: 10.0,
            height: 4.0,
        };
        assert_eq!(
            d.bbox(16, 12),
            Roi {
                x: 0,
                y: 8,
                width: 8,
                height: 4
            }
        );
    }

    #[test]
    fn excerpts_cut_on_character_boundaries() {
        assert_eq!(excerpt("ééé", 2), "éé…");
        assert_eq!(excerpt(" short ", 10), "short");
    }
}

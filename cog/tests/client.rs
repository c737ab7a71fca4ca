//! The VLM client against a real HTTP server on loopback: what it sends, what it retries,
//! what it refuses, and that the key never leaves in a message.

mod common;

use common::{KEY, PNG, client};
use serde_json::json;
use std::time::{Duration, Instant};
use trex_cog::testing::{FakeVlm, Reply};
use trex_cog::{
    AnswerSchema, ChatRequest, Message, PngImage, RetryPolicy, Vlm, VlmClient, VlmConfig, VlmError,
};

fn request() -> ChatRequest {
    ChatRequest {
        messages: vec![
            Message::system("you plan"),
            Message::user("the task").with_image(PngImage::from_png_bytes(PNG)),
        ],
        schema: Some(AnswerSchema {
            name: "answer".into(),
            schema: json!({"type": "object", "properties": {"ok": {"type": "boolean"}},
                           "required": ["ok"], "additionalProperties": false}),
        }),
        max_tokens: Some(64),
        temperature: None,
        deadline: None,
    }
}

#[test]
fn the_request_is_an_openai_chat_completion_with_image_schema_and_key() {
    let server = FakeVlm::start(vec![Reply::content("{\"ok\": true}")]);
    let answer = client(&server.url()).chat(&request()).unwrap();
    assert_eq!(answer.text, "{\"ok\": true}");
    assert_eq!(answer.attempts, 1);
    assert_eq!(answer.usage.map(|u| u.total_tokens), Some(120));

    let received = server.received();
    assert_eq!(received.len(), 1);
    let r = &received[0];
    assert_eq!(
        (r.method.as_str(), r.path.as_str()),
        ("POST", "/v1/chat/completions")
    );
    assert_eq!(
        r.header("authorization"),
        Some(format!("Bearer {KEY}").as_str())
    );
    assert_eq!(r.header("content-type"), Some("application/json"));
    let body = r.json();
    assert_eq!(body["model"], "fake-model");
    assert_eq!(body["max_tokens"], 64);
    assert_eq!(
        body["messages"][0],
        json!({"role": "system", "content": "you plan"})
    );
    let parts = &body["messages"][1]["content"];
    assert_eq!(parts[0], json!({"type": "text", "text": "the task"}));
    assert_eq!(parts[1]["type"], "image_url");
    let url = parts[1]["image_url"]["url"].as_str().unwrap();
    assert_eq!(url, PngImage::from_png_bytes(PNG).data_url());
    assert!(url.starts_with("data:image/png;base64,"));
    let format = &body["response_format"];
    assert_eq!(format["type"], "json_schema");
    assert_eq!(format["json_schema"]["name"], "answer");
    assert_eq!(format["json_schema"]["strict"], true);
    assert_eq!(format["json_schema"]["schema"]["required"], json!(["ok"]));
}

#[test]
fn a_429_is_retried_after_the_servers_retry_after() {
    let server = FakeVlm::start(vec![
        Reply::error(429, "slow down").with_header("Retry-After", "1"),
        Reply::content("{\"ok\": true}"),
    ]);
    let started = Instant::now();
    let answer = client(&server.url()).chat(&request()).unwrap();
    assert_eq!(answer.attempts, 2);
    let received = server.received();
    assert_eq!(received.len(), 2);
    let gap = received[1].at - received[0].at;
    // Our own backoff would have waited at most 50 ms.
    assert!(gap >= Duration::from_millis(950), "retried after {gap:?}");
    assert!(started.elapsed() < Duration::from_secs(4));
}

#[test]
fn server_errors_are_retried_with_backoff_until_the_attempts_run_out() {
    let server = FakeVlm::start(vec![
        Reply::error(500, "boom"),
        Reply::error(503, "overloaded"),
        Reply::content("{\"ok\": true}"),
    ]);
    let answer = client(&server.url()).chat(&request()).unwrap();
    assert_eq!(answer.attempts, 3);

    let server = FakeVlm::start(vec![
        Reply::error(502, "bad gateway"),
        Reply::error(502, "bad gateway"),
        Reply::error(502, "bad gateway"),
        Reply::content("{\"ok\": true}"),
    ]);
    let err = client(&server.url()).chat(&request()).unwrap_err();
    assert_eq!(server.received().len(), 3);
    assert!(
        matches!(
            err,
            VlmError::Http {
                status: 502,
                attempts: 3,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("after 3 attempts"), "{err}");
}

#[test]
fn a_401_fails_at_once_with_a_clear_message_and_no_key() {
    // A proxy that echoes the credentials it refused.
    let server = FakeVlm::start(vec![
        Reply::error(401, &format!("Incorrect API key provided: Bearer {KEY}")),
        Reply::content("{\"ok\": true}"),
    ]);
    let err = client(&server.url()).chat(&request()).unwrap_err();
    assert_eq!(server.received().len(), 1, "a 401 is not retried");
    let text = err.to_string();
    assert!(text.contains("HTTP 401"), "{text}");
    assert!(text.contains("TREX_VLM_API_KEY"), "{text}");
    assert!(!text.contains(KEY), "{text}");
    assert!(!format!("{err:?}").contains(KEY));
}

#[test]
fn a_400_is_not_retried() {
    let server = FakeVlm::start(vec![
        Reply::error(400, "messages: too long"),
        Reply::content("{\"ok\": true}"),
    ]);
    let err = client(&server.url()).chat(&request()).unwrap_err();
    assert_eq!(server.received().len(), 1);
    assert!(matches!(err, VlmError::Http { status: 400, .. }), "{err:?}");
    assert!(err.to_string().contains("messages: too long"), "{err}");
}

#[test]
fn a_server_that_rejects_response_format_gets_the_schema_in_the_prompt() {
    let server = FakeVlm::start(vec![
        Reply::error(400, "unknown field: response_format"),
        Reply::content("Here you go:\n```json\n{\"ok\": true}\n```"),
    ]);
    let answer = client(&server.url()).chat(&request()).unwrap();
    assert!(answer.schema_in_prompt);
    let received = server.received();
    assert_eq!(received.len(), 2);
    let second = received[1].json();
    assert!(second.get("response_format").is_none());
    let text = second["messages"][1]["content"][0]["text"]
        .as_str()
        .unwrap();
    assert!(text.contains("following this JSON schema"), "{text}");
    assert_eq!(
        trex_cog::schema::extract_json(&answer.text).unwrap(),
        json!({"ok": true})
    );
}

#[test]
fn a_hang_hits_the_timeout() {
    let server = FakeVlm::start(vec![
        Reply::Hang(Duration::from_secs(3)),
        Reply::Hang(Duration::from_secs(3)),
    ]);
    let mut config = VlmConfig::new(server.url(), "fake-model");
    config.timeout = Duration::from_millis(300);
    config.retry = RetryPolicy {
        max_attempts: 2,
        base_delay: Duration::from_millis(10),
        max_delay: Duration::from_millis(10),
        max_retry_after: Duration::from_secs(1),
    };
    let started = Instant::now();
    let err = VlmClient::new(config)
        .unwrap()
        .chat(&request())
        .unwrap_err();
    assert!(
        matches!(err, VlmError::Timeout { attempts: 2, .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("no answer within 0.3 s"), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(3),
        "{:?}",
        started.elapsed()
    );
}

#[test]
fn a_refusal_is_an_error() {
    let server = FakeVlm::start(vec![Reply::refusal("I can't help with that.")]);
    let err = client(&server.url()).chat(&request()).unwrap_err();
    assert_eq!(err, VlmError::Refused("I can't help with that.".into()));
    assert_eq!(
        err.to_string(),
        "the model refused: I can't help with that."
    );
}

#[test]
fn an_answer_cut_at_the_token_limit_is_an_error() {
    let server = FakeVlm::start(vec![Reply::completion(
        json!({"role": "assistant", "content": "{\"ok\": tr"}),
        "length",
    )]);
    let err = client(&server.url()).chat(&request()).unwrap_err();
    assert_eq!(
        err,
        VlmError::Truncated {
            max_tokens: Some(64)
        }
    );
    assert!(err.to_string().contains("max_tokens 64"), "{err}");
}

#[test]
fn a_connection_refused_is_retried_then_reported() {
    // A port nothing listens on: bind one, then free it.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let err = client(&format!("http://127.0.0.1:{port}/v1"))
        .chat(&request())
        .unwrap_err();
    assert!(
        matches!(err, VlmError::Transport { attempts: 3, .. }),
        "{err:?}"
    );
}

#[test]
fn a_body_that_is_not_a_completion_is_reported_with_an_excerpt() {
    let server = FakeVlm::start(vec![Reply::json(200, json!({"hello": "world"}))]);
    let err = client(&server.url()).chat(&request()).unwrap_err();
    assert!(matches!(err, VlmError::BadResponse { .. }), "{err:?}");
    assert!(err.to_string().contains("no choices[0]"), "{err}");
}

#[test]
fn a_retry_after_longer_than_the_client_waits_is_reported_not_retried() {
    let server = FakeVlm::start(vec![
        Reply::error(429, "quota").with_header("Retry-After", "3600"),
        Reply::content("{\"ok\": true}"),
    ]);
    let err = client(&server.url()).chat(&request()).unwrap_err();
    assert_eq!(server.received().len(), 1);
    assert!(matches!(err, VlmError::Http { status: 429, .. }), "{err:?}");
    assert!(
        err.to_string().contains(
            "the server asks to retry after 3600 s, longer than the 5 s this client waits"
        ),
        "{err}"
    );
}

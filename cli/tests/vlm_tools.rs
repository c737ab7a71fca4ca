//! The VLM-based tools end to end: the real `trex-host extract` runs VLMTaskPointExtractor
//! (the built plugin) on the bundled block frame, the plugin asks the host's VLM — a fake
//! OpenAI-compatible server on loopback — for a vision script, the first script is wrong and
//! is repaired, and the point lands on the red block's top face.

mod common;

use common::*;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use trex_cog::testing::{FakeVlm, Reply};

const KEY: &str = "sk-vlm-tools-test-0123456789-SECRET";
const INSTRUCTION: &str = "put the red block on the green block";

/// What a VLM would write: the centre of the top face of the blob of the object's colour.
const TOP_CENTRES: &str = r#"let out = #{};
for name in objects() {
    let blobs = components(open_mask(color_mask(name), 1));
    out[name] = if blobs.is_empty() { () } else { [centroid(top_face(blobs[0]))] };
}
out"#;

/// The built plugin (`target/<profile>/` or, built as this test's dependency, `deps/`).
fn point_tool() -> PathBuf {
    trex_conformance::built_library("trex-vlm-task-point").unwrap_or_else(|e| panic!("{e}"))
}

fn registry(dir: &Path) -> PathBuf {
    let registry = dir.join("registry.d");
    register(
        &registry,
        "vlm-task-point.toml",
        &point_tool(),
        "max_repairs = 1",
    );
    registry
}

fn extract(registry: &Path, history: &Path, vlm: Option<&str>, objects: &str) -> Output {
    extract_with(registry, history, vlm, objects, &[])
}

fn extract_with(
    registry: &Path,
    history: &Path,
    vlm: Option<&str>,
    objects: &str,
    global: &[&str],
) -> Output {
    let frame = workspace().join("tests/fixtures/frames/blocks");
    let mut command = Command::new(env!("CARGO_BIN_EXE_trex-host"));
    command
        .env_remove("TREX_VLM_URL")
        .env_remove("TREX_VLM_MODEL")
        .env_remove("OPENAI_API_KEY")
        .env("TREX_VLM_API_KEY", KEY)
        .arg("--plugins")
        .arg(registry)
        .arg("--history")
        .arg(history);
    if let Some(url) = vlm {
        command.args(["--vlm", url, "--model", "m"]);
    }
    command
        .args(global)
        .args(["extract", "--tool", "VLMTaskPointExtractor", "--frame"])
        .arg(&frame)
        .args(["--objects", objects, "--instruction", INSTRUCTION, "--json"])
        .output()
        .expect("run trex-host")
}

fn answer(script: &str) -> Reply {
    Reply::content(&json!({"reasoning": "the red blob's top face", "script": script}).to_string())
}

/// The text of a chat request's user message (its text part, when it also has the image).
fn user_text(body: &Value) -> String {
    let content = &body["messages"][1]["content"];
    match content {
        Value::String(s) => s.clone(),
        Value::Array(parts) => parts
            .iter()
            .filter_map(|p| p["text"].as_str())
            .collect::<Vec<_>>()
            .join("\n"),
        _ => String::new(),
    }
}

#[test]
fn the_point_tool_asks_the_hosts_vlm_repairs_the_script_and_finds_the_red_blocks_top() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry(tmp.path());
    let wrong = "let red = find_red_block();\n#{\"red block\": [centroid(red)]}";
    let server = FakeVlm::start(vec![answer(wrong), answer(TOP_CENTRES)]);
    let out = extract(
        &registry,
        &tmp.path().join("h.json"),
        Some(&server.url()),
        "red block",
    );
    assert!(out.status.success(), "{}\n{}", stdout(&out), stderr(&out));
    let json: Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(json["tool"], "VLMTaskPointExtractor");
    let red = &json["objects"]["red block"];
    assert_eq!(red["kind"], "points", "{json}");
    let point = [0, 1, 2].map(|i| red["points"][0][i].as_f64().expect("a number"));
    let truth: Value = serde_json::from_str(
        &std::fs::read_to_string(workspace().join("tests/fixtures/frames/blocks/truth.json"))
            .unwrap(),
    )
    .unwrap();
    let top = [0, 1, 2].map(|i| {
        truth["objects"]["red block"]["top_face_center"][i]
            .as_f64()
            .unwrap()
    });
    let err = distance(point, top);
    println!(
        "red block top centre (world): {point:?}, {:.1} mm from the truth",
        err * 1e3
    );
    assert!(err < 0.02, "{point:?} vs {top:?}");

    // Two questions: the script, then its repair with the error.
    let received = server.received();
    assert_eq!(received.len(), 2, "one repair");
    assert_eq!(
        received[0].header("authorization"),
        Some(format!("Bearer {KEY}").as_str())
    );
    let first = received[0].json();
    assert_eq!(first["model"], "m");
    let system = first["messages"][0]["content"].as_str().unwrap_or_default();
    assert!(
        system.contains("# Vision scripts: language and operators"),
        "{system}"
    );
    let parts = first["messages"][1]["content"]
        .as_array()
        .expect("text and image");
    assert!(
        parts.iter().any(|p| p["image_url"]["url"]
            .as_str()
            .is_some_and(|u| u.starts_with("data:image/png;base64,"))),
        "the frame's image is attached"
    );
    assert!(user_text(&first).contains(INSTRUCTION));
    let format = &first["response_format"]["json_schema"];
    assert_eq!(format["name"], "VLMTaskPointExtractor_answer");
    assert_eq!(format["schema"]["required"], json!(["reasoning", "script"]));
    let repair = user_text(&received[1].json());
    assert!(
        repair.contains("find_red_block()"),
        "the script is quoted: {repair}"
    );
    assert!(
        repair.contains("unknown function `find_red_block`") && repair.contains("(line 1)"),
        "{repair}"
    );
    assert!(
        stderr(&out).contains("asking for a repair"),
        "{}",
        stderr(&out)
    );
    assert!(!stderr(&out).contains(KEY) && !stdout(&out).contains(KEY));
}

#[test]
fn an_object_the_script_cannot_find_and_a_host_without_a_vlm_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry(tmp.path());
    let server = FakeVlm::start(vec![answer(TOP_CENTRES)]);
    let out = extract(
        &registry,
        &tmp.path().join("h.json"),
        Some(&server.url()),
        "red block,purple unicorn",
    );
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("purple unicorn") && err.contains("not found"),
        "{err}"
    );
    assert_eq!(server.received().len(), 1, "no repair for an honest ()");

    let out = extract(&registry, &tmp.path().join("h.json"), None, "red block");
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("VLMTaskPointExtractor") && err.contains("no VLM configured"),
        "{err}"
    );
    assert!(err.contains("--vlm"), "says how to configure one: {err}");
}

#[test]
fn a_vlm_that_never_answers_costs_a_tool_call_its_completion_deadline() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry(tmp.path());
    let server = FakeVlm::start(vec![Reply::Hang(std::time::Duration::from_secs(30)); 4]);
    let started = std::time::Instant::now();
    let out = extract_with(
        &registry,
        &tmp.path().join("h.json"),
        Some(&server.url()),
        "red block",
        &["--completion-timeout", "1"],
    );
    let took = started.elapsed();
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("VLMTaskPointExtractor") && err.contains("no answer before the deadline"),
        "{err}"
    );
    // Without the deadline: 4 attempts of the client's 180 s.
    assert!(took < std::time::Duration::from_secs(20), "took {took:?}");
}

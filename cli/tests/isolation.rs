//! Out-of-process plugins through the command line: a plugin that aborts under
//! `isolation = "process"` is a reported failure of the command (exit status 1, the signal
//! named), not a host killed by SIGABRT; and `--isolate-all` on the bundled registry answers
//! exactly what the in-process registry answers.

mod common;

use common::*;
use serde_json::Value;
use std::path::Path;

const BLOCKS: [&str; 3] = ["red block", "green block", "blue block"];

/// A registry file for `library` that runs it in a worker process.
fn register_isolated(registry: &Path, file: &str, library: &Path, config: &str) {
    std::fs::create_dir_all(registry).unwrap();
    let text = format!(
        "library = {:?}\nisolation = \"process\"\n[config]\n{config}\n",
        library.display().to_string()
    );
    std::fs::write(registry.join(file), text).unwrap();
}

#[test]
fn an_aborting_isolated_plugin_fails_the_command_not_the_host() {
    let tmp = tempfile::tempdir().unwrap();
    let frame = tmp.path().join("frame");
    blocks_frame(&frame);
    let registry = tmp.path().join("registry.d");
    register_isolated(
        &registry,
        "misbehaving.toml",
        &plugin("trex_test_misbehaving"),
        "fault = \"abort\"",
    );
    let history = tmp.path().join("history.json");
    let out = trex_host(
        &registry,
        &history,
        &[
            "extract",
            "--tool",
            "MisbehavingPoints",
            "--frame",
            frame.to_str().unwrap(),
            "--objects",
            "red block",
        ],
    );
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("MisbehavingPoints") && err.contains("SIGABRT"),
        "the error names the tool and the signal: {err}"
    );
}

/// `extract --json` of CenterPointExtractor on the bundled frame through the bundled
/// registry, with `extra` flags; the `objects` part of the answer.
fn bundled_extract(tmp: &Path, extra: &[&str]) -> Value {
    let frame = workspace().join("tests/fixtures/frames/blocks");
    let objects = BLOCKS.join(",");
    let mut args = vec![
        "extract",
        "--tool",
        "CenterPointExtractor",
        "--frame",
        frame.to_str().unwrap(),
        "--objects",
        &objects,
        "--json",
    ];
    args.extend_from_slice(extra);
    let out = trex_host(
        &workspace().join("registry.d"),
        &tmp.join("history.json"),
        &args,
    );
    assert!(out.status.success(), "{extra:?}: {}", stderr(&out));
    let json: Value = serde_json::from_str(&stdout(&out)).unwrap();
    json["objects"].clone()
}

#[test]
fn isolate_all_on_the_bundled_registry_answers_as_in_process() {
    let tmp = tempfile::tempdir().unwrap();
    for granularity in ["coarse", "fine"] {
        let flags = ["--granularity", granularity];
        let in_process = bundled_extract(tmp.path(), &flags);
        let isolated = bundled_extract(tmp.path(), &[&flags[..], &["--isolate-all"]].concat());
        assert!(
            in_process.as_object().is_some_and(|o| o.len() == 3),
            "{in_process}"
        );
        assert_eq!(isolated, in_process, "{granularity}");
    }
}

/// What a VLM would write for VLMTaskPointExtractor: the centre of each blob's top face.
const TOP_CENTRES: &str = r#"let out = #{};
for name in objects() {
    let blobs = components(open_mask(color_mask(name), 1));
    out[name] = if blobs.is_empty() { () } else { [centroid(top_face(blobs[0]))] };
}
out"#;

#[test]
fn an_isolated_plugins_completions_are_served_by_the_hosts_vlm() {
    use trex_cog::testing::{FakeVlm, Reply};
    let tmp = tempfile::tempdir().unwrap();
    let registry = tmp.path().join("registry.d");
    let library =
        trex_conformance::built_library("trex-vlm-task-point").unwrap_or_else(|e| panic!("{e}"));
    register_isolated(
        &registry,
        "vlm-task-point.toml",
        &library,
        "max_repairs = 0",
    );
    let script = serde_json::json!({"reasoning": "top faces", "script": TOP_CENTRES});
    let server = FakeVlm::start(vec![Reply::content(&script.to_string())]);
    let frame = workspace().join("tests/fixtures/frames/blocks");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trex-host"))
        .env_remove("TREX_VLM_URL")
        .env_remove("TREX_VLM_MODEL")
        .env("TREX_VLM_API_KEY", "sk-isolation-test")
        .arg("--plugins")
        .arg(&registry)
        .arg("--history")
        .arg(tmp.path().join("history.json"))
        .args(["--vlm", &server.url(), "--model", "m"])
        .args(["extract", "--tool", "VLMTaskPointExtractor", "--frame"])
        .arg(&frame)
        .args([
            "--objects",
            "red block",
            "--instruction",
            "pick up the red block",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let json: Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert!(
        json["objects"]["red block"]["points"][0].is_array(),
        "{json}"
    );
    // The host's client asked the server, with the host's frame as the image.
    let received = server.received();
    assert_eq!(received.len(), 1);
    let body = received[0].json();
    let shown = body["messages"][1]["content"]
        .as_array()
        .is_some_and(|parts| parts.iter().any(|p| p["image_url"]["url"].is_string()));
    assert!(shown, "the frame was shown: {body}");
}

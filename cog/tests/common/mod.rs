//! Shared pieces of trex-cog's tests: the repository's prompt set and example plans, a
//! catalogue like the live registry's, and fake-server answers built from plans.
#![allow(dead_code)] // each test binary uses a different subset

use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Duration;
use trex_cog::schema::SingleAnswer;
use trex_cog::{
    ApiKey, Capabilities, Catalogue, CatalogueTool, Plan, PngImage, Prompts, RetryPolicy, Task,
    VlmClient, VlmConfig,
};

pub const KEY: &str = "sk-test-0123456789abcdef-SECRET";

pub fn crate_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

pub fn prompts() -> Prompts {
    Prompts::builtin()
}

/// A plan of `tests/plans/`.
pub fn example_plan(name: &str) -> Plan {
    Plan::from_file(&crate_dir().join("tests/plans").join(name)).expect("an example plan")
}

/// The built-in prompts' worked example (`prompts/cog-v1/examples.md`): the stacking plan,
/// which is also the host's bundled stack-blocks plan (the host's tests check that).
pub fn stacking_plan() -> Plan {
    let examples = std::fs::read_to_string(crate_dir().join("prompts/cog-v1/examples.md"))
        .expect("the built-in examples");
    let start = examples.find("```json\n").expect("a JSON block") + "```json\n".len();
    let end = start
        + examples[start..]
            .find("\n```")
            .expect("the end of the JSON block");
    Plan::from_json_str("examples.md", &examples[start..end]).expect("the worked example")
}

/// The live registry's CenterPointExtractor with a measured time, and stand-ins for the tools
/// the example plans name that `registry.d/` does not have yet, with the paper's manifests.
pub fn catalogue() -> Catalogue {
    let tools = vec![
        CatalogueTool::new(
            "CenterPointExtractor",
            &["rgb_image", "depth_image", "object_list"],
            "points",
        ),
        CatalogueTool::new(
            "SE3PoseEstimator",
            &["rgb_image", "depth_image", "predefined_object_id"],
            "pose",
        ),
        CatalogueTool::new(
            "VLMTaskVectorExtractor",
            &["rgb_image", "instruction"],
            "vectors",
        ),
        CatalogueTool::new(
            "LocalSubImageExtractor",
            &["rgb_image", "object"],
            "sub_image",
        ),
    ];
    let registry = json!({"tool_registry": [
        {"tool_name": "CenterPointExtractor",
         "output": "visual_center_points : coordinates of each object's visual center in the camera frame",
         "output_format": [{"x": "float", "y": "float", "z": "float"}, "..."],
         "input": ["rgb_image", "depth_image", "object_list"],
         "implementation_summary": "Colour segmentation and top-surface centroid.",
         "avg_historical_exec_time_s": 0.0042},
        {"tool_name": "SE3PoseEstimator", "output": "6d_poses of object",
         "output_format": {"type": "float", "shape": [4, 4]},
         "input": ["rgb_image", "depth_image", "predefined_object_id"],
         "implementation_summary": "Model-based 6D pose.", "avg_historical_exec_time_s": 5.2},
        {"tool_name": "VLMTaskVectorExtractor", "output": "task_relevant_vectors",
         "output_format": [{"start_point": {"x": "float", "y": "float", "z": "float"},
                            "end_point": {"x": "float", "y": "float", "z": "float"}}, "..."],
         "input": ["rgb_image", "instruction"],
         "implementation_summary": "VLM-generated extraction code.", "avg_historical_exec_time_s": 4.0},
        {"tool_name": "LocalSubImageExtractor", "output": "a sub_image around the object",
         "output_format": {"type": "RGB_image", "shape": ["H", "W", 3]},
         "input": ["rgb_image", "object"],
         "implementation_summary": "Crop around a detected box.", "avg_historical_exec_time_s": 1.4}
    ]});
    Catalogue::new(tools, registry)
}

/// Not a real PNG: the client only base64-encodes it, which is what the tests check.
pub const PNG: &[u8] = b"\x89PNG\r\n\x1a\nfake image bytes";

pub fn task(instruction: &str) -> Task {
    Task {
        instruction: instruction.to_string(),
        image: PngImage::from_png_bytes(PNG),
        capabilities: Capabilities::frame(640, 480, instruction),
    }
}

/// A client for `url` with the test key and quick retries.
pub fn client(url: &str) -> VlmClient {
    let mut config = VlmConfig::new(url, "fake-model");
    config.api_key = ApiKey::new(KEY);
    config.timeout = Duration::from_secs(5);
    config.retry = RetryPolicy {
        max_attempts: 3,
        base_delay: Duration::from_millis(10),
        max_delay: Duration::from_millis(50),
        max_retry_after: Duration::from_secs(5),
    };
    VlmClient::new(config).expect("client")
}

/// The four phase answers that make up `plan`.
pub fn phases(plan: &Plan) -> SingleAnswer {
    SingleAnswer::from_plan(plan)
}

pub fn to_json(value: &impl serde::Serialize) -> String {
    serde_json::to_string(value).expect("json")
}

/// The text of the user message of a recorded request body.
pub fn user_text(body: &Value) -> String {
    let messages = body["messages"].as_array().expect("messages");
    messages
        .iter()
        .filter(|m| m["role"] == "user")
        .map(|m| match &m["content"] {
            Value::String(s) => s.clone(),
            Value::Array(parts) => parts
                .iter()
                .filter_map(|p| p["text"].as_str())
                .collect::<Vec<_>>()
                .join(""),
            _ => String::new(),
        })
        .collect::<Vec<_>>()
        .join("\n---\n")
}

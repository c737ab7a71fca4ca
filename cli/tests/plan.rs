//! `trex-host plan` end to end: the real binary, the real registry (CenterPointExtractor) with
//! a measured history, and a fake OpenAI-compatible server on loopback.

mod common;

use common::*;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};
use trex_cog::schema::SingleAnswer;
use trex_cog::testing::{FakeVlm, Reply};
use trex_plan::Plan;

const KEY: &str = "sk-host-test-9876543210-SECRET";
const INSTRUCTION: &str = "put the red block on the green block";

struct Setup {
    tmp: tempfile::TempDir,
    registry: PathBuf,
    history: PathBuf,
    frame: PathBuf,
}

impl Setup {
    /// A registry with CenterPointExtractor, a history saying it took 5 ms a call, and the
    /// bundled blocks frame.
    fn new() -> Setup {
        let tmp = tempfile::tempdir().unwrap();
        let registry = tmp.path().join("registry.d");
        register(
            &registry,
            "center-point.toml",
            &plugin("trex_center_point"),
            "backend = \"color\"",
        );
        let history = tmp.path().join("history.json");
        std::fs::write(
            &history,
            json!({"version": 1, "tools": {"CenterPointExtractor": {"calls": 4, "total_s": 0.02}}})
                .to_string(),
        )
        .unwrap();
        let frame = workspace().join("tests/fixtures/frames/blocks");
        Setup {
            tmp,
            registry,
            history,
            frame,
        }
    }

    fn out(&self, name: &str) -> PathBuf {
        self.tmp.path().join(name)
    }

    /// Runs `trex-host … plan …` with the test key in the environment and no other VLM
    /// configuration inherited.
    fn plan(&self, args: &[&str]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_trex-host"))
            .env_remove("TREX_VLM_URL")
            .env_remove("TREX_VLM_MODEL")
            .env_remove("OPENAI_API_KEY")
            .env("TREX_VLM_API_KEY", KEY)
            .arg("--plugins")
            .arg(&self.registry)
            .arg("--history")
            .arg(&self.history)
            .arg("plan")
            .args(["--instruction", INSTRUCTION])
            .arg("--frame")
            .arg(&self.frame)
            .args(args)
            .output()
            .expect("run trex-host")
    }
}

fn stack() -> Plan {
    Plan::from_file(&workspace().join("host/tasks/plans/stack-blocks.json")).unwrap()
}

fn single_answer(plan: &Plan) -> String {
    serde_json::to_string(&SingleAnswer::from_plan(plan)).unwrap()
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn assert_no_key(out: &Output, files: &[&Path]) {
    assert!(!stdout(out).contains(KEY), "key in stdout");
    assert!(!stderr(out).contains(KEY), "key in stderr");
    for file in files {
        if file.exists() {
            let text = std::fs::read_to_string(file).unwrap();
            assert!(!text.contains(KEY), "key in {}", file.display());
        }
    }
}

#[test]
fn single_mode_plans_with_the_live_registry_and_writes_plan_and_transcript() {
    let setup = Setup::new();
    let server = FakeVlm::start(vec![Reply::content(&single_answer(&stack()))]);
    let output = setup.out("plan.json");
    let url = server.url();
    let out = setup.plan(&[
        "--vlm",
        &url,
        "--model",
        "fake-model",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(Plan::from_file(&output).unwrap(), stack());
    assert!(
        stdout(&out).contains("2 stage(s), 1 VLM call(s) (single)"),
        "{}",
        stdout(&out)
    );

    let received = server.received();
    assert_eq!(received.len(), 1);
    assert_eq!(
        received[0].header("authorization"),
        Some(format!("Bearer {KEY}").as_str())
    );
    let body = received[0].json();
    assert_eq!(body["model"], "fake-model");
    let system = body["messages"][0]["content"].as_str().unwrap();
    // The registry as the host measured it: 0.02 s over 4 calls.
    let start = system
        .find("{\n  \"tool_registry\"")
        .expect("registry JSON in the prompt");
    let end = start + system[start..].find("\n```").unwrap();
    let registry: Value = serde_json::from_str(&system[start..end]).unwrap();
    assert_eq!(
        registry["tool_registry"][0]["tool_name"],
        "CenterPointExtractor"
    );
    assert_eq!(
        registry["tool_registry"][0]["avg_historical_exec_time_s"],
        0.005
    );
    let image = body["messages"][1]["content"][1]["image_url"]["url"]
        .as_str()
        .unwrap();
    assert!(
        image.starts_with("data:image/png;base64,iVBORw0KGgo"),
        "a PNG data URL"
    );
    assert_eq!(body["response_format"]["json_schema"]["strict"], true);

    let transcript_path = setup.out("plan.transcript.json");
    let transcript = read_json(&transcript_path);
    assert_eq!(transcript["accepted"], true);
    assert_eq!(transcript["mode"], "single");
    assert_eq!(transcript["calls"][0]["usage"]["total_tokens"], 120);
    assert_no_key(&out, &[&output, &transcript_path]);
}

#[test]
fn staged_mode_and_no_cog_work_end_to_end() {
    let setup = Setup::new();
    let phases = SingleAnswer::from_plan(&stack());
    let server = FakeVlm::start(vec![
        Reply::content(&serde_json::to_string(&phases.phase1_decomposition).unwrap()),
        Reply::content(&serde_json::to_string(&phases.phase2_constraints).unwrap()),
        Reply::content(&serde_json::to_string(&phases.phase3_tools).unwrap()),
        Reply::content(&serde_json::to_string(&phases.phase4_code).unwrap()),
    ]);
    let output = setup.out("staged.json");
    let url = server.url();
    let out = setup.plan(&[
        "--vlm",
        &url,
        "--model",
        "m",
        "--mode",
        "staged",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(Plan::from_file(&output).unwrap(), stack());
    assert_eq!(server.received().len(), 4);
    let transcript = read_json(&setup.out("staged.transcript.json"));
    let names: Vec<&str> = transcript["calls"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["phase1", "phase2", "phase3", "phase4"]);

    let server = FakeVlm::start(vec![Reply::content(
        &serde_json::to_string(&stack()).unwrap(),
    )]);
    let output = setup.out("no-cog.json");
    let url = server.url();
    let out = setup.plan(&[
        "--vlm",
        &url,
        "--model",
        "m",
        "--no-cog",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(Plan::from_file(&output).unwrap(), stack());
    assert_eq!(
        read_json(&setup.out("no-cog.transcript.json"))["mode"],
        "no-cog"
    );
}

#[test]
fn an_unknown_tool_is_repaired_through_the_cli() {
    let setup = Setup::new();
    let mut wrong = stack();
    wrong.stages[0].tools[0].tool = "SE3PoseEstimator".into();
    let server = FakeVlm::start(vec![
        Reply::content(&single_answer(&wrong)),
        Reply::content(&serde_json::to_string(&stack()).unwrap()),
    ]);
    let output = setup.out("plan.json");
    let url = server.url();
    let out = setup.plan(&[
        "--vlm",
        &url,
        "--model",
        "m",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let transcript = read_json(&setup.out("plan.transcript.json"));
    assert_eq!(
        transcript["validations"][0]["problems"][0],
        "stages[0].tools[0].tool: 'SE3PoseEstimator' is not a registered tool; choose one of: CenterPointExtractor"
    );
    assert_eq!(transcript["calls"][1]["name"], "repair");
}

#[test]
fn a_401_fails_with_a_clear_message_a_transcript_and_no_key() {
    let setup = Setup::new();
    let server = FakeVlm::start(vec![Reply::error(401, &format!("Incorrect API key {KEY}"))]);
    let output = setup.out("plan.json");
    let url = server.url();
    let out = setup.plan(&[
        "--vlm",
        &url,
        "--model",
        "m",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains("HTTP 401"), "{err}");
    assert!(err.contains("TREX_VLM_API_KEY"), "{err}");
    assert!(!output.exists());
    let transcript_path = setup.out("plan.transcript.json");
    assert_eq!(read_json(&transcript_path)["accepted"], false);
    assert_eq!(server.received().len(), 1);
    assert_no_key(&out, &[&transcript_path]);
}

#[test]
fn a_hand_written_plan_is_validated_and_written_back_unchanged_in_meaning() {
    let setup = Setup::new();
    let output = setup.out("checked.json");
    let plan_file = workspace().join("host/tasks/plans/stack-blocks.json");
    let out = setup.plan(&[
        "--plan",
        plan_file.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(Plan::from_file(&output).unwrap(), stack());
    assert_eq!(
        read_json(&setup.out("checked.transcript.json"))["mode"],
        "plan-file"
    );
}

#[test]
fn a_hand_written_plan_with_a_mistake_in_each_field_reports_each_precisely() {
    let setup = Setup::new();
    let mut plan = stack();
    plan.stages[0].tools[0].tool = "CentrePointExtractor".into();
    plan.stages[0].tools[0].region = Some([0, 0, 9999, 10]);
    plan.stages[0].code = "fn reach_red(ee, reps) {\n    norm(ee.pos - \n}\n".into();
    plan.stages[1].constraints[1].function = "keep_down".into();
    plan.stages[1].code = plan.stages[1]
        .code
        .replace("reps[\"green block\"].point", "reps[\"blue block\"].point")
        .replace(
            "reps[\"red block\"].point",
            "reps[\"red block\"].vector.start",
        );
    let plan_file = setup.out("mistakes.json");
    std::fs::write(&plan_file, serde_json::to_string_pretty(&plan).unwrap()).unwrap();
    let output = setup.out("out.json");
    let out = setup.plan(&[
        "--plan",
        plan_file.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(!output.exists());
    let err = stderr(&out);
    for expected in [
        "6 problem(s)",
        "stages[0].tools[0].tool: 'CentrePointExtractor' is not a registered tool; choose one of: CenterPointExtractor",
        "stages[0].tools[0].region: [0, 0, 9999, 10] is not a non-empty box inside the 640×480 image",
        "stages[0].code: does not compile (line 3): ",
        "stages[1].constraints[1].fn: 'keep_down' is not defined in stages[1].code as fn keep_down(ee, reps); it defines red_on_green, stay_down",
        "stages[1].code: reads reps[\"blue block\"], but no tool in this stage extracts 'blue block' (tools extract: red block, green block)",
        "stages[1].code: reads reps[\"red block\"].vector, but 'red block' comes from CenterPointExtractor which outputs points (readable: .point, .points)",
    ] {
        assert!(err.contains(expected), "missing {expected:?} in:\n{err}");
    }
}

#[test]
fn bad_usage_exits_2() {
    let setup = Setup::new();
    let output = setup.out("plan.json");
    let out = setup.plan(&["-o", output.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("plan needs --vlm URL --model M"),
        "{}",
        stderr(&out)
    );

    let out = setup.plan(&[
        "--vlm",
        "http://127.0.0.1:9/v1",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("no model"), "{}", stderr(&out));

    let out = setup.plan(&[
        "--vlm",
        "http://127.0.0.1:9/v1",
        "--model",
        "m",
        "--latency-weight=-1",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("--latency-weight"),
        "{}",
        stderr(&out)
    );

    // NaN passed every comparison and meant "no weight at all".
    let out = setup.plan(&[
        "--vlm",
        "http://127.0.0.1:9/v1",
        "--model",
        "m",
        "--latency-weight",
        "nan",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("'nan' is not a finite number"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn the_output_directory_is_made_as_solve_and_run_make_theirs() {
    let setup = Setup::new();
    let output = setup.out("new/dir/plan.json");
    let plan_file = workspace().join("host/tasks/plans/stack-blocks.json");
    let out = setup.plan(&[
        "--plan",
        plan_file.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(output.is_file());
    assert!(setup.out("new/dir/plan.transcript.json").is_file());
}

#[test]
fn a_server_that_never_answers_costs_the_plan_deadline_not_the_retries() {
    let setup = Setup::new();
    // Four hangs: the client's retries would take 4 × the per-request timeout without the
    // plan's own deadline.
    let server = FakeVlm::start(vec![Reply::Hang(Duration::from_secs(20)); 4]);
    let output = setup.out("plan.json");
    let url = server.url();
    let started = Instant::now();
    let out = setup.plan(&[
        "--vlm",
        &url,
        "--model",
        "m",
        "--vlm-timeout",
        "5",
        "--plan-timeout",
        "2",
        "-o",
        output.to_str().unwrap(),
    ]);
    let took = started.elapsed();
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("no answer before the deadline, 2 s after the call began"),
        "{err}"
    );
    assert!(took < Duration::from_secs(15), "took {took:?}");
    // Said once: the call's name, then the client's sentence, no part of it repeated.
    let line = err
        .lines()
        .find(|l| l.starts_with("error:"))
        .expect("an error line");
    assert_eq!(line.matches("deadline").count(), 1, "{line}");
    assert_eq!(line.matches(&url[..url.len() - 3]).count(), 1, "{line}");
    let transcript = read_json(&setup.out("plan.transcript.json"));
    assert_eq!(transcript["accepted"], false);
}

#[test]
fn a_key_in_the_urls_query_is_sent_but_never_shown_and_the_path_goes_before_it() {
    let setup = Setup::new();
    let secret = "sk-query-secret-123";
    let server = FakeVlm::start(vec![Reply::error(
        401,
        &format!("bad key {secret} at /v1/chat/completions?api_key={secret}"),
    )]);
    let output = setup.out("plan.json");
    let url = format!("{}?api_key={secret}", server.url());
    let out = setup.plan(&[
        "--vlm",
        &url,
        "--model",
        "m",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let received = server.received();
    assert_eq!(
        received[0].path,
        format!("/v1/chat/completions?api_key={secret}"),
        "the query follows the endpoint's path"
    );
    let err = stderr(&out);
    assert!(err.contains("api_key=<redacted>"), "{err}");
    let transcript_path = setup.out("plan.transcript.json");
    for (what, text) in [
        ("stderr", err.clone()),
        ("stdout", stdout(&out)),
        (
            "transcript",
            std::fs::read_to_string(&transcript_path).unwrap(),
        ),
    ] {
        assert!(
            !text.contains(secret),
            "the query's key in {what}: {text:.400}"
        );
    }
}

#[test]
fn repairs_are_capped() {
    let setup = Setup::new();
    let output = setup.out("plan.json");
    let out = setup.plan(&[
        "--vlm",
        "http://127.0.0.1:9/v1",
        "--model",
        "m",
        "--repairs",
        "4294967295",
        "-o",
        output.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--repairs"), "{}", stderr(&out));
}

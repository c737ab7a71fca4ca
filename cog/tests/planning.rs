//! The Chain of Grounding end to end against a fake OpenAI-compatible server: both modes and
//! the ablation, repairs of each kind of bad answer, and the transcript.

mod common;

use common::{KEY, catalogue, client, phases, prompts, stacking_plan, task, to_json, user_text};
use serde_json::Value;
use trex_cog::testing::{FakeVlm, Reply};
use trex_cog::{Cog, CogError, Mode, Options, Plan, Transcript, Vlm};
use trex_constraints::Engine;

const INSTRUCTION: &str = "put the red block on the green block";

struct Run {
    result: Result<Plan, CogError>,
    transcript: Transcript,
    bodies: Vec<Value>,
    transcript_json: String,
}

fn run(replies: Vec<Reply>, options: Options) -> Run {
    let server = FakeVlm::start(replies);
    let vlm = client(&server.url());
    let prompts = prompts();
    let catalogue = catalogue();
    let engine = Engine::default();
    let cog = Cog {
        vlm: &vlm,
        prompts: &prompts,
        catalogue: &catalogue,
        engine: &engine,
    };
    let mut transcript = Transcript::default();
    let result = cog.plan(&task(INSTRUCTION), &options, &mut transcript);
    let transcript_json = transcript.to_json_string(&|t| vlm.redact(t));
    Run {
        result,
        transcript,
        bodies: server.received().iter().map(|r| r.json()).collect(),
        transcript_json,
    }
}

fn stack() -> Plan {
    stacking_plan()
}

fn single(mode: Mode) -> Options {
    Options {
        mode,
        ..Options::default()
    }
}

fn call_names(run: &Run) -> Vec<&str> {
    run.transcript
        .calls
        .iter()
        .map(|c| c.name.as_str())
        .collect()
}

#[test]
fn single_mode_asks_once_for_the_four_phases_and_accepts_a_valid_plan() {
    let answer = to_json(&phases(&stack()));
    let run = run(vec![Reply::content(&answer)], single(Mode::Single));
    let plan = run.result.as_ref().expect("a plan");
    assert_eq!(plan, &stack());
    assert_eq!(call_names(&run), ["single"]);
    assert!(run.transcript.accepted);
    assert_eq!(
        run.transcript.validations.last().unwrap().problems,
        Vec::<String>::new()
    );

    let body = &run.bodies[0];
    let format = &body["response_format"]["json_schema"];
    assert_eq!(format["name"], "cog_single");
    assert_eq!(format["strict"], true);
    let order: Vec<&String> = format["schema"]["properties"]
        .as_object()
        .unwrap()
        .keys()
        .collect();
    assert_eq!(
        order,
        [
            "phase1_decomposition",
            "phase2_constraints",
            "phase3_tools",
            "phase4_code"
        ]
    );
    let system = body["messages"][0]["content"].as_str().unwrap();
    // The live registry with its measured times, the prelude, and the worked example.
    assert!(
        system.contains("\"tool_name\": \"CenterPointExtractor\""),
        "{system}"
    );
    assert!(
        system.contains("\"avg_historical_exec_time_s\": 0.0042"),
        "{system}"
    );
    assert!(system.contains(Engine::prelude_doc()));
    // The tools describe their answers in the camera frame, and the planner is told the host
    // has moved them into the world frame, so that the two texts do not contradict each other.
    assert!(system.contains("in the camera frame"), "{system}");
    assert!(
        system.contains("the host has moved its answer into the world frame"),
        "{system}"
    );
    assert!(system.contains("fn red_on_green(ee, reps)"));
    assert!(!system.contains("{{"), "an unfilled placeholder: {system}");
    let user = &body["messages"][1]["content"];
    assert!(user[0]["text"].as_str().unwrap().contains(INSTRUCTION));
    assert!(
        user[0]["text"]
            .as_str()
            .unwrap()
            .contains("λ = 0.1 per second")
    );
    assert!(
        user[1]["image_url"]["url"]
            .as_str()
            .unwrap()
            .starts_with("data:image/png;base64,")
    );
}

#[test]
fn staged_mode_makes_four_calls_each_fed_the_phases_before_it() {
    let p = phases(&stack());
    let replies = vec![
        Reply::content(&to_json(&p.phase1_decomposition)),
        Reply::content(&to_json(&p.phase2_constraints)),
        Reply::content(&to_json(&p.phase3_tools)),
        Reply::content(&to_json(&p.phase4_code)),
    ];
    let run = run(replies, single(Mode::Staged));
    assert_eq!(run.result.as_ref().expect("a plan"), &stack());
    assert_eq!(call_names(&run), ["phase1", "phase2", "phase3", "phase4"]);
    let schemas: Vec<&str> = run
        .bodies
        .iter()
        .map(|b| {
            b["response_format"]["json_schema"]["name"]
                .as_str()
                .unwrap()
        })
        .collect();
    assert_eq!(
        schemas,
        [
            "cog_phase1_decomposition",
            "cog_phase2_constraints",
            "cog_phase3_tools",
            "cog_phase4_code"
        ]
    );
    // Phase 2 sees phase 1's stages; phase 4 sees the tools of phase 3.
    assert!(
        user_text(&run.bodies[1]).contains("close the fingers across the block, not on a corner")
    );
    assert!(!user_text(&run.bodies[1]).contains("\"phase3_tools\""));
    let fourth = user_text(&run.bodies[3]);
    assert!(fourth.contains("\"phase3_tools\""), "{fourth}");
    assert!(fourth.contains("the target's centre point fixes where the red block goes"));
    for body in &run.bodies {
        assert_eq!(body["messages"][1]["content"][1]["type"], "image_url");
    }
}

#[test]
fn no_cog_asks_for_the_plan_with_one_simple_prompt() {
    let run = run(
        vec![Reply::content(&to_json(&stack()))],
        Options {
            no_cog: true,
            ..Options::default()
        },
    );
    assert_eq!(run.result.as_ref().expect("a plan"), &stack());
    assert_eq!(call_names(&run), ["no-cog"]);
    assert_eq!(run.transcript.mode, "no-cog");
    let body = &run.bodies[0];
    assert_eq!(body["response_format"]["json_schema"]["name"], "trex_plan");
    let user = user_text(body);
    assert!(
        !user.contains("phase"),
        "the ablation has no phases: {user}"
    );
    assert!(
        body["messages"][0]["content"]
            .as_str()
            .unwrap()
            .contains("avg_historical_exec_time_s")
    );
}

#[test]
fn an_answer_that_is_not_json_is_asked_again_in_the_same_conversation() {
    let run = run(
        vec![
            Reply::content("Sure! First we grasp the red block, then we place it."),
            Reply::content(&to_json(&phases(&stack()))),
        ],
        single(Mode::Single),
    );
    assert_eq!(
        run.result.as_ref().expect("a plan after one repair"),
        &stack()
    );
    assert_eq!(call_names(&run), ["single", "single (re-answer)"]);
    assert!(
        run.transcript.calls[0]
            .parse_error
            .as_deref()
            .unwrap()
            .starts_with("the answer is not JSON")
    );
    let messages = run.bodies[1]["messages"].as_array().unwrap();
    assert_eq!(messages.len(), 4);
    assert_eq!(messages[2]["role"], "assistant");
    assert_eq!(
        messages[2]["content"],
        "Sure! First we grasp the red block, then we place it."
    );
    assert!(
        messages[3]["content"]
            .as_str()
            .unwrap()
            .contains("the answer is not JSON")
    );
    assert_eq!(
        run.bodies[1]["response_format"]["json_schema"]["name"],
        "cog_single"
    );
}

#[test]
fn an_answer_still_unreadable_with_no_repairs_left_keeps_why() {
    let run = run(
        vec![Reply::content("Sure! First we grasp the red block.")],
        Options {
            repairs: 0,
            ..single(Mode::Single)
        },
    );
    let err = run.result.as_ref().expect_err("no plan");
    assert!(
        matches!(
            err,
            trex_cog::CogError::Unparseable {
                error: trex_cog::schema::AnswerError::NotJson(_),
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        err.to_string().starts_with(
            "single: the answer could not be read, and no repairs are left: the answer is not JSON ("
        ),
        "{err}"
    );
    assert!(!err.is_bad_input());
    let json = std::error::Error::source(err)
        .and_then(std::error::Error::source)
        .and_then(|e| e.downcast_ref::<serde_json::Error>());
    assert!(
        json.is_some(),
        "the chain ends at serde_json's error: {err:?}"
    );
}

#[test]
fn an_unknown_tool_is_sent_back_and_repaired_on_the_next_call() {
    let mut wrong = stack();
    wrong.stages[1].tools[1].tool = "MagicPointFinder".into();
    let run = run(
        vec![
            Reply::content(&to_json(&phases(&wrong))),
            Reply::content(&to_json(&stack())),
        ],
        single(Mode::Single),
    );
    assert_eq!(run.result.as_ref().expect("a repaired plan"), &stack());
    assert_eq!(call_names(&run), ["single", "repair"]);
    let first = &run.transcript.validations[0].problems;
    assert_eq!(
        first,
        &[
            "stages[1].tools[1].tool: 'MagicPointFinder' is not a registered tool; choose one of: \
           CenterPointExtractor, SE3PoseEstimator, VLMTaskVectorExtractor, LocalSubImageExtractor"
        ]
    );
    let repair = user_text(&run.bodies[1]);
    assert!(
        repair.contains("1. stages[1].tools[1].tool: 'MagicPointFinder' is not a registered tool"),
        "{repair}"
    );
    assert!(
        repair.contains("\"MagicPointFinder\""),
        "the plan is shown: {repair}"
    );
    assert_eq!(
        run.bodies[1]["response_format"]["json_schema"]["name"],
        "trex_plan"
    );
}

#[test]
fn code_that_does_not_compile_is_sent_back_and_repaired_on_the_next_call() {
    let mut wrong = stack();
    wrong.stages[0].code = "fn reach_red(ee, reps) {\n    norm(ee.pos - reps[\"red block\"].point\n}\nfn top_down(ee, reps) { 0.0 }".into();
    let p = phases(&wrong);
    let replies = vec![
        Reply::content(&to_json(&p.phase1_decomposition)),
        Reply::content(&to_json(&p.phase2_constraints)),
        Reply::content(&to_json(&p.phase3_tools)),
        Reply::content(&to_json(&p.phase4_code)),
        Reply::content(&to_json(&stack())),
    ];
    let run = run(replies, single(Mode::Staged));
    assert_eq!(run.result.as_ref().expect("a repaired plan"), &stack());
    assert_eq!(
        call_names(&run),
        ["phase1", "phase2", "phase3", "phase4", "repair"]
    );
    let problems = &run.transcript.validations[0].problems;
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(
        problems[0].starts_with("stages[0].code: does not compile (line "),
        "{problems:?}"
    );
    assert!(user_text(&run.bodies[4]).contains("stages[0].code: does not compile"));
}

#[test]
fn repairs_are_bounded_and_the_last_problems_are_the_error() {
    let mut wrong = stack();
    wrong.stages[0].constraints[0].function = "reach".into();
    let run = run(
        vec![
            Reply::content(&to_json(&phases(&wrong))),
            Reply::content(&to_json(&wrong)),
            Reply::content(&to_json(&stack())),
        ],
        Options {
            repairs: 1,
            ..Options::default()
        },
    );
    let err = run
        .result
        .as_ref()
        .expect_err("one repair is not enough here");
    assert_eq!(run.bodies.len(), 2);
    let text = err.to_string();
    assert!(
        text.contains("after 1 repair(s): stages[0].constraints[0].fn: 'reach' is not defined in stages[0].code as fn reach(ee, reps); it defines reach_red, top_down"),
        "{text}"
    );
    assert!(!run.transcript.accepted);
    assert_eq!(run.transcript.failure.as_deref(), Some(text.as_str()));
}

#[test]
fn a_refusal_ends_planning_with_an_error_naming_the_call() {
    let run = run(vec![Reply::refusal("I won't.")], single(Mode::Staged));
    let err = run.result.as_ref().expect_err("refused");
    assert_eq!(err.to_string(), "phase1: the model refused: I won't.");
    assert!(
        !err.is_bad_input(),
        "a refusal is the model's doing, not the user's input"
    );
    assert_eq!(
        run.transcript.calls[0].error.as_deref(),
        Some("the model refused: I won't.")
    );
}

#[test]
fn the_key_is_absent_from_the_transcript_even_when_the_server_echoes_it() {
    let run = run(
        vec![
            Reply::content(&format!("I saw Authorization: Bearer {KEY}, not JSON")),
            Reply::content(&to_json(&phases(&stack()))),
        ],
        single(Mode::Single),
    );
    assert!(run.result.is_ok());
    assert!(!run.transcript_json.contains(KEY));
    assert!(run.transcript_json.contains("<redacted>"));
    assert!(!format!("{:?}", run.transcript).contains(KEY));
    // The transcript records prompts, answers, timings and usage, not the image itself.
    let t: Value = serde_json::from_str(&run.transcript_json).unwrap();
    assert_eq!(t["usage"]["total_tokens"], 240);
    assert_eq!(
        t["calls"][0]["messages"][1]["image"],
        "[image/png, 32 base64 bytes]"
    );
    assert!(t["calls"][0]["elapsed_s"].as_f64().unwrap() > 0.0);
    assert_eq!(t["model"], "fake-model");
    assert_eq!(t["prompts"], "cog-v1");
}

#[test]
fn a_client_error_message_never_carries_the_key() {
    let server = FakeVlm::start(vec![Reply::error(401, &format!("bad key {KEY}"))]);
    let vlm = client(&server.url());
    let err = vlm.chat(&trex_cog::ChatRequest::default()).unwrap_err();
    assert!(!err.to_string().contains(KEY), "{err}");
}

//! `bench --variant` (the paper's baselines written as plans) and `bench --vlm` (every trial
//! planned by the CoG), end to end through the binary with the bundled registry's plugins.

mod common;

use common::*;
use serde_json::Value;
use std::path::Path;
use trex_host::registry::Registry;
use trex_host::tasks::{self, Variant, VariantPlan};

fn registry() -> std::path::PathBuf {
    workspace().join("registry.d")
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every bundled task has every variant, and every variant plan validates against the
/// bundled registry on the task's rendered frame (tools, inputs, code that compiles and reads
/// only what its tools give), using only its toolkit's tools.
#[test]
fn every_bundled_variant_plan_validates_against_the_bundled_registry() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = Registry::load(&[registry()], &tmp.path().join("h.json")).unwrap();
    assert!(registry.problems.is_empty(), "{:?}", registry.problems);
    let (mut plans, mut inexpressible) = (0, 0);
    for name in tasks::names() {
        let task = tasks::load(name).unwrap();
        let frame = trex_host::pipeline::render_scene(&task.scene, Some(1)).unwrap();
        let instruction = task.scene.task.as_ref().unwrap().instruction.clone();
        for variant in Variant::ALL {
            let plan = match task.variant(variant) {
                Ok(VariantPlan::Plan(plan)) => plan,
                Ok(VariantPlan::CannotExpress(reason)) => {
                    assert!(reason.len() > 20, "{name} {}: {reason}", variant.name());
                    inexpressible += 1;
                    continue;
                }
                Err(e) => panic!("{name} {}: {e}", variant.name()),
            };
            let origin = format!("{name} {}", variant.name());
            let (checked, _) =
                trex_host::planner::check_plan(&registry, &plan, &origin, &frame, &instruction);
            checked.unwrap_or_else(|e| panic!("{e}"));
            if let Some(toolkit) = variant.toolkit() {
                for (_, choice) in plan.tool_uses() {
                    assert!(
                        toolkit.contains(&choice.tool.as_str()),
                        "{origin}: {choice:?}"
                    );
                }
            }
            plans += 1;
        }
    }
    assert!(
        plans >= 30 && inexpressible >= 1,
        "{plans} plans, {inexpressible} not"
    );
}

/// Every `plans/<task>.<variant>.json` is compiled in (listed in `host/src/tasks.rs`).
#[test]
fn every_variant_file_is_compiled_in() {
    let dir = workspace().join("host/tasks/plans");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        let Some((task, variant)) = name.strip_suffix(".json").and_then(|s| s.split_once('.'))
        else {
            continue;
        };
        let variant = Variant::parse(variant).unwrap_or_else(|e| panic!("{name}: {e}"));
        let task = tasks::load(task).unwrap_or_else(|e| panic!("{name}: {e}"));
        task.variant(variant)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        seen += 1;
    }
    assert_eq!(seen, tasks::names().len() * 2);
}

/// Two variants side by side: stack-blocks runs in both columns; points-only cannot express
/// hammer-button (which end is the head), which says so in its cell instead of a trial's
/// type error; the JSON carries a row per task and variant.
#[test]
fn bench_prints_variants_side_by_side_with_a_cannot_express_cell() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("bench.json");
    let run = trex_host(
        &registry(),
        &tmp.path().join("h.json"),
        &[
            "bench",
            "--variant",
            "adaptive,points-only",
            "--tasks",
            "stack-blocks,hammer-button",
            "--trials",
            "1",
            "--json",
            json.to_str().unwrap(),
        ],
    );
    let table = stdout(&run);
    assert!(run.status.success(), "{table}\n{}", stderr(&run));
    let header = table.lines().next().unwrap();
    assert!(
        header.contains("adaptive") && header.contains("points-only"),
        "{table}"
    );
    let hammer = table
        .lines()
        .find(|l| l.starts_with("hammer-button"))
        .unwrap();
    assert!(hammer.contains("cannot express [1]"), "{table}");
    assert!(
        table.contains("[1] hammer-button, points-only: cannot express: "),
        "{table}"
    );
    assert!(!table.contains("representation:"), "a type error: {table}");
    let stack = table
        .lines()
        .find(|l| l.starts_with("stack-blocks"))
        .unwrap();
    assert_eq!(stack.matches("1/1").count(), 2, "{table}");

    let value = read_json(&json);
    assert_eq!(
        value["variants"],
        serde_json::json!(["adaptive", "points-only"])
    );
    let rows = value["tasks"].as_array().unwrap();
    let row = |task: &str, variant: &str| {
        rows.iter()
            .find(|r| r["task"] == task && r["variant"] == variant)
            .unwrap_or_else(|| panic!("no row {task} {variant}: {value}"))
    };
    assert_eq!(row("stack-blocks", "adaptive")["successes"], 1);
    assert_eq!(row("stack-blocks", "points-only")["successes"], 1);
    assert_eq!(row("hammer-button", "adaptive")["trials"], 1);
    let cannot = row("hammer-button", "points-only");
    assert_eq!(cannot["trials"], 0);
    assert!(
        cannot["cannot_express"]
            .as_str()
            .is_some_and(|r| r.contains("hammer"))
    );
    // Three trials ran, each report saying which variant planned it.
    let reports = value["reports"].as_array().unwrap();
    assert_eq!(reports.len(), 3);
    assert_eq!(
        reports
            .iter()
            .filter(|r| r["variant"] == "points-only")
            .count(),
        1
    );
}

/// `bench --vlm`: each trial is planned by the CoG on its own rendered frame. The fake server
/// answers the stacking plan for the first trial and garbage for the second: one success, one
/// failure in the planning phase with the CoG's reason, and a transcript per trial.
#[test]
fn bench_with_the_vlm_plans_every_trial_and_counts_planning_failures() {
    use trex_cog::schema::SingleAnswer;
    use trex_cog::testing::{FakeVlm, Reply};
    let plan = trex_plan::Plan::from_file(&workspace().join("host/tasks/plans/stack-blocks.json"))
        .unwrap();
    let answer = serde_json::to_string(&SingleAnswer::from_plan(&plan)).unwrap();
    let server = FakeVlm::start(vec![
        Reply::content(&answer),
        Reply::content("I would rather not plan today."),
    ]);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let json = tmp.path().join("bench.json");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_trex-host"))
        .env_remove("TREX_VLM_URL")
        .env_remove("TREX_VLM_MODEL")
        .env("TREX_VLM_API_KEY", "sk-test")
        .arg("--plugins")
        .arg(registry())
        .arg("--history")
        .arg(tmp.path().join("h.json"))
        .args(["--vlm", &server.url(), "--model", "fake"])
        .args([
            "bench",
            "--tasks",
            "stack-blocks",
            "--trials",
            "2",
            "--seed",
            "7",
        ])
        .args(["--repairs", "0", "--out", out.to_str().unwrap()])
        .args(["--json", json.to_str().unwrap()])
        .output()
        .unwrap();
    let table = stdout(&run);
    assert!(run.status.success(), "{table}\n{}", stderr(&run));
    let received = server.received();
    assert_eq!(received.len(), 2, "one CoG call per trial in single mode");
    for request in &received {
        assert!(request.json().to_string().contains("image_url"));
    }
    let value = read_json(&json);
    let row = &value["tasks"][0];
    assert_eq!(row["variant"], "cog-single");
    assert_eq!(
        (row["successes"].as_u64(), row["trials"].as_u64()),
        (Some(1), Some(2))
    );
    let reports = value["reports"].as_array().unwrap();
    assert_eq!(reports[0]["success"], true, "{}", reports[0]);
    let failure = &reports[1]["failure"];
    assert_eq!(failure["phase"], "planning", "{}", reports[1]);
    assert!(
        failure["reason"]
            .as_str()
            .is_some_and(|r| r.contains("CoG")),
        "{failure}"
    );
    // The table counts it and says why, under the phase.
    assert!(
        table.contains("1/2") && table.contains("Planning: "),
        "{table}"
    );
    // Planning time includes the VLM: the successful trial's is at least its extraction and
    // solving, and the plan came from the VLM (its transcript is there).
    for trial in 0..2 {
        let transcript = out.join(format!("stack-blocks.cog-single-{trial}/transcript.json"));
        assert!(transcript.is_file(), "{}", transcript.display());
    }
    let times = &reports[0]["times"];
    assert!(
        times["planning_s"].as_f64().unwrap()
            >= times["extraction_s"].as_f64().unwrap() + times["solve_s"].as_f64().unwrap(),
        "{times}"
    );
}

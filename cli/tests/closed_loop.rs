//! The closed loop end to end, against the open loop on the same seeds: a moved target is
//! seen again, a block knocked out of the grip is grasped again, a stage's policy decides
//! from the state it sees, and a plan with policies is refused open loop.

mod common;

use common::*;
use serde_json::Value;
use std::fs;
use std::path::{Path, PathBuf};

fn registry() -> PathBuf {
    workspace().join("registry.d")
}

/// `demo` with `args`; its report.json.
fn demo(tmp: &Path, args: &[&str]) -> (std::process::Output, Value) {
    let out = tmp.join("out");
    let mut all = vec!["demo"];
    all.extend_from_slice(args);
    all.extend(["-o", out.to_str().unwrap()]);
    let run = trex_host(&registry(), &tmp.join("h.json"), &all);
    let text = fs::read_to_string(out.join("report.json"))
        .unwrap_or_else(|e| panic!("no report ({e}): {}\n{}", stdout(&run), stderr(&run)));
    (run, serde_json::from_str(&text).unwrap())
}

fn events(report: &Value) -> Vec<String> {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            format!(
                "{}: {}",
                e["stage"].as_str().unwrap(),
                e["what"].as_str().unwrap()
            )
        })
        .collect()
}

fn has(events: &[String], what: &str) -> bool {
    events.iter().any(|e| e.contains(what))
}

/// A bundled scene rewritten: its plan named by absolute path, `edit` applied to its text.
fn scene_file(tmp: &Path, task: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let dir = workspace().join("host/tasks");
    let text = fs::read_to_string(dir.join(format!("scenes/{task}.toml"))).unwrap();
    let plan = format!("../plans/{task}.json");
    assert!(text.contains(&plan), "{task} names another plan");
    let absolute = dir.join("plans").join(format!("{task}.json"));
    let text = edit(text.replace(&plan, absolute.to_str().unwrap()));
    let file = tmp.join(format!("{task}.toml"));
    fs::write(&file, text).unwrap();
    file
}

#[test]
fn a_target_moved_while_the_block_is_carried_is_seen_again_and_missed_open_loop() {
    // Seed 3's default disturbance moves the green block 77 mm when the carrying stage
    // starts.
    let tmp = tempfile::tempdir().unwrap();
    let (run, closed) = demo(tmp.path(), &["stack-blocks", "--seed", "3", "--disturb"]);
    let seen = events(&closed);
    assert!(run.status.success(), "{}\n{seen:#?}", stdout(&run));
    assert!(has(&seen, "disturbance: green block moved"), "{seen:#?}");
    assert_eq!(closed["success"], true);
    let figures = &closed["loop"];
    assert!(figures["ticks"].as_u64().unwrap() > 10, "{figures}");
    for key in ["tick_p50_s", "tick_p95_s", "extract_p95_s", "solve_p95_s"] {
        assert!(figures[key].as_f64().unwrap() > 0.0, "{key}: {figures}");
    }

    let tmp = tempfile::tempdir().unwrap();
    let (run, open) = demo(
        tmp.path(),
        &["stack-blocks", "--seed", "3", "--disturb", "--open-loop"],
    );
    assert_eq!(run.status.code(), Some(1), "{}", stdout(&run));
    assert_eq!(open["success"], false);
    assert!(has(&events(&open), "disturbance: green block moved"));
    assert_eq!(open["failure"]["phase"], "execution", "{}", open["failure"]);
    assert!(open.get("loop").is_none());
}

#[test]
fn a_block_knocked_out_of_the_grip_is_detected_and_grasped_again() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scene_file(tmp.path(), "stack-blocks", |text| {
        text + "\n[[disturbance]]\nstage = \"place red block on green block\"\nknock = true\n"
    });
    // A scene's own disturbances happen with --disturb (one per trial, drawn by the seed).
    let (run, report) = demo(
        tmp.path(),
        &[scene.to_str().unwrap(), "--seed", "1", "--disturb"],
    );
    let seen = events(&report);
    assert!(run.status.success(), "{}\n{seen:#?}", stdout(&run));
    assert!(has(&seen, "knocked out of the grip"), "{seen:#?}");
    let slip = seen
        .iter()
        .position(|e| e.contains("slip detected: red block") || e.contains("grasp not verified"))
        .unwrap_or_else(|| panic!("no slip detected: {seen:#?}"));
    assert!(
        seen[slip..]
            .iter()
            .any(|e| e.contains("recovering: back to stage 'grasp red block'")),
        "{seen:#?}"
    );
    assert_eq!(report["loop"]["recoveries"], 1);
    assert_eq!(report["success"], true);

    // With no retries left, the same slip ends the run, saying so.
    let tmp2 = tempfile::tempdir().unwrap();
    let scene = scene_file(tmp2.path(), "stack-blocks", |text| {
        text + "\n[[disturbance]]\nstage = \"place red block on green block\"\nknock = true\n"
    });
    let (run, report) = demo(
        tmp2.path(),
        &[
            scene.to_str().unwrap(),
            "--seed",
            "1",
            "--disturb",
            "--retries",
            "0",
        ],
    );
    assert_eq!(run.status.code(), Some(1));
    assert_eq!(report["failure"]["phase"], "execution");
    let reason = report["failure"]["reason"].as_str().unwrap();
    assert!(reason.contains("red block"), "{reason}");
}

#[test]
fn the_drawer_policy_opens_a_shut_drawer_and_leaves_an_open_one() {
    let start = |travels: &'static str| {
        move |text: String| {
            text.replace(
                "random = { joint_start = [0.0, 0.12] }",
                &format!("random = {{ joint_start = [{travels}] }}"),
            )
        }
    };
    let tmp = tempfile::tempdir().unwrap();
    // The start is drawn with the trial's randomisation: a seed makes one.
    let scene = scene_file(tmp.path(), "open-drawer-if-closed", start("0.0"));
    let (run, shut) = demo(tmp.path(), &[scene.to_str().unwrap(), "--seed", "1"]);
    let seen = events(&shut);
    assert!(run.status.success(), "{}\n{seen:#?}", stdout(&run));
    assert!(
        has(
            &seen,
            "check the drawer: policy: go_to(\"move in front of drawer handle\")"
        ),
        "{seen:#?}"
    );
    assert!(has(&seen, "grasped orange drawer"), "{seen:#?}");

    let tmp = tempfile::tempdir().unwrap();
    let scene = scene_file(tmp.path(), "open-drawer-if-closed", start("0.12"));
    let (run, open) = demo(tmp.path(), &[scene.to_str().unwrap(), "--seed", "1"]);
    let seen = events(&open);
    assert!(run.status.success(), "{}\n{seen:#?}", stdout(&run));
    assert!(
        has(&seen, "policy: finish(\"the drawer is open already"),
        "{seen:#?}"
    );
    assert!(
        has(&seen, "finished: the drawer is open already"),
        "{seen:#?}"
    );
    // Nothing moved: no stage was solved, nothing grasped.
    assert!(
        open["stages"].as_array().unwrap().is_empty(),
        "{}",
        open["stages"]
    );
    assert!(!has(&seen, "grasped"), "{seen:#?}");
}

/// Seed 6268 puts the drawer where the hand, 8 cm in front of the handle, hides its left
/// part from the camera when the grasp stage looks again: the orange that shows is centred
/// 28 mm off, and grasping there turned the pull 11° off the slide (`keep_facing` failed).
#[test]
fn a_handle_the_hand_partly_hides_keeps_where_it_was_seen_and_the_drawer_opens() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, report) = demo(tmp.path(), &["open-drawer", "--seed", "6268", "--no-anim"]);
    let seen = events(&report);
    assert!(run.status.success(), "{}\n{seen:#?}", stdout(&run));
    assert!(
        has(
            &seen,
            "grasp drawer handle: orange drawer partly hidden by the arm"
        ),
        "{seen:#?}"
    );
    // The first look, before the arm moves, extracts all three objects the plan names — the
    // pull's "orange handle" too, which no stage reads before the hand holds the handle — in
    // one call of their tool.
    let first = &report["extractions"][0];
    assert_eq!(first["tool"], "CenterPointExtractor", "{first}");
    assert_eq!(
        first["objects"],
        serde_json::json!(["orange drawer", "green cabinet", "orange handle"]),
        "{first}"
    );
}

#[test]
fn a_plan_with_policies_is_refused_open_loop_naming_the_stage() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, report) = demo(tmp.path(), &["open-drawer-if-closed", "--open-loop"]);
    assert_eq!(run.status.code(), Some(1), "{}", stdout(&run));
    assert_eq!(report["failure"]["phase"], "planning");
    let reason = report["failure"]["reason"].as_str().unwrap();
    assert!(
        reason.contains("'check the drawer' has a policy") && reason.contains("closed loop"),
        "{reason}"
    );
}

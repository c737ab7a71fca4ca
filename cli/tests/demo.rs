//! `demo`, `run` and `bench` end to end: the bundled registry's real plugins on rendered
//! scenes, the solver, the simulator and the task checks.

mod common;

use common::*;
use nalgebra::Point3;
use serde_json::Value;
use std::fs;
use std::path::Path;
use trex_sim::Scene;

fn registry() -> std::path::PathBuf {
    workspace().join("registry.d")
}

fn read_json(path: &Path) -> Value {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The yellow of the overlay's point markers within `radius` pixels of `(u, v)`.
fn marker_near(img: &image::RgbImage, at: (f64, f64), radius: i64) -> bool {
    colour_near(img, at, radius, [255, 230, 0])
}

/// A pixel of exactly `colour` within `radius` pixels of `(u, v)`.
fn colour_near(img: &image::RgbImage, (u, v): (f64, f64), radius: i64, colour: [u8; 3]) -> bool {
    (-radius..=radius).any(|dy| {
        (-radius..=radius).any(|dx| {
            let (x, y) = (u.round() as i64 + dx, v.round() as i64 + dy);
            x >= 0
                && y >= 0
                && img
                    .get_pixel_checked(x as u32, y as u32)
                    .is_some_and(|p| p.0 == colour)
        })
    })
}

/// What a GIF holds: its screen size, its frames, and how many of them change a pixel.
struct Film {
    width: u16,
    height: u16,
    frames: usize,
    changed_frames: usize,
}

fn read_gif(path: &Path) -> Film {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::Indexed);
    let file = fs::File::open(path).unwrap();
    let mut decoder = options.read_info(file).unwrap();
    let (width, height) = (decoder.width(), decoder.height());
    let (mut frames, mut changed_frames) = (0, 0);
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        frames += 1;
        let transparent = frame.transparent;
        if frame.buffer.iter().any(|&i| Some(i) != transparent) {
            changed_frames += 1;
        }
    }
    Film {
        width,
        height,
        frames,
        changed_frames,
    }
}

#[test]
fn the_demo_stacks_the_blocks_and_draws_what_it_extracted_where_the_blocks_are() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let run = trex_host(
        &registry(),
        &tmp.path().join("h.json"),
        &["demo", "stack-blocks", "-o", out.to_str().unwrap()],
    );
    assert!(run.status.success(), "{}\n{}", stdout(&run), stderr(&run));
    assert!(stdout(&run).contains("SUCCESS"), "{}", stdout(&run));
    for file in [
        "frame/rgb.png",
        "frame/depth.png",
        "frame/camera.json",
        "plan.json",
        "representations.json",
        "trajectory.json",
        "overlay.png",
        "final/rgb.png",
        "report.json",
        "animation.gif",
    ] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    assert!(
        stdout(&run).contains("animation.gif"),
        "the summary says where the film is: {}",
        stdout(&run)
    );
    let report = read_json(&out.join("report.json"));
    assert_eq!(report["success"], true);
    assert!(report["checks"].as_array().is_some_and(|c| !c.is_empty()));

    // The film: half the camera's size, ten stills a simulated second from the start of the
    // execution to the end of the settling, and most of them show something move.
    let film = read_gif(&out.join("animation.gif"));
    assert_eq!((film.width, film.height), (320, 240));
    let sim_s = report["times"]["execution_sim_s"].as_f64().unwrap();
    // (The simulated clock also counts the quarter second the scene settles before the
    // first picture, which is not filmed.)
    let frames = film.frames as f64;
    assert!(
        (sim_s * 10.0 - 5.0..=sim_s * 10.0 + 1.0).contains(&frames),
        "{frames} frames for {sim_s:.2} s simulated"
    );
    assert!(
        film.changed_frames * 2 > film.frames,
        "most frames change something: {} of {}",
        film.changed_frames,
        film.frames
    );

    // The overlay's markers sit on the blocks' top faces, as the camera sees them.
    let scene = Scene::load(&workspace().join("host/tasks/scenes/stack-blocks.toml")).unwrap();
    let camera = scene.camera.camera();
    let overlay = image::open(out.join("overlay.png")).unwrap().to_rgb8();
    // The planned TCP path is drawn in cyan, ending over the green block, where the red one
    // is put down.
    let cyan = overlay.pixels().filter(|p| p.0 == [0, 220, 255]).count();
    assert!(cyan > 200, "{cyan} pixels of the TCP path");
    let green = scene.object("green block").unwrap().pose.translation.vector;
    let above_green = camera
        .project(&Point3::from(
            green + nalgebra::Vector3::new(0.0, 0.0, 0.05),
        ))
        .unwrap();
    assert!(
        colour_near(&overlay, above_green, 25, [0, 220, 255]),
        "the path passes above the green block at {above_green:?}"
    );
    for name in ["red block", "green block"] {
        let o = scene.object(name).unwrap();
        let top = o.pose.translation.vector + nalgebra::Vector3::new(0.0, 0.0, 0.025);
        let pixel = camera.project(&Point3::from(top)).unwrap();
        assert!(
            marker_near(&overlay, pixel, 6),
            "no marker near {name} at {pixel:?}"
        );
    }
    // The centre points themselves, against the simulator's truth (never seen by the tools):
    // the top-face centres. Measured 3.0 mm (red) and 2.8 mm (green) on this seeded scene:
    // 4 mm leaves rounding room and still fails a centre that drifted (the toolkit's own
    // tolerance is 2 cm, far looser than what the demo achieves).
    // The closed loop perceives at every stage: an object's first sighting is before
    // anything moved it.
    let reps = read_json(&out.join("representations.json"));
    for name in ["red block", "green block"] {
        let truth = scene.object(name).unwrap().pose.translation.vector
            + nalgebra::Vector3::new(0.0, 0.0, 0.025);
        let first = reps
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["objects"].get(name).is_some())
            .unwrap_or_else(|| panic!("{name} was never perceived"));
        let p = &first["objects"][name]["points"][0];
        let got = nalgebra::Vector3::new(
            p[0].as_f64().unwrap(),
            p[1].as_f64().unwrap(),
            p[2].as_f64().unwrap(),
        );
        let error = (got - truth).norm();
        println!("{name}: centre point {:.1} mm from the truth", error * 1e3);
        assert!(
            error <= 0.004,
            "{name}: {:.1} mm from the truth",
            error * 1e3
        );
    }
    // ...and nowhere near the blue block, which the plan does not use.
    let blue = scene.object("blue block").unwrap().pose.translation.vector;
    let pixel = camera
        .project(&Point3::from(
            blue + nalgebra::Vector3::new(0.0, 0.0, 0.025),
        ))
        .unwrap();
    assert!(!marker_near(&overlay, pixel, 10));
}

#[test]
fn bench_runs_seeded_trials_and_prints_a_table_and_json() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("bench.json");
    let run = trex_host(
        &registry(),
        &tmp.path().join("h.json"),
        &[
            "bench",
            "--trials",
            "2",
            "--seed",
            "7",
            "--tasks",
            "stack-blocks",
            "--json",
            json.to_str().unwrap(),
        ],
    );
    assert!(run.status.success(), "{}", stderr(&run));
    let table = stdout(&run);
    assert!(
        table.contains("stack-blocks") && table.contains("total"),
        "{table}"
    );
    let value = read_json(&json);
    let task = &value["tasks"][0];
    assert_eq!(task["task"], "stack-blocks");
    assert_eq!(task["trials"], 2);
    // Randomised poses: the two trials saw different frames, so different extractions.
    let reports = value["reports"].as_array().unwrap();
    assert_eq!(reports.len(), 2);
    assert_ne!(reports[0]["seed"], reports[1]["seed"]);
    assert_eq!(task["successes"], 2, "{table}");
    // Closed loop by default: the tick figures are in the row.
    assert!(
        task["median_tick_p95_s"].as_f64().is_some_and(|t| t > 0.0),
        "{task}"
    );
    assert!(table.contains("tick p95 (ms)"), "{table}");
}

#[test]
fn run_dry_run_plans_on_a_real_frame_directory_and_executes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let frame = workspace().join("tests/fixtures/frames/blocks");
    let plan = workspace().join("host/tasks/plans/stack-blocks.json");
    let run = trex_host(
        &registry(),
        &tmp.path().join("h.json"),
        &[
            "run",
            "--frame",
            frame.to_str().unwrap(),
            "--plan",
            plan.to_str().unwrap(),
            "--backend",
            "dry-run",
            "-o",
            out.to_str().unwrap(),
        ],
    );
    assert!(run.status.success(), "{}\n{}", stdout(&run), stderr(&run));
    assert!(out.join("trajectory.json").is_file());
    assert!(!out.join("final").exists(), "a dry run executed something");
    let report = read_json(&out.join("report.json"));
    assert!(report["events"].as_array().is_some_and(Vec::is_empty));

    // Without --backend dry-run a frame has nowhere to execute: a clear refusal.
    let run = trex_host(
        &registry(),
        &tmp.path().join("h.json"),
        &[
            "run",
            "--frame",
            frame.to_str().unwrap(),
            "--plan",
            plan.to_str().unwrap(),
        ],
    );
    assert_eq!(run.status.code(), Some(2));
    assert!(stderr(&run).contains("dry-run"), "{}", stderr(&run));
}

#[test]
fn unknown_tasks_and_tools_are_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let run = trex_host(
        &registry(),
        &tmp.path().join("h.json"),
        &["demo", "fold-the-coat"],
    );
    assert_eq!(run.status.code(), Some(2));
    let err = stderr(&run);
    assert!(
        err.contains("fold-the-coat") && err.contains("stack-blocks"),
        "{err}"
    );
    let run = trex_host(
        &registry(),
        &tmp.path().join("h.json"),
        &["bench", "--trials", "1", "--fixed-tool", "NoSuchTool"],
    );
    assert_eq!(run.status.code(), Some(2));
    assert!(stderr(&run).contains("NoSuchTool"), "{}", stderr(&run));
}

/// `run --vlm`: the CoG plans on the rendered frame through an OpenAI-compatible server (a
/// fake one on loopback, answering with the four phases of the stacking plan), then the plan
/// is perceived, solved, executed and checked like the bundled one.
#[test]
fn run_plans_with_the_vlm_and_executes_in_the_simulator() {
    use trex_cog::schema::SingleAnswer;
    use trex_cog::testing::{FakeVlm, Reply};
    let plan = trex_plan::Plan::from_file(&workspace().join("host/tasks/plans/stack-blocks.json"))
        .unwrap();
    let answer = serde_json::to_string(&SingleAnswer::from_plan(&plan)).unwrap();
    let server = FakeVlm::start(vec![Reply::content(&answer)]);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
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
            "run",
            "--scene",
            "stack-blocks",
            "--no-anim",
            "-o",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}\n{}", stdout(&run), stderr(&run));
    assert!(
        !out.join("animation.gif").exists(),
        "--no-anim films nothing"
    );
    let received = server.received();
    assert_eq!(received.len(), 1, "one CoG call in single mode");
    // The VLM saw the rendered frame and the scene's instruction.
    let body = received[0].json().to_string();
    assert!(body.contains("image_url") && body.contains("put the red block on the green block"));
    assert!(out.join("transcript.json").is_file());
    assert_eq!(read_json(&out.join("report.json"))["success"], true);
}

/// A plan that names a tool the registry lacks used to be found out after the first stage's
/// extraction, in the report on stdout; now it is refused before any tool runs, on stderr,
/// naming the stage and the field.
#[test]
fn run_validates_the_plan_against_the_registry_before_extracting() {
    let mut plan =
        trex_plan::Plan::from_file(&workspace().join("host/tasks/plans/stack-blocks.json"))
            .unwrap();
    plan.stages[1].tools[0].tool = "CentrePointExtractor".into();
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("plan.json");
    std::fs::write(&file, serde_json::to_string(&plan).unwrap()).unwrap();
    let out = tmp.path().join("out");
    let history = tmp.path().join("h.json");
    let run = trex_host(
        &registry(),
        &history,
        &[
            "run",
            "--scene",
            "stack-blocks",
            "--plan",
            file.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(run.status.code(), Some(2), "{}", stdout(&run));
    let err = stderr(&run);
    assert!(
        err.contains("stages[1].tools[0]") && err.contains("CentrePointExtractor"),
        "{err}"
    );
    assert!(!stdout(&run).contains("extract"), "{}", stdout(&run));
    assert!(!history.exists(), "no tool ran, so no time was measured");
}

/// The hand reaching over a standing lid stays out of it: a touched object is an obstacle
/// until the stage's constraints make contact (`solver/src/contact.rs`), not only for the
/// arm but for the fingers. The simulator measures how deep the gripper goes into each
/// object from rapier's contacts (`report.json`'s `gripper_penetrations`). When the lid left
/// the collision scene for the whole stage, a finger went 4–5 mm into it while reaching
/// behind its upper edge, on every run; rapier's own contacts settle about 1 mm deep, so
/// 1 mm is "touched, not cut into".
#[test]
fn reaching_behind_the_lid_does_not_cut_into_it() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let run = trex_host(
        &registry(),
        &tmp.path().join("h.json"),
        &[
            "demo",
            "close-laptop",
            "--seed",
            "1",
            "--open-loop",
            "-o",
            out.to_str().unwrap(),
        ],
    );
    assert!(run.status.success(), "{}\n{}", stdout(&run), stderr(&run));
    let report = read_json(&out.join("report.json"));
    assert_eq!(report["success"], true, "{}", stdout(&run));
    let penetrations = report["gripper_penetrations"].as_array().unwrap();
    let reach = "reach behind the lid's upper edge";
    for p in penetrations {
        let depth = p["depth_m"].as_f64().unwrap();
        // Reaching touches nothing; no stage cuts into the table or the fixed laptop base.
        let must_not_touch =
            p["stage"] == reach || p["object"] == "table" || p["object"] == "blue laptop";
        assert!(
            !must_not_touch || depth <= 1e-3,
            "the gripper went {:.1} mm into {}: {p}",
            depth * 1e3,
            p["object"]
        );
    }
}

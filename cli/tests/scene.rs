//! `trex-host scene check`: a bundled scene is sound; a scene whose task is done before the
//! robot moves is named as such (exit 1); a scene that does not load is bad input (exit 2).

mod common;

use common::*;

fn scene_check(scene: &str) -> std::process::Output {
    let tmp = tempfile::tempdir().unwrap();
    trex_host(
        &workspace().join("registry.d"),
        &tmp.path().join("h.json"),
        &["scene", "check", scene],
    )
}

#[test]
fn a_bundled_scene_is_sound() {
    let out = scene_check("open-bottle");
    assert!(out.status.success(), "{}\n{}", stdout(&out), stderr(&out));
    let text = stdout(&out);
    assert!(
        text.contains("ok   untouched, 'red cap joint ≥ 0.03' fails (joint at 0.000 m)"),
        "{text}"
    );
    assert!(
        text.contains("ok   untouched, 'green bottle left where it was' passes"),
        "{text}"
    );
    assert!(
        text.contains("ok   at the goal, 'red cap joint ≥ 0.03' passes"),
        "{text}"
    );
    assert!(
        text.ends_with("open-bottle: the scene is sound\n"),
        "{text}"
    );
}

#[test]
fn a_task_done_before_it_starts_and_a_goal_that_fails_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("done.toml");
    // The red block starts on the green one; the goal lifts it 5 cm off.
    std::fs::write(
        &file,
        r#"
[[object]]
name = "red block"
color = [200, 30, 30]
position = [0.5, 0.0, 0.075]
shape = "box"
size = [0.05, 0.05, 0.05]

[[object]]
name = "green block"
color = [30, 160, 40]
position = [0.5, 0.0, 0.025]
shape = "box"
size = [0.05, 0.05, 0.05]
fixed = true

[[check]]
kind = "on_top"
object = "red block"
support = "green block"

[[goal]]
object = "red block"
position = [0.5, 0.0, 0.125]
"#,
    )
    .unwrap();
    let out = scene_check(file.to_str().unwrap());
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}\n{}",
        stdout(&out),
        stderr(&out)
    );
    let text = stdout(&out);
    assert!(
        text.contains("FAIL untouched, 'red block on top of green block' passes")
            && text.contains("the task would succeed without the robot"),
        "{text}"
    );
    assert!(
        text.contains("FAIL at the goal, 'red block on top of green block' fails (bottom +50.0 mm"),
        "{text}"
    );
    assert!(text.ends_with("done: 2 problem(s)\n"), "{text}");
}

#[test]
fn a_scene_that_does_not_load_is_bad_input_naming_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("bad.toml");
    std::fs::write(
        &file,
        "[[object]]\nname = \"red block\"\ncolor = [200, 30, 30]\nposition = [0.5, 0.0]\nshape = \"box\"\nsize = [0.05, 0.05, 0.05]\n",
    )
    .unwrap();
    let out = scene_check(file.to_str().unwrap());
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}\n{}",
        stdout(&out),
        stderr(&out)
    );
    let err = stderr(&out);
    assert!(
        err.contains("bad.toml") && err.contains("position"),
        "{err}"
    );
}

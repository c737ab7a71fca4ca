//! Every bundled scene: it loads, renders, and passes its audit (in view, its checks failing
//! on the untouched scene and passing on its hand-placed goal state); the audit finds each
//! mistake it looks for.

use std::path::{Path, PathBuf};
use std::time::Instant;
use trex_sim::audit::audit;
use trex_sim::render::render;
use trex_sim::{Scene, World};

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../host/tasks/scenes")
}

fn scenes() -> Vec<Scene> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(scenes_dir())
        .expect("scenes dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|f| Scene::load(f).unwrap_or_else(|e| panic!("{e}")))
        .collect()
}

fn far_tcp() -> nalgebra::Isometry3<f64> {
    nalgebra::Isometry3::translation(0.0, 0.0, 1.5)
}

/// What `trex-host scene check` says of every bundled scene: in view, its checks failing on
/// the untouched scene (guards passing) and passing on its hand-placed goal state.
#[test]
fn every_bundled_scene_passes_its_audit() {
    for scene in scenes() {
        let started = Instant::now();
        let audit = audit(&scene);
        println!("{}: audited in {:?}", scene.name, started.elapsed());
        let problems: Vec<&str> = audit.problems().map(|f| f.what.as_str()).collect();
        assert!(problems.is_empty(), "{}: {problems:#?}", scene.name);
        // Each check is judged twice (untouched, goal), each object's view once.
        assert!(
            audit.findings.len() >= 2 * scene.checks.len() + scene.objects.len(),
            "{}: {:#?}",
            scene.name,
            audit.findings
        );
    }
}

/// The audit finds what a scene author gets wrong: a check the untouched scene already
/// passes, a goal that does not pass, an object out of view, a guard alone.
#[test]
fn the_audit_names_each_mistake() {
    let scene = |objects: &str, checks: &str| {
        let text = format!(
            "{objects}\n{checks}\n[[goal]]\nobject = \"red block\"\nposition = [0.5, 0.0, 0.125]\n"
        );
        Scene::parse(Path::new("/tmp/audit.toml"), &text).unwrap_or_else(|e| panic!("{e}"))
    };
    let blocks = "[[object]]\nname = \"red block\"\ncolor = [200, 30, 30]\nposition = [0.5, 0.0, 0.075]\nshape = \"box\"\nsize = [0.05, 0.05, 0.05]\n\n\
                  [[object]]\nname = \"green block\"\ncolor = [30, 160, 40]\nposition = [0.5, 0.0, 0.025]\nshape = \"box\"\nsize = [0.05, 0.05, 0.05]\nfixed = true\n";
    let problems = |scene: &Scene| -> Vec<String> {
        audit(scene).problems().map(|f| f.what.clone()).collect()
    };
    // The red block starts on the green one: the task is done before it starts.
    let done = problems(&scene(
        blocks,
        "[[check]]\nkind = \"on_top\"\nobject = \"red block\"\nsupport = \"green block\"\n",
    ));
    assert!(
        done.iter().any(
            |p| p.contains("untouched, 'red block on top of green block' passes")
                && p.contains("would succeed without the robot")
        ),
        "{done:#?}"
    );
    // The goal puts the red block 5 cm above the green one's top: not resting on it.
    assert!(
        done.iter()
            .any(|p| p.starts_with("at the goal, 'red block on top of green block' fails")),
        "{done:#?}"
    );
    // An unmoved guard alone: nothing to do.
    let guard = problems(&scene(
        blocks,
        "[[check]]\nkind = \"unmoved\"\nobject = \"green block\"\n",
    ));
    assert!(
        guard
            .iter()
            .any(|p| p.contains("every check is an `unmoved` guard")),
        "{guard:#?}"
    );
    // An object behind the camera's back.
    let far = blocks.replace(
        "position = [0.5, 0.0, 0.075]",
        "position = [-3.0, 0.0, 0.075]",
    );
    let out = problems(&scene(
        &far,
        "[[check]]\nkind = \"on_top\"\nobject = \"red block\"\nsupport = \"green block\"\n",
    ));
    assert!(
        out.iter()
            .any(|p| p.starts_with("'red block' is out of view")
                || p.starts_with("'red block' is behind")),
        "{out:#?}"
    );
}

/// `unmoved` passes for an object left alone and fails for one that was moved, naming how
/// far.
#[test]
fn unmoved_measures_how_far_an_object_went() {
    let scene = Scene::load(&scenes_dir().join("stack-blocks.toml")).expect("stack-blocks");
    let check = scene
        .checks
        .iter()
        .find(|c| c.holds_untouched())
        .expect("stack-blocks guards its blue block");
    let mut world = World::new(&scene, &far_tcp());
    let first = world.snapshot();
    let blue = scene.object("blue block").expect("blue block").pose;
    let nudged = nalgebra::Translation3::new(0.015, 0.0, 0.0) * blue;
    assert!(world.teleport("blue block", &nudged));
    let verdict = check.judge(&[first.clone(), world.snapshot()]);
    assert!(verdict.passed, "{}", verdict.detail);
    assert!(
        verdict.detail.starts_with("moved 15.0 mm"),
        "{}",
        verdict.detail
    );
    let pushed = nalgebra::Translation3::new(0.0, 0.03, 0.0) * blue;
    assert!(world.teleport("blue block", &pushed));
    let verdict = check.judge(&[first, world.snapshot()]);
    assert!(!verdict.passed, "{}", verdict.detail);
    assert!(
        verdict.detail.starts_with("moved 30.0 mm"),
        "{}",
        verdict.detail
    );
}

#[test]
fn a_bad_scene_file_names_the_file_and_field() {
    let file = Path::new("/tmp/bad.toml");
    let err = Scene::parse(
        file,
        "[[object]]\nname = \"a\"\nposition = [0, 0, 0]\nshape = \"cube\"\n",
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("bad.toml") && err.contains("object[0] ('a').shape") && err.contains("cube"),
        "{err}"
    );
    let err = Scene::parse(file, "[[object]]\nname = \"a\"\nposition = [0, 0]\n")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.toml") && err.contains("position"),
        "{err}"
    );
    let err = Scene::parse(
        file,
        "[[check]]\nkind = \"on_top\"\nobject = \"x\"\nsupport = \"y\"\n",
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("check[0]") && err.contains("'x'"), "{err}");
    let err = Scene::parse(
        file,
        "[[object]]\nname = \"a\"\nposition = [nan, 0, 0]\nshape = \"sphere\"\nradius = 0.1\n",
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("object[0] ('a').position") && err.contains("finite"),
        "{err}"
    );
}

#[test]
fn a_mesh_object_is_rendered_and_simulated_and_a_flat_mesh_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // A 6 cm tetrahedron standing on the table.
    std::fs::write(
        dir.path().join("tetra.obj"),
        "v 0 0 0\nv 0.06 0 0\nv 0 0.06 0\nv 0 0 0.06\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("flat.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    let scene_text = |mesh: &str| {
        format!(
            "[[object]]\nname = \"orange tetra\"\ncolor = [240, 140, 20]\nposition = [0.5, 0, 0.001]\nshape = \"mesh\"\nmesh = \"{mesh}\"\n"
        )
    };
    let file = dir.path().join("scene.toml");
    let scene = Scene::parse(&file, &scene_text("tetra.obj")).unwrap();
    let mut world = World::new(&scene, &far_tcp());
    for _ in 0..240 {
        world.step(&far_tcp());
    }
    let z = world.snapshot().get("orange tetra").unwrap().aabb_min.z;
    assert!(
        z.abs() < 0.004,
        "the tetrahedron rests on the table: bottom at {z}"
    );
    let camera = scene.camera.camera();
    let frame = render(&camera, &scene.table, &world.drawables(false), None);
    let (u, v) = camera
        .project(&nalgebra::Point3::new(0.515, 0.015, 0.015))
        .unwrap();
    let i = 3 * (v as usize * 640 + u as usize);
    let px = &frame.rgb[i..i + 3];
    assert!(
        px[0] > px[2] + 60,
        "orange at the tetrahedron's pixel, got {px:?}"
    );

    let err = Scene::parse(&file, &scene_text("flat.obj"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("mesh") && err.contains("flat"), "{err}");
}

#[test]
fn scene_errors_keep_their_cause_and_say_whose_fault_they_are() {
    use std::error::Error;
    use trex_sim::SceneError;
    use trex_sim::obj::ObjError;

    let err = Scene::load(Path::new("/nonexistent/scene.toml")).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("/nonexistent/scene.toml: cannot read: "),
        "{err}"
    );
    assert!(
        !err.is_bad_input(),
        "an unreadable file is a runtime failure"
    );
    assert!(err.source().is_some_and(|e| e.is::<std::io::Error>()));

    let file = Path::new("/tmp/bad.toml");
    let err = Scene::parse(file, "[camera\n").unwrap_err();
    assert!(matches!(err, SceneError::Syntax { .. }), "{err:?}");
    assert!(err.is_bad_input());
    assert!(
        err.to_string().starts_with("/tmp/bad.toml: ") && !err.to_string().ends_with('\n'),
        "{err:?}"
    );
    assert!(err.source().is_some_and(|e| e.is::<toml::de::Error>()));

    let mesh = |name: &str| {
        format!(
            "[[object]]\nname = \"m\"\nposition = [0.5, 0, 0]\nshape = \"mesh\"\nmesh = \"{name}\"\n"
        )
    };
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("scene.toml");
    let err = Scene::parse(&file, &mesh("absent.obj")).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("object[0] ('m').mesh: cannot read ") && text.contains("absent.obj"),
        "{text}"
    );
    assert!(
        !err.is_bad_input(),
        "a mesh file that cannot be read is a runtime failure"
    );
    let obj = err.source().and_then(|e| e.downcast_ref::<ObjError>());
    assert!(matches!(obj, Some(ObjError::Read { .. })), "{err:?}");

    std::fs::write(dir.path().join("broken.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
    let err = Scene::parse(&file, &mesh("broken.obj")).unwrap_err();
    assert!(
        err.to_string()
            .ends_with("broken.obj: line 2: face index 2 out of range"),
        "{err}"
    );
    assert!(err.is_bad_input());
}

/// The drawer of `open-drawer-if-closed`, with its `random` replaced by `random`.
fn drawer_scene(random: &str) -> Result<Scene, trex_sim::SceneError> {
    let file = scenes_dir().join("open-drawer-if-closed.toml");
    let text = std::fs::read_to_string(&file).unwrap();
    let line = "random = { joint_start = [0.0, 0.12] }";
    assert!(text.contains(line), "the scene changed: update this test");
    Scene::parse(&file, &text.replace(line, random))
}

#[test]
fn a_joint_starts_where_its_scene_says_and_nowhere_outside_its_limits() {
    use trex_geometry::XorShift64;
    // One choice: every trial starts with the drawer 12 cm open, and the world reads it so.
    let scene = drawer_scene("random = { joint_start = [0.12] }").unwrap();
    let world = World::new(&scene.randomized(&mut XorShift64::new(7)), &far_tcp());
    let (_, travel) = world
        .snapshot()
        .get("orange drawer")
        .unwrap()
        .joint
        .unwrap();
    assert!((travel - 0.12).abs() < 1e-9, "travel {travel}");
    // Both choices come up over a few seeds, and nothing in between.
    let scene = drawer_scene("random = { joint_start = [0.0, 0.12] }").unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..16 {
        let world = World::new(&scene.randomized(&mut XorShift64::new(seed)), &far_tcp());
        let (_, travel) = world
            .snapshot()
            .get("orange drawer")
            .unwrap()
            .joint
            .unwrap();
        seen.insert((travel * 1000.0).round() as i64);
    }
    assert_eq!(seen.into_iter().collect::<Vec<_>>(), [0, 120]);
    // Outside the limits, empty, or on an object without a joint: errors naming the field.
    let err = drawer_scene("random = { joint_start = [0.2] }")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("('orange drawer').random.joint_start") && err.contains("outside"),
        "{err}"
    );
    let err = drawer_scene("random = { joint_start = [] }")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("random.joint_start") && err.contains("no travel"),
        "{err}"
    );
    let err = Scene::parse(
        Path::new("/tmp/s.toml"),
        "[[object]]\nname = \"a\"\nposition = [0.5, 0, 0.05]\nshape = \"sphere\"\nradius = 0.05\nrandom = { joint_start = [0.1] }\n",
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("random.joint_start") && err.contains("not on a joint"),
        "{err}"
    );
}

#[test]
fn a_disturbance_of_an_object_the_scene_does_not_have_is_refused_by_field() {
    let file = scenes_dir().join("stack-blocks.toml");
    let text = std::fs::read_to_string(&file).unwrap();
    let err = Scene::parse(
        &file,
        &format!("{text}\n[[disturbance]]\ntime_s = 1.0\nobject = \"purple block\"\noffset = [0.05, 0, 0]\n"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("stack-blocks.toml")
            && err.contains("disturbance[0]")
            && err.contains("purple block"),
        "{err}"
    );
    // The blue block is there, but an `unmoved` check guards it: moving it would fail the
    // task whatever the robot did.
    let err = Scene::parse(
        &file,
        &format!("{text}\n[[disturbance]]\ntime_s = 1.0\nobject = \"blue block\"\noffset = [0.05, 0, 0]\n"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("disturbance[0].object")
            && err.contains("no object a disturbance may move is called 'blue block'")
            && err.contains("red block, green block)"),
        "{err}"
    );
    let scene = Scene::load(&file).unwrap();
    assert!(scene.disturbable("red block") && !scene.disturbable("blue block"));
}

/// stack-blocks with `extra` small spheres added in a grid beside the blocks.
fn stack_blocks_with(extra: usize) -> Result<Scene, trex_sim::SceneError> {
    let file = scenes_dir().join("stack-blocks.toml");
    let mut text = std::fs::read_to_string(&file).expect("stack-blocks scene");
    for i in 0..extra {
        let (x, y) = (0.3 + 0.03 * (i % 10) as f64, -0.3 + 0.03 * (i / 10) as f64);
        text.push_str(&format!(
            "\n[[object]]\nname = \"pebble {i}\"\ncolor = [90, 90, 90]\nposition = [{x}, {y}, 0.01]\nshape = \"sphere\"\nradius = 0.01\n"
        ));
    }
    Scene::parse(&file, &text)
}

#[test]
fn a_scene_holds_at_most_max_objects_and_names_of_at_most_max_name_chars() {
    let own = stack_blocks_with(0).expect("stack-blocks").objects.len();
    let full = stack_blocks_with(trex_sim::scene::MAX_OBJECTS - own).expect("at the limit");
    assert_eq!(full.objects.len(), trex_sim::scene::MAX_OBJECTS);
    let err = stack_blocks_with(trex_sim::scene::MAX_OBJECTS - own + 1)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("stack-blocks.toml")
            && err.contains(&format!("{} objects", trex_sim::scene::MAX_OBJECTS + 1))
            && err.contains("at most 64"),
        "{err}"
    );

    let long = "x".repeat(10_000);
    let err = Scene::parse(
        Path::new("/tmp/long.toml"),
        &format!("[[object]]\nname = \"{long}\"\nposition = [0, 0, 0]\nshape = \"sphere\"\nradius = 0.1\n"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("object[0].name") && err.contains("10000 characters") && err.len() < 300,
        "{} bytes: {}",
        err.len(),
        &err[..err.len().min(300)]
    );
}

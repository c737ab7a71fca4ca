//! The physics the tasks rely on: a grasp holds only what is between the pads, a released
//! object settles, a prop on a joint moves along it (and only along it) when pulled.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::path::Path;
use trex_sim::Scene;
use trex_sim::world::{GraspOutcome, World};

/// A top-down TCP (approach axis = world −z) at `p`.
fn down_at(p: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Moves the gripper from `a` to `b` in `seconds`, stepping the physics.
fn glide(world: &mut World, a: &Isometry3<f64>, b: &Isometry3<f64>, seconds: f64) {
    let steps = (seconds / trex_sim::world::DT) as usize;
    for k in 1..=steps {
        let t = k as f64 / steps as f64;
        world.step(&a.lerp_slerp(b, t));
    }
}

fn hold(world: &mut World, at: &Isometry3<f64>, seconds: f64) {
    glide(world, at, at, seconds);
}

fn position(world: &World, name: &str) -> Vector3<f64> {
    world
        .snapshot()
        .get(name)
        .expect(name)
        .pose
        .translation
        .vector
}

const BLOCKS: &str = r#"
[[object]]
name = "red block"
color = [200, 30, 30]
position = [0.5, 0.0, 0.025]
shape = "box"
size = [0.05, 0.05, 0.05]

[[object]]
name = "big green box"
color = [30, 160, 40]
position = [0.5, 0.3, 0.05]
shape = "box"
size = [0.12, 0.12, 0.1]
"#;

#[test]
fn a_grasp_holds_what_is_between_the_pads_and_a_release_lets_it_settle() {
    let scene = Scene::parse(Path::new("blocks.toml"), BLOCKS).unwrap();
    let high = down_at([0.5, 0.0, 0.3]);
    let mut world = World::new(&scene, &high);
    hold(&mut world, &high, 0.2);

    // Closing in the air grasps nothing.
    assert_eq!(world.close_gripper(), GraspOutcome::Nothing);
    world.open_gripper();

    let at_block = down_at([0.5, 0.0, 0.045]);
    glide(&mut world, &high, &at_block, 1.0);
    match world.close_gripper() {
        GraspOutcome::Grasped { object, width } => {
            assert_eq!(object, "red block");
            assert!((width - 0.05).abs() < 0.004, "width {width}");
        }
        other => panic!("{other:?}"),
    }
    let lifted = down_at([0.5, 0.0, 0.145]);
    glide(&mut world, &at_block, &lifted, 1.0);
    let z = position(&world, "red block").z;
    assert!((z - 0.125).abs() < 0.01, "held block at z = {z}");

    assert_eq!(world.open_gripper().as_deref(), Some("red block"));
    hold(&mut world, &lifted, 1.5);
    let p = position(&world, "red block");
    assert!((p.z - 0.025).abs() < 0.004, "settled at z = {}", p.z);
    assert!(world.settled());

    // A box wider than the opening cannot be held.
    let above_big = down_at([0.5, 0.3, 0.09]);
    glide(&mut world, &lifted, &down_at([0.5, 0.3, 0.3]), 0.5);
    glide(&mut world, &down_at([0.5, 0.3, 0.3]), &above_big, 0.5);
    assert!(
        !matches!(world.close_gripper(), GraspOutcome::Grasped { .. }),
        "a 12 cm box was grasped by an 8.5 cm gripper"
    );
}

const DRAWER: &str = r#"
[[object]]
name = "brown cabinet"
color = [110, 65, 25]
position = [0.6, 0.0, 0.06]
fixed = true
[[object.part]]
shape = "box"
size = [0.2, 0.22, 0.01]
offset = [0, 0, 0.055]

[[object]]
name = "orange drawer"
color = [240, 140, 20]
position = [0.6, 0.0, 0.06]
mass = 0.3
[[object.part]]
shape = "box"
size = [0.18, 0.2, 0.01]
offset = [0, 0, -0.05]
[[object.part]]
shape = "box"
size = [0.02, 0.03, 0.03]
offset = [-0.11, 0, 0]
[object.joint]
type = "prismatic"
parent = "brown cabinet"
axis = [-1, 0, 0]
limits = [0, 0.15]
"#;

#[test]
fn a_drawer_slides_out_along_its_joint_when_pulled_and_stops_at_its_limit() {
    let scene = Scene::parse(Path::new("drawer.toml"), DRAWER).unwrap();
    let start = down_at([0.49, 0.0, 0.3]);
    let mut world = World::new(&scene, &start);
    hold(&mut world, &start, 0.3);
    let travel = |w: &World| w.snapshot().get("orange drawer").unwrap().joint.unwrap().1;
    assert!(
        travel(&world).abs() < 0.002,
        "the drawer moved by itself: {}",
        travel(&world)
    );

    // Handle centre at x = 0.49, z = 0.06; grasp it from above.
    let at_handle = down_at([0.49, 0.0, 0.07]);
    glide(&mut world, &start, &at_handle, 1.0);
    assert!(matches!(
        world.close_gripper(),
        GraspOutcome::Grasped { .. }
    ));
    // Pull 10 cm towards the robot, and a little sideways: the joint takes only the pull.
    let pulled = down_at([0.39, 0.03, 0.07]);
    glide(&mut world, &at_handle, &pulled, 2.0);
    hold(&mut world, &pulled, 0.3);
    let t = travel(&world);
    assert!((t - 0.10).abs() < 0.01, "travel {t}");
    let y = position(&world, "orange drawer").y;
    assert!(
        y.abs() < 0.003,
        "the drawer left its rail sideways: y = {y}"
    );

    // Pulling past the limit leaves it at the limit.
    let far = down_at([0.30, 0.0, 0.07]);
    glide(&mut world, &pulled, &far, 1.0);
    world.open_gripper();
    hold(&mut world, &far, 0.3);
    let t = travel(&world);
    assert!((t - 0.15).abs() < 0.01, "travel past the limit: {t}");
}

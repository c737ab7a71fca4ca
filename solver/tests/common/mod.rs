//! Reference problems shared by the integration tests and the bench: scenes (analytic shapes
//! on a table at z = 0, the robot base at the world origin), representations, plans, and
//! random collision-free start configurations.
#![allow(dead_code)]

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use trex_constraints::{Rep, Reps};
use trex_geometry::{SeededRng, SplitMix64};
use trex_plan::Plan;
use trex_robot::Robot;
use trex_solver::{BodyModel, CollisionWorld, Shape};

pub struct Problem {
    pub name: &'static str,
    pub plan: Plan,
    pub reps: Reps,
    pub world: CollisionWorld,
}

const BLOCK: f64 = 0.025; // half size of the 5 cm blocks

fn block_at(world: CollisionWorld, name: &str, pose: Isometry3<f64>) -> CollisionWorld {
    world.with_shape(
        Some(name),
        pose,
        Shape::Box {
            half_extents: [BLOCK; 3],
        },
    )
}

fn plan(json: &str) -> Plan {
    Plan::from_json_str("reference problem", json).expect("reference plans parse")
}

/// (1) Pick the red block, place it 5 cm above the green one (points).
pub fn pick_and_place() -> Problem {
    let red = Point3::new(0.45, -0.15, BLOCK);
    let green = Point3::new(0.40, 0.20, BLOCK);
    let mut reps = Reps::default();
    reps.insert("red block", Rep::points(vec![red]));
    reps.insert("green block", Rep::points(vec![green]));
    let world = CollisionWorld::empty().with_table(0.0);
    let world = block_at(world, "red block", Translation3::from(red.coords).into());
    let world = block_at(
        world,
        "green block",
        Translation3::from(green.coords).into(),
    );
    Problem {
        name: "pick and place (points)",
        plan: plan(
            r#"{"instruction": "put the red block on the green block", "stages": [
          {"name": "grasp red block",
           "constraints": [{"text": "the TCP is at the red block", "objects": ["red block"], "type": "subgoal", "fn": "at_red"}],
           "tools": [{"object": "red block", "tool": "CenterPointExtractor"}],
           "code": "fn at_red(ee, reps) { distance(ee.pos, reps[\"red block\"].point) }",
           "grasp": "red block"},
          {"name": "place on green block",
           "constraints": [{"text": "the red block is 5 cm above the green block", "objects": ["red block", "green block"], "type": "subgoal", "fn": "above_green"}],
           "tools": [{"object": "red block", "tool": "CenterPointExtractor"}, {"object": "green block", "tool": "CenterPointExtractor"}],
           "code": "fn above_green(ee, reps) { distance(reps[\"red block\"].point, reps[\"green block\"].point + vec3(0, 0, 0.05)) }",
           "release": true}]}"#,
        ),
        reps,
        world,
    }
}

/// (2) Place an object 12 cm beside another, with the other's orientation (poses).
pub fn same_orientation() -> Problem {
    let box_pose = Isometry3::from_parts(
        Translation3::new(0.50, -0.20, BLOCK),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
    );
    let reference = Isometry3::from_parts(
        Translation3::new(0.35, 0.15, BLOCK),
        UnitQuaternion::from_euler_angles(0.0, 0.0, -0.7),
    );
    let mut reps = Reps::default();
    reps.insert("box", Rep::Pose(box_pose));
    reps.insert("reference", Rep::Pose(reference));
    let world = CollisionWorld::empty().with_table(0.0);
    let world = block_at(world, "box", box_pose);
    let world = block_at(world, "reference", reference);
    Problem {
        name: "offset, same orientation (poses)",
        plan: plan(
            r#"{"instruction": "put the box 12 cm to the side of the reference, turned the same way", "stages": [
          {"name": "grasp box",
           "constraints": [{"text": "the TCP is at the box", "objects": ["box"], "type": "subgoal", "fn": "at_box"}],
           "tools": [{"object": "box", "tool": "PoseExtractor"}],
           "code": "fn at_box(ee, reps) { distance(ee.pos, reps[\"box\"].pose.pos) }",
           "grasp": "box"},
          {"name": "place beside reference",
           "constraints": [
             {"text": "the box is 12 cm along the reference's y axis", "objects": ["box", "reference"], "type": "subgoal", "fn": "beside"},
             {"text": "the box is turned like the reference", "objects": ["box", "reference"], "type": "subgoal", "fn": "aligned"}],
           "tools": [{"object": "box", "tool": "PoseExtractor"}, {"object": "reference", "tool": "PoseExtractor"}],
           "code": "fn beside(ee, reps) { let r = reps[\"reference\"].pose; distance(reps[\"box\"].pose.pos, r.pos + r.y * 0.12) }\nfn aligned(ee, reps) { let b = reps[\"box\"].pose; let r = reps[\"reference\"].pose; angle(b.x, r.x) + angle(b.z, r.z) }",
           "release": true}]}"#,
        ),
        reps,
        world,
    }
}

/// (3) Tilt a held cup so its axis is 60° from up with its lip 8 cm above another cup's lip
/// (vectors).
pub fn tilt_cup() -> Problem {
    let cup = (
        Point3::new(0.45, -0.20, 0.0),
        Point3::new(0.45, -0.20, 0.10),
    );
    let other = (Point3::new(0.40, 0.20, 0.0), Point3::new(0.40, 0.20, 0.10));
    let mut reps = Reps::default();
    reps.insert("cup", Rep::Vectors(vec![cup]));
    reps.insert("other cup", Rep::Vectors(vec![other]));
    let cylinder = Shape::Cylinder {
        radius: 0.035,
        half_length: 0.05,
    };
    let world = CollisionWorld::empty()
        .with_table(0.0)
        .with_shape(
            Some("cup"),
            Translation3::new(0.45, -0.20, 0.05).into(),
            cylinder.clone(),
        )
        .with_shape(
            Some("other cup"),
            Translation3::new(0.40, 0.20, 0.05).into(),
            cylinder,
        );
    Problem {
        name: "tilt cup over cup (vectors)",
        plan: plan(
            r#"{"instruction": "pour from the cup into the other cup", "stages": [
          {"name": "grasp cup",
           "constraints": [{"text": "the TCP is at the middle of the cup", "objects": ["cup"], "type": "subgoal", "fn": "at_cup"}],
           "tools": [{"object": "cup", "tool": "AxisExtractor"}],
           "code": "fn at_cup(ee, reps) { let c = reps[\"cup\"].vector; distance(ee.pos, (c.start + c.end) * 0.5) }",
           "grasp": "cup"},
          {"name": "tilt over other cup",
           "constraints": [
             {"text": "the cup's axis is 60 degrees from up", "objects": ["cup"], "type": "subgoal", "fn": "tilted"},
             {"text": "the cup's lip is 8 cm above the other cup's lip", "objects": ["cup", "other cup"], "type": "subgoal", "fn": "lip_over"}],
           "tools": [{"object": "cup", "tool": "AxisExtractor"}, {"object": "other cup", "tool": "AxisExtractor"}],
           "code": "fn tilted(ee, reps) { abs(angle(reps[\"cup\"].vector.dir, up()) - rad(60)) }\nfn lip_over(ee, reps) { distance(reps[\"cup\"].vector.end, reps[\"other cup\"].vector.end + vec3(0, 0, 0.08)) }"}]}"#,
        ),
        reps,
        world,
    }
}

pub const REACH_TARGET: [f64; 3] = [0.45, 0.25, 0.25];

/// (4) Reach a point; the box obstacle is placed per start, across the straight line.
pub fn reach_past_obstacle() -> Problem {
    let target = Point3::from(Vector3::from(REACH_TARGET));
    let mut reps = Reps::default();
    reps.insert("target", Rep::points(vec![target]));
    Problem {
        name: "reach past an obstacle",
        plan: plan(
            r#"{"instruction": "touch the target", "stages": [
          {"name": "reach target",
           "constraints": [{"text": "the TCP is at the target", "objects": ["target"], "type": "subgoal", "fn": "at_target"}],
           "tools": [{"object": "target", "tool": "CenterPointExtractor"}],
           "code": "fn at_target(ee, reps) { distance(ee.pos, reps[\"target\"].point) }"}]}"#,
        ),
        reps,
        world: CollisionWorld::empty().with_table(0.0),
    }
}

pub const OBSTACLE_HALF: [f64; 3] = [0.06, 0.06, 0.06];

/// The obstacle for a start TCP position: centred on the straight line to the target.
pub fn obstacle_for(start: &Point3<f64>) -> Isometry3<f64> {
    let target = Point3::from(Vector3::from(REACH_TARGET));
    Translation3::from(start.coords.lerp(&target.coords, 0.5)).into()
}

/// (5) A target 2 m from the base.
pub fn unreachable_target() -> Problem {
    let mut reps = Reps::default();
    reps.insert("far target", Rep::points(vec![Point3::new(2.0, 0.3, 0.3)]));
    Problem {
        name: "unreachable target",
        plan: plan(
            r#"{"instruction": "touch the far target", "stages": [
          {"name": "reach far target",
           "constraints": [{"text": "the TCP is at the far target", "objects": ["far target"], "type": "subgoal", "fn": "at_far"}],
           "tools": [{"object": "far target", "tool": "CenterPointExtractor"}],
           "code": "fn at_far(ee, reps) { distance(ee.pos, reps[\"far target\"].point) }"}]}"#,
        ),
        reps,
        world: CollisionWorld::empty().with_table(0.0),
    }
}

/// (6) A stage whose cost function never returns.
pub fn endless_loop() -> Problem {
    let mut reps = Reps::default();
    reps.insert("target", Rep::points(vec![Point3::new(0.4, 0.0, 0.3)]));
    Problem {
        name: "endless script",
        plan: plan(
            r#"{"instruction": "spin", "stages": [
          {"name": "spin forever",
           "constraints": [{"text": "never answers", "objects": ["target"], "type": "subgoal", "fn": "spin"}],
           "tools": [{"object": "target", "tool": "CenterPointExtractor"}],
           "code": "fn spin(ee, reps) { let x = 0; loop { x += 1; } x }"}]}"#,
        ),
        reps,
        world: CollisionWorld::empty().with_table(0.0),
    }
}

/// Random start configurations about home: within the limits, TCP well above the table, the
/// whole arm clear of the scene (the table and `world`'s shapes) and of itself.
pub fn random_starts(robot: &Robot, world: &CollisionWorld, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let body = BodyModel::new(robot);
    let scene = world.view(&[]);
    let home = robot.home();
    let spread = [1.2, 0.5, 0.5, 0.6, 0.6, 1.5];
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::with_capacity(n);
    let (mut frames, mut centres) = (Vec::new(), Vec::new());
    while out.len() < n {
        let q: Vec<f64> = home
            .iter()
            .zip(spread)
            .map(|(h, s)| h + rng.uniform(-s, s))
            .collect();
        if !robot.within_limits(&q) {
            continue;
        }
        let tcp = robot.fk(&q);
        if tcp.translation.z < 0.15 || tcp.translation.vector.xy().norm() < 0.25 {
            continue;
        }
        body.world_spheres(robot, &Isometry3::identity(), &q, &mut frames, &mut centres);
        let hand: f64 = body
            .hand
            .iter()
            .map(|ball| ball.distance(&tcp, |p| scene.signed_distance(p)))
            .fold(f64::INFINITY, f64::min);
        if body.self_distance(&centres).0 < 0.01
            || body.arm_scene_distance(&scene, &frames, &centres) < 0.03
            || hand < 0.03
        {
            continue;
        }
        out.push(q);
    }
    out
}

/// How many trials a test runs: all 100 when optimised, fewer in a debug build (the same
/// code, ~20× slower).
pub fn trials() -> usize {
    if cfg!(debug_assertions) { 10 } else { 100 }
}

/// The median (NaN for no values), for reporting.
pub fn median(values: &mut [f64]) -> f64 {
    trex_geometry::median(values).unwrap_or(f64::NAN)
}

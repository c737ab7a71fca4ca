//! The arm drawn from its URDF, and the self filter cutting exactly it out of the depth.
#![cfg(feature = "arm")]

use parry3d_f64::shape::SharedShape;
use trex_geometry::{Isometry3, Vector3};
use trex_render::arm::{self, LINK_COLOR, Shapes};
use trex_render::{Camera, Drawable, Extent, Look, Plane, render};
use trex_robot::Robot;

fn look() -> Look {
    Look {
        background: [0, 0, 0],
        light_towards: Vector3::new(0.3, 0.1, 1.0),
        two_sided: true,
        max_range_m: 6.0,
    }
}

fn table() -> Plane {
    Plane {
        height: 0.0,
        x: [-0.5, 1.2],
        y: [-0.8, 0.8],
        extent: Extent::Inside,
        color: [120, 100, 80],
    }
}

/// A block on the table, away from the arm.
fn block() -> Drawable {
    Drawable {
        shape: SharedShape::cuboid(0.025, 0.025, 0.025),
        pose: Isometry3::translation(0.55, -0.35, 0.025),
        color: [200, 30, 30],
    }
}

/// The arm reaching forward and down over the table, the hand 20 cm above it.
const REACHING: [f64; 6] = [0.3, -1.1, 1.6, -2.07, -std::f64::consts::FRAC_PI_2, 0.0];

#[test]
fn the_self_filter_removes_the_arm_and_nothing_the_scene_shows_without_it() {
    let robot = Robot::ur5e();
    let camera = Camera::d435i_like([1.4, 0.3, 0.9], [0.3, 0.0, 0.1]);
    let base = Isometry3::identity();
    let mut with_arm = vec![block()];
    with_arm.extend(arm::parts(
        &robot,
        &base,
        &REACHING,
        Shapes::All {
            gripper_opening_m: None,
        },
        0.0,
        LINK_COLOR,
    ));
    let bare = render(&camera, &[table()], &[block()], &look(), None);
    let mut seen = render(&camera, &[table()], &with_arm, &look(), None);
    let arm_pixels = (0..seen.depth.len())
        .filter(|&i| seen.depth[i] != bare.depth[i])
        .count();
    assert!(arm_pixels > 2000, "the arm covers {arm_pixels} pixels");

    let unfiltered = seen.clone();
    let mask = arm::self_filter(&mut seen, &robot, &base, &REACHING, None);
    // Every reading left is one the scene shows without the arm: no part of the arm is left.
    let left_of_arm = (0..seen.depth.len())
        .filter(|&i| seen.depth[i] != 0.0 && seen.depth[i] != bare.depth[i])
        .count();
    assert_eq!(left_of_arm, 0, "readings of the arm left after the filter");
    // What it removed beyond the arm is the inflation's reach (the table round the base):
    // a thin rim, not the scene.
    let beyond = (0..seen.depth.len())
        .filter(|&i| mask.mask[i] && unfiltered.depth[i] == bare.depth[i])
        .count();
    assert_eq!(
        mask.removed - beyond,
        arm_pixels,
        "every arm pixel removed once"
    );
    assert!(
        beyond <= arm_pixels / 20,
        "{beyond} pixels removed beyond the arm's {arm_pixels}"
    );
    // The block is untouched, and colour is kept where depth was cut.
    let block_pixels = (0..bare.depth.len())
        .filter(|&i| bare.rgb[3 * i] > 150 && bare.rgb[3 * i + 1] < 60)
        .collect::<Vec<_>>();
    assert!(block_pixels.len() > 100);
    assert!(block_pixels.iter().all(|&i| seen.depth[i] == bare.depth[i]));
    let removed_with_colour = (0..seen.depth.len())
        .filter(|&i| mask.mask[i] && seen.rgb[3 * i..3 * i + 3] != [0, 0, 0])
        .count();
    assert_eq!(removed_with_colour, mask.removed);
}

#[test]
fn the_fingers_are_left_out_for_a_caller_that_draws_them_itself() {
    let robot = Robot::ur5e();
    let base = Isometry3::identity();
    let open = Shapes::All {
        gripper_opening_m: None,
    };
    let all = arm::parts(&robot, &base, &REACHING, open, 0.0, LINK_COLOR);
    let chain = arm::parts(&robot, &base, &REACHING, Shapes::ChainOnly, 0.0, LINK_COLOR);
    let fingers = robot
        .collision()
        .iter()
        .filter(|c| c.frozen_joint.is_some())
        .count();
    assert_eq!(
        fingers, 2,
        "the bundled gripper has two fingers on prismatic joints"
    );
    assert_eq!(all.len(), chain.len() + fingers);
    // The parts sit where FK puts the links: the last chain part near the TCP.
    let tcp = robot.fk(&REACHING).translation.vector;
    let nearest = chain
        .iter()
        .map(|d| (d.pose.translation.vector - tcp).norm())
        .fold(f64::INFINITY, f64::min);
    assert!(nearest < 0.15, "nearest part {nearest} m from the TCP");
}

/// The hand closed on something 2 cm wide: its fingers drawn where they really are.
fn closed_hand_scene(robot: &Robot, base: &Isometry3<f64>, opening: f64) -> Vec<Drawable> {
    let closed = Shapes::All {
        gripper_opening_m: Some(opening),
    };
    let mut parts = vec![block()];
    parts.extend(arm::parts(robot, base, &REACHING, closed, 0.0, LINK_COLOR));
    parts
}

#[test]
fn the_self_filter_places_the_fingers_at_the_measured_opening() {
    let robot = Robot::ur5e();
    // Looking at the hand from close by, so the fingers cover many pixels.
    let tcp = robot.fk(&REACHING).translation.vector;
    let camera = Camera::d435i_like(
        [tcp.x + 0.35, tcp.y + 0.25, tcp.z + 0.1],
        [tcp.x, tcp.y, tcp.z],
    );
    let base = Isometry3::identity();
    let opening = 0.02;
    let seen = render(
        &camera,
        &[table()],
        &closed_hand_scene(&robot, &base, opening),
        &look(),
        None,
    );
    let left = |gripper_opening_m: Option<f64>| {
        let mut filtered = seen.clone();
        let mask = arm::self_filter(&mut filtered, &robot, &base, &REACHING, gripper_opening_m);
        let bare = render(&camera, &[table()], &[block()], &look(), None);
        let left = (0..filtered.depth.len())
            .filter(|&i| filtered.depth[i] != 0.0 && filtered.depth[i] != bare.depth[i])
            .count();
        (left, mask.removed)
    };
    let (left_measured, _) = left(Some(opening));
    assert_eq!(
        left_measured, 0,
        "finger readings left at the measured opening"
    );
    // Assumed fully open, the filter misses the closed fingers' inner halves: the failure
    // that put a drawer's pull inside its own fingers.
    let (left_open, _) = left(None);
    assert!(
        left_open > 100,
        "only {left_open} finger readings left with the fingers assumed open"
    );
}

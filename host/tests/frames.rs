//! A bag's frame with the arm in view is self-filtered at the arm's joints then: the
//! JointState nearest the frame (`trex_host::frames::load`); a bag without one, or with one
//! that cannot say where the arm was, is loaded as it is and says why.

use std::path::Path;
use trex_bag::write::{ImageCoding, write_bag_with_joints};
use trex_bag::{BagOptions, JointSample};
use trex_frame::{Frame, FrameLimits};
use trex_geometry::{Isometry3, Vector3};
use trex_host::frames::{SelfFilter, load};
use trex_render::arm::{self, LINK_COLOR, Shapes};
use trex_render::{Camera, Extent, Look, Plane, render};
use trex_robot::Robot;

/// The arm reaching forward and down over the table.
const REACHING: [f64; 6] = [0.3, -1.1, 1.6, -2.07, -std::f64::consts::FRAC_PI_2, 0.0];
const STAMP_NS: i64 = 1_700_000_000_000_000_000;
const MS: i64 = 1_000_000;

fn table() -> Plane {
    Plane {
        height: 0.0,
        x: [-0.5, 1.2],
        y: [-0.8, 0.8],
        extent: Extent::Inside,
        color: [120, 100, 80],
    }
}

fn look() -> Look {
    Look {
        background: [0, 0, 0],
        light_towards: Vector3::new(0.3, 0.1, 1.0),
        two_sided: true,
        max_range_m: 6.0,
    }
}

fn camera() -> Camera {
    Camera::d435i_like([1.4, 0.3, 0.9], [0.3, 0.0, 0.1])
}

/// The table alone, and the table with the arm at `REACHING` in front of it.
fn frames() -> (Frame, Frame) {
    let robot = Robot::ur5e();
    let parts = arm::parts(
        &robot,
        &Isometry3::identity(),
        &REACHING,
        Shapes::All {
            gripper_opening_m: None,
        },
        0.0,
        LINK_COLOR,
    );
    (
        render(&camera(), &[table()], &[], &look(), None),
        render(&camera(), &[table()], &parts, &look(), None),
    )
}

/// A UR driver's joint state: its own joint order, names with a `tf_prefix`.
fn joint_state(stamp_ns: i64, q: &[f64; 6]) -> JointSample {
    let order = [2, 1, 0, 3, 4, 5];
    let urdf = Robot::ur5e().joint_names().to_vec();
    JointSample {
        stamp_ns,
        names: order.iter().map(|&k| format!("ur_{}", urdf[k])).collect(),
        positions: order.iter().map(|&k| q[k]).collect(),
    }
}

fn bag(dir: &Path, name: &str, frame: &Frame, joints: &[JointSample]) -> std::path::PathBuf {
    let path = dir.join(name);
    write_bag_with_joints(
        &path,
        &[(frame.clone(), STAMP_NS)],
        ImageCoding::Raw,
        joints,
    )
    .unwrap();
    path
}

fn load_default(path: &Path) -> trex_host::frames::Loaded {
    load(
        path,
        &BagOptions::default(),
        &FrameLimits::default(),
        &Robot::ur5e(),
    )
    .unwrap()
}

/// Readings that differ from the bare table's by more than the bag's millimetre steps.
fn arm_readings(frame: &Frame, bare: &Frame) -> usize {
    (0..frame.depth.len())
        .filter(|&i| frame.depth[i] != 0.0 && (frame.depth[i] - bare.depth[i]).abs() > 0.002)
        .count()
}

/// The table alone and the table with the arm, each as a bag without joint states gives it
/// back (depth in millimetres).
fn frames_through_bags(dir: &Path) -> (Frame, Frame) {
    let (bare, seen) = frames();
    let bare = load_default(&bag(dir, "bare.mcap", &bare, &[]));
    let seen = load_default(&bag(dir, "seen.mcap", &seen, &[]));
    assert_eq!(bare.filter, SelfFilter::NoJoints);
    assert_eq!(seen.filter, SelfFilter::NoJoints);
    (bare.frame, seen.frame)
}

#[test]
fn the_arm_is_cut_out_at_the_joint_state_nearest_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let (bare, seen) = frames_through_bags(dir.path());
    let in_view = arm_readings(&seen, &bare);
    assert!(in_view > 2000, "the arm covers {in_view} readings");
    // Joint states every 10 ms; the one 3 ms from the frame is where the arm was, the others
    // have the arm turned 0.6 rad about its base, so a wrong pick would leave it in the depth.
    let mut elsewhere = REACHING;
    elsewhere[0] += 0.6;
    let joints: Vec<JointSample> = (-5..=5)
        .map(|k| {
            let t = STAMP_NS + 3 * MS + 10 * MS * k;
            joint_state(t, if k == 0 { &REACHING } else { &elsewhere })
        })
        .collect();
    let loaded = load_default(&bag(dir.path(), "arm.mcap", &seen, &joints));
    match &loaded.filter {
        SelfFilter::Filtered {
            topic,
            removed,
            gap_s,
        } => {
            assert_eq!(topic, "/joint_states");
            assert!(*removed >= in_view, "{removed} removed of {in_view}");
            assert!((gap_s - 0.003).abs() < 1e-9, "{gap_s}");
        }
        other => panic!("not filtered: {other}"),
    }
    assert_eq!(
        arm_readings(&loaded.frame, &bare),
        0,
        "readings of the arm left after the filter"
    );
    // The table beyond the arm's reach is left alone.
    let table_left = (0..bare.depth.len())
        .filter(|&i| bare.depth[i] != 0.0 && loaded.frame.depth[i] != 0.0)
        .count();
    let table = bare.depth.iter().filter(|&&d| d != 0.0).count();
    assert!(
        table_left as f64 > 0.7 * table.saturating_sub(in_view) as f64,
        "{table_left} of {table} table readings left"
    );
}

#[test]
fn a_bag_without_usable_joints_is_loaded_as_it_is_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let (bare, seen) = frames_through_bags(dir.path());
    let in_view = arm_readings(&seen, &bare);
    assert!(in_view > 2000, "the arm covers {in_view} readings");

    let late = load_default(&bag(
        dir.path(),
        "late.mcap",
        &seen,
        &[joint_state(STAMP_NS + 200 * MS, &REACHING)],
    ));
    let SelfFilter::Skipped(why) = &late.filter else {
        panic!("{}", late.filter);
    };
    assert!(why.contains("200 ms from it"), "{why}");
    assert_eq!(arm_readings(&late.frame, &bare), in_view);

    // A world that is not the robot's base: where the arm stands in it is not known.
    let on_time = bag(
        dir.path(),
        "on_time.mcap",
        &seen,
        &[joint_state(STAMP_NS, &REACHING)],
    );
    let camera_world = BagOptions {
        base_frame: trex_bag::write::OPTICAL_FRAME.into(),
        ..BagOptions::default()
    };
    let elsewhere = load(
        &on_time,
        &camera_world,
        &FrameLimits::default(),
        &Robot::ur5e(),
    )
    .unwrap();
    let SelfFilter::Skipped(why) = &elsewhere.filter else {
        panic!("{}", elsewhere.filter);
    };
    assert!(why.contains("not the robot's base base_link"), "{why}");
    // The same bag in the robot's base is filtered.
    assert!(matches!(
        load_default(&on_time).filter,
        SelfFilter::Filtered { .. }
    ));

    let mut short = joint_state(STAMP_NS, &REACHING);
    let wrist = short
        .names
        .iter()
        .position(|n| n.ends_with("wrist_3_joint"))
        .unwrap();
    short.names.remove(wrist);
    short.positions.remove(wrist);
    let short = load_default(&bag(dir.path(), "short.mcap", &seen, &[short]));
    let SelfFilter::Skipped(why) = &short.filter else {
        panic!("{}", short.filter);
    };
    assert!(why.contains("has no single wrist_3_joint"), "{why}");

    // A topic asked for that the bag does not have is an error listing the topics it has.
    let options = BagOptions {
        joint_topic: Some("/arm/joint_states".into()),
        ..BagOptions::default()
    };
    let error = load(
        &dir.path().join("seen.mcap"),
        &options,
        &FrameLimits::default(),
        &Robot::ur5e(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        error.contains("--joint-topic /arm/joint_states")
            && error.contains("/camera/color/camera_info"),
        "{error}"
    );
}

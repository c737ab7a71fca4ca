//! Broken URDFs give errors that say what is wrong and where.

use std::path::Path;

use trex_robot::{Robot, RobotError, UR5E_URDF};

/// A two-joint chain a → b → c, with `extra` spliced in before `</robot>`.
fn urdf(extra: &str) -> String {
    format!(
        r#"<robot name="t">
  <link name="a"/><link name="b"/><link name="c"/>
  <joint name="ab" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="bc" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.5" effort="1" velocity="0.2"/></joint>
  {extra}
</robot>"#
    )
}

fn error(xml: &str, base: &str, tip: &str) -> String {
    let err = Robot::from_urdf_str(xml, base, tip).expect_err("should fail");
    let message = err.to_string();
    println!("{message}");
    message
}

#[test]
fn the_small_chain_loads() {
    let r = Robot::from_urdf_str(&urdf(""), "a", "c").unwrap();
    assert_eq!(r.dof(), 2);
    assert_eq!(r.joint_limits(), [(-1.0, 1.0), (0.0, 0.5)]);
    assert_eq!(r.max_joint_speed(), [1.0, 0.2]);
    assert_eq!(r.home(), vec![0.0, 0.0]);
    let t = r.fk(&[std::f64::consts::FRAC_PI_2, 0.3]);
    // The prismatic joint moves along b's x, which the revolute joint turned onto a's y.
    assert!((t.translation.vector - trex_robot::Vector3::new(0.0, 0.3, 0.0)).norm() < 1e-12);
}

#[test]
fn missing_link_is_named_with_the_links_there_are() {
    let m = error(&urdf(""), "a", "gripper");
    assert!(m.contains("link `gripper` is not in the URDF"), "{m}");
    assert!(m.contains("a, b, c"), "{m}");
    let m = error(&urdf(""), "world", "c");
    assert!(m.contains("`world`"), "{m}");
}

#[test]
fn broken_chain_says_where_the_walk_up_ended() {
    let xml = urdf(r#"<link name="d"/>"#);
    let m = error(&xml, "d", "c");
    assert!(m.contains("no chain from `d` to `c`"), "{m}");
    assert!(m.contains("c ← b ← a (a root)"), "{m}");
    // Reversed base and tip is broken too.
    assert!(error(&urdf(""), "c", "a").contains("no chain from `c` to `a`"));
}

#[test]
fn bad_xml_is_a_parse_error() {
    let m = error("<robot name='x'><link name='a'>", "a", "b");
    assert!(m.starts_with("invalid URDF:"), "{m}");
    let m = error("not xml at all", "a", "b");
    assert!(m.starts_with("invalid URDF:"), "{m}");
    let m = error(
        &urdf(r#"<joint name="bad" type="revolute"><parent link="c"/></joint>"#),
        "a",
        "c",
    );
    assert!(m.starts_with("invalid URDF:"), "{m}");
}

#[test]
fn joints_naming_missing_links_are_named() {
    let xml = urdf(r#"<joint name="cd" type="fixed"><parent link="c"/><child link="d"/></joint>"#);
    let m = error(&xml, "a", "c");
    assert!(m.contains("joint `cd` names child link `d`"), "{m}");
}

#[test]
fn a_link_with_two_parents_is_not_a_tree() {
    let xml = urdf(r#"<joint name="ac" type="fixed"><parent link="a"/><child link="c"/></joint>"#);
    let m = error(&xml, "a", "c");
    assert!(
        m.contains("link `c` is the child of two joints, `bc` and `ac`"),
        "{m}"
    );
}

#[test]
fn a_cycle_is_reported() {
    // c → a closes the loop a → b → c → a, even though the walk from c up to a never sees it.
    let xml = urdf(r#"<joint name="ca" type="fixed"><parent link="c"/><child link="a"/></joint>"#);
    let m = error(&xml, "a", "c");
    assert!(
        m.contains("the joints form a cycle through link `a`"),
        "{m}"
    );
}

#[test]
fn unsupported_and_broken_joints_are_named() {
    let floating = urdf(
        r#"<link name="d"/><joint name="cd" type="floating"><parent link="c"/><child link="d"/></joint>"#,
    );
    let m = error(&floating, "a", "d");
    assert!(m.contains("joint `cd` is floating"), "{m}");

    let no_limit = urdf(
        r#"<link name="d"/><joint name="cd" type="revolute"><parent link="c"/><child link="d"/><axis xyz="0 0 1"/></joint>"#,
    );
    let m = error(&no_limit, "a", "d");
    assert!(
        m.contains("joint `cd`: position limits [0, 0] leave no range"),
        "{m}"
    );

    let no_speed = urdf(
        r#"<link name="d"/><joint name="cd" type="continuous"><parent link="c"/><child link="d"/><axis xyz="0 0 1"/></joint>"#,
    );
    let m = error(&no_speed, "a", "d");
    assert!(
        m.contains("joint `cd`: velocity limit 0 must be positive"),
        "{m}"
    );

    let zero_axis = urdf(
        r#"<link name="d"/><joint name="cd" type="revolute"><parent link="c"/><child link="d"/><axis xyz="0 0 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#,
    );
    let m = error(&zero_axis, "a", "d");
    assert!(
        m.contains("joint `cd`: axis [0 0 0] has no direction"),
        "{m}"
    );
}

#[test]
fn a_chain_of_fixed_joints_has_nothing_to_move() {
    let xml = urdf(
        r#"<link name="d"/><joint name="cd" type="fixed"><parent link="c"/><child link="d"/></joint>"#,
    );
    let m = error(&xml, "c", "d");
    assert!(
        m.contains("the chain from `c` to `d` has no moving joints"),
        "{m}"
    );
}

#[test]
fn duplicate_names_are_rejected() {
    let m = error(&urdf(r#"<link name="b"/>"#), "a", "c");
    assert!(m.contains("two links named `b`"), "{m}");
    let dup = urdf(
        r#"<link name="d"/><joint name="ab" type="fixed"><parent link="c"/><child link="d"/></joint>"#,
    );
    assert!(error(&dup, "a", "c").contains("two joints named `ab`"));
}

#[test]
fn mesh_collisions_are_skipped_and_listed() {
    let xml = urdf("").replace(
        r#"<link name="b"/>"#,
        r#"<link name="b"><collision><geometry><mesh filename="package://x/b.stl"/></geometry></collision>
           <collision><geometry><sphere radius="0.1"/></geometry></collision></link>"#,
    );
    let r = Robot::from_urdf_str(&xml, "a", "c").unwrap();
    assert_eq!(r.mesh_collisions_ignored(), ["b"]);
    assert_eq!(r.collision().len(), 1);
    assert_eq!(r.collision()[0].chain_index, 1);
}

#[test]
fn file_errors_name_the_file() {
    let missing = Path::new("/nonexistent/robot.urdf");
    let err = Robot::from_urdf_file(missing, "a", "b").unwrap_err();
    assert!(matches!(err, RobotError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/robot.urdf"), "{err}");
    // An unreadable file is a runtime failure, and the io error is kept for the caller.
    assert!(!err.is_bad_input());
    let io = std::error::Error::source(&err).and_then(|e| e.downcast_ref::<std::io::Error>());
    assert_eq!(io.map(|e| e.kind()), Some(std::io::ErrorKind::NotFound));

    let dir = std::env::temp_dir().join(format!("trex-robot-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("chain.urdf");
    std::fs::write(&path, urdf("")).unwrap();
    let err = Robot::from_urdf_file(&path, "a", "nope").unwrap_err();
    let m = err.to_string();
    println!("{m}");
    assert!(
        m.starts_with(&format!("URDF file {}: link `nope`", path.display())),
        "{m}"
    );
    assert!(
        err.is_bad_input(),
        "a chain the file does not have is the input's fault"
    );
    assert_eq!(Robot::from_urdf_file(&path, "a", "c").unwrap().dof(), 2);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_bundled_file_on_disk_is_the_compiled_in_one() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/ur5e.urdf");
    let on_disk = std::fs::read_to_string(&path).unwrap();
    assert_eq!(on_disk, UR5E_URDF);
    let r = Robot::from_urdf_file(&path, "base_link", "tcp").unwrap();
    assert_eq!(r.dof(), 6);
}

#[test]
fn malformed_xml_keeps_the_parser_error_as_its_source() {
    let err = Robot::from_urdf_str("<robot name=\"t\"><link", "a", "b").unwrap_err();
    assert!(matches!(err, RobotError::Parse { .. }), "{err:?}");
    assert!(err.is_bad_input());
    let source = std::error::Error::source(&err).expect("the urdf-rs error");
    assert!(
        err.to_string().starts_with("invalid URDF: ")
            && err.to_string().ends_with(&source.to_string()),
        "{err}"
    );
}

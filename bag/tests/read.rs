//! trex-bag against bags written by the official Python MCAP writer for ROS 2 (`mcap` +
//! `mcap-ros2-support`): the committed fixtures `tests/fixtures/*.mcap`, made by
//! `tests/write_bag.py`, and (with `TREX_BAG_PYTHON` naming a Python that has those packages,
//! as `.ci/run` sets it) bags that script writes afresh. The images' pixel values are the
//! script's: colour (4u, 5v, 100), depth 500 + u + 10v mm with no reading at (0, 0).

use nalgebra::{Point3, Vector3};
use std::path::{Path, PathBuf};
use trex_bag::{Bag, BagCamera, BagError, BagOptions, load_frame};
use trex_cell::{Camera, CameraError};
use trex_frame::{Frame, FrameLimits};

const W: u32 = 64;
const H: u32 = 48;
const T0_NS: i64 = 1_700_000_000_000_000_000;
const MS: i64 = 1_000_000;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn open(path: &Path, options: &BagOptions) -> Result<Bag, BagError> {
    Bag::open(path, options, &FrameLimits::default())
}

fn open_default(path: &Path) -> Bag {
    open(path, &BagOptions::default()).unwrap()
}

fn rgb_at(frame: &Frame, u: u32, v: u32) -> [u8; 3] {
    let i = ((v * frame.width + u) * 3) as usize;
    [frame.rgb[i], frame.rgb[i + 1], frame.rgb[i + 2]]
}

fn depth_mm(u: u32, v: u32) -> f32 {
    if (u, v) == (0, 0) {
        0.0
    } else {
        500.0 + u as f32 + 10.0 * v as f32
    }
}

/// Pixels, intrinsics and the pose every fixture frame has. `exact_color`: lossless colour.
fn check_frame(frame: &Frame, exact_color: bool) {
    assert_eq!((frame.width, frame.height), (W, H));
    assert_eq!(frame.rgb.len(), (W * H * 3) as usize);
    assert_eq!(frame.depth.len(), (W * H) as usize);
    let mut worst = 0u8;
    for v in 0..H {
        for u in 0..W {
            let want = [(4 * u) as u8, (5 * v) as u8, 100];
            let got = rgb_at(frame, u, v);
            for c in 0..3 {
                worst = worst.max(want[c].abs_diff(got[c]));
            }
            let d = frame.depth[(v * W + u) as usize];
            assert!(
                (d - depth_mm(u, v) / 1000.0).abs() < 1e-6,
                "depth at ({u}, {v}) is {d} m"
            );
        }
    }
    if exact_color {
        assert_eq!(worst, 0, "colour differs by {worst}");
    } else {
        // JPEG at quality 95 of a smooth gradient.
        assert!(worst <= 16, "colour differs by {worst}");
    }
    let k = frame.intrinsics;
    assert_eq!((k.fx, k.fy, k.cx, k.cy), (60.0, 61.0, 31.5, 23.5));
    assert_eq!(frame.depth_scale, 0.001);
    // base_link → camera_link: (0.5, 0, 1), 90° about y (looking down); camera_link → the
    // optical frame: 1.5 cm along y, then ROS's body → optical rotation.
    let pose = frame.world_from_camera;
    let at = pose * Point3::origin();
    assert!((at - Point3::new(0.5, 0.015, 1.0)).norm() < 1e-9, "{at}");
    let forward = pose * Vector3::z();
    assert!(
        (forward - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9,
        "{forward}"
    );
    let right = pose * Vector3::x();
    assert!(
        (right - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9,
        "{right}"
    );
}

fn check_raw_bag(path: &Path) {
    let bag = open_default(path);
    assert_eq!(
        bag.chosen_topics(),
        [
            "/camera/color/image_raw",
            "/camera/aligned_depth_to_color/image_raw",
            "/camera/color/camera_info"
        ]
    );
    // Three pairs; the fourth colour image has no depth within 20 ms.
    assert_eq!(bag.len(), 3);
    let stamps = bag.stamps();
    for (i, s) in stamps.iter().enumerate() {
        let colour = T0_NS + 100 * MS * (i as i64 + 1);
        assert_eq!((s.color_ns, s.depth_ns), (colour, colour + 2 * MS));
    }
    assert_eq!(bag.time_s(2), Some(0.2));
    for i in 0..3 {
        check_frame(&bag.frame(i).unwrap(), true);
    }
    // The arm's joints at each frame: /joint_states every 10 ms, joint k (URDF order) at
    // t ms is 0.001 t + k, the names prefixed and in the driver's order.
    assert_eq!(bag.joint_topic(), Some("/joint_states"));
    let urdf: Vec<String> = [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    ]
    .map(String::from)
    .to_vec();
    for i in 0..3 {
        let (sample, gap) = bag.joints(i).unwrap();
        let t_ms = 100.0 * (i as f64 + 1.0);
        // Nearest the depth image (2 ms after its colour, what the self filter edits): the
        // joint state at the colour stamp, 2 ms before it.
        assert_eq!(sample.stamp_ns, T0_NS + 100 * MS * (i as i64 + 1));
        assert!((gap - 0.002).abs() < 1e-12, "{gap}");
        let q = sample.positions_of(&urdf).unwrap();
        for (k, q) in q.iter().enumerate() {
            assert!((q - (0.001 * t_ms + k as f64)).abs() < 1e-12, "{q:?}");
        }
    }
    let mut other = urdf.clone();
    other.push("gripper_joint".into());
    let (sample, _) = bag.joints(0).unwrap();
    assert_eq!(
        sample.positions_of(&other),
        Err(vec!["gripper_joint".to_string()])
    );
    // Two arms' joints under two prefixes say nothing of which is meant.
    let two = trex_bag::JointSample {
        stamp_ns: 0,
        names: vec!["left_elbow_joint".into(), "right_elbow_joint".into()],
        positions: vec![0.1, 0.2],
    };
    assert_eq!(
        two.positions_of(&["elbow_joint".to_string()]),
        Err(vec!["elbow_joint".to_string()])
    );
    assert_eq!(
        two.positions_of(&["left_elbow_joint".to_string()]),
        Ok(vec![0.1])
    );
}

#[test]
fn raw_rgb8_and_16uc1_with_a_tf_static_chain() {
    check_raw_bag(&fixture("raw.mcap"));
}

#[test]
fn compressed_png_colour_and_16_bit_png_depth_with_dynamic_tf() {
    let bag = open_default(&fixture("compressed.mcap"));
    assert_eq!(
        bag.chosen_topics(),
        [
            "/camera/color/image_raw/compressed",
            "/camera/aligned_depth_to_color/image_raw/compressed",
            "/camera/color/camera_info"
        ]
    );
    assert_eq!(bag.len(), 1);
    check_frame(&bag.frame(0).unwrap(), true);
}

#[test]
fn jpeg_colour() {
    let bag = open_default(&fixture("jpeg.mcap"));
    check_frame(&bag.frame(0).unwrap(), false);
}

#[test]
fn bgr8_and_32fc1_metres_in_uncompressed_chunks() {
    let bag = open_default(&fixture("bgr_float.mcap"));
    assert_eq!(bag.len(), 2);
    check_frame(&bag.frame(1).unwrap(), true);
}

#[test]
fn an_ambiguous_or_missing_topic_lists_the_topics_the_bag_has() {
    let err = open(&fixture("two_depths.mcap"), &BagOptions::default()).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, BagError::Topics { .. }), "{text}");
    assert!(err.is_bad_input());
    for want in [
        "two_depths.mcap",
        "2 depth topics",
        "--depth-topic",
        "/camera/aligned_depth_to_color/image_raw (sensor_msgs/msg/Image '16UC1', 1 message)",
        "/camera/depth/image_rect_raw (sensor_msgs/msg/Image '16UC1', 1 message)",
        "/camera/color/image_raw (sensor_msgs/msg/Image 'rgb8', 1 message)",
        "/tf_static (tf2_msgs/msg/TFMessage, 1 message)",
    ] {
        assert!(text.contains(want), "'{want}' not in: {text}");
    }
    let options = BagOptions {
        color_topic: Some("/camera/colour".into()),
        ..BagOptions::default()
    };
    let text = open(&fixture("raw.mcap"), &options)
        .unwrap_err()
        .to_string();
    assert!(
        text.contains("no colour topic '/camera/colour' (--color-topic)")
            && text.contains("/camera/color/image_raw (sensor_msgs/msg/Image 'rgb8', 4 messages)")
            && text.contains("/camera/color/camera_info (sensor_msgs/msg/CameraInfo, 3 messages)"),
        "{text}"
    );
    let options = BagOptions {
        depth_topic: Some("/camera/color/camera_info".into()),
        ..BagOptions::default()
    };
    let text = open(&fixture("raw.mcap"), &options)
        .unwrap_err()
        .to_string();
    assert!(
        text.contains("depth topic '/camera/color/camera_info' (--depth-topic) is a sensor_msgs/msg/CameraInfo"),
        "{text}"
    );
}

#[test]
fn no_tf_path_names_the_frames_and_the_way_out() {
    let options = BagOptions {
        depth_topic: Some("/camera/depth/image_rect_raw".into()),
        ..BagOptions::default()
    };
    let bag = open(&fixture("two_depths.mcap"), &options).unwrap();
    let err = bag.frame(0).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, BagError::NoTransform { .. }), "{text}");
    assert!(
        text.contains(
            "no transform from 'base_link' to the colour image's frame 'camera_color_optical_frame'"
        ) && text.contains("frames there: base_link, camera_link")
            && text.contains("--base-frame"),
        "{text}"
    );
    // The camera's own frame as the world.
    let options = BagOptions {
        base_frame: "camera_color_optical_frame".into(),
        ..options
    };
    let frame = open(&fixture("two_depths.mcap"), &options)
        .unwrap()
        .frame(0)
        .unwrap();
    assert_eq!(frame.world_from_camera, nalgebra::Isometry3::identity());
}

#[test]
fn depth_of_another_size_is_named_with_topics_encodings_and_sizes() {
    let err = open_default(&fixture("bad_sizes.mcap"))
        .frame(0)
        .unwrap_err();
    let text = err.to_string();
    assert!(err.is_bad_input());
    assert!(
        text.contains(
            "depth /camera/aligned_depth_to_color/image_raw ('16UC1') is 32x24 but colour \
             /camera/color/image_raw ('rgb8') is 64x48"
        ),
        "{text}"
    );
}

#[test]
fn a_depth_topic_of_a_wrong_encoding_is_named() {
    // By type, the 8UC3 topic is no depth topic: none is found.
    let text = open(&fixture("bad_encoding.mcap"), &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        text.contains("no depth topic")
            && text.contains(
                "/camera/aligned_depth_to_color/image_raw (sensor_msgs/msg/Image '8UC3', 1 message)"
            ),
        "{text}"
    );
    // Named, it is refused for its encoding.
    let options = BagOptions {
        depth_topic: Some("/camera/aligned_depth_to_color/image_raw".into()),
        ..BagOptions::default()
    };
    let text = open(&fixture("bad_encoding.mcap"), &options)
        .unwrap_err()
        .to_string();
    assert!(
        text.contains(
            "/camera/aligned_depth_to_color/image_raw: encoding '8UC3' is not a depth encoding"
        ),
        "{text}"
    );
}

#[test]
fn truncated_corrupt_and_empty_files_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let whole = std::fs::read(fixture("raw.mcap")).unwrap();
    let mut cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty.mcap", Vec::new()),
        ("magic-only.mcap", whole[..8].to_vec()),
        (
            "not-mcap.mcap",
            b"just some text, not a bag at all".to_vec(),
        ),
    ];
    for cut in [9, 100, whole.len() / 3, whole.len() / 2, whole.len() - 30] {
        cases.push(("truncated.mcap", whole[..cut].to_vec()));
    }
    // A byte flipped every 97 bytes: inside records, chunk lengths, compressed data.
    for start in [20, 500, 3000] {
        let mut flipped = whole.clone();
        for i in (start..flipped.len() - 8).step_by(97) {
            flipped[i] ^= 0x5a;
        }
        cases.push(("flipped.mcap", flipped));
    }
    for (name, bytes) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, &bytes).unwrap();
        // Opening or decoding may fail; neither may panic, and a failure names the file.
        match open(&path, &BagOptions::default()) {
            Ok(bag) => {
                for i in 0..bag.len() {
                    if let Err(e) = bag.frame(i) {
                        assert!(e.to_string().contains(name), "{e}");
                    }
                }
            }
            Err(e) => {
                assert!(e.to_string().contains(name), "{e}");
                assert!(e.is_bad_input(), "{e}");
            }
        }
    }
    let truncated = dir.path().join("half.mcap");
    std::fs::write(&truncated, &whole[..whole.len() / 2]).unwrap();
    let err = open(&truncated, &BagOptions::default()).unwrap_err();
    assert!(
        err.to_string()
            .contains("half.mcap: not a readable MCAP file (corrupt or truncated?)"),
        "{err}"
    );
    let missing = dir.path().join("missing.mcap");
    let err = open(&missing, &BagOptions::default()).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!("{}: no such file", missing.display())
    );
}

#[test]
fn frame_limits_are_applied_before_decoding() {
    let limits = FrameLimits { max_pixels: 1000 };
    let bag = Bag::open(&fixture("compressed.mcap"), &BagOptions::default(), &limits).unwrap();
    let text = bag.frame(0).unwrap_err().to_string();
    assert!(
        text.contains("/camera/color/image_raw/compressed")
            && text.contains("a 64x48 image (3072 pixels) is over the limit of 1000 pixels"),
        "{text}"
    );
}

#[test]
fn load_frame_takes_a_directory_a_bag_an_index_or_a_time() {
    let options = BagOptions::default();
    let limits = FrameLimits::default();
    let raw = fixture("raw.mcap");
    let bag = open_default(&raw);
    let first = load_frame(&raw, &options, &limits).unwrap();
    assert_eq!(first, bag.frame(0).unwrap());
    let with = |suffix: &str| PathBuf::from(format!("{}{suffix}", raw.display()));
    assert_eq!(
        load_frame(&with("#2"), &options, &limits).unwrap(),
        bag.frame(2).unwrap()
    );
    assert_eq!(bag.index_at(0.19).unwrap(), 2);
    assert_eq!(
        load_frame(&with("@0.1s"), &options, &limits).unwrap(),
        bag.frame(1).unwrap()
    );
    let text = load_frame(&with("#3"), &options, &limits)
        .unwrap_err()
        .to_string();
    assert!(
        text.contains("frame 3 asked for; the bag has 3 paired frames (0 to 2)"),
        "{text}"
    );
    // A directory is a frame directory, as before.
    let dir = tempfile::tempdir().unwrap();
    let written = bag.export(dir.path()).unwrap();
    assert_eq!(written.len(), 3);
    assert_eq!(written[1].dir, dir.path().join("000001"));
    let loaded = load_frame(&written[0].dir, &options, &limits).unwrap();
    // 16UC1 millimetres survive depth.png exactly; the pose to the file's precision.
    assert_eq!(loaded.rgb, first.rgb);
    assert_eq!(loaded.depth, first.depth);
    assert_eq!(loaded.intrinsics, first.intrinsics);
    let missing = load_frame(&dir.path().join("nothing"), &options, &limits).unwrap_err();
    assert!(matches!(missing, BagError::Frame(_)), "{missing}");
}

#[test]
fn a_bag_replays_as_a_camera_in_stamp_order() {
    let mut camera = BagCamera::new(open_default(&fixture("raw.mcap")));
    let mut times = Vec::new();
    loop {
        match camera.observe() {
            Ok((frame, t)) => {
                check_frame(&frame, true);
                times.push(t);
            }
            Err(CameraError::Exhausted) => break,
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(times, [0.0, 0.1, 0.2]);
}

/// Bags written now by the official writer, not only the committed ones.
#[test]
fn bags_the_python_writer_writes_now() {
    let Some(python) = std::env::var_os("TREX_BAG_PYTHON") else {
        eprintln!(
            "TREX_BAG_PYTHON is not set: not regenerating bags with the official Python writer \
             (the committed fixtures are read by the other tests; .ci/run sets it to a venv \
             with mcap and mcap-ros2-support)"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let status = std::process::Command::new(&python)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/write_bag.py"))
        .arg(dir.path())
        .status()
        .unwrap();
    assert!(status.success(), "write_bag.py failed: {status}");
    check_raw_bag(&dir.path().join("raw.mcap"));
    for (name, exact) in [
        ("compressed.mcap", true),
        ("jpeg.mcap", false),
        ("bgr_float.mcap", true),
    ] {
        let bag = open_default(&dir.path().join(name));
        for i in 0..bag.len() {
            check_frame(&bag.frame(i).unwrap(), exact);
        }
    }
    let text = open(&dir.path().join("two_depths.mcap"), &BagOptions::default())
        .unwrap_err()
        .to_string();
    assert!(text.contains("2 depth topics"), "{text}");
}

//! `trex-host` on ROS 2 bags: `frames export` on a bag of the official Python writer
//! (`bag/tests/fixtures/raw.mcap`), and `extract --frame FILE.mcap` on the blocks scene
//! recorded as a bag, which must find the blocks where the frame directory does.

mod common;

use common::*;
use serde_json::Value;
use trex_bag::write::{ImageCoding, write_bag};

const BLOCKS: [&str; 3] = ["red block", "green block", "blue block"];

#[test]
fn frames_export_writes_one_frame_directory_per_paired_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("frames");
    let bag = workspace().join("bag/tests/fixtures/raw.mcap");
    let history = tmp.path().join("history.json");
    let run = trex_host(
        tmp.path(),
        &history,
        &[
            "frames",
            "export",
            bag.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
    );
    assert!(run.status.success(), "{}", stderr(&run));
    let text = stdout(&run);
    assert!(text.contains("wrote 3 frames to"), "{text}");
    for (i, stamp) in [
        "1700000000.100000000",
        "1700000000.200000000",
        "1700000000.300000000",
    ]
    .iter()
    .enumerate()
    {
        let dir = out.join(format!("{i:06}"));
        assert!(
            text.contains(&format!(
                "{}  stamp {stamp} s  (depth +2.0 ms)",
                dir.display()
            )),
            "{text}"
        );
        let frame = trex_frame::Frame::load(&dir).unwrap();
        assert_eq!((frame.width, frame.height), (64, 48));
        // Depth 500 + u + 10 v mm (script's pattern) at (3, 2).
        assert!((frame.depth[2 * 64 + 3] - 0.523).abs() < 1e-6);
    }
    assert!(!out.join("000003").exists());

    // A bag whose depth is ambiguous: exit 2, and the topics it has.
    let two = workspace().join("bag/tests/fixtures/two_depths.mcap");
    let run = trex_host(
        tmp.path(),
        &history,
        &[
            "frames",
            "export",
            two.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(run.status.code(), Some(2), "{}", stderr(&run));
    let err = stderr(&run);
    assert!(
        err.contains("2 depth topics")
            && err.contains(
                "/camera/depth/image_rect_raw (sensor_msgs/msg/Image '16UC1', 1 message)"
            ),
        "{err}"
    );
    // The flag settles it; then the missing tf chain is the error, still exit 2.
    let run = trex_host(
        tmp.path(),
        &history,
        &[
            "frames",
            "export",
            two.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--depth-topic",
            "/camera/depth/image_rect_raw",
        ],
    );
    assert_eq!(run.status.code(), Some(2), "{}", stderr(&run));
    assert!(
        stderr(&run).contains("no transform from 'base_link'"),
        "{}",
        stderr(&run)
    );
}

#[test]
fn extract_reads_a_bag_as_it_reads_a_frame_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("frame");
    let scene = blocks_frame(&dir);
    let frame = trex_frame::Frame::load(&dir).unwrap();
    let registry = tmp.path().join("registry.d");
    register(
        &registry,
        "center-point.toml",
        &plugin("trex_center_point"),
        "backend = \"color\"",
    );
    let history = tmp.path().join("history.json");
    for coding in [ImageCoding::Raw, ImageCoding::Png] {
        let bag = tmp.path().join(format!("blocks-{coding:?}.mcap"));
        // Two frames 33 ms apart; `#1` picks the second.
        let stamp = 1_700_000_000_000_000_000;
        write_bag(
            &bag,
            &[(frame.clone(), stamp), (frame.clone(), stamp + 33_000_000)],
            coding,
        )
        .unwrap();
        for path in [bag.display().to_string(), format!("{}#1", bag.display())] {
            let run = trex_host(
                &registry,
                &history,
                &[
                    "extract",
                    "--tool",
                    "CenterPointExtractor",
                    "--frame",
                    &path,
                    "--objects",
                    &BLOCKS.join(","),
                    "--json",
                ],
            );
            assert!(run.status.success(), "{path}: {}", stderr(&run));
            let json: Value = serde_json::from_str(&stdout(&run)).unwrap();
            for name in BLOCKS {
                let p = &json["objects"][name]["points"][0];
                let p = [0, 1, 2].map(|i| p[i].as_f64().unwrap());
                let truth: [f64; 3] = scene.truth_top_center(name).unwrap().into();
                let error = distance(p, truth);
                assert!(
                    error < 0.02,
                    "{path}: {name} is {error} m from its top-face centre"
                );
            }
        }
    }
    // A frame past the end, and a truncated bag: exit 2, naming the file.
    let bag = tmp.path().join("blocks-Raw.mcap");
    let past = format!("{}#5", bag.display());
    let run = trex_host(
        &registry,
        &history,
        &[
            "extract",
            "--tool",
            "CenterPointExtractor",
            "--frame",
            &past,
            "--objects",
            "red block",
        ],
    );
    assert_eq!(run.status.code(), Some(2), "{}", stderr(&run));
    assert!(
        stderr(&run).contains("frame 5 asked for; the bag has 2 paired frames"),
        "{}",
        stderr(&run)
    );
    let bytes = std::fs::read(&bag).unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let run = trex_host(
        &registry,
        &history,
        &[
            "extract",
            "--tool",
            "CenterPointExtractor",
            "--frame",
            cut.to_str().unwrap(),
            "--objects",
            "red block",
        ],
    );
    assert_eq!(run.status.code(), Some(2), "{}", stderr(&run));
    assert!(
        stderr(&run).contains("cut.mcap: not a readable MCAP file"),
        "{}",
        stderr(&run)
    );
}

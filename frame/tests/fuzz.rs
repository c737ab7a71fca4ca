//! A bounded fuzz run of the frame reader: seeded mutations of a valid frame directory's
//! three files. The reader must never panic; what it accepts must be a frame the rest of the
//! host can use, and what it refuses must be said in a bounded message naming the file.

#[path = "../../tests/fuzz/mutate.rs"]
mod mutate;

use std::cell::Cell;
use trex_frame::{Frame, FrameLimits, MAX_FOCAL_PX};
use trex_geometry::isometry_from_row_major;
use trex_plugin_api::Intrinsics;

fn valid_frame() -> Frame {
    let (width, height) = (8u32, 6u32);
    Frame {
        width,
        height,
        rgb: (0..width * height * 3)
            .map(|i| (i * 13 % 256) as u8)
            .collect(),
        depth: (0..width * height).map(|i| 0.4 + 0.01 * i as f32).collect(),
        intrinsics: Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 4.0,
            cy: 3.0,
        },
        world_from_camera: isometry_from_row_major(&[
            1.0, 0.0, 0.0, 0.1, 0.0, -1.0, 0.0, 0.2, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 1.0,
        ])
        .expect("rigid"),
        depth_scale: 0.001,
    }
}

/// What every accepted frame must satisfy for the tools and the solver to use it.
fn assert_usable(frame: &Frame) {
    let pixels = (frame.width * frame.height) as usize;
    assert_eq!(frame.rgb.len(), pixels * 3);
    assert_eq!(frame.depth.len(), pixels);
    assert!(frame.depth.iter().all(|d| d.is_finite() && *d >= 0.0));
    let k = &frame.intrinsics;
    for f in [k.fx, k.fy] {
        assert!((1.0..=MAX_FOCAL_PX).contains(&f), "focal length {f}");
    }
    assert!(k.cx.is_finite() && k.cy.is_finite());
    assert!(frame.depth_scale.is_finite() && frame.depth_scale > 0.0);
    let t = frame.world_from_camera.translation.vector;
    assert!(t.iter().all(|v| v.is_finite()));
}

#[test]
fn mutated_frame_directories_are_read_or_refused_never_a_panic() {
    let root = std::env::temp_dir().join(format!("trex-frame-fuzz-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let valid = root.join("valid");
    valid_frame()
        .write_dir(&valid)
        .expect("write the valid frame");
    let files = ["camera.json", "rgb.png", "depth.png"];
    let originals: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(valid.join(f)).expect("read back"))
        .collect();
    let case = root.join("case");
    std::fs::create_dir_all(&case).unwrap();
    let (turn, accepted, refused) = (Cell::new(0usize), Cell::new(0), Cell::new(0));
    // The round robin of `run` mutates camera.json, rgb.png, depth.png in turn.
    mutate::run(0x7265_7821, 1500, &originals, |bytes| {
        let which = turn.get() % files.len();
        turn.set(turn.get() + 1);
        for (i, f) in files.iter().enumerate() {
            let content = if i == which { bytes } else { &originals[i][..] };
            std::fs::write(case.join(f), content).unwrap();
        }
        // A small limit: a mutated header that claims a huge image must be refused by it.
        match Frame::load_limited(
            &case,
            &FrameLimits {
                max_pixels: 1 << 16,
            },
        ) {
            Ok(frame) => {
                assert_usable(&frame);
                accepted.set(accepted.get() + 1);
            }
            Err(e) => {
                let text = e.to_string();
                mutate::assert_short(&text, 1000);
                assert!(text.contains(&case.display().to_string()), "{text}");
                refused.set(refused.get() + 1);
            }
        }
    });
    let _ = std::fs::remove_dir_all(&root);
    // Both outcomes happen: the mutations neither all break the files nor all miss (PNG's
    // checksums refuse almost every edit of an image; camera.json edits are often readable:
    // 26 of 1500 cases were accepted when this test was written).
    assert!(
        accepted.get() > 10 && refused.get() > 1000,
        "{} accepted, {} refused",
        accepted.get(),
        refused.get()
    );
}

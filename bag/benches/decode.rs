//! `cargo bench -p trex-bag --bench decode`: how long one 640×480 RGB-D frame takes to decode
//! from a bag (`Bag::frame`: CDR, pixels, depth to metres, CameraInfo, the tf chain), raw
//! (`rgb8` + `16UC1`) and PNG-compressed; and opening the bag (both passes over it). The bags
//! are written here (`trex_bag::write`, uncompressed chunks as `ros2 bag record` writes) from
//! a synthetic 640×480 frame: a shaded table with a box on it, scattered depth holes, and
//! sensor-like noise (±8 levels of colour, ±2 mm of depth) so that PNG has a camera image's
//! work, not a flat one's. Medians.

use std::time::Instant;
use trex_bag::write::{ImageCoding, write_bag};
use trex_bag::{Bag, BagOptions};
use trex_frame::{Frame, FrameLimits};
use trex_plugin_api::Intrinsics;

/// Median seconds per call over `samples` calls, after a few unmeasured ones.
fn median(samples: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..3 {
        f();
    }
    let mut times: Vec<f64> = (0..samples)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[samples / 2]
}

/// A 640×480 frame: a table-like depth ramp with a box on it, shaded colour, noise.
fn frame() -> Frame {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut noise = move |amplitude: i32| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % (2 * amplitude as u64 + 1)) as i32 - amplitude
    };
    let (w, h) = (640u32, 480u32);
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    let mut depth = Vec::with_capacity((w * h) as usize);
    for v in 0..h {
        for u in 0..w {
            let on_box = (250..390).contains(&u) && (180..300).contains(&v);
            let d = if on_box {
                0.62
            } else {
                0.7 + 0.0004 * v as f32
            };
            let d = d + noise(2) as f32 * 0.001;
            depth.push(if (u * 7 + v * 13) % 97 == 0 { 0.0 } else { d });
            let shade = (u * 255 / w) as i32;
            let base = if on_box {
                [200, 30, 30]
            } else {
                [shade, 120, 255 - shade]
            };
            for c in base {
                rgb.push((c + noise(8)).clamp(0, 255) as u8);
            }
        }
    }
    Frame {
        width: w,
        height: h,
        rgb,
        depth,
        intrinsics: Intrinsics {
            fx: 615.0,
            fy: 615.0,
            cx: 320.0,
            cy: 240.0,
        },
        world_from_camera: nalgebra::Isometry3::translation(0.4, 0.0, 0.8),
        depth_scale: 0.001,
    }
}

fn main() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let frame = frame();
    for (name, coding) in [
        ("raw rgb8 + 16UC1", ImageCoding::Raw),
        ("PNG", ImageCoding::Png),
    ] {
        let path = dir.path().join("bench.mcap");
        let frames: Vec<(Frame, i64)> = (0..5)
            .map(|i| (frame.clone(), 1_700_000_000_000_000_000 + i * 33_333_333))
            .collect();
        write_bag(&path, &frames, coding).expect("write the bench bag");
        let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        let options = BagOptions::default();
        let limits = FrameLimits::default();
        let bag = Bag::open(&path, &options, &limits).expect("open the bench bag");
        assert_eq!(bag.len(), 5);
        let decoded = bag.frame(0).expect("decode");
        assert_eq!(decoded.rgb, frame.rgb);
        assert_eq!(decoded.depth.len(), frame.depth.len());
        let decode = median(30, || {
            std::hint::black_box(bag.frame(2).expect("decode"));
        });
        let open = median(10, || {
            std::hint::black_box(Bag::open(&path, &options, &limits).expect("open"));
        });
        println!(
            "640x480 {name}: decode one frame {:.2} ms (median of 30); open a 5-frame bag of \
             {:.2} MB {:.2} ms (median of 10)",
            decode * 1e3,
            size as f64 / 1e6,
            open * 1e3
        );
    }
}

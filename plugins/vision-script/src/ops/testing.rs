//! A tiny frame with known pixels, for the operators' unit tests.

use super::{Budget, Context};
use crate::frame::ScriptFrame;
use std::sync::Arc;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{Intrinsics, Request, Roi};

/// Where the red square is in [`square_frame`].
pub(crate) const SQUARE: Roi = Roi {
    x: 2,
    y: 1,
    width: 3,
    height: 2,
};

/// 8×6 pixels of grey floor 0.6 m below a camera looking straight down, with a red 3×2
/// square ([`SQUARE`]) 0.1 m high (0.5 m away); the bottom-right pixel has no depth reading.
pub(crate) fn square_frame() -> ScriptFrame {
    let (width, height) = (8u32, 6u32);
    let mut rgb = Vec::new();
    let mut depth = Vec::new();
    for v in 0..height {
        for u in 0..width {
            let inside = (SQUARE.x..SQUARE.x + SQUARE.width).contains(&u)
                && (SQUARE.y..SQUARE.y + SQUARE.height).contains(&v);
            rgb.extend(if inside { [200, 20, 20] } else { [40, 40, 40] });
            depth.push(if inside {
                0.5
            } else if (u, v) == (width - 1, height - 1) {
                0.0
            } else {
                0.6
            });
        }
    }
    let names = [RStr::from("red square")];
    let request = Request {
        width,
        height,
        rgb: rgb.as_slice().into(),
        depth: depth.as_slice().into(),
        intrinsics: Intrinsics {
            fx: 10.0,
            fy: 10.0,
            cx: 4.0,
            cy: 3.0,
        },
        // Looking down: world z = 0.6 − camera z.
        world_from_camera: [
            1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.6, 0.0, 0.0, 0.0, 1.0,
        ],
        roi: None.into(),
        objects: names.as_slice().into(),
        instruction: "pick it up".into(),
    };
    ScriptFrame::from_request(&request).expect("a consistent frame")
}

/// The operators' context on `frame` with `max_pixel_work` and an array limit of 100.
pub(crate) fn context(frame: ScriptFrame, max_pixel_work: u64) -> Context {
    Context {
        frame: Arc::new(frame),
        budget: Budget::new(max_pixel_work),
        max_array_size: 100,
    }
}

//! From a script's pixels to camera-frame points: the median depth of a small window.

use crate::frame::ScriptFrame;
use crate::shapes::Pixel;
use trex_plugin_api::Point3;
use trex_vision::geometry;

/// Half-width of the depth window: 5×5 pixels. Wide enough to bridge a missing reading or
/// two, narrow enough to stay on a 5 cm object at arm's length (~40 px across).
pub const DEFAULT_DEPTH_WINDOW_PX: u32 = 2;

/// Why a pixel has no 3D point.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PixelError {
    /// The pixel, rounded, is not in the image (or is not finite).
    #[error("pixel [{u:.1}, {v:.1}] is outside the {width}x{height} image")]
    Outside {
        /// The pixel's column, as the script gave it.
        u: f64,
        /// The pixel's row, as the script gave it.
        v: f64,
        /// The image's width, pixels.
        width: u32,
        /// The image's height, pixels.
        height: u32,
    },
    /// No pixel of the window around it has a depth reading.
    #[error(
        "pixel [{u:.1}, {v:.1}] has no depth reading within {half_px} px (the sensor saw nothing \
         there: a hole, or the background)"
    )]
    NoDepth {
        /// The pixel's column, as the script gave it.
        u: f64,
        /// The pixel's row, as the script gave it.
        v: f64,
        /// The window's half-width, pixels.
        half_px: u32,
    },
}

/// The camera-frame point at sub-pixel `[u, v]`, at the median of the depth readings in the
/// `(2·half_px + 1)²` window around it.
pub fn back_project(
    frame: &ScriptFrame,
    [u, v]: Pixel,
    half_px: u32,
) -> Result<Point3, PixelError> {
    let (pu, pv) = (u.round(), v.round());
    if !(pu.is_finite() && pv.is_finite() && frame.contains(pu as i64, pv as i64)) {
        return Err(PixelError::Outside {
            u,
            v,
            width: frame.width,
            height: frame.height,
        });
    }
    let (pu, pv) = (pu as u32, pv as u32);
    let mut readings = Vec::with_capacity(((2 * half_px + 1) * (2 * half_px + 1)) as usize);
    for y in pv.saturating_sub(half_px)..=(pv + half_px).min(frame.height - 1) {
        for x in pu.saturating_sub(half_px)..=(pu + half_px).min(frame.width - 1) {
            readings.extend(frame.depth_at(x, y));
        }
    }
    let z = geometry::median(&mut readings).ok_or(PixelError::NoDepth { u, v, half_px })?;
    Ok(frame.intrinsics.back_project(u, v, z))
}

//! Tracking: a tool run on a crop of the frame around where its object was last seen, the
//! way fine granularity runs a tool on a crop (the crop is a frame of its own, with its own
//! intrinsics, in the same camera), so every registered tool can track without code of its
//! own. A crop is a fraction of the frame, so the call is a fraction of a full one; when the
//! object is not in the crop (it moved further, or was never there) the whole frame is tried.

use super::{Registry, RegistryError, ToolResult};
use crate::crop;
use nalgebra::Point3;
use trex_frame::Frame;
use trex_plugin_api::ErrorKind;

/// Where a tracked call ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Searched {
    /// On the crop around the last position.
    Crop,
    /// On the whole frame (the last position was out of view, or the crop held nothing).
    Frame,
}

impl Registry {
    /// `name` asked for `object` on a crop of `frame` around the world point `near` (a cube
    /// `radius_m` about it, projected), falling back to the whole frame when the crop does not
    /// show the object. The result is in the full frame's terms, timed like any call.
    pub fn extract_near(
        &self,
        name: &str,
        frame: &Frame,
        object: &str,
        instruction: &str,
        near: &Point3<f64>,
        radius_m: f64,
    ) -> Result<(ToolResult, Searched), RegistryError> {
        if let Some(cropped) = crop_around(frame, near, radius_m) {
            match self.extract(name, &cropped, &[object], instruction) {
                Ok(on_crop) => {
                    let mapped = self.mapped_back(on_crop, &cropped, frame);
                    return Ok((mapped, Searched::Crop));
                }
                Err(RegistryError::Plugin { error, .. }) if error.kind == ErrorKind::NotFound => {}
                Err(other) => return Err(other),
            }
        }
        let whole = self.extract(name, frame, &[object], instruction)?;
        Ok((whole, Searched::Frame))
    }

    /// A result on `cropped` as it reads on `full` (the camera frame is shared; pixel-space
    /// results move to the full image).
    fn mapped_back(&self, result: ToolResult, cropped: &Frame, full: &Frame) -> ToolResult {
        let camera = crop::map_back_all(result.camera, cropped, full);
        let world = self.to_world(&result.tool, &camera, &full.world_from_camera);
        ToolResult {
            camera,
            world,
            ..result
        }
    }
}

/// The pixels of `frame` that a cube of half-size `radius_m` about the world point `near`
/// projects onto, as a frame of its own; `None` if the point is behind the camera or the box
/// misses the image.
pub fn crop_around(frame: &Frame, near: &Point3<f64>, radius_m: f64) -> Option<Frame> {
    let (u, v, z) = frame.project(near)?;
    if z <= radius_m.max(1e-3) {
        return None;
    }
    let k = &frame.intrinsics;
    // The box's nearest face is the largest in the image: project at z − radius.
    let near_z = z - radius_m;
    let (half_u, half_v) = (k.fx * radius_m / near_z, k.fy * radius_m / near_z);
    let clamp = |x: f64, limit: u32| x.clamp(0.0, f64::from(limit)) as u32;
    let (x0, x1) = (
        clamp((u - half_u).floor(), frame.width),
        clamp((u + half_u).ceil(), frame.width),
    );
    let (y0, y1) = (
        clamp((v - half_v).floor(), frame.height),
        clamp((v + half_v).ceil(), frame.height),
    );
    (x1 > x0 && y1 > y0).then(|| cut(frame, x0, y0, x1 - x0, y1 - y0))
}

/// The `width × height` box of `frame` at `(x0, y0)`, pixel for pixel, with the intrinsics
/// of its own pixels.
fn cut(frame: &Frame, x0: u32, y0: u32, width: u32, height: u32) -> Frame {
    let (w, h) = (width as usize, height as usize);
    let full_w = frame.width as usize;
    let mut rgb = Vec::with_capacity(3 * w * h);
    let mut depth = Vec::with_capacity(w * h);
    for y in y0 as usize..y0 as usize + h {
        let row = y * full_w + x0 as usize;
        rgb.extend_from_slice(&frame.rgb[3 * row..3 * (row + w)]);
        depth.extend_from_slice(&frame.depth[row..row + w]);
    }
    let mut intrinsics = frame.intrinsics;
    intrinsics.cx -= f64::from(x0);
    intrinsics.cy -= f64::from(y0);
    Frame {
        width,
        height,
        rgb,
        depth,
        intrinsics,
        world_from_camera: frame.world_from_camera,
        depth_scale: frame.depth_scale,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_plugin_api::Intrinsics;

    fn frame() -> Frame {
        let (w, h) = (64u32, 48u32);
        let n = (w * h) as usize;
        Frame {
            width: w,
            height: h,
            rgb: (0..3 * n).map(|i| (i % 251) as u8).collect(),
            depth: (0..n).map(|i| 1.0 + i as f32 * 1e-4).collect(),
            intrinsics: Intrinsics {
                fx: 50.0,
                fy: 50.0,
                cx: 32.0,
                cy: 24.0,
            },
            // Camera at the origin looking along world z.
            world_from_camera: nalgebra::Isometry3::identity(),
            depth_scale: 0.001,
        }
    }

    #[test]
    fn a_crop_keeps_the_pixels_and_the_camera() {
        let full = frame();
        let crop = crop_around(&full, &Point3::new(0.0, 0.0, 1.0), 0.1).expect("in view");
        // ±0.1 m at 0.9 m → ±5.6 px about the centre.
        assert!((10..=14).contains(&crop.width), "{}", crop.width);
        // The same world point is seen at the same camera ray in both.
        let (u, v) = (3u32, 2u32);
        let x0 = (32.0 - crop.intrinsics.cx) as u32;
        let y0 = (24.0 - crop.intrinsics.cy) as u32;
        let full_index = ((v + y0) * full.width + u + x0) as usize;
        assert_eq!(
            crop.depth[(v * crop.width + u) as usize],
            full.depth[full_index]
        );
        assert_eq!(
            crop.world_point(u, v).unwrap(),
            full.world_point(u + x0, v + y0).unwrap()
        );
    }

    #[test]
    fn a_point_behind_or_beside_the_camera_has_no_crop() {
        let full = frame();
        assert!(crop_around(&full, &Point3::new(0.0, 0.0, -1.0), 0.1).is_none());
        assert!(crop_around(&full, &Point3::new(5.0, 0.0, 1.0), 0.1).is_none());
        // Partly in view: clamped to the image.
        let edge = crop_around(&full, &Point3::new(0.62, 0.0, 1.0), 0.1).expect("partly in view");
        assert!(edge.width < 12);
    }
}

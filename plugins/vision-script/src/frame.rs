//! The frame a script runs on: an owned copy of the request's RGB-D image, shared by every
//! operator of one run.

use trex_geometry::{Isometry3, row_major};
use trex_plugin_api::std_types::{ROption, RSlice};
use trex_plugin_api::{Intrinsics, PluginError, Point3, Request, Roi};

/// An owned copy of a request's frame and what it asks for.
///
/// The operators are registered into the script engine as `'static` closures, so they cannot
/// borrow the request; one copy per call (2 MB for 640×480) costs a fraction of a millisecond.
#[derive(Clone, Debug, PartialEq)]
pub struct ScriptFrame {
    /// The image's width, pixels.
    pub width: u32,
    /// The image's height, pixels.
    pub height: u32,
    rgb: Vec<u8>,
    depth: Vec<f32>,
    /// The camera's pinhole intrinsics, pixels.
    pub intrinsics: Intrinsics,
    /// The camera's pose in the world, converted from the request's matrix once.
    pub world_from_camera: Isometry3<f64>,
    /// Where the caller expects the objects; the whole image when it gave no region.
    pub search_region: Roi,
    /// The objects asked for, each once, in order.
    pub objects: Vec<String>,
    /// The task's instruction, as the request gave it (may be empty).
    pub instruction: String,
}

impl ScriptFrame {
    /// Copies `request`'s frame, after checking it is self-consistent and its pose rigid.
    pub fn from_request(request: &Request<'_>) -> Result<ScriptFrame, PluginError> {
        request.check_frame()?;
        let mut objects: Vec<String> = Vec::new();
        for o in request.objects() {
            if !objects.iter().any(|x| x == o) {
                objects.push(o.to_string());
            }
        }
        Ok(ScriptFrame {
            width: request.width,
            height: request.height,
            rgb: request.rgb.as_slice().to_vec(),
            depth: request.depth.as_slice().to_vec(),
            intrinsics: request.intrinsics,
            world_from_camera: trex_vision::abi::world_from_camera(request)?,
            search_region: request.search_region(),
            objects,
            instruction: request.instruction.as_str().to_string(),
        })
    }

    /// A request borrowing this frame (no objects), for the `trex_vision` functions.
    pub fn request(&self) -> Request<'_> {
        Request {
            width: self.width,
            height: self.height,
            rgb: self.rgb.as_slice().into(),
            depth: self.depth.as_slice().into(),
            intrinsics: self.intrinsics,
            world_from_camera: row_major(&self.world_from_camera),
            roi: ROption::RSome(self.search_region),
            objects: RSlice::from_slice(&[]),
            instruction: self.instruction.as_str().into(),
        }
    }

    /// The whole image as a region.
    pub fn image(&self) -> Roi {
        Roi {
            x: 0,
            y: 0,
            width: self.width,
            height: self.height,
        }
    }

    /// The image's pixel count, width × height.
    pub fn pixels(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }

    /// Whether pixel `(u, v)` is inside the image.
    pub fn contains(&self, u: i64, v: i64) -> bool {
        u >= 0 && v >= 0 && u < i64::from(self.width) && v < i64::from(self.height)
    }

    /// The RGB at `(u, v)`, which must be inside the image.
    pub fn rgb_at(&self, u: u32, v: u32) -> [u8; 3] {
        let i = 3 * (v as usize * self.width as usize + u as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The depth reading at `(u, v)` in metres, or `None` (no reading, or outside the image).
    pub fn depth_at(&self, u: u32, v: u32) -> Option<f64> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.depth[v as usize * self.width as usize + u as usize];
        (d.is_finite() && d > 0.0).then_some(f64::from(d))
    }

    /// The camera-frame point at pixel `(u, v)` with its own depth reading.
    pub fn point_at(&self, u: u32, v: u32) -> Option<Point3> {
        self.depth_at(u, v)
            .map(|z| self.intrinsics.back_project(f64::from(u), f64::from(v), z))
    }

    /// The world-frame height (z) of a camera-frame point.
    pub fn world_height(&self, p: Point3) -> f64 {
        (self.world_from_camera * trex_geometry::Point3::new(p.x, p.y, p.z)).z
    }

    /// Whether any pixel of the search region has a depth reading.
    pub fn has_depth(&self) -> bool {
        self.request().has_depth()
    }
}

//! The request a plugin receives: a borrowed RGB-D frame plus what to look for.

use crate::{PluginError, Point3};
use abi_stable::{
    StableAbi,
    std_types::{ROption, RSlice, RStr},
};

/// Pinhole intrinsics of the image the request carries (OpenCV convention: x right, y down,
/// z forward; pixel centres at integer coordinates).
#[repr(C)]
#[derive(StableAbi, Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// The camera-frame point at pixel `(u, v)` with depth `z` metres.
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Point3 {
        Point3 {
            x: (u - self.cx) * z / self.fx,
            y: (v - self.cy) * z / self.fy,
            z,
        }
    }

    /// The pixel a camera-frame point projects to, or `None` behind the camera.
    pub fn project(&self, p: Point3) -> Option<(f64, f64)> {
        (p.z > 0.0).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The intrinsics of a crop whose top-left corner is pixel `(x, y)` of this image.
    pub fn cropped(&self, x: u32, y: u32) -> Intrinsics {
        Intrinsics {
            cx: self.cx - f64::from(x),
            cy: self.cy - f64::from(y),
            ..*self
        }
    }

    fn is_valid(&self) -> bool {
        [self.fx, self.fy, self.cx, self.cy]
            .iter()
            .all(|v| v.is_finite())
            && self.fx > 0.0
            && self.fy > 0.0
    }
}

/// A pixel rectangle: `x, y` is the top-left corner.
#[repr(C)]
#[derive(StableAbi, Clone, Copy, Debug, PartialEq, Eq)]
pub struct Roi {
    /// Left edge, pixels from the image's left.
    pub x: u32,
    /// Top edge, pixels from the image's top.
    pub y: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

/// One extraction request. Everything is borrowed from the host: the frame is never copied
/// across the plugin boundary.
///
/// * `rgb` is row-major 8-bit RGB, `width * height * 3` bytes.
/// * `depth` is row-major metres, `width * height` values; `0.0` or a non-finite value means
///   "no reading" (use [`Request::depth_at`], which hides the distinction).
/// * `world_from_camera` is the camera pose, a row-major 4×4 matrix. Plugins answer in the
///   camera frame; the pose is there for tools that need to know where "up" is.
/// * `roi`, when set, is where the caller expects the objects to be.
#[repr(C)]
#[derive(StableAbi, Clone, Copy, Debug)]
pub struct Request<'a> {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Row-major 8-bit RGB, `width * height * 3` bytes.
    pub rgb: RSlice<'a, u8>,
    /// Row-major depth in metres, `width * height` values; `0.0` or non-finite means no reading.
    pub depth: RSlice<'a, f32>,
    /// Pinhole intrinsics of `rgb` and `depth` (they are registered: one camera).
    pub intrinsics: Intrinsics,
    /// The camera pose in the world frame, row-major 4×4 (checked only to be finite).
    pub world_from_camera: [f64; 16],
    /// Where the caller expects the objects to be, if it says; may extend past the image
    /// (see [`Request::search_region`]).
    pub roi: ROption<Roi>,
    /// The names of the objects to look for (see [`Request::objects`]); may be empty.
    pub objects: RSlice<'a, RStr<'a>>,
    /// The free-text task instruction; empty or blank when there is none (see
    /// [`Request::instruction`]).
    pub instruction: RStr<'a>,
}

impl<'a> Request<'a> {
    /// The names of the objects asked for, in order.
    pub fn objects(&self) -> impl Iterator<Item = &'a str> + 'a {
        self.objects.as_slice().iter().map(|s| s.as_str())
    }

    /// The instruction, or `None` if the caller gave none.
    pub fn instruction(&self) -> Option<&'a str> {
        let text = self.instruction.as_str();
        (!text.trim().is_empty()).then_some(text)
    }

    /// The RGB value at pixel `(u, v)`. Panics outside the image, like slice indexing.
    pub fn rgb_at(&self, u: u32, v: u32) -> [u8; 3] {
        let i = 3 * (v as usize * self.width as usize + u as usize);
        let rgb = self.rgb.as_slice();
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    }

    /// The depth at pixel `(u, v)` in metres, or `None` where the sensor has no reading.
    pub fn depth_at(&self, u: u32, v: u32) -> Option<f64> {
        let d = self.depth.as_slice()[v as usize * self.width as usize + u as usize];
        (d.is_finite() && d > 0.0).then_some(f64::from(d))
    }

    /// The camera-frame point seen at pixel `(u, v)`, or `None` without a depth reading.
    pub fn point_at(&self, u: u32, v: u32) -> Option<Point3> {
        self.depth_at(u, v)
            .map(|z| self.intrinsics.back_project(f64::from(u), f64::from(v), z))
    }

    /// The region to search: the `roi` clipped to the image, or the whole image.
    pub fn search_region(&self) -> Roi {
        let full = Roi {
            x: 0,
            y: 0,
            width: self.width,
            height: self.height,
        };
        match self.roi {
            ROption::RSome(r) => {
                let x = r.x.min(self.width);
                let y = r.y.min(self.height);
                Roi {
                    x,
                    y,
                    width: r.width.min(self.width - x),
                    height: r.height.min(self.height - y),
                }
            }
            ROption::RNone => full,
        }
    }

    /// Checks that the frame is self-consistent. The export macro runs this before the plugin
    /// sees a request, so plugin code may index pixels freely.
    pub fn check_frame(&self) -> Result<(), PluginError> {
        let pixels = self.width as usize * self.height as usize;
        if pixels == 0 {
            return Err(PluginError::bad_input(format!(
                "empty frame ({}x{} pixels)",
                self.width, self.height
            )));
        }
        if self.rgb.len() != 3 * pixels {
            return Err(PluginError::bad_input(format!(
                "rgb has {} bytes, a {}x{} RGB8 frame needs {}",
                self.rgb.len(),
                self.width,
                self.height,
                3 * pixels
            )));
        }
        if self.depth.len() != pixels {
            return Err(PluginError::bad_input(format!(
                "depth has {} values, a {}x{} frame needs {}",
                self.depth.len(),
                self.width,
                self.height,
                pixels
            )));
        }
        if !self.intrinsics.is_valid() {
            return Err(PluginError::bad_input(format!(
                "invalid intrinsics {:?}",
                self.intrinsics
            )));
        }
        if !self.world_from_camera.iter().all(|v| v.is_finite()) {
            return Err(PluginError::bad_input(
                "world_from_camera has non-finite entries",
            ));
        }
        Ok(())
    }

    /// True if at least one pixel of the search region has a depth reading.
    pub fn has_depth(&self) -> bool {
        let r = self.search_region();
        (r.y..r.y + r.height).any(|v| (r.x..r.x + r.width).any(|u| self.depth_at(u, v).is_some()))
    }
}

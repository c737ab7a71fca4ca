//! RGB-D frames and frame directories (`rgb.png`, 16-bit `depth.png`, `camera.json`, as
//! ARCHITECTURE.md, "Frames", fixes): the reader the host uses and the writer renderers use, in one place so
//! the two cannot drift apart.

use serde::Deserialize;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};
use trex_geometry::{Isometry3, Point3, SeededRng, SplitMix64, isometry_from_row_major};
use trex_plugin_api::{
    Intrinsics, Request,
    std_types::{ROption, RStr},
};

/// One RGB-D observation, loaded and checked. Depth is converted to metres once, here, so
/// that every tool call borrows the same buffers.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Row-major RGB8.
    pub rgb: Vec<u8>,
    /// Row-major metres; 0 = no reading.
    pub depth: Vec<f32>,
    /// The pinhole intrinsics of the images.
    pub intrinsics: Intrinsics,
    /// The camera's pose in the world (camera.json holds it as a row-major 4×4 matrix; the
    /// plugin ABI's [`Request`] too, converted in [`Frame::request`]).
    pub world_from_camera: Isometry3<f64>,
    /// Metres per unit of `depth.png`.
    pub depth_scale: f64,
}

/// Why a frame directory could not be loaded. Every variant names the path at fault.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The directory does not exist.
    #[error("{0}: no such frame directory")]
    NoDir(PathBuf),
    /// One of the three files is absent.
    #[error("{0}: missing (a frame directory holds rgb.png, depth.png and camera.json)")]
    Missing(PathBuf),
    /// A file exists but could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// An image could not be decoded.
    #[error("{path}: cannot read: {source}")]
    Decode {
        /// The image file.
        path: PathBuf,
        /// The decoder's error.
        #[source]
        source: image::ImageError,
    },
    /// `camera.json` is not JSON, or not a camera description.
    #[error("{path}: not a camera description: {source}")]
    Camera {
        /// The `camera.json` file.
        path: PathBuf,
        /// The parser's error (unknown and missing fields included).
        #[source]
        source: serde_json::Error,
    },
    /// The files disagree, or an image has the wrong pixel format.
    #[error("{path}: {reason}")]
    Invalid {
        /// The file at fault.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A field of `camera.json` has a value no camera has.
    #[error("{path}: field '{field}': {reason}")]
    Field {
        /// The `camera.json` file.
        path: PathBuf,
        /// The field's name (`fx`, `depth_scale`, `world_from_camera`, …).
        field: &'static str,
        /// What is wrong with its value.
        reason: String,
    },
}

impl FrameError {
    /// True when the frame directory's content (or the path given) is at fault; false when a
    /// file could not be read, a runtime failure.
    pub fn is_bad_input(&self) -> bool {
        match self {
            FrameError::Read { .. } => false,
            FrameError::Decode { source, .. } => !matches!(source, image::ImageError::IoError(_)),
            FrameError::NoDir(_)
            | FrameError::Missing(_)
            | FrameError::Camera { .. }
            | FrameError::Invalid { .. }
            | FrameError::Field { .. } => true,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraJson {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    depth_scale: f64,
    world_from_camera: Matrix4Json,
}

/// A 4×4 row-major matrix, written either as four rows or as sixteen numbers.
#[derive(Deserialize)]
#[serde(untagged)]
enum Matrix4Json {
    Rows(Vec<Vec<f64>>),
    Flat(Vec<f64>),
}

impl Matrix4Json {
    fn to_array(&self) -> Result<[f64; 16], String> {
        let flat: Vec<f64> = match self {
            Matrix4Json::Rows(rows) => {
                if rows.len() != 4 || rows.iter().any(|r| r.len() != 4) {
                    return Err("must be 4 rows of 4 numbers".to_string());
                }
                rows.concat()
            }
            Matrix4Json::Flat(values) => values.clone(),
        };
        flat.try_into()
            .map_err(|v: Vec<f64>| format!("must have 16 numbers, has {}", v.len()))
    }
}

impl Frame {
    /// Where the world point `world` is in the image: the pixel `(u, v)` (integer coordinates
    /// at pixel centres, as the intrinsics assume) and its depth along the optical axis,
    /// metres. `None` behind the camera (or for a point that is not finite).
    pub fn project(&self, world: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let p = self.world_from_camera.inverse_transform_point(world);
        if !(p.z.is_finite() && p.z > 0.0) {
            return None;
        }
        let k = &self.intrinsics;
        Some((k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy, p.z))
    }

    /// Loads and checks the frame directory `dir`.
    pub fn load(dir: &Path) -> Result<Frame, FrameError> {
        if !dir.is_dir() {
            return Err(FrameError::NoDir(dir.to_path_buf()));
        }
        let camera_path = dir.join("camera.json");
        let camera = read_camera(&camera_path)?;
        let (width, height, rgb) = read_rgb(&dir.join("rgb.png"))?;
        let depth_path = dir.join("depth.png");
        let (dw, dh, raw_depth) = read_depth(&depth_path)?;
        if (dw, dh) != (width, height) {
            return Err(FrameError::Invalid {
                path: depth_path,
                reason: format!("is {dw}x{dh} but rgb.png is {width}x{height}"),
            });
        }
        if (camera.width, camera.height) != (width, height) {
            return Err(FrameError::Field {
                path: camera_path,
                field: "width/height",
                reason: format!(
                    "say {}x{} but the images are {width}x{height}",
                    camera.width, camera.height
                ),
            });
        }
        let field = |field, reason: String| FrameError::Field {
            path: camera_path.clone(),
            field,
            reason,
        };
        let intrinsics = Intrinsics {
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
        };
        for (name, value) in [("fx", camera.fx), ("fy", camera.fy)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(field(
                    name,
                    format!("{value} is not a positive focal length"),
                ));
            }
        }
        if !(camera.cx.is_finite() && camera.cy.is_finite()) {
            return Err(field("cx/cy", "principal point is not finite".to_string()));
        }
        if !(camera.depth_scale.is_finite() && camera.depth_scale > 0.0) {
            return Err(field(
                "depth_scale",
                format!("{} is not a positive scale", camera.depth_scale),
            ));
        }
        let matrix = camera
            .world_from_camera
            .to_array()
            .map_err(|reason| field("world_from_camera", reason))?;
        let world_from_camera = isometry_from_row_major(&matrix)
            .map_err(|e| field("world_from_camera", e.to_string()))?;
        let scale = camera.depth_scale;
        let depth = raw_depth
            .iter()
            .map(|&d| (f64::from(d) * scale) as f32)
            .collect();
        Ok(Frame {
            width,
            height,
            rgb,
            depth,
            intrinsics,
            world_from_camera,
            depth_scale: scale,
        })
    }

    /// A request borrowing this frame's buffers. The one place a frame's pose becomes the
    /// ABI's row-major array.
    pub fn request<'a>(&'a self, objects: &'a [RStr<'a>], instruction: &'a str) -> Request<'a> {
        Request {
            width: self.width,
            height: self.height,
            rgb: self.rgb.as_slice().into(),
            depth: self.depth.as_slice().into(),
            intrinsics: self.intrinsics,
            world_from_camera: trex_geometry::row_major(&self.world_from_camera),
            roi: ROption::RNone,
            objects: objects.into(),
            instruction: instruction.into(),
        }
    }

    /// The world-frame point seen at pixel `(u, v)`, or `None` without a depth reading.
    pub fn world_point(&self, u: u32, v: u32) -> Option<Point3<f64>> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let z = f64::from(self.depth[(v * self.width + u) as usize]);
        if !(z.is_finite() && z > 0.0) {
            return None;
        }
        let p = self.intrinsics.back_project(f64::from(u), f64::from(v), z);
        Some(self.world_from_camera * Point3::new(p.x, p.y, p.z))
    }

    /// Writes the frame directory the host reads: `rgb.png`, `depth.png` (16-bit, value =
    /// round(depth / depth_scale), 0 = no reading) and `camera.json`. Creates `dir` if needed.
    pub fn write_dir(&self, dir: &Path) -> io::Result<()> {
        fs::create_dir_all(dir)?;
        let rgb = image::RgbImage::from_raw(self.width, self.height, self.rgb.clone()).ok_or_else(
            || {
                invalid(format!(
                    "rgb has {} bytes, not {}x{}x3",
                    self.rgb.len(),
                    self.width,
                    self.height
                ))
            },
        )?;
        rgb.save_with_format(dir.join("rgb.png"), image::ImageFormat::Png)
            .map_err(io::Error::other)?;
        let units: Vec<u16> = self.depth.iter().map(|&d| self.depth_units(d)).collect();
        let depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
            self.width,
            self.height,
            units,
        )
        .ok_or_else(|| {
            invalid(format!(
                "depth has {} values, not {}x{}",
                self.depth.len(),
                self.width,
                self.height
            ))
        })?;
        depth
            .save_with_format(dir.join("depth.png"), image::ImageFormat::Png)
            .map_err(io::Error::other)?;
        fs::write(dir.join("camera.json"), self.camera_json())
    }

    fn depth_units(&self, d: f32) -> u16 {
        let units = (f64::from(d) / self.depth_scale).round();
        if units.is_finite() && units > 0.0 {
            units.min(f64::from(u16::MAX)) as u16
        } else {
            0
        }
    }

    fn camera_json(&self) -> String {
        let rows = trex_geometry::rows(&self.world_from_camera);
        let json = serde_json::json!({
            "width": self.width,
            "height": self.height,
            "fx": self.intrinsics.fx,
            "fy": self.intrinsics.fy,
            "cx": self.intrinsics.cx,
            "cy": self.intrinsics.cy,
            "depth_scale": self.depth_scale,
            "world_from_camera": rows,
        });
        // Serialising a json! value cannot fail; the fallback keeps the function total.
        serde_json::to_string_pretty(&json).unwrap_or_else(|_| json.to_string())
    }

    /// Zeroes about `fraction` of the depth pixels, chosen by a seeded generator: the same
    /// seed gives the same holes.
    pub fn with_depth_holes(mut self, fraction: f64, seed: u64) -> Frame {
        let mut rng = SplitMix64::new(seed);
        for d in &mut self.depth {
            if rng.next_f64() < fraction {
                *d = 0.0;
            }
        }
        self
    }

    /// The same frame with no depth readings at all.
    pub fn empty_depth(mut self) -> Frame {
        self.depth.iter_mut().for_each(|d| *d = 0.0);
        self
    }
}

fn read_camera(path: &Path) -> Result<CameraJson, FrameError> {
    let text = std::fs::read_to_string(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => FrameError::Missing(path.to_path_buf()),
        _ => FrameError::Read {
            path: path.to_path_buf(),
            source: e,
        },
    })?;
    serde_json::from_str(&text).map_err(|source| FrameError::Camera {
        path: path.to_path_buf(),
        source,
    })
}

fn open_png(path: &Path) -> Result<image::DynamicImage, FrameError> {
    if !path.exists() {
        return Err(FrameError::Missing(path.to_path_buf()));
    }
    image::ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|source| FrameError::Read {
            path: path.to_path_buf(),
            source,
        })?
        .decode()
        .map_err(|source| FrameError::Decode {
            path: path.to_path_buf(),
            source,
        })
}

fn read_rgb(path: &Path) -> Result<(u32, u32, Vec<u8>), FrameError> {
    let image = open_png(path)?;
    let (w, h) = (image.width(), image.height());
    let rgb = match image {
        image::DynamicImage::ImageRgb8(img) => img.into_raw(),
        // Many tools save RGBA; the alpha channel carries nothing a camera measures.
        image::DynamicImage::ImageRgba8(img) => {
            image::DynamicImage::ImageRgba8(img).to_rgb8().into_raw()
        }
        other => {
            return Err(FrameError::Invalid {
                path: path.to_path_buf(),
                reason: format!("is {:?}, an RGB image must be 8-bit RGB", other.color()),
            });
        }
    };
    Ok((w, h, rgb))
}

fn read_depth(path: &Path) -> Result<(u32, u32, Vec<u16>), FrameError> {
    match open_png(path)? {
        image::DynamicImage::ImageLuma16(img) => Ok((img.width(), img.height(), img.into_raw())),
        other => Err(FrameError::Invalid {
            path: path.to_path_buf(),
            reason: format!(
                "is {:?}, a depth image must be 16-bit single channel (value × depth_scale = metres)",
                other.color()
            ),
        }),
    }
}

fn invalid(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, message)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small_frame() -> Frame {
        let (width, height) = (4u32, 3u32);
        Frame {
            width,
            height,
            rgb: (0..width * height * 3)
                .map(|i| (i * 7 % 256) as u8)
                .collect(),
            depth: (0..width * height)
                .map(|i| if i == 5 { 0.0 } else { 0.5 + 0.001 * i as f32 })
                .collect(),
            intrinsics: Intrinsics {
                fx: 100.0,
                fy: 110.0,
                cx: 2.0,
                cy: 1.5,
            },
            world_from_camera: isometry_from_row_major(&[
                0.0, -1.0, 0.0, 0.3, 1.0, 0.0, 0.0, -0.2, 0.0, 0.0, 1.0, 0.8, 0.0, 0.0, 0.0, 1.0,
            ])
            .expect("rigid"),
            depth_scale: 0.001,
        }
    }

    #[test]
    fn a_written_frame_reads_back_identically() {
        let dir = std::env::temp_dir().join(format!("trex-frame-roundtrip-{}", std::process::id()));
        let frame = small_frame();
        frame.write_dir(&dir).unwrap();
        let read = Frame::load(&dir).unwrap();
        let _ = fs::remove_dir_all(&dir);
        assert_eq!(read.rgb, frame.rgb);
        assert_eq!(read.intrinsics, frame.intrinsics);
        // camera.json holds the pose as a 4×4 matrix, the frame as an isometry (a quaternion):
        // the round trip through the matrix is exact up to rounding.
        let moved = (read.world_from_camera.to_homogeneous()
            - frame.world_from_camera.to_homogeneous())
        .abs()
        .max();
        assert!(moved < 1e-15, "{moved}");
        for (a, b) in read.depth.iter().zip(&frame.depth) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        assert_eq!(read.world_point(1, 1), None, "pixel 5 has no reading");
        // Pixel (0, 0) at 0.5 m: (-0.01, -0.5 × 1.5 / 110, 0.5) in the camera, turned 90° about
        // z and shifted.
        let p = read.world_point(0, 0).expect("a reading");
        let want = Point3::new(0.3 + 0.75 / 110.0, -0.2 - 0.01, 1.3);
        assert!((p - want).norm() < 1e-6, "{p}");
    }

    #[test]
    fn load_errors_name_the_file_keep_the_cause_and_say_whose_fault_they_are() {
        use std::error::Error;
        let dir = std::env::temp_dir().join(format!("trex-frame-errors-{}", std::process::id()));
        small_frame().write_dir(&dir).unwrap();
        let camera = dir.join("camera.json");

        fs::write(&camera, "{\"width\": 4").unwrap();
        let err = Frame::load(&dir).unwrap_err();
        assert!(
            err.to_string()
                .starts_with(&format!("{}: not a camera description: ", camera.display())),
            "{err}"
        );
        assert!(err.is_bad_input());
        assert!(err.source().is_some_and(|e| e.is::<serde_json::Error>()));

        small_frame().write_dir(&dir).unwrap();
        let rgb = dir.join("rgb.png");
        fs::write(&rgb, b"not a png").unwrap();
        let err = Frame::load(&dir).unwrap_err();
        assert!(
            err.to_string()
                .starts_with(&format!("{}: cannot read: ", rgb.display())),
            "{err}"
        );
        assert!(
            err.is_bad_input(),
            "an undecodable image is bad input: {err:?}"
        );
        assert!(err.source().is_some_and(|e| e.is::<image::ImageError>()));

        // A directory where a file should be: it exists, but reading it fails.
        small_frame().write_dir(&dir).unwrap();
        fs::remove_file(&camera).unwrap();
        fs::create_dir(&camera).unwrap();
        let err = Frame::load(&dir).unwrap_err();
        let _ = fs::remove_dir_all(&dir);
        assert!(matches!(err, FrameError::Read { .. }), "{err:?}");
        assert!(!err.is_bad_input());
        assert!(err.source().is_some_and(|e| e.is::<io::Error>()));

        let err = Frame::load(Path::new("/nonexistent/frame")).unwrap_err();
        assert!(
            err.is_bad_input(),
            "a directory that does not exist is bad usage"
        );
    }
}

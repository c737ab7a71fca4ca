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

/// What the reader accepts before it decodes anything, so that a huge or hostile frame is
/// refused by its header instead of filling memory (ARCHITECTURE.md, "Frames").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLimits {
    /// The most pixels an image may have (width × height).
    pub max_pixels: u64,
}

impl FrameLimits {
    /// 4096 × 4096: above every RGB-D camera labs use (a RealSense D435i streams 1280 × 720,
    /// an Azure Kinect's colour camera 4096 × 3072) and about 120 MB once decoded.
    pub const DEFAULT_MAX_PIXELS: u64 = 4096 * 4096;
}

impl Default for FrameLimits {
    fn default() -> Self {
        FrameLimits {
            max_pixels: Self::DEFAULT_MAX_PIXELS,
        }
    }
}

/// The widest focal length the reader accepts, pixels: a 4096-pixel image at this focal
/// length sees 0.2°, narrower than any camera a robot cell uses.
pub const MAX_FOCAL_PX: f64 = 1e6;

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
    #[error("{path}: not a camera description: {}", trex_plan::shorten(&.source.to_string()))]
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

    /// Loads and checks the frame directory `dir`, within the default [`FrameLimits`].
    pub fn load(dir: &Path) -> Result<Frame, FrameError> {
        Self::load_limited(dir, &FrameLimits::default())
    }

    /// Loads and checks the frame directory `dir`; images larger than `limits` allow are
    /// refused from their headers, before they are decoded.
    pub fn load_limited(dir: &Path, limits: &FrameLimits) -> Result<Frame, FrameError> {
        if !dir.is_dir() {
            return Err(FrameError::NoDir(dir.to_path_buf()));
        }
        let camera_path = dir.join("camera.json");
        let camera = read_camera(&camera_path)?;
        let (width, height, rgb) = read_rgb(&dir.join("rgb.png"), limits)?;
        let depth_path = dir.join("depth.png");
        let (dw, dh, raw_depth) = read_depth(&depth_path, limits)?;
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
            if !(1.0..=MAX_FOCAL_PX).contains(&value) {
                return Err(field(
                    name,
                    format!("{value} pixels is not a camera's focal length (1 to {MAX_FOCAL_PX})"),
                ));
            }
        }
        // The principal point lies near the image; one image size beyond its edges leaves
        // room for off-centre crops and rules out values that would put points at 1e297 m.
        for (name, value, size) in [("cx", camera.cx, width), ("cy", camera.cy, height)] {
            let size = f64::from(size);
            if !(value.is_finite() && (-size..=2.0 * size).contains(&value)) {
                return Err(field(
                    name,
                    format!(
                        "{value} is not a principal point for a {size}-pixel axis (between \
                         -{size} and {})",
                        2.0 * size
                    ),
                ));
            }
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
    serde_json::from_str(&text).map_err(|source| match non_json_number(&text, &source) {
        Some((field, token)) => FrameError::Field {
            path: path.to_path_buf(),
            field,
            reason: format!(
                "{token} is not a number JSON can hold (JSON has no NaN or Infinity): \
                     write a finite number"
            ),
        },
        None => FrameError::Camera {
            path: path.to_path_buf(),
            source,
        },
    })
}

/// Where serde_json stopped at `NaN`, `Infinity` or `-Infinity` (which other JSON writers
/// emit for non-finite floats): the camera field whose value it is, and the token.
fn non_json_number(text: &str, error: &serde_json::Error) -> Option<(&'static str, &'static str)> {
    let line = text.lines().nth(error.line().checked_sub(1)?)?;
    let offset = text
        .lines()
        .take(error.line() - 1)
        .map(|l| l.len() + 1)
        .sum::<usize>();
    // serde_json's column is 1-based and points at (or just past) the offending character.
    let at = offset + error.column().min(line.len() + 1).saturating_sub(1);
    let start = text[..at.min(text.len())]
        .rfind([':', ',', '['])
        .map_or(0, |i| i + 1);
    let rest = text[start..].trim_start();
    let token = ["NaN", "-Infinity", "Infinity", "-NaN"]
        .into_iter()
        .find(|t| rest.starts_with(t))?;
    let key_end = text[..start].rfind('"')?;
    let key_start = text[..key_end].rfind('"')? + 1;
    let key = &text[key_start..key_end];
    let field = CAMERA_FIELDS.iter().copied().find(|f| *f == key)?;
    Some((field, token))
}

/// The fields of `camera.json`, as error messages name them.
const CAMERA_FIELDS: [&str; 8] = [
    "width",
    "height",
    "fx",
    "fy",
    "cx",
    "cy",
    "depth_scale",
    "world_from_camera",
];

/// Decodes the image at `path` if its header says it is within `limits`.
fn open_png(path: &Path, limits: &FrameLimits) -> Result<image::DynamicImage, FrameError> {
    if !path.exists() {
        return Err(FrameError::Missing(path.to_path_buf()));
    }
    let read_error = |source| FrameError::Read {
        path: path.to_path_buf(),
        source,
    };
    let decode_error = |source| FrameError::Decode {
        path: path.to_path_buf(),
        source,
    };
    let reader = || {
        image::ImageReader::open(path)
            .and_then(|r| r.with_guessed_format())
            .map_err(read_error)
    };
    let (w, h) = reader()?.into_dimensions().map_err(decode_error)?;
    let pixels = u64::from(w) * u64::from(h);
    if pixels > limits.max_pixels {
        return Err(FrameError::Invalid {
            path: path.to_path_buf(),
            reason: format!(
                "is {w}x{h} ({pixels} pixels), more than the {} this reader accepts \
                 (--max-frame-pixels raises the limit)",
                limits.max_pixels
            ),
        });
    }
    reader()?.decode().map_err(decode_error)
}

fn read_rgb(path: &Path, limits: &FrameLimits) -> Result<(u32, u32, Vec<u8>), FrameError> {
    let image = open_png(path, limits)?;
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

fn read_depth(path: &Path, limits: &FrameLimits) -> Result<(u32, u32, Vec<u16>), FrameError> {
    match open_png(path, limits)? {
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

    /// Rewrites `camera.json` of a written small frame with `edit` applied to its text.
    fn with_camera_text(dir: &Path, edit: impl Fn(&str) -> String) {
        small_frame().write_dir(dir).unwrap();
        let camera = dir.join("camera.json");
        let text = fs::read_to_string(&camera).unwrap();
        fs::write(&camera, edit(&text)).unwrap();
    }

    fn field_error(err: FrameError) -> (&'static str, String) {
        match err {
            FrameError::Field { field, reason, .. } => (field, reason),
            other => panic!("expected a field error, got {other}"),
        }
    }

    #[test]
    fn non_json_numbers_and_unphysical_intrinsics_are_refused_naming_the_field() {
        let dir = std::env::temp_dir().join(format!("trex-frame-fields-{}", std::process::id()));
        // Python's json.dump writes NaN and Infinity for non-finite floats.
        with_camera_text(&dir, |t| t.replace("\"fx\": 100.0", "\"fx\": NaN"));
        let text = fs::read_to_string(dir.join("camera.json")).unwrap();
        assert!(text.contains("NaN"), "the edit applies: {text}");
        let (field, reason) = field_error(Frame::load(&dir).unwrap_err());
        assert_eq!(field, "fx");
        assert!(
            reason.contains("NaN") && reason.contains("JSON has no NaN"),
            "{reason}"
        );

        with_camera_text(&dir, |t| t.replacen("0.3", "-Infinity", 1));
        let (field, reason) = field_error(Frame::load(&dir).unwrap_err());
        assert_eq!(field, "world_from_camera");
        assert!(reason.starts_with("-Infinity"), "{reason}");

        for (from, to, want) in [
            ("\"cx\": 2.0", "\"cx\": 1e300", "cx"),
            ("\"cy\": 1.5", "\"cy\": -7", "cy"),
            ("\"fx\": 100.0", "\"fx\": 1e-300", "fx"),
            ("\"fy\": 110.0", "\"fy\": 1e9", "fy"),
        ] {
            with_camera_text(&dir, |t| t.replace(from, to));
            let text = fs::read_to_string(dir.join("camera.json")).unwrap();
            assert!(text.contains(to), "the edit applies: {text}");
            let (field, reason) = field_error(Frame::load(&dir).unwrap_err());
            assert_eq!(field, want, "{to}: {reason}");
        }
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_image_over_the_pixel_limit_is_refused_from_its_header() {
        let dir = std::env::temp_dir().join(format!("trex-frame-limit-{}", std::process::id()));
        small_frame().write_dir(&dir).unwrap();
        let exact = FrameLimits { max_pixels: 12 };
        assert!(
            Frame::load_limited(&dir, &exact).is_ok(),
            "4x3 is 12 pixels"
        );
        let err = Frame::load_limited(&dir, &FrameLimits { max_pixels: 11 }).unwrap_err();
        let _ = fs::remove_dir_all(&dir);
        assert!(err.is_bad_input());
        let text = err.to_string();
        assert!(
            text.contains("rgb.png")
                && text.contains("4x3 (12 pixels)")
                && text.contains("--max-frame-pixels"),
            "{text}"
        );
    }
}

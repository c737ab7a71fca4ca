//! Frame directories: `rgb.png`, 16-bit `depth.png` and `camera.json`, as DESIGN.md fixes.

use serde::Deserialize;
use std::path::{Path, PathBuf};
use trex_plugin_api::{
    Intrinsics, Request,
    std_types::{ROption, RStr},
};

/// One RGB-D observation, loaded and checked. Depth is converted to metres once, here, so
/// that every tool call borrows the same buffers.
#[derive(Debug, Clone)]
pub struct Frame {
    pub dir: PathBuf,
    pub width: u32,
    pub height: u32,
    /// Row-major RGB8.
    pub rgb: Vec<u8>,
    /// Row-major metres; 0 = no reading.
    pub depth: Vec<f32>,
    pub intrinsics: Intrinsics,
    pub world_from_camera: [f64; 16],
    pub depth_scale: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error("{0}: no such frame directory")]
    NoDir(PathBuf),
    #[error("{0}: missing (a frame directory holds rgb.png, depth.png and camera.json)")]
    Missing(PathBuf),
    #[error("{path}: cannot read: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
    #[error("{path}: field '{field}': {reason}")]
    Field {
        path: PathBuf,
        field: &'static str,
        reason: String,
    },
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
        let world_from_camera = camera
            .world_from_camera
            .to_array()
            .map_err(|reason| field("world_from_camera", reason))?;
        if let Some(problem) = trex_plugin_api::rigid_transform_problem(&world_from_camera) {
            return Err(field(
                "world_from_camera",
                problem.replace("pose", "matrix"),
            ));
        }
        let scale = camera.depth_scale;
        let depth = raw_depth
            .iter()
            .map(|&d| (f64::from(d) * scale) as f32)
            .collect();
        Ok(Frame {
            dir: dir.to_path_buf(),
            width,
            height,
            rgb,
            depth,
            intrinsics,
            world_from_camera,
            depth_scale: scale,
        })
    }

    /// A request borrowing this frame's buffers.
    pub fn request<'a>(&'a self, objects: &'a [RStr<'a>], instruction: &'a str) -> Request<'a> {
        Request {
            width: self.width,
            height: self.height,
            rgb: self.rgb.as_slice().into(),
            depth: self.depth.as_slice().into(),
            intrinsics: self.intrinsics,
            world_from_camera: self.world_from_camera,
            roi: ROption::RNone,
            objects: objects.into(),
            instruction: instruction.into(),
        }
    }
}

fn read_camera(path: &Path) -> Result<CameraJson, FrameError> {
    let text = std::fs::read_to_string(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => FrameError::Missing(path.to_path_buf()),
        _ => FrameError::Read {
            path: path.to_path_buf(),
            reason: e.to_string(),
        },
    })?;
    serde_json::from_str(&text).map_err(|e| FrameError::Invalid {
        path: path.to_path_buf(),
        reason: format!("not a camera description: {e}"),
    })
}

fn open_png(path: &Path) -> Result<image::DynamicImage, FrameError> {
    if !path.exists() {
        return Err(FrameError::Missing(path.to_path_buf()));
    }
    image::ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| FrameError::Read {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?
        .decode()
        .map_err(|e| FrameError::Read {
            path: path.to_path_buf(),
            reason: e.to_string(),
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

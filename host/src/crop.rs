//! Crops as frames, for fine granularity: the frame a sub-image tool's crop stands for, and
//! results found on such a frame mapped back to the full one.
//!
//! A crop keeps the camera: same `world_from_camera`, intrinsics that describe the crop's
//! own pixels (shifted by its offset, scaled if the sub-image tool resampled it). So any tool
//! works on a crop without knowing it, and whatever it reports in the camera frame (points,
//! vectors, poses) holds for the full frame unchanged. Only pixel positions in the crop (a
//! sub-image cut from the crop) need mapping back.

use std::path::{Path, PathBuf};
use trex_frame::Frame;
use trex_plugin_api::{Extraction, Intrinsics, ObjectRepresentation, Representation, SubImage};

/// A crop may be resampled, but not beyond this many times the full frame's pixels: more is
/// a broken sub-image tool, not detail.
pub const MAX_CROP_PIXELS_PER_FRAME_PIXEL: u64 = 16;

/// Why a sub-image cannot stand for part of a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CropError {
    /// The sub-image has no pixels.
    #[error("the sub-image is empty ({width}x{height})")]
    Empty {
        /// The sub-image's width, pixels.
        width: u32,
        /// The sub-image's height, pixels.
        height: u32,
    },
    /// The RGB buffer's length does not match the declared size.
    #[error("the sub-image has {got} bytes, {width}x{height} RGB8 needs {needed}")]
    Bytes {
        /// The bytes the sub-image holds.
        got: usize,
        /// The bytes `width * height * 3` RGB8 needs.
        needed: u64,
        /// The sub-image's width, pixels.
        width: u32,
        /// The sub-image's height, pixels.
        height: u32,
    },
    /// The sub-image has more than [`MAX_CROP_PIXELS_PER_FRAME_PIXEL`] times the frame's pixels.
    #[error(
        "the sub-image is {width}x{height}, more than {MAX_CROP_PIXELS_PER_FRAME_PIXEL} times the {frame_width}x{frame_height} frame"
    )]
    TooLarge {
        /// The sub-image's width, pixels.
        width: u32,
        /// The sub-image's height, pixels.
        height: u32,
        /// The full frame's width, pixels.
        frame_width: u32,
        /// The full frame's height, pixels.
        frame_height: u32,
    },
    /// The sub-image's intrinsics are not finite or have a focal length that is not positive.
    #[error("the sub-image's intrinsics {0:?} are not a camera (focal lengths must be positive)")]
    Intrinsics(Intrinsics),
    /// The sub-image's top-left corner is not a pixel of the frame.
    #[error("the sub-image's offset {offset:?} is outside the {width}x{height} frame")]
    Offset {
        /// The sub-image's top-left corner in the frame, pixels.
        offset: [u32; 2],
        /// The full frame's width, pixels.
        width: u32,
        /// The full frame's height, pixels.
        height: u32,
    },
    /// No crop pixel's ray meets the full image (its columns or its rows all miss).
    #[error("the sub-image shows nothing of the frame (its pixels map outside the image)")]
    Outside,
    /// [`write_frame`] could not write the frame directory.
    #[error("{path}: cannot write: {reason}")]
    Write {
        /// The frame directory.
        path: PathBuf,
        /// The underlying error, as text.
        reason: String,
    },
}

/// The frame `sub` (cut from `full` by a sub-image tool) stands for: its RGB as given, depth
/// sampled from `full` along each crop pixel's ray (nearest full pixel; none outside the
/// image), the crop's intrinsics, `full`'s camera pose and depth scale.
pub fn crop_frame(full: &Frame, sub: &SubImage) -> Result<Frame, CropError> {
    let (width, height) = (sub.width, sub.height);
    if width == 0 || height == 0 {
        return Err(CropError::Empty { width, height });
    }
    let pixels = u64::from(width) * u64::from(height);
    let frame_pixels = u64::from(full.width) * u64::from(full.height);
    if pixels > MAX_CROP_PIXELS_PER_FRAME_PIXEL * frame_pixels.max(1) {
        return Err(CropError::TooLarge {
            width,
            height,
            frame_width: full.width,
            frame_height: full.height,
        });
    }
    if sub.rgb.len() as u64 != 3 * pixels {
        return Err(CropError::Bytes {
            got: sub.rgb.len(),
            needed: 3 * pixels,
            width,
            height,
        });
    }
    let k = sub.intrinsics;
    let valid = [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite()) && k.fx > 0.0 && k.fy > 0.0;
    if !valid {
        return Err(CropError::Intrinsics(k));
    }
    if sub.offset[0] >= full.width || sub.offset[1] >= full.height {
        return Err(CropError::Offset {
            offset: sub.offset,
            width: full.width,
            height: full.height,
        });
    }
    // Per crop column and row, the full image's column and row its ray meets.
    let columns: Vec<Option<usize>> = (0..width)
        .map(|i| {
            full_index(
                f64::from(i),
                k.cx,
                k.fx,
                &full.intrinsics,
                Axis::U,
                full.width,
            )
        })
        .collect();
    let rows: Vec<Option<usize>> = (0..height)
        .map(|j| {
            full_index(
                f64::from(j),
                k.cy,
                k.fy,
                &full.intrinsics,
                Axis::V,
                full.height,
            )
        })
        .collect();
    if columns.iter().all(Option::is_none) || rows.iter().all(Option::is_none) {
        return Err(CropError::Outside);
    }
    let stride = full.width as usize;
    let mut depth = Vec::with_capacity(pixels as usize);
    for row in &rows {
        for column in &columns {
            depth.push(match (row, column) {
                (Some(v), Some(u)) => full.depth[v * stride + u],
                _ => 0.0,
            });
        }
    }
    Ok(Frame {
        width,
        height,
        rgb: sub.rgb.to_vec(),
        depth,
        intrinsics: k,
        world_from_camera: full.world_from_camera,
        depth_scale: full.depth_scale,
    })
}

#[derive(Clone, Copy)]
enum Axis {
    U,
    V,
}

/// The full image's pixel index whose centre is nearest to crop pixel `i`'s ray, or `None`
/// outside the image. A crop pixel at `i` looks along `(i − c)/f`; the full image sees that
/// direction at `f_full·(i − c)/f + c_full`.
fn full_index(i: f64, c: f64, f: f64, full: &Intrinsics, axis: Axis, limit: u32) -> Option<usize> {
    let (f_full, c_full) = match axis {
        Axis::U => (full.fx, full.cx),
        Axis::V => (full.fy, full.cy),
    };
    let x = (f_full * (i - c) / f + c_full).round();
    (x >= 0.0 && x < f64::from(limit)).then_some(x as usize)
}

/// The full frame's pixel seen at pixel `(x, y)` of `crop` (nearest, clamped to the image).
pub fn full_pixel(crop: &Frame, full: &Frame, [x, y]: [u32; 2]) -> [u32; 2] {
    let map = |i: u32, c: f64, f: f64, f_full: f64, c_full: f64, limit: u32| {
        let v = (f_full * (f64::from(i) - c) / f + c_full).round();
        v.clamp(0.0, f64::from(limit.saturating_sub(1))) as u32
    };
    let (k, kf) = (&crop.intrinsics, &full.intrinsics);
    [
        map(x, k.cx, k.fx, kf.fx, kf.cx, full.width),
        map(y, k.cy, k.fy, kf.fy, kf.cy, full.height),
    ]
}

/// A representation a tool gave on `crop`, as it reads on `full`. Camera-frame geometry is
/// the same in both (the crop keeps the camera); a sub-image cut from the crop gets its
/// offset in the full image, and keeps its intrinsics, which already describe its own pixels
/// in the shared camera.
pub fn map_back(representation: Representation, crop: &Frame, full: &Frame) -> Representation {
    match representation {
        // Camera frame: unchanged.
        Representation::Points(p) => Representation::Points(p),
        Representation::Vectors(v) => Representation::Vectors(v),
        Representation::Pose(p) => Representation::Pose(p),
        // Pixel space: the offset moves to the full image.
        Representation::SubImage(mut s) => {
            s.offset = full_pixel(crop, full, s.offset);
            Representation::SubImage(s)
        }
        // No geometry.
        Representation::StateMachine(m) => Representation::StateMachine(m),
        Representation::Order(o) => Representation::Order(o),
    }
}

/// A whole answer a tool gave on `crop`, as it reads on `full` (see [`map_back`]); what it did
/// not find stays missing.
pub fn map_back_all(answer: Extraction, crop: &Frame, full: &Frame) -> Extraction {
    let mut mapped = Extraction {
        missing: answer.missing,
        ..Extraction::default()
    };
    for o in answer.objects {
        mapped.objects.push(ObjectRepresentation {
            representation: map_back(o.representation, crop, full),
            ..o
        });
    }
    mapped
}

/// A file-name-safe, readable name for an object: `red block` → `red-block`.
pub fn slug(object: &str) -> String {
    let mut out = String::new();
    for c in object.trim().chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('-') && !out.is_empty() {
            out.push('-');
        }
    }
    let out = out.trim_end_matches('-').to_string();
    if out.is_empty() {
        "object".to_string()
    } else {
        out
    }
}

/// Writes `frame` as a frame directory `dir` (rgb.png, depth.png, camera.json).
pub fn write_frame(frame: &Frame, dir: &Path) -> Result<(), CropError> {
    frame.write_dir(dir).map_err(|e| CropError::Write {
        path: dir.to_path_buf(),
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_plugin_api::Point3;

    fn full() -> Frame {
        let (width, height) = (8u32, 6u32);
        Frame {
            width,
            height,
            rgb: (0..width * height * 3).map(|i| (i % 251) as u8).collect(),
            depth: (0..width * height).map(|i| 1.0 + i as f32 * 0.01).collect(),
            intrinsics: Intrinsics {
                fx: 10.0,
                fy: 12.0,
                cx: 3.5,
                cy: 2.5,
            },
            world_from_camera: trex_geometry::Isometry3::identity(),
            depth_scale: 0.001,
        }
    }

    fn plain_crop(full: &Frame, x: u32, y: u32, w: u32, h: u32) -> SubImage {
        let mut rgb = Vec::new();
        for v in y..y + h {
            let start = 3 * (v * full.width + x) as usize;
            rgb.extend_from_slice(&full.rgb[start..start + 3 * w as usize]);
        }
        SubImage {
            offset: [x, y],
            width: w,
            height: h,
            rgb: rgb.into(),
            intrinsics: full.intrinsics.cropped(x, y),
        }
    }

    #[test]
    fn a_plain_crop_has_the_frames_depth_and_the_same_rays() {
        let full = full();
        let sub = plain_crop(&full, 2, 1, 4, 3);
        let crop = crop_frame(&full, &sub).expect("a valid crop");
        for v in 0..3 {
            for u in 0..4 {
                assert_eq!(
                    crop.depth[(v * 4 + u) as usize],
                    full.depth[((v + 1) * 8 + u + 2) as usize]
                );
                // The same ray: back-projecting the crop pixel gives the full pixel's point.
                let z = 1.0;
                let a = crop.intrinsics.back_project(f64::from(u), f64::from(v), z);
                let b = full
                    .intrinsics
                    .back_project(f64::from(u + 2), f64::from(v + 1), z);
                assert!((a.x - b.x).abs() < 1e-12 && (a.y - b.y).abs() < 1e-12);
                assert_eq!(full_pixel(&crop, &full, [u, v]), [u + 2, v + 1]);
            }
        }
        assert_eq!(crop.world_from_camera, full.world_from_camera);
    }

    #[test]
    fn an_upsampled_crop_samples_the_nearest_full_pixel() {
        let full = full();
        // 2× of the 4×3 crop at (2, 1), with the intrinsics an upsampling tool gives.
        let k = 2.0;
        let f = full.intrinsics;
        let sub = SubImage {
            offset: [2, 1],
            width: 8,
            height: 6,
            rgb: vec![7u8; 8 * 6 * 3].into(),
            intrinsics: Intrinsics {
                fx: k * f.fx,
                fy: k * f.fy,
                cx: k * (f.cx - 2.0 + 0.5) - 0.5,
                cy: k * (f.cy - 1.0 + 0.5) - 0.5,
            },
        };
        let crop = crop_frame(&full, &sub).expect("valid");
        // Output pixels 0,1 → source 2; 2,3 → 3; … (each source pixel covers two).
        for j in 0..6u32 {
            for i in 0..8u32 {
                let (u, v) = (2 + i / 2, 1 + j / 2);
                assert_eq!(
                    crop.depth[(j * 8 + i) as usize],
                    full.depth[(v * 8 + u) as usize],
                    "{i},{j}"
                );
            }
        }
        assert_eq!(full_pixel(&crop, &full, [0, 0]), [2, 1]);
        assert_eq!(full_pixel(&crop, &full, [7, 5]), [5, 3]);
    }

    #[test]
    fn broken_sub_images_are_refused() {
        let full = full();
        let good = plain_crop(&full, 0, 0, 2, 2);
        let mut s = good.clone();
        s.width = 0;
        assert!(matches!(
            crop_frame(&full, &s),
            Err(CropError::Empty { .. })
        ));
        let mut s = good.clone();
        s.rgb.pop();
        assert!(matches!(
            crop_frame(&full, &s),
            Err(CropError::Bytes { .. })
        ));
        let mut s = good.clone();
        s.intrinsics.fx = 0.0;
        assert!(matches!(
            crop_frame(&full, &s),
            Err(CropError::Intrinsics(_))
        ));
        let mut s = good.clone();
        s.offset = [8, 0];
        assert!(matches!(
            crop_frame(&full, &s),
            Err(CropError::Offset { .. })
        ));
        let mut s = good.clone();
        s.intrinsics.cx = -1000.0;
        assert_eq!(crop_frame(&full, &s), Err(CropError::Outside));
        let mut s = good;
        s.width = 100;
        s.height = 100;
        s.rgb = vec![0u8; 3 * 100 * 100].into();
        assert!(matches!(
            crop_frame(&full, &s),
            Err(CropError::TooLarge { .. })
        ));
    }

    #[test]
    fn only_pixel_positions_move_back() {
        let full = full();
        let crop = crop_frame(&full, &plain_crop(&full, 2, 1, 4, 3)).expect("valid");
        let points = Representation::Points(vec![Point3::new(0.1, 0.2, 0.3)].into());
        assert_eq!(map_back(points.clone(), &crop, &full), points);
        let inner = SubImage {
            offset: [1, 1],
            width: 2,
            height: 2,
            rgb: vec![0u8; 12].into(),
            intrinsics: crop.intrinsics.cropped(1, 1),
        };
        match map_back(Representation::SubImage(inner.clone()), &crop, &full) {
            Representation::SubImage(s) => {
                assert_eq!(s.offset, [3, 2]);
                // Its intrinsics were right already: the full image's, shifted to (3, 2).
                assert_eq!(s.intrinsics, full.intrinsics.cropped(3, 2));
                assert_eq!(s.intrinsics, inner.intrinsics);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn slugs_are_file_names() {
        assert_eq!(slug("red block"), "red-block");
        assert_eq!(slug("  Mug_01 / left "), "mug-01-left");
        assert_eq!(slug("../.."), "object");
    }
}

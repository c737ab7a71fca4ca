//! Pixels out of image messages: raw `sensor_msgs/Image` encodings and compressed images,
//! each checked against the frame limits before anything is decoded. Errors are reasons; the
//! caller names the bag and the topic.

use crate::msg::{CompressedImage, Image};
use std::io::Cursor;
use trex_frame::FrameLimits;

/// Metres per unit of a 16-bit depth image (ROS 2's `16UC1` convention: millimetres).
pub const MM: f64 = 0.001;

/// What an image topic carries, judged from one message's encoding or format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Content {
    /// A colour image this reader decodes.
    Color,
    /// A depth image this reader decodes.
    Depth,
    /// Neither (infrared, mono, Bayer, …).
    Other,
}

const COLOR_ENCODINGS: [&str; 4] = ["rgb8", "bgr8", "rgba8", "bgra8"];
const DEPTH_ENCODINGS: [&str; 3] = ["16UC1", "mono16", "32FC1"];

/// What a raw image of `encoding` is.
pub fn raw_content(encoding: &str) -> Content {
    if COLOR_ENCODINGS.contains(&encoding) {
        Content::Color
    } else if DEPTH_ENCODINGS.contains(&encoding) {
        Content::Depth
    } else {
        Content::Other
    }
}

/// What a compressed image of `format` is: image_transport writes `"<encoding>; <codec>
/// compressed …"` or `"<encoding>; compressedDepth png"`, other drivers just `jpeg` or `png`.
pub fn compressed_content(format: &str) -> Content {
    let f = format.to_ascii_lowercase();
    let depthy = f.contains("compresseddepth")
        || ["16uc1", "mono16", "32fc1"]
            .iter()
            .any(|e| f.trim_start().starts_with(e));
    if depthy {
        Content::Depth
    } else if f.contains("png") || f.contains("jpeg") || f.contains("jpg") {
        Content::Color
    } else {
        Content::Other
    }
}

fn check_limit(width: u32, height: u32, limits: &FrameLimits) -> Result<(), String> {
    let pixels = u64::from(width) * u64::from(height);
    if pixels > limits.max_pixels {
        return Err(format!(
            "a {width}x{height} image ({pixels} pixels) is over the limit of {} pixels \
             (--max-frame-pixels)",
            limits.max_pixels
        ));
    }
    if pixels == 0 {
        return Err(format!("a {width}x{height} image has no pixels"));
    }
    Ok(())
}

/// The rows of a raw image, `bpp` bytes a pixel, after checking `step` and the buffer's size.
fn rows<'a>(image: &Image<'a>, bpp: u32) -> Result<impl Iterator<Item = &'a [u8]>, String> {
    let (w, h, step) = (
        u64::from(image.width),
        u64::from(image.height),
        u64::from(image.step),
    );
    let row = w * u64::from(bpp);
    if step < row {
        return Err(format!(
            "step {step} is less than {w} pixels x {bpp} bytes ({} encoding)",
            image.encoding
        ));
    }
    let need = step * h;
    if (image.data.len() as u64) < need {
        return Err(format!(
            "data has {} bytes, a {w}x{h} {} image with step {step} needs {need}",
            image.data.len(),
            image.encoding
        ));
    }
    // Both fit in memory (they are within the buffer's length).
    let (row, step) = (row as usize, step as usize);
    let data = image.data;
    Ok((0..image.height as usize).map(move |r| &data[r * step..r * step + row]))
}

/// RGB8 pixels of a raw colour image (`rgb8`, `bgr8`, `rgba8`, `bgra8`).
pub fn color_raw(image: &Image, limits: &FrameLimits) -> Result<Vec<u8>, String> {
    check_limit(image.width, image.height, limits)?;
    let (bpp, bgr) = match image.encoding.as_str() {
        "rgb8" => (3, false),
        "bgr8" => (3, true),
        "rgba8" => (4, false),
        "bgra8" => (4, true),
        other => {
            return Err(format!(
                "encoding '{other}' is not a colour encoding this reader decodes (rgb8, bgr8, \
                 rgba8, bgra8)"
            ));
        }
    };
    let mut rgb = Vec::with_capacity(image.width as usize * image.height as usize * 3);
    for row in rows(image, bpp)? {
        for px in row.chunks_exact(bpp as usize) {
            if bgr {
                rgb.extend_from_slice(&[px[2], px[1], px[0]]);
            } else {
                rgb.extend_from_slice(&px[..3]);
            }
        }
    }
    Ok(rgb)
}

/// Metres of a raw depth image: `16UC1`/`mono16` millimetres, `32FC1` metres; 0 where there
/// is no reading (0, NaN, ±∞ or negative).
pub fn depth_raw(image: &Image, limits: &FrameLimits) -> Result<Vec<f32>, String> {
    check_limit(image.width, image.height, limits)?;
    let big = image.is_bigendian != 0;
    let mut depth = Vec::with_capacity(image.width as usize * image.height as usize);
    match image.encoding.as_str() {
        "16UC1" | "mono16" => {
            for row in rows(image, 2)? {
                depth.extend(row.chunks_exact(2).map(|b| {
                    let v = if big {
                        u16::from_be_bytes([b[0], b[1]])
                    } else {
                        u16::from_le_bytes([b[0], b[1]])
                    };
                    (f64::from(v) * MM) as f32
                }));
            }
        }
        "32FC1" => {
            for row in rows(image, 4)? {
                depth.extend(row.chunks_exact(4).map(|b| {
                    let b = [b[0], b[1], b[2], b[3]];
                    let v = if big {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    if v.is_finite() && v > 0.0 { v } else { 0.0 }
                }));
            }
        }
        other => {
            return Err(format!(
                "encoding '{other}' is not a depth encoding this reader decodes (16UC1 in mm, \
                 mono16, 32FC1 in m)"
            ));
        }
    }
    Ok(depth)
}

const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";

fn reader(data: &[u8], format: image::ImageFormat) -> image::ImageReader<Cursor<&[u8]>> {
    image::ImageReader::with_format(Cursor::new(data), format)
}

/// Decodes `data` as `format` after reading its size from the header and checking it.
fn decode_checked(
    data: &[u8],
    format: image::ImageFormat,
    limits: &FrameLimits,
) -> Result<image::DynamicImage, String> {
    let name = format!("{format:?}").to_uppercase();
    let (w, h) = reader(data, format)
        .into_dimensions()
        .map_err(|e| format!("not a {name} image: {e}"))?;
    check_limit(w, h, limits)?;
    reader(data, format)
        .decode()
        .map_err(|e| format!("cannot decode the {name} image: {e}"))
}

/// Width, height and RGB8 pixels of a compressed colour image (PNG or JPEG).
pub fn color_compressed(
    image: &CompressedImage,
    limits: &FrameLimits,
) -> Result<(u32, u32, Vec<u8>), String> {
    let f = image.format.to_ascii_lowercase();
    let format = if f.contains("jpeg") || f.contains("jpg") {
        image::ImageFormat::Jpeg
    } else if f.contains("png") {
        image::ImageFormat::Png
    } else {
        return Err(format!(
            "format '{}' is not a colour format this reader decodes (png, jpeg)",
            image.format
        ));
    };
    let decoded = decode_checked(image.data, format, limits)?;
    Ok((
        decoded.width(),
        decoded.height(),
        decoded.to_rgb8().into_raw(),
    ))
}

/// Width, height and metres of a compressed depth image: a 16-bit PNG of millimetres, bare
/// or behind compressed_depth_image_transport's 12-byte header.
pub fn depth_compressed(
    image: &CompressedImage,
    limits: &FrameLimits,
) -> Result<(u32, u32, Vec<f32>), String> {
    let f = image.format.to_ascii_lowercase();
    if f.trim_start().starts_with("32fc1") {
        return Err(format!(
            "format '{}': compressed 32FC1 depth (quantised inverse depth) is not decoded; \
             record 16UC1 depth",
            image.format
        ));
    }
    let data = if image.data.starts_with(PNG_MAGIC) {
        image.data
    } else if image
        .data
        .get(12..)
        .is_some_and(|d| d.starts_with(PNG_MAGIC))
    {
        &image.data[12..]
    } else {
        return Err(format!(
            "format '{}': the data is not a PNG (bare or behind compressedDepth's 12-byte header)",
            image.format
        ));
    };
    let decoded = decode_checked(data, image::ImageFormat::Png, limits)?;
    let (w, h) = (decoded.width(), decoded.height());
    match decoded {
        image::DynamicImage::ImageLuma16(gray) => Ok((
            w,
            h,
            gray.into_raw()
                .into_iter()
                .map(|v| (f64::from(v) * MM) as f32)
                .collect(),
        )),
        other => Err(format!(
            "format '{}': the depth PNG is {:?}, not 16-bit grey (millimetres)",
            image.format,
            other.color()
        )),
    }
}

//! # LocalSubImageExtractor
//!
//! The RGB crop around an object, for tools that should look closer (the host's fine
//! granularity runs another tool on the crop with the crop's intrinsics).
//!
//! The object is segmented by colour ([`trex_vision::segment`]: the colour word in its name
//! or a configured HSV range, largest connected component). Its bounding box is grown by
//! `padding_px` plus `padding_fraction` of the box's longer side on every side, then to at
//! least `min_size_px` square around its centre (a far, small object still gets context),
//! and clipped to the image. The answer is the crop's pixels, its offset (top-left corner in
//! the full image) and its intrinsics (the full image's principal point shifted by the
//! offset; focal lengths unchanged).
//!
//! With `upsample = k` (an integer, default 1: no resampling) the crop is enlarged k times
//! (each pixel repeated k × k times: colour is not interpolated, so that every pixel's colour
//! and the depth the host samples along its ray come from the same real pixel), so that a tool run on it sees a small, far object with k² times the pixels —
//! what makes the host's fine granularity worth it for tools that work in pixels (a colour
//! mask's opening and minimum area, a detector's input size). The factor is lowered so that
//! the result's longer side stays within `max_upsampled_px` (default 512): a large object's
//! crop is already detailed enough. The intrinsics follow the resampling: focal lengths × k,
//! and the principal point `k·(c − offset + ½) − ½` (pixel centres at integer coordinates).

use serde_json::Value;
use trex_plugin_api::{
    Extraction, Host, InputKind, Intrinsics, Manifest, Plugin, PluginError, Representation,
    RepresentationKind, Request, Roi, SubImage, export_plugin,
};
use trex_vision::config::Config;
use trex_vision::segment::{self, SEGMENT_KEYS, Segmenter};

/// The registry name.
pub const NAME: &str = "LocalSubImageExtractor";

const OWN_KEYS: &[&str] = &[
    "padding_px",
    "padding_fraction",
    "min_size_px",
    "upsample",
    "max_upsampled_px",
];

/// Enough context around a box for a detector or a VLM to see what the object touches.
const DEFAULT_PADDING_PX: u64 = 16;
const DEFAULT_PADDING_FRACTION: f64 = 0.1;
/// Crops smaller than this are hard to use for anything downstream (a VLM sees a blur).
const DEFAULT_MIN_SIZE_PX: u64 = 48;
/// No resampling unless asked for.
const DEFAULT_UPSAMPLE: u64 = 1;
const MAX_UPSAMPLE: u64 = 8;
/// Beyond this an enlarged crop costs more than it shows.
const DEFAULT_MAX_UPSAMPLED_PX: u64 = 512;

/// The tool, opened with its config: the colour segmentation and how the crop is padded,
/// sized and upsampled.
#[derive(Debug)]
pub struct SubImageTool {
    segmenter: Segmenter,
    padding_px: u32,
    padding_fraction: f64,
    min_size_px: u32,
    upsample: u32,
    max_upsampled_px: u32,
}

impl Plugin for SubImageTool {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::Object])
            .output(
                RepresentationKind::SubImage,
                "sub_image : the RGB crop around the object (its box plus padding), with the crop's offset in the full image and the crop's camera intrinsics",
            )
            .format(serde_json::json!({"type": "RGB_image", "shape": ["H", "W", 3]}))
            .summary(
                "Segments the object by the colour word in its name (or a configured HSV range: mask, \
                 opening, largest connected component), grows its bounding box by a fixed padding \
                 (and to a minimum size), clips it to the image and crops, optionally enlarging the \
                 crop by an integer factor (nearest pixel, not interpolated); returns the crop, its offset and its \
                 intrinsics (principal point shifted by the offset, scaled with the crop).",
            )
            // Measured with `cargo bench` (release, 640×480 workbench frame, on a 2-core machine
            // shared with other builds, load 2–4): 0.7–1.2 ms median for one
            // object, 4.1–6.6 ms for five.
            .prior_s(0.001)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        // `erode_px` shapes the back-projected surface, which a crop never uses.
        let keys: Vec<&str> = SEGMENT_KEYS
            .iter()
            .filter(|k| **k != "erode_px")
            .chain(OWN_KEYS)
            .copied()
            .collect();
        let config = Config::new(config, &keys)?;
        Ok(SubImageTool {
            segmenter: Segmenter::from_config(&config)?,
            padding_px: config.integer("padding_px", DEFAULT_PADDING_PX, 0, 4096)? as u32,
            padding_fraction: config.number(
                "padding_fraction",
                DEFAULT_PADDING_FRACTION,
                0.0,
                10.0,
            )?,
            min_size_px: config.integer("min_size_px", DEFAULT_MIN_SIZE_PX, 1, 4096)? as u32,
            upsample: config.integer("upsample", DEFAULT_UPSAMPLE, 1, MAX_UPSAMPLE)? as u32,
            max_upsampled_px: config.integer(
                "max_upsampled_px",
                DEFAULT_MAX_UPSAMPLED_PX,
                1,
                16384,
            )? as u32,
        })
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let objects = segment::distinct_objects(request);
        for object in &objects {
            self.segmenter
                .appearance(object)
                .map_err(|e| e.for_object(object))?;
        }
        // Object by object: one not found is missing, the others are answered.
        Extraction::per_object(objects, |object| {
            let segment_error = |e: trex_vision::segment::SegmentError| e.for_object(object);
            let look = self.segmenter.appearance(object).map_err(segment_error)?;
            let found = self.segmenter.find(request, &look).map_err(segment_error)?;
            let crop = self.crop_box(found.bbox, request.width, request.height);
            let factor = self.factor_for(crop);
            let sub = if factor > 1 {
                upsampled(request, crop, factor)
            } else {
                cut(request, crop)
            };
            Ok((Representation::SubImage(sub), None))
        })
    }
}

export_plugin!(SubImageTool);

impl SubImageTool {
    /// The crop for an object whose box is `bbox`, in a `width`×`height` image.
    pub fn crop_box(&self, bbox: Roi, width: u32, height: u32) -> Roi {
        let longer = f64::from(bbox.width.max(bbox.height));
        let pad = f64::from(self.padding_px) + self.padding_fraction * longer;
        // Work in f64 pixel edges: [x0, x1) × [y0, y1).
        let (mut x0, mut y0) = (f64::from(bbox.x) - pad, f64::from(bbox.y) - pad);
        let (mut x1, mut y1) = (
            f64::from(bbox.x + bbox.width) + pad,
            f64::from(bbox.y + bbox.height) + pad,
        );
        let min = f64::from(self.min_size_px);
        for (lo, hi) in [(&mut x0, &mut x1), (&mut y0, &mut y1)] {
            let grow = (min - (*hi - *lo)).max(0.0) / 2.0;
            *lo -= grow;
            *hi += grow;
        }
        let clip = |v: f64, max: u32| v.round().clamp(0.0, f64::from(max)) as u32;
        let (x0, x1) = (clip(x0, width), clip(x1, width));
        let (y0, y1) = (clip(y0, height), clip(y1, height));
        Roi {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    }
}

impl SubImageTool {
    /// The upsampling factor for a crop: `upsample`, lowered until the longer side fits
    /// `max_upsampled_px` (never below 1).
    pub fn factor_for(&self, crop: Roi) -> u32 {
        let longer = crop.width.max(crop.height).max(1);
        (self.max_upsampled_px / longer).clamp(1, self.upsample)
    }
}

/// The pixels of `roi` (inside the image) enlarged `factor` times, each source pixel
/// repeated `factor × factor` times (nearest neighbour), with the intrinsics of the enlarged
/// pixels. Not interpolated: the host samples the crop's depth at the nearest full pixel
/// along each crop pixel's ray (`trex_host::crop`), which is this same source pixel, so every
/// crop pixel's colour and depth are one real pixel's. Bilinear colour gave an object's edge
/// pixels its colour with the table's depth behind it: a box tool's extent grew 5 cm.
fn upsampled(request: &Request<'_>, roi: Roi, factor: u32) -> SubImage {
    let rgb = request.rgb.as_slice();
    let (w, h) = (roi.width * factor, roi.height * factor);
    let k = f64::from(factor);
    let stride = 3 * request.width as usize;
    let mut out = Vec::with_capacity(3 * w as usize * h as usize);
    for y in 0..h {
        let source = (roi.y + y / factor) as usize * stride;
        let row = &rgb[source..source + stride];
        for x in 0..w {
            let i = 3 * (roi.x + x / factor) as usize;
            out.extend_from_slice(&row[i..i + 3]);
        }
    }
    let full = request.intrinsics;
    SubImage {
        offset: [roi.x, roi.y],
        width: w,
        height: h,
        rgb: out.into(),
        intrinsics: Intrinsics {
            fx: k * full.fx,
            fy: k * full.fy,
            cx: k * (full.cx - f64::from(roi.x) + 0.5) - 0.5,
            cy: k * (full.cy - f64::from(roi.y) + 0.5) - 0.5,
        },
    }
}

/// The pixels of `roi` (inside the image) as a sub-image with its intrinsics.
fn cut(request: &Request<'_>, roi: Roi) -> SubImage {
    let rgb = request.rgb.as_slice();
    let stride = 3 * request.width as usize;
    let mut out = Vec::with_capacity(3 * roi.width as usize * roi.height as usize);
    for v in roi.y..roi.y + roi.height {
        let start = v as usize * stride + 3 * roi.x as usize;
        out.extend_from_slice(&rgb[start..start + 3 * roi.width as usize]);
    }
    SubImage {
        offset: [roi.x, roi.y],
        width: roi.width,
        height: roi.height,
        rgb: out.into(),
        intrinsics: request.intrinsics.cropped(roi.x, roi.y),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use trex_plugin_api::ErrorKind;

    fn tool(config: Value) -> SubImageTool {
        SubImageTool::open(&config).expect("opens")
    }

    #[test]
    fn the_manifest_is_valid() {
        assert_eq!(SubImageTool::manifest().problems(), Vec::<String>::new());
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({"padding": 3}), "'padding'"),
            (json!({"erode_px": 1}), "'erode_px'"),
            (json!({"padding_px": -3}), "'padding_px'"),
            (json!({"padding_fraction": "a lot"}), "'padding_fraction'"),
            (json!({"min_size_px": 0}), "'min_size_px'"),
            (json!({"upsample": 0}), "'upsample'"),
            (json!({"upsample": 2.5}), "'upsample'"),
            (json!({"max_upsampled_px": 0}), "'max_upsampled_px'"),
            (json!({"colors": {"mug": {"s_min": 2}}}), "colors.\"mug\""),
        ] {
            let e = SubImageTool::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput);
            assert!(e.message.contains(key), "{e} should name {key}");
        }
    }

    #[test]
    fn boxes_are_padded_grown_and_clipped() {
        let t = tool(json!({"padding_px": 10, "padding_fraction": 0.0, "min_size_px": 1}));
        let b = Roi {
            x: 100,
            y: 50,
            width: 40,
            height: 20,
        };
        assert_eq!(
            t.crop_box(b, 640, 480),
            Roi {
                x: 90,
                y: 40,
                width: 60,
                height: 40
            }
        );
        let corner = Roi {
            x: 2,
            y: 3,
            width: 10,
            height: 10,
        };
        assert_eq!(
            t.crop_box(corner, 640, 480),
            Roi {
                x: 0,
                y: 0,
                width: 22,
                height: 23
            }
        );
        let t = tool(json!({"padding_px": 0, "padding_fraction": 0.5, "min_size_px": 100}));
        // 0.5 × 40 = 20 px each side (80 × 60), then grown to 100 px around the centre.
        assert_eq!(
            t.crop_box(b, 640, 480),
            Roi {
                x: 70,
                y: 10,
                width: 100,
                height: 100
            }
        );
    }
}

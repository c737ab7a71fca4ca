//! Finding one named object in a frame by colour, and the 3D points of its visible surface.
//!
//! The object's colour comes from a configured HSV range (`colors."<object>"`) or from the
//! colour word in its name ("red block"). Its pixels are the largest connected component of
//! the colour mask after a morphological opening. Every classical tool segments this way,
//! with the same config keys ([`SEGMENT_KEYS`]), so a registry file reads the same for all.

use crate::color::{self, HsvRange};
use crate::config::{Config, ConfigError, bad_value, object_key};
use crate::geometry::{self, OutlierRejection};
use crate::mask::{Mask, grow, intersect};
use crate::{Connectivity, Labeling};
use trex_plugin_api::{PluginError, Point3, Request, Roi};

/// The config keys [`Segmenter::from_config`] reads.
pub const SEGMENT_KEYS: &[&str] = &["colors", "min_area_px", "open_radius_px", "erode_px"];

/// A 10×10 patch: the smallest object worth reporting at arm's length in 640×480; anything
/// smaller is a reflection or stray pixels.
pub const DEFAULT_MIN_AREA_PX: u64 = 100;
/// A 3×3 opening removes single-pixel speckle and one-pixel bridges between objects.
pub const DEFAULT_OPEN_RADIUS_PX: u64 = 1;
/// One pixel off the mask's rim before back-projecting: on a real sensor the silhouette
/// pixels mix object and background depth (flying pixels); they would pull fits outwards.
pub const DEFAULT_ERODE_PX: u64 = 1;

/// Fewer depth readings than this on an object is too little to compute any geometry.
pub const MIN_DEPTH_READINGS: usize = 10;

/// How a tool finds objects by colour.
#[derive(Clone, Debug, PartialEq)]
pub struct Segmenter {
    /// Explicit ranges by object name (lower-cased, trimmed).
    colors: Vec<(String, HsvRange)>,
    /// Smallest component that counts as the object, pixels (config `min_area_px`).
    pub min_area_px: usize,
    /// Radius of the morphological opening applied to the colour mask, pixels (config
    /// `open_radius_px`; 0: none).
    pub open_radius_px: u32,
    /// Pixels taken off the mask's rim before back-projecting (config `erode_px`).
    pub erode_px: u32,
}

impl Default for Segmenter {
    fn default() -> Self {
        Segmenter {
            colors: Vec::new(),
            min_area_px: DEFAULT_MIN_AREA_PX as usize,
            open_radius_px: DEFAULT_OPEN_RADIUS_PX as u32,
            erode_px: DEFAULT_ERODE_PX as u32,
        }
    }
}

/// What an object looks like, and how to say so in a message.
#[derive(Clone, Debug, PartialEq)]
pub struct Appearance {
    /// The colours the object's pixels have.
    pub hsv: HsvRange,
    /// What is looked for, in words, for messages: `red pixels`, or the configured range
    /// (`pixels in the configured colors."cup" range`).
    pub described: String,
}

/// Why an object was not segmented.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SegmentError {
    /// The caller's mistake: nothing says what colour the object is.
    #[error("cannot tell what '{0}' looks like: name a colour or configure colors.\"{0}\"")]
    NoAppearance(String),
    /// No pixel of the object's colour in the search region (what was looked for, described).
    #[error("no {0} in the search region")]
    Absent(String),
    /// Pixels of the colour, but no component large enough.
    #[error(
        "no region of {described} of at least min_area_px = {min_area_px} px (the largest has {largest} px)"
    )]
    TooSmall {
        /// What was looked for, described.
        described: String,
        /// The smallest area that counts, pixels.
        min_area_px: usize,
        /// The largest component's area, pixels.
        largest: usize,
    },
    /// The segment has too few depth readings for any geometry.
    #[error("only {readings} of its {area} px have a depth reading (need {needed})")]
    NoDepth {
        /// Pixels with a reading.
        readings: usize,
        /// Pixels in the segment.
        area: usize,
        /// Readings needed.
        needed: usize,
    },
}

impl SegmentError {
    /// The plugin error for `object`: an unreadable name is bad input, the rest not found.
    pub fn for_object(self, object: &str) -> PluginError {
        match self {
            SegmentError::NoAppearance(_) => {
                PluginError::bad_input(self.to_string()).for_object(object)
            }
            other => PluginError::not_found(object, other.to_string()),
        }
    }
}

/// One object's pixels: the largest component of its colour mask.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// Over the component's bounding box; only the component's pixels are set.
    pub mask: Mask,
    /// The component's bounding box in the image, pixels.
    pub bbox: Roi,
    /// The component's pixel count.
    pub area: usize,
}

impl Segmenter {
    /// Reads [`SEGMENT_KEYS`] from a tool's config (the caller has checked for unknown keys).
    pub fn from_config(config: &Config<'_>) -> Result<Self, ConfigError> {
        Ok(Segmenter {
            colors: parse_colors(config)?,
            min_area_px: config.integer("min_area_px", DEFAULT_MIN_AREA_PX, 1, 10_000_000)?
                as usize,
            open_radius_px: config.integer("open_radius_px", DEFAULT_OPEN_RADIUS_PX, 0, 20)? as u32,
            erode_px: config.integer("erode_px", DEFAULT_ERODE_PX, 0, 20)? as u32,
        })
    }

    /// The configured range for `object`, else the colour word in its name.
    pub fn appearance(&self, object: &str) -> Result<Appearance, SegmentError> {
        let key = object_key(object);
        if let Some((_, hsv)) = self.colors.iter().find(|(name, _)| *name == key) {
            return Ok(Appearance {
                hsv: *hsv,
                described: format!("pixels in the configured colors.\"{object}\" range"),
            });
        }
        color::colour_in_name(object)
            .map(|c| Appearance {
                hsv: c.hsv,
                described: format!("{} pixels", c.word),
            })
            .ok_or_else(|| SegmentError::NoAppearance(object.to_string()))
    }

    /// The object's pixels inside the request's search region.
    pub fn find(&self, request: &Request<'_>, look: &Appearance) -> Result<Segment, SegmentError> {
        self.find_in(request, request.search_region(), look)
    }

    /// The object's pixels inside `region`.
    pub fn find_in(
        &self,
        request: &Request<'_>,
        region: Roi,
        look: &Appearance,
    ) -> Result<Segment, SegmentError> {
        let mask = color::mask(request, &look.hsv, region).open(self.open_radius_px);
        let labeling = Labeling::of(&mask, Connectivity::Eight);
        let Some(blob) = labeling.largest(self.min_area_px) else {
            let largest = labeling
                .components()
                .iter()
                .map(|c| c.area)
                .max()
                .unwrap_or(0);
            return Err(if largest == 0 {
                SegmentError::Absent(look.described.clone())
            } else {
                SegmentError::TooSmall {
                    described: look.described.clone(),
                    min_area_px: self.min_area_px,
                    largest,
                }
            });
        };
        Ok(Segment {
            mask: labeling.mask_of(blob),
            bbox: blob.bbox,
            area: blob.area,
        })
    }

    /// The camera-frame points of the segment's surface: the mask eroded by `erode_px` (but
    /// never to nothing), back-projected, depth outliers removed by MAD.
    pub fn surface(
        &self,
        request: &Request<'_>,
        segment: &Segment,
    ) -> Result<SurfacePoints, SegmentError> {
        // Erode over the bounding box grown by the radius: erosion keeps pixels on the border
        // of the mask's own region (an object cut by a region of interest keeps its cut edge),
        // and the component's region is its bounding box, whose rim is the object's rim.
        let image = Roi {
            x: 0,
            y: 0,
            width: request.width,
            height: request.height,
        };
        let grown = intersect(grow(segment.bbox, self.erode_px + 1), image);
        let eroded = Mask::from_fn(grown, |u, v| segment.mask.contains(u, v)).erode(self.erode_px);
        // A thin object can vanish under erosion; its rim is then all there is.
        let mask = if eroded.count() >= MIN_DEPTH_READINGS {
            &eroded
        } else {
            &segment.mask
        };
        let mut surface = SurfacePoints::default();
        for (u, v) in mask.pixels() {
            if let Some(p) = request.point_at(u, v) {
                surface.points.push(p);
                surface.pixels.push((u, v));
            }
        }
        if surface.points.len() < MIN_DEPTH_READINGS {
            return Err(SegmentError::NoDepth {
                readings: surface.points.len(),
                area: segment.area,
                needed: MIN_DEPTH_READINGS,
            });
        }
        surface.reject_depth_outliers(OutlierRejection::default());
        Ok(surface)
    }

    /// [`Segmenter::appearance`], [`Segmenter::find`] and [`Segmenter::surface`] in one go,
    /// with errors for `object`.
    pub fn object_surface(
        &self,
        request: &Request<'_>,
        object: &str,
    ) -> Result<(Segment, SurfacePoints), PluginError> {
        let look = self.appearance(object).map_err(|e| e.for_object(object))?;
        let segment = self
            .find(request, &look)
            .map_err(|e| e.for_object(object))?;
        let surface = self
            .surface(request, &segment)
            .map_err(|e| e.for_object(object))?;
        Ok((segment, surface))
    }
}

/// Back-projected points and the pixels they came from, index for index.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfacePoints {
    /// Camera-frame points, metres.
    pub points: Vec<Point3>,
    /// The pixel `(u, v)` each point was seen at.
    pub pixels: Vec<(u32, u32)>,
}

impl SurfacePoints {
    /// The number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Drops the points whose depth is an outlier (and their pixels).
    pub fn reject_depth_outliers(&mut self, rejection: OutlierRejection) {
        let depths: Vec<f64> = self.points.iter().map(|p| p.z).collect();
        let Some((med, mad)) = geometry::median_and_mad(&depths) else {
            return;
        };
        let threshold = (rejection.k * geometry::MAD_TO_SIGMA * mad).max(rejection.min_threshold_m);
        let keep: Vec<bool> = depths
            .iter()
            .map(|z| (z - med).abs() <= threshold)
            .collect();
        let mut k = keep.iter();
        self.points.retain(|_| *k.next().unwrap_or(&false));
        let mut k = keep.iter();
        self.pixels.retain(|_| *k.next().unwrap_or(&false));
    }
}

fn parse_colors(config: &Config<'_>) -> Result<Vec<(String, HsvRange)>, ConfigError> {
    let entries = match config.get("colors") {
        None => return Ok(Vec::new()),
        Some(serde_json::Value::Object(entries)) => entries,
        Some(other) => {
            return Err(bad_value(
                "colors",
                other,
                "a table of object name → HSV range",
            ));
        }
    };
    let mut colors = Vec::with_capacity(entries.len());
    for (name, range) in entries {
        let key = object_key(name);
        let range = HsvRange::from_json(range).map_err(|e| ConfigError::Invalid {
            key: format!("colors.\"{name}\""),
            reason: e.to_string(),
        })?;
        if let Some(other) = entries.keys().find(|n| *n != name && object_key(n) == key) {
            return Err(ConfigError::Invalid {
                key: format!("colors.\"{name}\""),
                reason: format!(
                    "colors.\"{other}\" names the same object (names are case-insensitive)"
                ),
            });
        }
        colors.push((key, range));
    }
    Ok(colors)
}

/// The objects asked for, each once, in order: answering a repeated name twice would make
/// the result invalid.
pub fn distinct_objects<'a>(request: &Request<'a>) -> Vec<&'a str> {
    let mut objects: Vec<&str> = Vec::new();
    for o in request.objects() {
        if !objects.contains(&o) {
            objects.push(o);
        }
    }
    objects
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use trex_plugin_api::{ErrorKind, IDENTITY, Intrinsics};

    fn segmenter(config: serde_json::Value) -> Result<Segmenter, ConfigError> {
        Segmenter::from_config(&Config::new(&config, SEGMENT_KEYS)?)
    }

    #[test]
    fn config_is_read_and_checked() {
        assert_eq!(segmenter(json!({})), Ok(Segmenter::default()));
        let s = segmenter(json!({"colors": {"Mug": {"h_min": 20}}, "erode_px": 0})).expect("ok");
        assert_eq!(s.erode_px, 0);
        assert_eq!(s.appearance("mug").expect("configured").hsv.h_min, 20.0);
        for (config, key) in [
            (json!({"colors": []}), "'colors'"),
            (json!({"colors": {"mug": {"h_min": 400}}}), "colors.\"mug\""),
            (
                json!({"colors": {"mug": {}, "MUG": {}}}),
                "names the same object",
            ),
            (json!({"min_area_px": 0}), "'min_area_px'"),
            (json!({"erode_px": 99}), "'erode_px'"),
        ] {
            let e = segmenter(config).unwrap_err().to_string();
            assert!(e.contains(key), "{e} should name {key}");
        }
    }

    #[test]
    fn a_square_is_found_and_its_surface_back_projected() {
        let (w, h) = (40u32, 30u32);
        let mut rgb = vec![120u8; (w * h * 3) as usize];
        let mut depth = vec![1.0f32; (w * h) as usize];
        for v in 10..20 {
            for u in 5..17 {
                let i = (v * w + u) as usize;
                rgb[3 * i..3 * i + 3].copy_from_slice(&[210, 20, 20]);
                depth[i] = 0.8;
            }
        }
        depth[(15 * w + 10) as usize] = 0.0;
        let request = Request {
            width: w,
            height: h,
            rgb: rgb.as_slice().into(),
            depth: depth.as_slice().into(),
            intrinsics: Intrinsics {
                fx: 50.0,
                fy: 50.0,
                cx: 20.0,
                cy: 15.0,
            },
            world_from_camera: IDENTITY,
            roi: None.into(),
            objects: Default::default(),
            instruction: "".into(),
        };
        let s = Segmenter::default();
        let (segment, surface) = s.object_surface(&request, "red cup").expect("found");
        assert_eq!(segment.area, 120);
        assert_eq!(
            segment.bbox,
            Roi {
                x: 5,
                y: 10,
                width: 12,
                height: 10
            }
        );
        // Eroded by one pixel: 10×8, less the hole.
        assert_eq!(surface.len(), 79);
        assert!(surface.points.iter().all(|p| (p.z - 0.8).abs() < 1e-6));
        let e = s.object_surface(&request, "blue cup").unwrap_err();
        assert_eq!(e.kind, ErrorKind::NotFound);
        let e = s.object_surface(&request, "cup").unwrap_err();
        assert_eq!(e.kind, ErrorKind::BadInput);
        let no_depth = vec![0.0f32; (w * h) as usize];
        let request = Request {
            depth: no_depth.as_slice().into(),
            ..request
        };
        let e = s.object_surface(&request, "red cup").unwrap_err();
        assert_eq!(e.kind, ErrorKind::NotFound);
        assert!(e.message.contains("depth"), "{e}");
    }
}

//! Colour: RGB→HSV, HSV ranges (named or from config), and colour masks.
//!
//! Hue is in degrees `[0, 360)`, saturation and value in `[0, 1]`. A range whose `h_min` is
//! greater than its `h_max` wraps through 0° (red is `h_min = 345, h_max = 15`).

use crate::mask::{Mask, intersect};
use serde::{Deserialize, Serialize};
use trex_plugin_api::{Request, Roi};

/// A colour in HSV.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hsv {
    /// Degrees in `[0, 360)`; 0 for greys, which have no hue.
    pub h: f32,
    /// Saturation, in `[0, 1]`.
    pub s: f32,
    /// Value (the largest channel / 255), in `[0, 1]`.
    pub v: f32,
}

/// Converts 8-bit RGB to HSV (the usual hexcone model).
pub fn rgb_to_hsv([r, g, b]: [u8; 3]) -> Hsv {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let chroma = max - min;
    Hsv {
        h: hue(r, g, b, max, chroma),
        s: if max == 0 {
            0.0
        } else {
            f32::from(chroma) / f32::from(max)
        },
        v: f32::from(max) / 255.0,
    }
}

/// Hue in degrees of a colour whose largest channel is `max` and whose chroma (max − min) is
/// `chroma`; 0 when `chroma` is 0.
fn hue(r: u8, g: u8, b: u8, max: u8, chroma: u8) -> f32 {
    if chroma == 0 {
        return 0.0;
    }
    let (rf, gf, bf, c) = (f32::from(r), f32::from(g), f32::from(b), f32::from(chroma));
    let sector = if max == r {
        (gf - bf) / c
    } else if max == g {
        (bf - rf) / c + 2.0
    } else {
        (rf - gf) / c + 4.0
    };
    let h = 60.0 * sector;
    if h < 0.0 { h + 360.0 } else { h }
}

/// A box in HSV space. Every limit is inclusive; missing limits in config default to the
/// widest (`h` 0..360, `s` and `v` 0..1).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HsvRange {
    /// Lowest hue, degrees (above `h_max`: the range wraps through 0°).
    #[serde(default)]
    pub h_min: f64,
    /// Highest hue, degrees.
    #[serde(default = "full_hue")]
    pub h_max: f64,
    /// Lowest saturation, 0..=1.
    #[serde(default)]
    pub s_min: f64,
    /// Highest saturation, 0..=1.
    #[serde(default = "one")]
    pub s_max: f64,
    /// Lowest value, 0..=1.
    #[serde(default)]
    pub v_min: f64,
    /// Highest value, 0..=1.
    #[serde(default = "one")]
    pub v_max: f64,
}

fn full_hue() -> f64 {
    360.0
}

fn one() -> f64 {
    1.0
}

/// Why an [`HsvRange`] from config is unusable.
#[derive(Debug, thiserror::Error)]
pub enum RangeError {
    /// Not a table of the six limits (an unknown key, a string for a number, …).
    #[error(transparent)]
    Syntax(serde_json::Error),
    /// A limit outside the range of its channel.
    #[error("{field} = {value} is outside {lo}..={hi}")]
    OutOfBounds {
        /// The limit's name (`h_min`, …).
        field: &'static str,
        /// Its value.
        value: f64,
        /// The channel's lowest value.
        lo: f64,
        /// The channel's highest value.
        hi: f64,
    },
    /// A minimum above its maximum (saturation or value; hue may wrap).
    #[error("{min_field} = {min} is greater than {max_field} = {max}")]
    Inverted {
        /// The minimum's name (`s_min` or `v_min`).
        min_field: &'static str,
        /// Its value.
        min: f64,
        /// The maximum's name.
        max_field: &'static str,
        /// Its value.
        max: f64,
    },
}

impl HsvRange {
    /// A range from its six limits (unchecked; see [`HsvRange::validate`]).
    pub const fn new(h: (f64, f64), s: (f64, f64), v: (f64, f64)) -> Self {
        HsvRange {
            h_min: h.0,
            h_max: h.1,
            s_min: s.0,
            s_max: s.1,
            v_min: v.0,
            v_max: v.1,
        }
    }

    /// Parses and checks a range from a config value such as
    /// `{"h_min": 200, "h_max": 250, "s_min": 0.4}`.
    pub fn from_json(value: &serde_json::Value) -> Result<Self, RangeError> {
        let range = HsvRange::deserialize(value).map_err(RangeError::Syntax)?;
        range.validate()?;
        Ok(range)
    }

    /// Checks the limits: hue within 0..=360, saturation and value within 0..=1, and minimum
    /// ≤ maximum for saturation and value (hue may wrap, so `h_min > h_max` is allowed).
    pub fn validate(&self) -> Result<(), RangeError> {
        let bounded = [
            ("h_min", self.h_min, 360.0),
            ("h_max", self.h_max, 360.0),
            ("s_min", self.s_min, 1.0),
            ("s_max", self.s_max, 1.0),
            ("v_min", self.v_min, 1.0),
            ("v_max", self.v_max, 1.0),
        ];
        for (field, value, hi) in bounded {
            // `!(..contains)` also rejects NaN.
            if !(0.0..=hi).contains(&value) {
                return Err(RangeError::OutOfBounds {
                    field,
                    value,
                    lo: 0.0,
                    hi,
                });
            }
        }
        let ordered = [
            ("s_min", self.s_min, "s_max", self.s_max),
            ("v_min", self.v_min, "v_max", self.v_max),
        ];
        for (min_field, min, max_field, max) in ordered {
            if min > max {
                return Err(RangeError::Inverted {
                    min_field,
                    min,
                    max_field,
                    max,
                });
            }
        }
        Ok(())
    }

    /// Whether every hue is allowed.
    pub fn any_hue(&self) -> bool {
        self.h_min <= 0.0 && self.h_max >= 360.0
    }

    /// Whether an HSV colour falls in the range (limits inclusive, hue wrapping).
    pub fn contains(&self, hsv: Hsv) -> bool {
        self.compiled().contains(hsv)
    }

    /// Whether an RGB colour falls in the range.
    pub fn contains_rgb(&self, rgb: [u8; 3]) -> bool {
        self.compiled().contains_rgb(rgb)
    }

    fn compiled(&self) -> Compiled {
        Compiled {
            h_min: self.h_min as f32,
            h_max: self.h_max as f32,
            any_hue: self.any_hue(),
            s_min: self.s_min as f32,
            s_max: self.s_max as f32,
            v_min: self.v_min as f32,
            v_max: self.v_max as f32,
        }
    }
}

/// An [`HsvRange`] in the types the per-pixel test uses.
#[derive(Clone, Copy)]
struct Compiled {
    h_min: f32,
    h_max: f32,
    any_hue: bool,
    s_min: f32,
    s_max: f32,
    v_min: f32,
    v_max: f32,
}

impl Compiled {
    fn contains(&self, hsv: Hsv) -> bool {
        let in_sv = (self.s_min..=self.s_max).contains(&hsv.s)
            && (self.v_min..=self.v_max).contains(&hsv.v);
        in_sv && self.hue_ok(hsv.h, hsv.s > 0.0)
    }

    /// The per-pixel test. Value and saturation are checked before the hue division, because
    /// most pixels of a scene (table, walls, shadows) fail there and never pay for the hue.
    #[inline]
    fn contains_rgb(&self, [r, g, b]: [u8; 3]) -> bool {
        let max = r.max(g).max(b);
        let v = f32::from(max) / 255.0;
        if v < self.v_min || v > self.v_max {
            return false;
        }
        let chroma = max - r.min(g).min(b);
        let s = if max == 0 {
            0.0
        } else {
            f32::from(chroma) / f32::from(max)
        };
        if s < self.s_min || s > self.s_max {
            return false;
        }
        self.any_hue || self.hue_ok(hue(r, g, b, max, chroma), chroma > 0)
    }

    /// Whether hue `h` is in range; a grey (`has_hue` false) has no hue and so matches only a
    /// range that allows every hue.
    fn hue_ok(&self, h: f32, has_hue: bool) -> bool {
        if self.any_hue {
            return true;
        }
        if !has_hue {
            return false;
        }
        if self.h_min <= self.h_max {
            (self.h_min..=self.h_max).contains(&h)
        } else {
            h >= self.h_min || h <= self.h_max
        }
    }
}

/// The per-pixel test of [`mask`], table-driven: for each possible `max(r, g, b)`, whether
/// its value passes and which chromas (`max − min`) give a passing saturation. The tables
/// are filled with the very expressions [`Compiled::contains_rgb`] evaluates, so the answers
/// are identical (a test checks it); per pixel only integer compares remain before the hue,
/// which the few chromatic survivors pay for. Building the tables costs a few microseconds,
/// once per mask.
struct PixelTest {
    range: Compiled,
    v_ok: [bool; 256],
    /// Passing chromas for each `max` are `chroma_lo[max]..=chroma_hi[max]` (empty when
    /// `lo > hi`).
    chroma_lo: [u16; 256],
    chroma_hi: [u16; 256],
}

impl PixelTest {
    fn new(range: Compiled) -> Self {
        let mut test = PixelTest {
            range,
            v_ok: [false; 256],
            chroma_lo: [1; 256],
            chroma_hi: [0; 256],
        };
        for max in 0..=255u8 {
            let v = f32::from(max) / 255.0;
            test.v_ok[max as usize] = !(v < range.v_min || v > range.v_max);
            let s_of = |chroma: u16| {
                if max == 0 {
                    0.0
                } else {
                    f32::from(chroma as u8) / f32::from(max)
                }
            };
            // Saturation rises with chroma at a fixed max, so the passing chromas are one
            // interval: the first that reaches s_min to the last that stays within s_max.
            let chromas: Vec<u16> = (0..=u16::from(max)).collect();
            let lo = chromas.partition_point(|&c| s_of(c) < range.s_min);
            let hi = chromas.partition_point(|&c| s_of(c) <= range.s_max);
            if lo < hi {
                test.chroma_lo[max as usize] = lo as u16;
                test.chroma_hi[max as usize] = (hi - 1) as u16;
            }
        }
        test
    }

    #[inline]
    fn contains(&self, [r, g, b]: [u8; 3]) -> bool {
        let max = r.max(g).max(b);
        if !self.v_ok[max as usize] {
            return false;
        }
        let chroma = max - r.min(g).min(b);
        let c = u16::from(chroma);
        if c < self.chroma_lo[max as usize] || c > self.chroma_hi[max as usize] {
            return false;
        }
        self.range.any_hue || self.range.hue_ok(hue(r, g, b, max, chroma), chroma > 0)
    }
}

/// A colour word and the HSV range it stands for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColorRange {
    /// The canonical colour word, e.g. `"grey"` for both "grey" and "gray".
    pub word: &'static str,
    /// The colours the word covers.
    pub hsv: HsvRange,
}

/// The named colours, with their aliases.
///
/// Hue bands are contiguous and do not overlap, so a "red" mask never picks up an orange
/// object. The saturation floors keep the table, walls and greys out of the chromatic
/// colours; the value floors are low because the faces of an object turned away from the
/// light are dark but still its colour. Brown is dark orange: it shares orange's hues and is
/// told apart by value. These are defaults for typical indoor lighting; a scene that defeats
/// them should configure explicit ranges.
pub const NAMED_COLOURS: &[(&[&str], ColorRange)] = &[
    (
        &["red"],
        named("red", (345.0, 15.0), (0.45, 1.0), (0.15, 1.0)),
    ),
    (
        &["orange"],
        named("orange", (15.0, 40.0), (0.45, 1.0), (0.55, 1.0)),
    ),
    (
        &["yellow"],
        named("yellow", (40.0, 70.0), (0.40, 1.0), (0.30, 1.0)),
    ),
    (
        &["green"],
        named("green", (70.0, 165.0), (0.30, 1.0), (0.12, 1.0)),
    ),
    (
        &["cyan", "turquoise"],
        named("cyan", (165.0, 195.0), (0.30, 1.0), (0.15, 1.0)),
    ),
    (
        &["blue"],
        named("blue", (195.0, 255.0), (0.30, 1.0), (0.12, 1.0)),
    ),
    (
        &["purple", "violet"],
        named("purple", (255.0, 290.0), (0.30, 1.0), (0.12, 1.0)),
    ),
    (
        &["pink", "magenta"],
        named("pink", (290.0, 345.0), (0.25, 1.0), (0.30, 1.0)),
    ),
    (
        &["brown"],
        named("brown", (15.0, 40.0), (0.35, 1.0), (0.10, 0.55)),
    ),
    (
        &["white"],
        named("white", (0.0, 360.0), (0.0, 0.15), (0.80, 1.0)),
    ),
    (
        &["grey", "gray"],
        named("grey", (0.0, 360.0), (0.0, 0.15), (0.25, 0.80)),
    ),
    (
        &["black"],
        named("black", (0.0, 360.0), (0.0, 1.0), (0.0, 0.25)),
    ),
];

const fn named(word: &'static str, h: (f64, f64), s: (f64, f64), v: (f64, f64)) -> ColorRange {
    ColorRange {
        word,
        hsv: HsvRange::new(h, s, v),
    }
}

/// The range of a single colour word ("red", "Gray"), if it is one.
pub fn named_colour(word: &str) -> Option<ColorRange> {
    NAMED_COLOURS
        .iter()
        .find(|(aliases, _)| aliases.iter().any(|a| a.eq_ignore_ascii_case(word)))
        .map(|(_, range)| *range)
}

/// The colour named in an object name: the first word of `name` that is a colour word
/// ("red block" → red, "the Gray mug" → grey). Words are split at anything that is not a
/// letter, so "red-ish" counts but "redwood" does not.
pub fn colour_in_name(name: &str) -> Option<ColorRange> {
    name.split(|c: char| !c.is_alphabetic())
        .filter(|w| !w.is_empty())
        .find_map(named_colour)
}

/// The pixels of `roi` (clipped to the image) whose colour is in `range`, in one pass over
/// the request's RGB.
pub fn mask(request: &Request<'_>, range: &HsvRange, roi: Roi) -> Mask {
    let image = Roi {
        x: 0,
        y: 0,
        width: request.width,
        height: request.height,
    };
    let region = intersect(roi, image);
    let test = PixelTest::new(range.compiled());
    let rgb = request.rgb.as_slice();
    let stride = 3 * request.width as usize;
    let mut m = Mask::new(region);
    let (x0, w) = (region.x as usize, region.width as usize);
    for (row, out) in (region.y as usize..).zip(m.rows_mut()) {
        let line = &rgb[row * stride + 3 * x0..row * stride + 3 * (x0 + w)];
        for (px, bit) in line.chunks_exact(3).zip(out.iter_mut()) {
            *bit = test.contains([px[0], px[1], px[2]]);
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_plugin_api::{IDENTITY, Intrinsics};

    #[test]
    fn hsv_of_primaries_and_greys() {
        assert_eq!(
            rgb_to_hsv([255, 0, 0]),
            Hsv {
                h: 0.0,
                s: 1.0,
                v: 1.0
            }
        );
        assert_eq!(rgb_to_hsv([0, 255, 0]).h, 120.0);
        assert_eq!(rgb_to_hsv([0, 0, 255]).h, 240.0);
        assert_eq!(rgb_to_hsv([255, 255, 0]).h, 60.0);
        assert_eq!(rgb_to_hsv([255, 0, 255]).h, 300.0);
        assert_eq!(rgb_to_hsv([0, 255, 255]).h, 180.0);
        assert_eq!(
            rgb_to_hsv([128, 128, 128]),
            Hsv {
                h: 0.0,
                s: 0.0,
                v: 128.0 / 255.0
            }
        );
        assert_eq!(
            rgb_to_hsv([0, 0, 0]),
            Hsv {
                h: 0.0,
                s: 0.0,
                v: 0.0
            }
        );
        let crimson = rgb_to_hsv([220, 20, 60]);
        assert!((crimson.h - 348.0).abs() < 0.1, "{crimson:?}");
    }

    #[test]
    fn red_wraps_through_zero() {
        let red = named_colour("red").expect("red is a colour").hsv;
        assert!(red.contains_rgb([200, 30, 30]));
        assert!(red.contains_rgb([200, 30, 60]), "hue ~350");
        assert!(red.contains_rgb([200, 60, 30]), "hue ~11");
        assert!(!red.contains_rgb([200, 120, 30]), "orange");
        assert!(
            !red.contains_rgb([150, 140, 140]),
            "a reddish grey is not red"
        );
        assert!(
            red.contains_rgb([60, 8, 8]),
            "a shaded red face is still red"
        );
    }

    #[test]
    fn the_common_colour_words_are_told_apart() {
        let samples: &[(&str, [u8; 3])] = &[
            ("red", [210, 25, 25]),
            ("orange", [240, 140, 20]),
            ("yellow", [230, 210, 30]),
            ("green", [30, 170, 40]),
            ("cyan", [20, 200, 210]),
            ("blue", [25, 40, 200]),
            ("purple", [120, 30, 190]),
            ("pink", [230, 60, 170]),
            ("brown", [110, 65, 25]),
            ("white", [240, 240, 235]),
            ("grey", [128, 128, 130]),
            ("black", [15, 15, 18]),
        ];
        for (word, rgb) in samples {
            let hits: Vec<&str> = NAMED_COLOURS
                .iter()
                .filter(|(_, c)| c.hsv.contains_rgb(*rgb))
                .map(|(_, c)| c.word)
                .collect();
            assert_eq!(hits, vec![*word], "{rgb:?}");
        }
    }

    #[test]
    fn colour_words_in_names() {
        assert_eq!(colour_in_name("red block").map(|c| c.word), Some("red"));
        assert_eq!(colour_in_name("the Gray mug").map(|c| c.word), Some("grey"));
        assert_eq!(colour_in_name("grey mug").map(|c| c.word), Some("grey"));
        assert_eq!(
            colour_in_name("small_blue_cube").map(|c| c.word),
            Some("blue")
        );
        assert_eq!(colour_in_name("mug"), None);
        assert_eq!(colour_in_name("redwood box"), None, "whole words only");
        assert_eq!(
            colour_in_name("blue and white bowl").map(|c| c.word),
            Some("blue")
        );
    }

    #[test]
    fn ranges_from_config() {
        let r = HsvRange::from_json(&serde_json::json!({"h_min": 200, "h_max": 250, "s_min": 0.4}))
            .expect("a valid range");
        assert_eq!(r, HsvRange::new((200.0, 250.0), (0.4, 1.0), (0.0, 1.0)));
        let err = HsvRange::from_json(&serde_json::json!({"h_min": 200, "hue": 3})).unwrap_err();
        assert!(err.to_string().contains("hue"), "{err}");
        let err = HsvRange::from_json(&serde_json::json!({"s_min": 1.5})).unwrap_err();
        assert!(err.to_string().contains("s_min"), "{err}");
        let err =
            HsvRange::from_json(&serde_json::json!({"v_min": 0.8, "v_max": 0.2})).unwrap_err();
        assert!(err.to_string().contains("v_min"), "{err}");
        let err = HsvRange::from_json(&serde_json::json!({"h_min": "red"})).unwrap_err();
        assert!(matches!(err, RangeError::Syntax(_)), "{err}");
        let wrapping =
            HsvRange::from_json(&serde_json::json!({"h_min": 350, "h_max": 10})).expect("wraps");
        assert!(wrapping.contains(rgb_to_hsv([250, 0, 10])));
    }

    #[test]
    fn the_mask_test_agrees_with_the_range_test_everywhere() {
        let mut ranges: Vec<HsvRange> = NAMED_COLOURS.iter().map(|(_, c)| c.hsv).collect();
        ranges.push(HsvRange::new((0.0, 360.0), (0.0, 1.0), (0.0, 1.0)));
        ranges.push(HsvRange::new((200.0, 250.0), (0.4, 0.6), (0.3, 0.31)));
        ranges.push(HsvRange::new((350.0, 10.0), (1.0, 1.0), (0.0, 0.0)));
        for range in ranges {
            let compiled = range.compiled();
            let test = PixelTest::new(compiled);
            for r in (0..=255u8).step_by(5).chain([1, 254]) {
                for g in (0..=255u8).step_by(5).chain([1, 254]) {
                    for b in (0..=255u8).step_by(5).chain([1, 254]) {
                        let rgb = [r, g, b];
                        assert_eq!(
                            test.contains(rgb),
                            compiled.contains_rgb(rgb),
                            "{range:?} {rgb:?}"
                        );
                    }
                }
            }
            // Every max and chroma at the edges of the tables.
            for max in 0..=255u8 {
                for min in [0, max / 2, max.saturating_sub(1), max] {
                    let rgb = [max, min, min / 2 + max / 2];
                    assert_eq!(
                        test.contains(rgb),
                        compiled.contains_rgb(rgb),
                        "{range:?} {rgb:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn greys_do_not_match_hue_ranges() {
        let any_s = HsvRange::new((345.0, 15.0), (0.0, 1.0), (0.0, 1.0));
        assert!(!any_s.contains_rgb([100, 100, 100]));
        assert!(!any_s.contains(rgb_to_hsv([100, 100, 100])));
    }

    #[test]
    fn mask_covers_the_coloured_pixels_of_the_roi() {
        let (w, h) = (8u32, 6u32);
        let mut rgb = vec![90u8; (w * h * 3) as usize];
        for (u, v) in [(1, 1), (2, 1), (6, 4)] {
            let i = 3 * (v * w + u) as usize;
            rgb[i..i + 3].copy_from_slice(&[220, 20, 20]);
        }
        let depth = vec![0.5f32; (w * h) as usize];
        let request = Request {
            width: w,
            height: h,
            rgb: rgb.as_slice().into(),
            depth: depth.as_slice().into(),
            intrinsics: Intrinsics {
                fx: 10.0,
                fy: 10.0,
                cx: 4.0,
                cy: 3.0,
            },
            world_from_camera: IDENTITY,
            roi: None.into(),
            objects: Default::default(),
            instruction: "".into(),
        };
        let red = named_colour("red").expect("red").hsv;
        let all = mask(&request, &red, request.search_region());
        assert_eq!(
            all.pixels().collect::<Vec<_>>(),
            vec![(1, 1), (2, 1), (6, 4)]
        );
        let left = mask(
            &request,
            &red,
            Roi {
                x: 0,
                y: 0,
                width: 4,
                height: 100,
            },
        );
        assert_eq!(
            left.region(),
            Roi {
                x: 0,
                y: 0,
                width: 4,
                height: 6
            },
            "clipped to the image"
        );
        assert_eq!(left.pixels().collect::<Vec<_>>(), vec![(1, 1), (2, 1)]);
    }
}

//! Masks from the image: by colour (`color_mask`, `hsv_mask`, `rgb_distance_mask`), by depth
//! (`depth_mask`), by height (`height_mask`), and a mask's highest surface (`top_face`).
//! Each charges the pixels it looks at: the search region, or the mask's region.

use super::{Context, OpError, OpResult, area_of};
use trex_vision::Mask;
use trex_vision::color::{self, HsvRange, NAMED_COLOURS};
use trex_vision::geometry;

/// `top_face` keeps pixels within this many metres of the highest level.
pub const DEFAULT_TOP_BAND_M: f64 = 0.008;
/// The highest level is this quantile of the heights (not the maximum: stray pixels).
const TOP_QUANTILE: f64 = 0.95;

/// The pixels of the search region of the colour `name` names (a colour word, or an
/// object name holding one).
pub(crate) fn color_mask(c: &Context, name: &str) -> OpResult<Mask> {
    let range = color::colour_in_name(name).ok_or_else(|| {
        OpError::new(format!(
            "color_mask(\"{name}\"): no colour word in it (known: {}); for other colours use \
             hsv_mask or rgb_distance_mask",
            colour_words()
        ))
    })?;
    let region = c.frame.search_region;
    c.charge(area_of(region))?;
    Ok(color::mask(&c.frame.request(), &range.hsv, region))
}

fn colour_words() -> String {
    let words: Vec<&str> = NAMED_COLOURS
        .iter()
        .flat_map(|(a, _)| a.iter().copied())
        .collect();
    words.join(", ")
}

/// Hue in `h_lo..h_hi` degrees (wrapping through 0 when `h_lo > h_hi`), saturation ≥
/// `s_min`, value ≥ `v_min`.
pub(crate) fn hsv_mask(
    c: &Context,
    h_lo: f64,
    h_hi: f64,
    s_min: f64,
    v_min: f64,
) -> OpResult<Mask> {
    let range = HsvRange::new((h_lo, h_hi), (s_min, 1.0), (v_min, 1.0));
    range
        .validate()
        .map_err(|e| OpError::new(format!("hsv_mask(h_lo, h_hi, s_min, v_min): {e}")))?;
    let region = c.frame.search_region;
    c.charge(area_of(region))?;
    Ok(color::mask(&c.frame.request(), &range, region))
}

/// Colours within `tol` (Euclidean, 0–255 units) of `[r, g, b]`.
pub(crate) fn rgb_distance_mask(c: &Context, r: f64, g: f64, b: f64, tol: f64) -> OpResult<Mask> {
    if tol < 0.0 {
        return Err(OpError::new(format!(
            "rgb_distance_mask(r, g, b, tol): tol must be ≥ 0, found {tol}"
        )));
    }
    let region = c.frame.search_region;
    c.charge(area_of(region))?;
    let target = [r, g, b];
    let tol2 = tol * tol;
    Ok(Mask::from_fn(region, |u, v| {
        let px = c.frame.rgb_at(u, v);
        let d2: f64 = (0..3).map(|i| (f64::from(px[i]) - target[i]).powi(2)).sum();
        d2 <= tol2
    }))
}

/// A depth reading in `lo..=hi` metres.
pub(crate) fn depth_mask(c: &Context, lo: f64, hi: f64) -> OpResult<Mask> {
    let region = c.frame.search_region;
    c.charge(area_of(region))?;
    Ok(Mask::from_fn(region, |u, v| {
        c.frame.depth_at(u, v).is_some_and(|z| z >= lo && z <= hi)
    }))
}

/// A 3D point `lo..=hi` metres high in the world frame.
pub(crate) fn height_mask(c: &Context, lo: f64, hi: f64) -> OpResult<Mask> {
    let region = c.frame.search_region;
    c.charge(area_of(region))?;
    Ok(Mask::from_fn(region, |u, v| {
        c.frame.point_at(u, v).is_some_and(|p| {
            let h = c.frame.world_height(p);
            h >= lo && h <= hi
        })
    }))
}

/// The pixels of `m` within `band` metres of its top level (world z).
pub(crate) fn top_face(c: &Context, m: &Mask, band: f64) -> OpResult<Mask> {
    c.charge(area_of(m.region()))?;
    let mut seen: Vec<((u32, u32), f64)> = Vec::new();
    for (u, v) in m.pixels() {
        if let Some(p) = c.frame.point_at(u, v) {
            seen.push(((u, v), c.frame.world_height(p)));
        }
    }
    let mut heights: Vec<f64> = seen.iter().map(|(_, h)| *h).collect();
    let mut out = Mask::new(m.region());
    if let Some(top) = geometry::quantile(&mut heights, TOP_QUANTILE) {
        for ((u, v), h) in seen {
            if (h - top).abs() <= band {
                out.set(u, v, true);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::testing::{SQUARE, context, square_frame};

    #[test]
    fn colour_masks_find_the_square_and_charge_the_search_region() {
        let c = context(square_frame(), 1_000);
        let red = color_mask(&c, "red square").expect("a colour word");
        assert_eq!(red.count(), 6);
        assert_eq!(red.bounding_box(), Some(SQUARE));
        assert_eq!(c.budget.used(), 48, "the whole 8x6 region");
        let hsv = hsv_mask(&c, 345.0, 15.0, 0.45, 0.15).expect("valid range");
        assert_eq!(hsv.bits(), red.bits());
        let near = rgb_distance_mask(&c, 200.0, 20.0, 20.0, 1.0).expect("tol ≥ 0");
        assert_eq!(near.bits(), red.bits());
        assert_eq!(c.budget.used(), 3 * 48);
    }

    #[test]
    fn invalid_masks_are_refused_before_any_work() {
        let c = context(square_frame(), 1_000);
        let e = color_mask(&c, "chartreuse").unwrap_err().to_string();
        assert!(
            e.starts_with("color_mask(\"chartreuse\"): no colour word in it (known: red"),
            "{e}"
        );
        assert!(hsv_mask(&c, 0.0, 400.0, 0.0, 0.0).is_err());
        let e = rgb_distance_mask(&c, 1.0, 2.0, 3.0, -1.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "rgb_distance_mask(r, g, b, tol): tol must be ≥ 0, found -1"
        );
        assert_eq!(c.budget.used(), 0);
    }

    #[test]
    fn depth_and_height_masks_read_the_depth() {
        let c = context(square_frame(), 1_000);
        // The square is 0.5 m away and 0.1 m high; the floor 0.6 m away, at height 0.
        assert_eq!(depth_mask(&c, 0.4, 0.55).expect("mask").count(), 6);
        assert_eq!(
            depth_mask(&c, 0.0, 10.0).expect("mask").count(),
            47,
            "one pixel has no reading"
        );
        let high = height_mask(&c, 0.05, 0.2).expect("mask");
        assert_eq!(high.bounding_box(), Some(SQUARE));
        assert_eq!(height_mask(&c, -0.01, 0.01).expect("mask").count(), 41);
        let top = top_face(&c, &high, DEFAULT_TOP_BAND_M).expect("mask");
        assert_eq!(top.bits(), high.bits());
        assert_eq!(
            c.budget.used(),
            5 * 48,
            "top_face charges its mask's region"
        );
    }

    #[test]
    fn work_past_the_budget_is_an_error_and_flags_the_run() {
        let c = context(square_frame(), 100);
        assert!(color_mask(&c, "red").is_ok());
        assert!(color_mask(&c, "red").is_ok());
        assert!(!c.budget.exceeded());
        let e = color_mask(&c, "red").unwrap_err();
        assert_eq!(e.to_string(), "the pixel-work limit (100) is used up");
        assert!(c.budget.exceeded());
    }
}

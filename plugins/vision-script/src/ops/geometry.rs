//! The geometry of a mask or a blob: `area`, `centroid`, `bbox`, `principal_axis`,
//! `elongation`, `extreme_point`. A blob's area and centroid are known already and cost
//! nothing; everything else charges a pass over the mask's region.

use super::{Context, OpError, OpResult, Pixel, Shape, area_of};
use crate::values::corners;
use trex_vision::Mask;
use trex_vision::geometry;

/// The number of pixels.
pub(crate) fn area(c: &Context, m: &Shape) -> OpResult<usize> {
    match m {
        Shape::Blob(b) => Ok(b.area),
        Shape::Mask(m) => {
            c.charge(area_of(m.region()))?;
            Ok(m.count())
        }
    }
}

/// The mean of the pixels; an empty mask has none.
pub(crate) fn centroid(c: &Context, m: &Shape) -> OpResult<Pixel> {
    match m {
        Shape::Blob(b) => Ok(b.centroid),
        Shape::Mask(m) => {
            let pixels = pixels_of(c, m, "centroid(m)")?;
            let n = pixels.len() as f64;
            let s = pixels
                .iter()
                .fold((0.0, 0.0), |(a, b), (u, v)| (a + u, b + v));
            Ok((s.0 / n, s.1 / n))
        }
    }
}

/// `[u_min, v_min, u_max, v_max]`, inclusive; an empty mask has none.
pub(crate) fn bbox(c: &Context, m: &Mask) -> OpResult<[u32; 4]> {
    c.charge(area_of(m.region()))?;
    let b = m
        .bounding_box()
        .ok_or_else(|| OpError::new("bbox(m): the mask is empty"))?;
    Ok(corners(b))
}

/// The long axis through the centroid, from the 2nd to the 98th percentile of the pixels
/// along it; pointing right in the image (down when near vertical).
pub(crate) fn principal_axis(c: &Context, m: &Mask) -> OpResult<[Pixel; 2]> {
    let what = "principal_axis(m)";
    let pixels = pixels_of(c, m, what)?;
    let (mu, a, _) = pca(&pixels);
    let mut t: Vec<f64> = pixels
        .iter()
        .map(|(u, v)| (u - mu.0) * a.0 + (v - mu.1) * a.1)
        .collect();
    let (lo, hi) = geometry::extent(&mut t, 0.02).unwrap_or((0.0, 0.0));
    if hi - lo < 0.5 {
        return Err(OpError::new(format!(
            "{what}: the mask is too small to have an axis ({} px)",
            pixels.len()
        )));
    }
    // Deterministic sign: towards the right of the image, or down when near vertical.
    let sign = if a.0.abs() >= 0.1 {
        a.0.signum()
    } else {
        a.1.signum()
    };
    let (lo, hi) = if sign >= 0.0 { (lo, hi) } else { (hi, lo) };
    let at = |t: f64| (mu.0 + a.0 * t, mu.1 + a.1 * t);
    Ok([at(lo), at(hi)])
}

/// `1 − √(λ₂/λ₁)` of the pixels' spread: 0 for a disc or a square, near 1 for a thin bar.
pub(crate) fn elongation(c: &Context, m: &Mask) -> OpResult<f64> {
    let pixels = pixels_of(c, m, "elongation(m)")?;
    let (_, _, [l1, l2]) = pca(&pixels);
    Ok(if l1 > 0.0 {
        1.0 - (l2 / l1).sqrt()
    } else {
        0.0
    })
}

/// The `"top"`, `"bottom"`, `"left"` or `"right"`-most pixel: the middle one of that row or
/// column.
pub(crate) fn extreme_point(c: &Context, m: &Mask, side: &str) -> OpResult<Pixel> {
    let what = "extreme_point(m, side)";
    c.charge(area_of(m.region()))?;
    let pixels: Vec<(u32, u32)> = m.pixels().collect();
    if pixels.is_empty() {
        return Err(OpError::new(format!("{what}: the mask is empty")));
    }
    // (the coordinate that is extreme, the one to take the middle of), and whether the
    // extreme is the smallest.
    type Key = fn(&(u32, u32)) -> (u32, u32);
    let (key, smallest): (Key, bool) = match side {
        "top" => (|&(u, v)| (v, u), true),
        "bottom" => (|&(u, v)| (v, u), false),
        "left" => (|&(u, v)| (u, v), true),
        "right" => (|&(u, v)| (u, v), false),
        other => {
            return Err(OpError::new(format!(
                "{what}: side must be \"top\", \"bottom\", \"left\" or \"right\", found \
                 \"{other}\""
            )));
        }
    };
    let extreme = pixels.iter().map(|p| key(p).0);
    let target = if smallest {
        extreme.min()
    } else {
        extreme.max()
    }
    .unwrap_or(0);
    let mut along: Vec<u32> = pixels
        .iter()
        .map(key)
        .filter(|(e, _)| *e == target)
        .map(|(_, o)| o)
        .collect();
    along.sort_unstable();
    let middle = f64::from(along[along.len() / 2]);
    Ok(if matches!(side, "top" | "bottom") {
        (middle, f64::from(target))
    } else {
        (f64::from(target), middle)
    })
}

/// The set pixels of a non-empty mask, or an error naming `what`. Charges the mask's region.
fn pixels_of(c: &Context, m: &Mask, what: &str) -> OpResult<Vec<Pixel>> {
    c.charge(area_of(m.region()))?;
    let pixels: Vec<Pixel> = m
        .pixels()
        .map(|(u, v)| (f64::from(u), f64::from(v)))
        .collect();
    if pixels.is_empty() {
        return Err(OpError::new(format!(
            "{what}: the mask is empty (nothing of that colour or depth there?)"
        )));
    }
    Ok(pixels)
}

/// Mean, and the principal direction with its two variances (largest first).
fn pca(pixels: &[Pixel]) -> (Pixel, Pixel, [f64; 2]) {
    let n = pixels.len() as f64;
    let mu = pixels
        .iter()
        .copied()
        .fold((0.0, 0.0), |(a, b), (u, v)| (a + u, b + v));
    let mu = (mu.0 / n, mu.1 / n);
    let (mut suu, mut suv, mut svv) = (0.0, 0.0, 0.0);
    for (u, v) in pixels {
        let (du, dv) = (u - mu.0, v - mu.1);
        suu += du * du;
        suv += du * dv;
        svv += dv * dv;
    }
    let (suu, suv, svv) = (suu / n, suv / n, svv / n);
    let mid = 0.5 * (suu + svv);
    let spread = (0.25 * (suu - svv).powi(2) + suv * suv).sqrt();
    let (l1, l2) = (mid + spread, (mid - spread).max(0.0));
    let dir = if suv.abs() > 1e-12 {
        (l1 - svv, suv)
    } else if suu >= svv {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let norm = (dir.0 * dir.0 + dir.1 * dir.1).sqrt();
    (mu, (dir.0 / norm, dir.1 / norm), [l1, l2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::blobs::components;
    use crate::ops::testing::{context, square_frame};
    use std::sync::Arc;
    use trex_plugin_api::Roi;

    fn mask(width: u32, height: u32, inside: impl FnMut(u32, u32) -> bool) -> Mask {
        Mask::from_fn(
            Roi {
                x: 0,
                y: 0,
                width,
                height,
            },
            inside,
        )
    }

    /// A horizontal bar 6×1 at v = 2, in an 8×6 region.
    fn bar() -> Mask {
        mask(8, 6, |u, v| v == 2 && (1..7).contains(&u))
    }

    #[test]
    fn a_masks_area_centroid_and_box() {
        let c = context(square_frame(), 1_000);
        let m = Shape::Mask(Arc::new(bar()));
        assert_eq!(area(&c, &m).ok(), Some(6));
        assert_eq!(centroid(&c, &m).ok(), Some((3.5, 2.0)));
        assert_eq!(bbox(&c, &bar()).ok(), Some([1, 2, 6, 2]));
        assert_eq!(c.budget.used(), 3 * 48);
    }

    #[test]
    fn a_blobs_area_and_centroid_are_free() {
        let c = context(square_frame(), 1_000);
        let blob = components(&c, &bar(), 1, "components(m)")
            .expect("one blob")
            .remove(0);
        let used = c.budget.used();
        let b = Shape::Blob(Arc::clone(&blob.0));
        assert_eq!(area(&c, &b).ok(), Some(6));
        assert_eq!(centroid(&c, &b).ok(), Some((3.5, 2.0)));
        assert_eq!(c.budget.used(), used);
        assert_eq!(
            bbox(&c, &blob.0.mask).ok(),
            Some([1, 2, 6, 2]),
            "over the blob's box"
        );
        assert_eq!(c.budget.used(), used + 6);
    }

    #[test]
    fn a_bar_has_an_axis_along_it_pointing_right() {
        let c = context(square_frame(), 1_000);
        let [(u0, v0), (u1, v1)] = principal_axis(&c, &bar()).expect("an axis");
        assert!(u0 < u1 && u0 < 2.0 && u1 > 5.0, "{u0} {u1}");
        assert_eq!((v0, v1), (2.0, 2.0));
        assert!(elongation(&c, &bar()).expect("elongation") > 0.99);
        let square = mask(8, 6, |u, v| u < 3 && v < 3);
        assert!(elongation(&c, &square).expect("elongation").abs() < 1e-9);
        let vertical = mask(8, 6, |u, v| u == 4 && v < 5);
        let [(_, v0), (_, v1)] = principal_axis(&c, &vertical).expect("an axis");
        assert!(v0 < v1, "points down: {v0} {v1}");
        let e = principal_axis(&c, &mask(8, 6, |u, v| (u, v) == (1, 1))).unwrap_err();
        assert_eq!(
            e.to_string(),
            "principal_axis(m): the mask is too small to have an axis (1 px)"
        );
    }

    #[test]
    fn extreme_points_are_the_middle_of_the_extreme_row_or_column() {
        let c = context(square_frame(), 1_000);
        let square = mask(8, 6, |u, v| (2..5).contains(&u) && (1..4).contains(&v));
        assert_eq!(extreme_point(&c, &square, "top").ok(), Some((3.0, 1.0)));
        assert_eq!(extreme_point(&c, &square, "bottom").ok(), Some((3.0, 3.0)));
        assert_eq!(extreme_point(&c, &square, "left").ok(), Some((2.0, 2.0)));
        assert_eq!(extreme_point(&c, &square, "right").ok(), Some((4.0, 2.0)));
        let e = extreme_point(&c, &square, "up").unwrap_err().to_string();
        assert!(e.contains("side must be \"top\""), "{e}");
    }

    #[test]
    fn an_empty_mask_has_no_geometry_but_an_area() {
        let c = context(square_frame(), 1_000);
        let empty = mask(8, 6, |_, _| false);
        assert_eq!(
            area(&c, &Shape::Mask(Arc::new(empty.clone()))).ok(),
            Some(0)
        );
        let e = centroid(&c, &Shape::Mask(Arc::new(empty.clone()))).unwrap_err();
        assert_eq!(
            e.to_string(),
            "centroid(m): the mask is empty (nothing of that colour or depth there?)"
        );
        assert_eq!(
            bbox(&c, &empty).unwrap_err().to_string(),
            "bbox(m): the mask is empty"
        );
        assert!(elongation(&c, &empty).is_err());
        // Emptiness is found before the side is read.
        let e = extreme_point(&c, &empty, "up").unwrap_err();
        assert_eq!(e.to_string(), "extreme_point(m, side): the mask is empty");
    }
}

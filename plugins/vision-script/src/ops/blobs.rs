//! Connected components and choosing among them: `components`, `filter_area`, `largest`,
//! `nearest`.

use super::{Context, OpError, OpResult, Pixel, area_of};
use crate::values::{Blob, BlobData};
use std::sync::Arc;
use trex_vision::{Connectivity, Labeling, Mask};

/// `components(mask)` leaves out blobs smaller than this: specks of noise, not objects.
pub const DEFAULT_MIN_BLOB_PX: usize = 10;

/// The 8-connected components of `m` of at least `min_px` pixels, largest first (equal areas
/// in row-major order). Charges two passes over `m`'s region, then each blob's box as its
/// mask is made; more blobs than the array limit is an error naming `what`.
pub(crate) fn components(c: &Context, m: &Mask, min_px: usize, what: &str) -> OpResult<Vec<Blob>> {
    c.charge(2 * area_of(m.region()))?;
    let labeling = Labeling::of(m, Connectivity::Eight);
    let mut found: Vec<_> = labeling.at_least(min_px).collect();
    if found.len() > c.max_array_size {
        return Err(OpError::new(format!(
            "{what}: {} blobs, more than the array limit ({}); raise min_px or clean the mask \
             with open_mask first",
            found.len(),
            c.max_array_size
        )));
    }
    // Largest first; equal areas in label (row-major) order, so the order is deterministic.
    found.sort_by(|a, b| b.area.cmp(&a.area).then(a.label.cmp(&b.label)));
    let mut out = Vec::with_capacity(found.len());
    for component in found {
        // Charged one blob at a time: up to the array limit of full-image boxes would
        // otherwise be built before the budget could stop them.
        c.charge(area_of(component.bbox))?;
        out.push(Blob(Arc::new(BlobData {
            mask: labeling.mask_of(component),
            area: component.area,
            centroid: component.centroid,
            bbox: component.bbox,
        })));
    }
    Ok(out)
}

/// The blobs with `lo ≤ area ≤ hi`, in order.
pub(crate) fn filter_area(blobs: Vec<Blob>, lo: f64, hi: f64) -> Vec<Blob> {
    blobs
        .into_iter()
        .filter(|b| (lo..=hi).contains(&(b.0.area as f64)))
        .collect()
}

/// The largest blob (the first of equal areas: components are largest first already).
pub(crate) fn largest(blobs: Vec<Blob>) -> Option<Blob> {
    blobs.into_iter().fold(None::<Blob>, |best, b| match best {
        Some(x) if x.0.area >= b.0.area => Some(x),
        _ => Some(b),
    })
}

/// The blob whose centroid is nearest `(u, v)` (the first of equal distances).
pub(crate) fn nearest(blobs: Vec<Blob>, (u, v): Pixel) -> Option<Blob> {
    let d2 = |b: &Blob| (b.0.centroid.0 - u).powi(2) + (b.0.centroid.1 - v).powi(2);
    blobs.into_iter().fold(None::<Blob>, |best, b| match best {
        Some(x) if d2(&x) <= d2(&b) => Some(x),
        _ => Some(b),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::testing::{context, square_frame};
    use trex_plugin_api::Roi;

    /// A 2×2 block at (0, 0), a 3×2 block at (4, 2) and a lone pixel at (7, 5).
    fn three() -> Mask {
        Mask::from_fn(
            Roi {
                x: 0,
                y: 0,
                width: 8,
                height: 6,
            },
            |u, v| {
                (u < 2 && v < 2) || ((4..7).contains(&u) && (2..4).contains(&v)) || (u, v) == (7, 5)
            },
        )
    }

    #[test]
    fn components_are_largest_first_and_charge_their_boxes() {
        let c = context(square_frame(), 1_000);
        let blobs = components(&c, &three(), 1, "components(m, min_px)").expect("three");
        let areas: Vec<usize> = blobs.iter().map(|b| b.0.area).collect();
        assert_eq!(areas, [6, 4, 1]);
        assert_eq!(blobs[0].0.centroid, (5.0, 2.5));
        assert_eq!(
            blobs[0].0.bbox,
            Roi {
                x: 4,
                y: 2,
                width: 3,
                height: 2
            }
        );
        assert_eq!(c.budget.used(), 2 * 48 + 6 + 4 + 1);
        let big = components(&c, &three(), 4, "components(m, min_px)").expect("two");
        assert_eq!(big.len(), 2);
    }

    #[test]
    fn more_blobs_than_the_array_limit_is_an_error() {
        let mut c = context(square_frame(), 1_000);
        c.max_array_size = 2;
        let e = components(&c, &three(), 1, "components(m, min_px)").unwrap_err();
        assert_eq!(
            e.to_string(),
            "components(m, min_px): 3 blobs, more than the array limit (2); raise min_px or \
             clean the mask with open_mask first"
        );
    }

    #[test]
    fn the_budget_stops_components_between_blobs() {
        // Enough for the labelling and the first blob's box, not the second's.
        let c = context(square_frame(), 2 * 48 + 6 + 3);
        let e = components(&c, &three(), 1, "components(m)").unwrap_err();
        assert!(e.to_string().contains("pixel-work limit"), "{e}");
        assert!(c.budget.exceeded());
    }

    #[test]
    fn choosing_blobs_by_area_and_position() {
        let c = context(square_frame(), 1_000);
        let blobs = components(&c, &three(), 1, "components(m)").expect("three");
        let area = |b: Option<Blob>| b.map(|b| b.0.area);
        assert_eq!(area(largest(blobs.clone())), Some(6));
        assert_eq!(area(largest(Vec::new())), None);
        assert_eq!(area(nearest(blobs.clone(), (0.0, 0.0))), Some(4));
        assert_eq!(area(nearest(blobs.clone(), (7.0, 6.0))), Some(1));
        assert_eq!(area(nearest(Vec::new(), (0.0, 0.0))), None);
        let mid: Vec<usize> = filter_area(blobs.clone(), 2.0, 5.0)
            .iter()
            .map(|b| b.0.area)
            .collect();
        assert_eq!(mid, [4]);
        assert_eq!(filter_area(blobs, 0.0, f64::INFINITY).len(), 3);
    }
}

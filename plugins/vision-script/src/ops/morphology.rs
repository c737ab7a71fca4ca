//! Morphology (`open_mask`, `close_mask`, `dilate_mask`, `erode_mask`) and `edges`.

use super::{Context, OpResult, area_of};
use trex_vision::Mask;
use trex_vision::mask::{grow, intersect};

/// Morphology radii above this are a mistake (a 41×41 square erases most objects).
pub const MAX_RADIUS_PX: i64 = 20;

/// Which morphological operation, by a (2r+1)² square.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Morph {
    Open,
    Close,
    Dilate,
    Erode,
}

/// `op` of `m` by radius `r`, over `m`'s region grown by `r + 1` (within the image). Charges
/// three passes over that region.
pub(crate) fn morph(c: &Context, m: &Mask, r: u32, op: Morph) -> OpResult<Mask> {
    // Work over the region grown by the radius (within the image): a blob's mask covers only
    // its bounding box, whose border must count as outside the blob, not as an edge of the
    // world (erosion keeps pixels on the region's border, dilation cannot grow past it).
    let region = intersect(grow(m.region(), r + 1), c.frame.image());
    c.charge(3 * area_of(region))?;
    let grown = Mask::from_fn(region, |u, v| m.contains(u, v));
    Ok(match op {
        Morph::Open => grown.open(r),
        Morph::Close => grown.dilate(r).erode(r),
        Morph::Dilate => grown.dilate(r),
        Morph::Erode => grown.erode(r),
    })
}

/// The set pixels of `m` with an unset 4-neighbour (outside `m`'s region counts as unset).
pub(crate) fn edges(c: &Context, m: &Mask) -> OpResult<Mask> {
    c.charge(area_of(m.region()))?;
    let inside = |u: Option<u32>, v: Option<u32>| match (u, v) {
        (Some(u), Some(v)) => m.contains(u, v),
        _ => false,
    };
    Ok(Mask::from_fn(m.region(), |u, v| {
        m.contains(u, v)
            && !(inside(u.checked_sub(1), Some(v))
                && inside(u.checked_add(1), Some(v))
                && inside(Some(u), v.checked_sub(1))
                && inside(Some(u), v.checked_add(1)))
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::testing::{context, square_frame};
    use trex_plugin_api::Roi;

    fn dot() -> Mask {
        let mut m = Mask::new(Roi {
            x: 3,
            y: 2,
            width: 1,
            height: 1,
        });
        m.set(3, 2, true);
        m
    }

    #[test]
    fn dilation_grows_past_the_masks_region_within_the_image() {
        let c = context(square_frame(), 10_000);
        let grown = morph(&c, &dot(), 1, Morph::Dilate).expect("within budget");
        assert_eq!(grown.count(), 9);
        assert_eq!(
            grown.bounding_box(),
            Some(Roi {
                x: 2,
                y: 1,
                width: 3,
                height: 3
            })
        );
        // The dot's region grown by 2 is 5×5 pixels; three passes over it.
        assert_eq!(c.budget.used(), 3 * 25);
        let big = morph(&c, &dot(), 5, Morph::Dilate).expect("within budget");
        assert_eq!(big.count(), 48, "clipped to the 8x6 image");
    }

    #[test]
    fn erosion_opening_and_closing() {
        let c = context(square_frame(), 10_000);
        let square = morph(&c, &dot(), 1, Morph::Dilate).expect("3x3");
        assert_eq!(
            morph(&c, &square, 1, Morph::Erode).expect("eroded").count(),
            1
        );
        assert_eq!(
            morph(&c, &square, 1, Morph::Open).expect("opened").count(),
            9
        );
        assert_eq!(
            morph(&c, &dot(), 1, Morph::Open).expect("opened").count(),
            0,
            "a speck goes"
        );
        assert_eq!(
            morph(&c, &dot(), 1, Morph::Close).expect("closed").count(),
            1
        );
        assert_eq!(
            morph(&c, &dot(), 0, Morph::Erode).expect("r = 0").count(),
            1
        );
    }

    #[test]
    fn edges_are_the_set_pixels_next_to_unset_ones() {
        let c = context(square_frame(), 10_000);
        let square = morph(&c, &dot(), 1, Morph::Dilate).expect("3x3");
        let used = c.budget.used();
        let rim = edges(&c, &square).expect("edges");
        assert_eq!(rim.count(), 8, "all but the centre");
        assert!(!rim.contains(3, 2));
        assert_eq!(c.budget.used() - used, area_of(square.region()));
    }
}

//! Mask algebra: `mask_and` / `&`, `mask_or` / `|`, `mask_minus` / `-`, `mask_not` / `!`.

use super::{Context, OpResult, area_of};
use trex_plugin_api::Roi;
use trex_vision::Mask;
use trex_vision::mask::intersect;

/// A binary mask operation.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Algebra {
    And,
    Or,
    Minus,
}

/// `a op b`, over the region the result can occupy (the intersection for `And`, the
/// bounding union for `Or`, `a`'s for `Minus`), which it charges.
pub(crate) fn combine(c: &Context, a: &Mask, b: &Mask, op: Algebra) -> OpResult<Mask> {
    let region = match op {
        Algebra::And => intersect(a.region(), b.region()),
        Algebra::Or => union(a.region(), b.region()),
        Algebra::Minus => a.region(),
    };
    c.charge(area_of(region))?;
    Ok(Mask::from_fn(region, |u, v| match op {
        Algebra::And => a.contains(u, v) && b.contains(u, v),
        Algebra::Or => a.contains(u, v) || b.contains(u, v),
        Algebra::Minus => a.contains(u, v) && !b.contains(u, v),
    }))
}

/// Every pixel of the image not in `m`; charges the image.
pub(crate) fn complement(c: &Context, m: &Mask) -> OpResult<Mask> {
    let region = c.frame.image();
    c.charge(area_of(region))?;
    Ok(Mask::from_fn(region, |u, v| !m.contains(u, v)))
}

/// The smallest rectangle holding both (an empty one holds nothing).
fn union(a: Roi, b: Roi) -> Roi {
    if area_of(a) == 0 {
        return b;
    }
    if area_of(b) == 0 {
        return a;
    }
    let x0 = a.x.min(b.x);
    let y0 = a.y.min(b.y);
    let x1 = (a.x + a.width).max(b.x + b.width);
    let y1 = (a.y + a.height).max(b.y + b.height);
    Roi {
        x: x0,
        y: y0,
        width: x1 - x0,
        height: y1 - y0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::testing::{context, square_frame};

    fn rect(x: u32, y: u32, width: u32, height: u32) -> Mask {
        Mask::from_fn(
            Roi {
                x,
                y,
                width,
                height,
            },
            |_, _| true,
        )
    }

    #[test]
    fn and_or_minus_work_over_the_regions_they_need() {
        let c = context(square_frame(), 1_000);
        let (a, b) = (rect(0, 0, 3, 2), rect(2, 1, 3, 2));
        let and = combine(&c, &a, &b, Algebra::And).expect("and");
        assert_eq!((and.count(), area_of(and.region())), (1, 1));
        let or = combine(&c, &a, &b, Algebra::Or).expect("or");
        assert_eq!(
            (or.count(), or.region()),
            (
                11,
                Roi {
                    x: 0,
                    y: 0,
                    width: 5,
                    height: 3
                }
            )
        );
        let minus = combine(&c, &a, &b, Algebra::Minus).expect("minus");
        assert_eq!((minus.count(), minus.region()), (5, a.region()));
        assert_eq!(c.budget.used(), 1 + 15 + 6);
        let empty = Mask::new(Roi {
            x: 0,
            y: 0,
            width: 0,
            height: 0,
        });
        assert_eq!(
            combine(&c, &empty, &b, Algebra::Or).expect("or").region(),
            b.region()
        );
    }

    #[test]
    fn the_complement_covers_the_image() {
        let c = context(square_frame(), 1_000);
        let not = complement(&c, &rect(2, 1, 3, 2)).expect("not");
        assert_eq!((not.count(), not.region()), (42, c.frame.image()));
        assert_eq!(c.budget.used(), 48);
    }
}

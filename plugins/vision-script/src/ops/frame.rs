//! The image and what was asked: `image_size`, `search_region`, `objects`, `instruction`,
//! `depth_at`, `rgb_at`.

use super::{Context, OpError, OpResult};
use crate::frame::ScriptFrame;
use crate::values::corners;

/// `[width, height]`.
pub(crate) fn image_size(c: &Context) -> [u32; 2] {
    [c.frame.width, c.frame.height]
}

/// `[u_min, v_min, u_max, v_max]` of the search region, inclusive.
pub(crate) fn search_region(c: &Context) -> [u32; 4] {
    corners(c.frame.search_region)
}

/// The object names asked for.
pub(crate) fn objects(c: &Context) -> Vec<String> {
    c.frame.objects.clone()
}

pub(crate) fn instruction(c: &Context) -> String {
    c.frame.instruction.clone()
}

/// The depth reading at the pixel `(u, v)` rounds to, in metres; `None` where the sensor has
/// none.
pub(crate) fn depth_at(c: &Context, u: f64, v: f64) -> OpResult<Option<f64>> {
    let (u, v) = image_pixel(&c.frame, u, v, "depth_at(u, v)")?;
    Ok(c.frame.depth_at(u, v))
}

/// The colour at the pixel `(u, v)` rounds to.
pub(crate) fn rgb_at(c: &Context, u: f64, v: f64) -> OpResult<[u8; 3]> {
    let (u, v) = image_pixel(&c.frame, u, v, "rgb_at(u, v)")?;
    Ok(c.frame.rgb_at(u, v))
}

/// The pixel `(u, v)` rounds to, which must be in the image.
fn image_pixel(frame: &ScriptFrame, u: f64, v: f64, what: &str) -> OpResult<(u32, u32)> {
    let (u, v) = (u.round(), v.round());
    if !frame.contains(u as i64, v as i64) {
        return Err(OpError::new(format!(
            "{what}: pixel ({u}, {v}) is outside the {}x{} image",
            frame.width, frame.height
        )));
    }
    Ok((u as u32, v as u32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::testing::{context, square_frame};

    #[test]
    fn pixels_round_and_must_be_inside_the_image() {
        let c = context(square_frame(), 1_000);
        assert_eq!(image_size(&c), [8, 6]);
        assert_eq!(search_region(&c), [0, 0, 7, 5]);
        assert_eq!(objects(&c), ["red square"]);
        assert_eq!(
            rgb_at(&c, 2.4, 1.6).ok(),
            Some([200, 20, 20]),
            "in the square"
        );
        assert_eq!(rgb_at(&c, 0.0, 0.0).ok(), Some([40, 40, 40]));
        assert_eq!(depth_at(&c, 3.0, 2.0).ok(), Some(Some(0.5)));
        assert_eq!(depth_at(&c, 7.0, 5.0).ok(), Some(None), "no reading there");
        // (Depth is stored as f32.)
        assert_eq!(
            depth_at(&c, -0.4, 0.0).ok(),
            Some(Some(f64::from(0.6f32))),
            "rounds to 0"
        );
        let e = depth_at(&c, 8.0, 0.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "depth_at(u, v): pixel (8, 0) is outside the 8x6 image"
        );
        assert_eq!(c.budget.used(), 0, "reading pixels costs no pixel work");
    }
}

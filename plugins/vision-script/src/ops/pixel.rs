//! Pixel arithmetic: `midpoint`, `lerp`, `distance_px`.

use super::Pixel;

/// The pixel halfway between `p` and `q`.
pub(crate) fn midpoint(p: Pixel, q: Pixel) -> Pixel {
    (0.5 * (p.0 + q.0), 0.5 * (p.1 + q.1))
}

/// `p + (q − p)·t`.
pub(crate) fn lerp(p: Pixel, q: Pixel, t: f64) -> Pixel {
    (p.0 + (q.0 - p.0) * t, p.1 + (q.1 - p.1) * t)
}

/// The distance in pixels.
pub(crate) fn distance_px(p: Pixel, q: Pixel) -> f64 {
    ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_arithmetic() {
        assert_eq!(midpoint((0.0, 0.0), (10.0, 20.0)), (5.0, 10.0));
        assert_eq!(lerp((0.0, 0.0), (10.0, 20.0), 0.25), (2.5, 5.0));
        assert_eq!(lerp((1.0, 1.0), (3.0, 1.0), -1.0), (-1.0, 1.0));
        assert_eq!(distance_px((0.0, 0.0), (3.0, 4.0)), 5.0);
    }
}

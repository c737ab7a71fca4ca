//! From pixels to camera-frame points: back-projection, robust statistics (trex-geometry's,
//! re-exported), robust centroids and robust depth around a pixel.
//!
//! Depth sensors miss pixels (black, shiny or too-close surfaces read 0) and bleed at
//! silhouettes (a mask edge pixel can read the table behind the object). Everything here
//! skips missing readings and uses medians and MAD rather than means and standard deviations.

use crate::mask::intersect;
use trex_geometry::Vector3;
pub use trex_geometry::{MAD_TO_SIGMA, extent, median, median_and_mad, quantile};
use trex_plugin_api::{Point3, Request, Roi};

/// The camera-frame points of `pixels`, skipping pixels without a depth reading.
pub fn back_project(
    request: &Request<'_>,
    pixels: impl IntoIterator<Item = (u32, u32)>,
) -> Vec<Point3> {
    pixels
        .into_iter()
        .filter_map(|(u, v)| request.point_at(u, v))
        .collect()
}

/// How far from the median depth a point may be before it counts as an outlier.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutlierRejection {
    /// Points further than `k` robust standard deviations (`1.4826 × MAD`) are rejected.
    pub k: f64,
    /// The threshold never falls below this (metres). Without it a flat, fronto-parallel
    /// object (MAD ≈ 0) would lose its own points to a millimetre of sensor noise.
    pub min_threshold_m: f64,
}

impl Default for OutlierRejection {
    fn default() -> Self {
        OutlierRejection {
            k: 3.0,
            min_threshold_m: 0.01,
        }
    }
}

impl OutlierRejection {
    /// Removes the points whose depth (camera z) is an outlier. This is what stops mask bleed
    /// onto the background (far) or onto an occluder (near) from dragging a centroid.
    pub fn retain_inliers(&self, points: &mut Vec<Point3>) {
        let depths: Vec<f64> = points.iter().map(|p| p.z).collect();
        let Some((med, mad)) = median_and_mad(&depths) else {
            return;
        };
        let threshold = (self.k * MAD_TO_SIGMA * mad).max(self.min_threshold_m);
        points.retain(|p| (p.z - med).abs() <= threshold);
    }
}

/// The mean of `points`, each weighted by `weight(p)`; `None` if the weights sum to zero.
pub fn weighted_mean(points: &[Point3], weight: impl Fn(&Point3) -> f64) -> Option<Point3> {
    let (mut sum, mut total) = ([0.0; 3], 0.0);
    for p in points {
        let w = weight(p);
        sum[0] += w * p.x;
        sum[1] += w * p.y;
        sum[2] += w * p.z;
        total += w;
    }
    (total > 0.0).then(|| Point3::new(sum[0] / total, sum[1] / total, sum[2] / total))
}

/// The weight that turns a mean over pixels into a mean over surface area.
///
/// A pixel at depth `z` covers `z² / (fx·fy)` of a fronto-parallel surface, so a plain mean
/// over pixels over-weights the near part of a surface; weighting by `z²` undoes that.
pub fn area_weight(p: &Point3) -> f64 {
    p.z * p.z
}

/// The centroid of `points` after rejecting depth outliers: a robust 3D centre of whatever
/// surface the points sample, with no notion of "up".
pub fn robust_centroid(points: &[Point3], rejection: OutlierRejection) -> Option<Point3> {
    let mut inliers = points.to_vec();
    rejection.retain_inliers(&mut inliers);
    weighted_mean(&inliers, area_weight)
}

/// Whether a camera with this up direction (world +z in the camera frame, see
/// [`crate::abi::up_in_camera`]) looks down on the scene, and so sees the top surfaces of
/// objects: its viewing axis (camera +z) points below the horizon.
pub fn looks_down(up: &Vector3<f64>) -> bool {
    up.z < 0.0
}

/// How to find an object's top surface among its points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TopSurface {
    /// The top is this quantile of the points' heights: a high quantile rather than the
    /// maximum, so a few stray high points (bleed onto something behind) cannot set it.
    pub top_quantile: f64,
    /// Points within this many metres of the top (above or below) belong to the top
    /// surface. It must cover depth noise (a few mm on a RealSense at arm's length) and be
    /// small next to the object, because it also admits the upper strip of the side faces.
    pub band_m: f64,
}

impl Default for TopSurface {
    fn default() -> Self {
        TopSurface {
            top_quantile: 0.95,
            band_m: 0.008,
        }
    }
}

impl TopSurface {
    /// The area-weighted centroid of the points on the object's upward-facing surface, where
    /// `up` is the world's up direction in the points' frame.
    ///
    /// This is the centre a robot reaches for and stacks on. The visible surface of a solid
    /// seen from above and in front is its top and its front (and perhaps a side); a plain
    /// mean of those points sits between the faces, inside the object, centimetres from the
    /// top centre. Keeping only the points near the highest level measured along `up` and
    /// averaging them over area gives the top face's centre for boxes and cylinders, and the
    /// centre of the cap for round objects.
    pub fn centroid(&self, points: &[Point3], up: &Vector3<f64>) -> Option<Point3> {
        let height = |p: &Point3| up.dot(&Vector3::new(p.x, p.y, p.z));
        let mut heights: Vec<f64> = points.iter().map(height).collect();
        let top = quantile(&mut heights, self.top_quantile)?;
        let mut top_points = points.to_vec();
        top_points.retain(|p| (height(p) - top).abs() <= self.band_m);
        weighted_mean(&top_points, area_weight)
    }
}

/// The median of the depth readings in a window around `(u, v)`, clipped to `within` and the
/// image. The window starts at the pixel itself and doubles its half-width (1, 2, 4, …)
/// until it holds at least `min_readings` readings or would exceed `max_half_px`; `None` if
/// it never does. Growing only as far as needed keeps the depth local where the sensor has
/// it and still answers across holes.
pub fn robust_depth(
    request: &Request<'_>,
    (u, v): (u32, u32),
    within: Roi,
    min_readings: usize,
    max_half_px: u32,
) -> Option<f64> {
    let image = Roi {
        x: 0,
        y: 0,
        width: request.width,
        height: request.height,
    };
    let bounds = intersect(within, image);
    let mut readings = Vec::new();
    let mut half = 0u32;
    loop {
        let window = intersect(
            Roi {
                x: u.saturating_sub(half),
                y: v.saturating_sub(half),
                width: (u - u.saturating_sub(half)) + half + 1,
                height: (v - v.saturating_sub(half)) + half + 1,
            },
            bounds,
        );
        readings.clear();
        for y in window.y..window.y + window.height {
            readings
                .extend((window.x..window.x + window.width).filter_map(|x| request.depth_at(x, y)));
        }
        if readings.len() >= min_readings.max(1) {
            return median(&mut readings);
        }
        let covers_bounds = window == bounds;
        if half >= max_half_px || covers_bounds {
            return None;
        }
        half = if half == 0 {
            1
        } else {
            (half * 2).min(max_half_px)
        };
    }
}

/// The camera-frame point at sub-pixel `(u, v)` with the [`robust_depth`] around it.
pub fn back_project_robust(
    request: &Request<'_>,
    (u, v): (f64, f64),
    within: Roi,
    min_readings: usize,
    max_half_px: u32,
) -> Option<Point3> {
    let in_image =
        u >= 0.0 && v >= 0.0 && u < f64::from(request.width) && v < f64::from(request.height);
    if !in_image {
        return None;
    }
    let pixel = (
        u.round().min(f64::from(request.width - 1)) as u32,
        v.round().min(f64::from(request.height - 1)) as u32,
    );
    let z = robust_depth(request, pixel, within, min_readings, max_half_px)?;
    Some(request.intrinsics.back_project(u, v, z))
}

/// The unit surface normal at pixel `(u, v)` from the depth image, facing the camera: the
/// cross product of the back-projected neighbours `step` pixels left/right and up/down.
/// `None` where a neighbour has no reading or lies more than `max_jump_m` off in depth (a
/// silhouette, where the neighbours are on different surfaces).
pub fn normal_at(
    request: &Request<'_>,
    (u, v): (u32, u32),
    step: u32,
    max_jump_m: f64,
) -> Option<[f64; 3]> {
    if u < step || v < step || u + step >= request.width || v + step >= request.height {
        return None;
    }
    let centre = request.depth_at(u, v)?;
    let at = |x: u32, y: u32| {
        request
            .point_at(x, y)
            .filter(|p| (p.z - centre).abs() <= max_jump_m)
    };
    let (l, r) = (at(u - step, v)?, at(u + step, v)?);
    let (t, b) = (at(u, v - step)?, at(u, v + step)?);
    let dx = [r.x - l.x, r.y - l.y, r.z - l.z];
    let dy = [b.x - t.x, b.y - t.y, b.z - t.z];
    let mut n = [
        dx[1] * dy[2] - dx[2] * dy[1],
        dx[2] * dy[0] - dx[0] * dy[2],
        dx[0] * dy[1] - dx[1] * dy[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if len.is_nan() || len <= 0.0 {
        return None;
    }
    // Towards the camera: against the viewing ray through the pixel.
    let ray = request
        .intrinsics
        .back_project(f64::from(u), f64::from(v), 1.0);
    let sign = if n[0] * ray.x + n[1] * ray.y + n[2] * ray.z > 0.0 {
        -1.0
    } else {
        1.0
    };
    for c in &mut n {
        *c *= sign / len;
    }
    Some(n)
}

/// Free-space test of a hypothesised surface: of `points` (camera frame) that project into
/// the image onto depth readings, how many sit in front of what the camera actually saw by
/// more than `margin_m` — the camera sees *through* where the hypothesis puts matter, so
/// the hypothesis is wrong there. The nearest reading of a 3×3 window is used, so a point on
/// a silhouette is not condemned for a pixel of misalignment. Returns (violations, checked).
pub fn free_space_violations(
    request: &Request<'_>,
    points: impl IntoIterator<Item = [f64; 3]>,
    margin_m: f64,
) -> (usize, usize) {
    let (mut violations, mut checked) = (0, 0);
    let (w, h) = (i64::from(request.width), i64::from(request.height));
    for p in points {
        let Some((u, v)) = request.intrinsics.project(Point3::new(p[0], p[1], p[2])) else {
            continue;
        };
        let (u, v) = (u.round() as i64, v.round() as i64);
        if u < 0 || v < 0 || u >= w || v >= h {
            continue;
        }
        let mut nearest = f64::INFINITY;
        for y in (v - 1).max(0)..=(v + 1).min(h - 1) {
            for x in (u - 1).max(0)..=(u + 1).min(w - 1) {
                if let Some(d) = request.depth_at(x as u32, y as u32) {
                    nearest = nearest.min(d);
                }
            }
        }
        if nearest.is_finite() {
            checked += 1;
            if nearest > p[2] + margin_m {
                violations += 1;
            }
        }
    }
    (violations, checked)
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_plugin_api::{IDENTITY, Intrinsics};

    const K: Intrinsics = Intrinsics {
        fx: 100.0,
        fy: 100.0,
        cx: 10.0,
        cy: 10.0,
    };

    fn request<'a>(w: u32, h: u32, rgb: &'a [u8], depth: &'a [f32]) -> Request<'a> {
        Request {
            width: w,
            height: h,
            rgb: rgb.into(),
            depth: depth.into(),
            intrinsics: K,
            world_from_camera: IDENTITY,
            roi: None.into(),
            objects: Default::default(),
            instruction: "".into(),
        }
    }

    fn close(a: Point3, b: Point3, tol: f64) -> bool {
        (a.x - b.x).abs() <= tol && (a.y - b.y).abs() <= tol && (a.z - b.z).abs() <= tol
    }

    #[test]
    fn back_projection_skips_missing_depth() {
        let (w, h) = (20u32, 20u32);
        let rgb = vec![0u8; (w * h * 3) as usize];
        let mut depth = vec![1.0f32; (w * h) as usize];
        depth[(5 * w + 5) as usize] = 0.0;
        depth[(5 * w + 6) as usize] = f32::NAN;
        let r = request(w, h, &rgb, &depth);
        let points = back_project(&r, [(5, 5), (6, 5), (10, 10), (20 - 1, 10)]);
        assert_eq!(
            points,
            vec![Point3::new(0.0, 0.0, 1.0), Point3::new(0.09, 0.0, 1.0)]
        );
    }

    #[test]
    fn depth_outliers_do_not_drag_the_centroid() {
        // 80 points on a surface at 1 m, 20 bleeding onto a wall 0.5 m behind.
        let mut points: Vec<Point3> = (0..80)
            .map(|i| Point3::new(0.001 * f64::from(i % 9), 0.0, 1.0))
            .collect();
        points.extend((0..20).map(|_| Point3::new(0.5, 0.0, 1.5)));
        let c = robust_centroid(&points, OutlierRejection::default()).expect("points");
        assert!((c.z - 1.0).abs() < 1e-9 && c.x < 0.01, "{c:?}");
    }

    #[test]
    fn outlier_threshold_has_a_floor() {
        let mut points = vec![Point3::new(0.0, 0.0, 1.0); 10];
        points.push(Point3::new(0.0, 0.0, 1.004)); // 4 mm of noise, MAD 0
        OutlierRejection::default().retain_inliers(&mut points);
        assert_eq!(points.len(), 11);
    }

    #[test]
    fn top_surface_centroid_ignores_the_front_face() {
        // A 5 cm cube centred at the origin of a z-up frame, sampled on its top (z = 0.05) and
        // front (y = -0.025) faces, as a camera above and in front would see it.
        let mut points = Vec::new();
        for i in 0..=10 {
            for j in 0..=10 {
                let (a, b) = (-0.025 + 0.005 * f64::from(i), -0.025 + 0.005 * f64::from(j));
                points.push(Point3::new(a, b, 0.05)); // top
                points.push(Point3::new(a, -0.025, 0.025 + b)); // front
            }
        }
        let up = Vector3::z();
        let top = TopSurface::default()
            .centroid(&points, &up)
            .expect("points");
        let plain = weighted_mean(&points, |_| 1.0).expect("points");
        let err = |p: Point3| ((p.x).powi(2) + (p.y).powi(2) + (p.z - 0.05).powi(2)).sqrt();
        assert!(
            err(top) < 0.005,
            "top-surface centroid {top:?} is {} m off",
            err(top)
        );
        assert!(
            err(plain) > 0.015,
            "the plain mean {plain:?} sits between the faces"
        );
    }

    #[test]
    fn looking_down_is_up_pointing_away_from_the_view() {
        // Straight down (camera z = world -z), and level (the identity pose).
        assert!(looks_down(&Vector3::new(0.0, 0.0, -1.0)));
        assert!(looks_down(&Vector3::new(0.0, -0.7, -0.7)));
        assert!(!looks_down(&Vector3::z()));
        assert!(!looks_down(&Vector3::new(0.0, -1.0, 0.0)));
    }

    #[test]
    fn robust_depth_grows_over_holes() {
        let (w, h) = (21u32, 21u32);
        let rgb = vec![0u8; (w * h * 3) as usize];
        let mut depth = vec![0.0f32; (w * h) as usize];
        // Readings only in a ring 3..=4 px from the centre; one wild reading.
        for v in 0..h {
            for u in 0..w {
                let d = (i64::from(u) - 10).abs().max((i64::from(v) - 10).abs());
                if (3..=4).contains(&d) {
                    depth[(v * w + u) as usize] = 0.75;
                }
            }
        }
        depth[(7 * w + 7) as usize] = 5.0;
        let r = request(w, h, &rgb, &depth);
        let all = Roi {
            x: 0,
            y: 0,
            width: w,
            height: h,
        };
        assert_eq!(robust_depth(&r, (10, 10), all, 5, 8), Some(0.75));
        assert_eq!(
            robust_depth(&r, (10, 10), all, 5, 2),
            None,
            "the window may not grow far enough"
        );
        let inner = Roi {
            x: 8,
            y: 8,
            width: 5,
            height: 5,
        };
        assert_eq!(
            robust_depth(&r, (10, 10), inner, 1, 8),
            None,
            "clipped to the box"
        );
        let p = back_project_robust(&r, (10.0, 12.0), all, 5, 8).expect("depth");
        assert!(close(p, Point3::new(0.0, 0.015, 0.75), 1e-9), "{p:?}");
        assert_eq!(back_project_robust(&r, (-1.0, 2.0), all, 5, 8), None);
    }
}

//! # OcclusionOrderSorter
//!
//! The order in which to handle a pile, without a VLM: the objects asked for, most exposed
//! first. Each object is found by colour (the colour word in its name, or a configured
//! `colors."<object>"` range: the shared [`Segmenter`]) and its visible surface
//! back-projected into the world frame. Then, for every pair:
//!
//! * **on top**: A rests on B when A's lowest points touch B's highest ones — A's bottom is
//!   within `contact_m` of B's top, A reaches higher, and some of A's lowest points lie within
//!   `contact_m` (horizontally) of some of B's highest;
//! * **in front**: A hides part of B when, along their shared boundary in the image (pixels
//!   of B within 2 px of A's rim), A's depth is nearer the camera than B's by more than
//!   `occlusion_margin_m` at `min_boundary_px` or more pixels, and at more pixels than the
//!   other way round.
//!
//! Either makes A come before B. The order is a topological sort of these relations; among
//! the objects free to go next, the highest (top of its visible surface) goes first, heights
//! within `height_tie_m` counting as equal and then the nearer the camera first, then the
//! order asked. A cycle (objects hiding each other) is broken at its highest object.
//!
//! Every asked object's answer is the whole order (an
//! [`Order`](trex_plugin_api::Representation::Order)), as VLMTaskTopoSorter answers, so a
//! plan reads it through any of them (`reps["red block"].order`). An object that cannot be
//! seen is `not found`, and so is the whole request: an order of the visible objects alone
//! would hide that one is missing.

use nalgebra::{Matrix4, Point3 as WorldPoint};
use serde_json::{Value, json};
use std::cmp::Ordering;
use trex_plugin_api::std_types::{RString, RVec};
use trex_plugin_api::{
    ErrorKind, Extraction, Host, InputKind, Manifest, Plugin, PluginError, Representation,
    RepresentationKind, Request, Roi, export_plugin,
};
use trex_vision::Mask;
use trex_vision::config::Config;
use trex_vision::geometry::quantile;
use trex_vision::segment::{SEGMENT_KEYS, Segmenter, distinct_objects};

/// The registry name.
pub const NAME: &str = "OcclusionOrderSorter";

const ORDER_KEYS: &[&str] = &[
    "contact_m",
    "occlusion_margin_m",
    "min_boundary_px",
    "height_tie_m",
];

/// Two surfaces closer than this (metres) touch: a block's bottom edge on another's top edge
/// is a few millimetres off on a real sensor; 2 cm also covers a slightly tilted object.
const DEFAULT_CONTACT_M: f64 = 0.02;
/// Nearer by more than this at a shared boundary is in front: well above a D435i's depth
/// noise at arm's length (~2–5 mm), well below any real gap between a pile's objects.
const DEFAULT_OCCLUSION_MARGIN_M: f64 = 0.01;
/// Fewer boundary pixels than this are a corner touching, not one object hiding another.
const DEFAULT_MIN_BOUNDARY_PX: u64 = 5;
/// Heights closer than this are a tie (two blocks of one size side by side).
const DEFAULT_HEIGHT_TIE_M: f64 = 0.005;

/// How far (pixels) from an object's rim to look for the other object's pixels: the rim
/// pixel's neighbours and theirs, which also bridges a one-pixel seam of neither colour.
const BOUNDARY_REACH_PX: i64 = 2;
/// The lowest and highest points of a surface are these quantiles of its heights: robust to
/// the odd stray point a mask picks up at a silhouette.
const LOW_QUANTILE: f64 = 0.02;
const HIGH_QUANTILE: f64 = 0.98;
/// At most this many points of each band are compared for contact (evenly spaced): enough
/// to find a touching edge, and the comparison stays a few thousand distances.
const MAX_BAND_POINTS: usize = 200;

/// The tool, opened with its config.
#[derive(Debug)]
pub struct OcclusionOrder {
    segmenter: Segmenter,
    contact_m: f64,
    occlusion_margin_m: f64,
    min_boundary_px: usize,
    height_tie_m: f64,
}

impl Plugin for OcclusionOrder {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::DepthImage, InputKind::ObjectList])
            .output(
                RepresentationKind::Order,
                "task_relevant_topo_order : an ordered list of object IDs sorted by their extraction priority (from most exposed to most occluded: an object under another or partly hidden behind a nearer one comes after it), the same list for each object in object_list",
            )
            .format(json!({"type": "array", "shape": ["object_id_1", "object_id_2", "..."]}))
            .summary(
                "Segments each object by colour and back-projects its visible surface to the world \
                 frame; an object resting on another (its lowest points touching the other's \
                 highest) or nearer the camera along their shared image boundary comes first; the \
                 order is a topological sort of these relations, the highest object first among \
                 those free to go. No VLM.",
            )
            // Measured: ~1 ms for two blocks on 640×480 in release
            // (`cargo bench -p trex-occlusion-order`).
            .prior_s(0.002)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        let keys: Vec<&str> = SEGMENT_KEYS.iter().chain(ORDER_KEYS).copied().collect();
        let config = Config::new(config, &keys)?;
        Ok(OcclusionOrder {
            segmenter: Segmenter::from_config(&config)?,
            contact_m: config.number("contact_m", DEFAULT_CONTACT_M, 0.001, 0.2)?,
            occlusion_margin_m: config.number(
                "occlusion_margin_m",
                DEFAULT_OCCLUSION_MARGIN_M,
                0.001,
                0.5,
            )?,
            min_boundary_px: config.integer(
                "min_boundary_px",
                DEFAULT_MIN_BOUNDARY_PX,
                1,
                10_000,
            )? as usize,
            height_tie_m: config.number("height_tie_m", DEFAULT_HEIGHT_TIE_M, 0.0, 0.5)?,
        })
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let objects = distinct_objects(request);
        // Every name must be readable before any work: that is the caller's mistake whatever
        // the image shows.
        for object in &objects {
            self.segmenter
                .appearance(object)
                .map_err(|e| e.for_object(object))?;
        }
        // An object not found is left out of the order and reported missing.
        let mut result = Extraction::new();
        let mut observed = Vec::with_capacity(objects.len());
        for object in &objects {
            match self.observe(request, object) {
                Ok(seen) => observed.push(seen),
                Err(e) if e.kind == ErrorKind::NotFound => {
                    result.push_missing(object, e.message.as_str())
                }
                Err(e) => return Err(e),
            }
        }
        let before = self.relations(request, &observed);
        let order: RVec<RString> = self
            .sort(&observed, &before)
            .into_iter()
            .map(|i| RString::from(observed[i].name))
            .collect();
        for seen in &observed {
            result.push(seen.name, Representation::Order(order.clone()), None);
        }
        Ok(result)
    }
}

export_plugin!(OcclusionOrder);

/// One object as seen: its pixels, and its visible surface in the world frame.
#[derive(Debug)]
struct Observed<'a> {
    /// The name asked for.
    name: &'a str,
    /// Its pixels (the largest component of its colour).
    mask: Mask,
    /// Its visible surface, world frame, depth outliers removed.
    surface: Vec<WorldPoint<f64>>,
    /// The low and high quantiles of the surface's heights (world z).
    bottom: f64,
    /// See [`Observed::bottom`].
    top: f64,
    /// The median distance of its surface from the camera.
    range: f64,
}

impl OcclusionOrder {
    /// Finds `object` and measures what the relations need.
    fn observe<'a>(
        &self,
        request: &Request<'_>,
        object: &'a str,
    ) -> Result<Observed<'a>, PluginError> {
        let (segment, surface) = self.segmenter.object_surface(request, object)?;
        let world_from_camera = Matrix4::from_row_slice(&request.world_from_camera);
        let surface: Vec<WorldPoint<f64>> = surface
            .points
            .iter()
            .map(|p| {
                let h = world_from_camera * nalgebra::Vector4::new(p.x, p.y, p.z, 1.0);
                WorldPoint::new(h.x, h.y, h.z)
            })
            .collect();
        let mut ranges: Vec<f64> = Vec::with_capacity(surface.len());
        let eye = world_from_camera.fixed_view::<3, 1>(0, 3).into_owned();
        ranges.extend(surface.iter().map(|p| (p.coords - eye).norm()));
        let mut heights: Vec<f64> = surface.iter().map(|p| p.z).collect();
        let not_measured = || PluginError::not_found(object, "no depth readings on its surface");
        let bottom = quantile(&mut heights, LOW_QUANTILE).ok_or_else(not_measured)?;
        let top = quantile(&mut heights, HIGH_QUANTILE).ok_or_else(not_measured)?;
        let range = quantile(&mut ranges, 0.5).ok_or_else(not_measured)?;
        Ok(Observed {
            name: object,
            mask: segment.mask,
            surface,
            bottom,
            top,
            range,
        })
    }

    /// `before[a][b]`: a must come before b (a rests on b, or hides part of it).
    fn relations(&self, request: &Request<'_>, observed: &[Observed<'_>]) -> Vec<Vec<bool>> {
        let n = observed.len();
        let mut before = vec![vec![false; n]; n];
        for a in 0..n {
            for b in 0..n {
                if a != b && self.rests_on(&observed[a], &observed[b]) {
                    before[a][b] = true;
                }
            }
        }
        for a in 0..n {
            for b in a + 1..n {
                let (a_nearer, b_nearer) = self.boundary_votes(request, &observed[a], &observed[b]);
                if a_nearer >= self.min_boundary_px && a_nearer > b_nearer {
                    before[a][b] = true;
                } else if b_nearer >= self.min_boundary_px && b_nearer > a_nearer {
                    before[b][a] = true;
                }
            }
        }
        before
    }

    /// Whether `a` rests on `b`: its lowest points touch `b`'s highest.
    fn rests_on(&self, a: &Observed<'_>, b: &Observed<'_>) -> bool {
        let c = self.contact_m;
        if (a.bottom - b.top).abs() > c || a.top <= b.top + c {
            return false;
        }
        let low: Vec<&WorldPoint<f64>> = band(&a.surface, |p| p.z <= a.bottom + c);
        let high: Vec<&WorldPoint<f64>> = band(&b.surface, |p| p.z >= b.top - c);
        low.iter()
            .any(|p| high.iter().any(|q| (p.x - q.x).hypot(p.y - q.y) <= c))
    }

    /// Along the boundary between `a` and `b` in the image: at how many of `a`'s rim pixels
    /// `a` is nearer the camera than the nearest pixel of `b` (by the margin), and at how many
    /// `b` is nearer.
    fn boundary_votes(
        &self,
        request: &Request<'_>,
        a: &Observed<'_>,
        b: &Observed<'_>,
    ) -> (usize, usize) {
        let reach = BOUNDARY_REACH_PX;
        if !near(a.mask.region(), b.mask.region(), reach) {
            return (0, 0);
        }
        let (mut a_nearer, mut b_nearer) = (0, 0);
        for (u, v) in a.mask.pixels() {
            if !on_rim(&a.mask, u, v) {
                continue;
            }
            let Some(depth_a) = request.depth_at(u, v) else {
                continue;
            };
            let Some(depth_b) = nearest_depth(request, &b.mask, (u, v), reach) else {
                continue;
            };
            if depth_a + self.occlusion_margin_m < depth_b {
                a_nearer += 1;
            } else if depth_b + self.occlusion_margin_m < depth_a {
                b_nearer += 1;
            }
        }
        (a_nearer, b_nearer)
    }

    /// The indices of `observed` in order: a topological sort of `before`, the best free
    /// object first ([`OcclusionOrder::goes_first`]); a cycle is broken at its best object.
    fn sort(&self, observed: &[Observed<'_>], before: &[Vec<bool>]) -> Vec<usize> {
        let n = observed.len();
        let mut placed = vec![false; n];
        let mut order = Vec::with_capacity(n);
        while order.len() < n {
            let waiting: Vec<usize> = (0..n).filter(|&i| !placed[i]).collect();
            let free: Vec<usize> = waiting
                .iter()
                .copied()
                .filter(|&i| !waiting.iter().any(|&j| before[j][i]))
                .collect();
            let candidates = if free.is_empty() { &waiting } else { &free };
            let best = candidates
                .iter()
                .copied()
                .reduce(|best, i| {
                    if self.goes_first(&observed[i], &observed[best]) == Ordering::Less {
                        i
                    } else {
                        best
                    }
                })
                .unwrap_or(waiting[0]);
            placed[best] = true;
            order.push(best);
        }
        order
    }

    /// Among objects free to go: the higher first (heights within `height_tie_m` tie), then
    /// the nearer the camera. `Equal` keeps the order asked.
    fn goes_first(&self, a: &Observed<'_>, b: &Observed<'_>) -> Ordering {
        if (a.top - b.top).abs() > self.height_tie_m {
            return b.top.total_cmp(&a.top);
        }
        a.range.total_cmp(&b.range)
    }
}

/// The points of `surface` for which `keep` holds, at most [`MAX_BAND_POINTS`] evenly spaced.
fn band(
    surface: &[WorldPoint<f64>],
    keep: impl Fn(&WorldPoint<f64>) -> bool,
) -> Vec<&WorldPoint<f64>> {
    let all: Vec<&WorldPoint<f64>> = surface.iter().filter(|p| keep(p)).collect();
    let step = all.len().div_ceil(MAX_BAND_POINTS).max(1);
    all.into_iter().step_by(step).collect()
}

/// Whether two regions come within `reach` pixels of each other.
fn near(a: Roi, b: Roi, reach: i64) -> bool {
    let span = |start: u32, len: u32| {
        (
            i64::from(start) - reach,
            i64::from(start) + i64::from(len) + reach,
        )
    };
    let (ax0, ax1) = span(a.x, a.width);
    let (ay0, ay1) = span(a.y, a.height);
    let (bx0, bx1) = (i64::from(b.x), i64::from(b.x) + i64::from(b.width));
    let (by0, by1) = (i64::from(b.y), i64::from(b.y) + i64::from(b.height));
    ax0 < bx1 && bx0 < ax1 && ay0 < by1 && by0 < ay1
}

/// Whether `(u, v)` of `mask` has a 4-neighbour outside it.
fn on_rim(mask: &Mask, u: u32, v: u32) -> bool {
    let outside = |du: i64, dv: i64| {
        let (x, y) = (i64::from(u) + du, i64::from(v) + dv);
        match (u32::try_from(x), u32::try_from(y)) {
            (Ok(x), Ok(y)) => !mask.contains(x, y),
            _ => true,
        }
    };
    outside(-1, 0) || outside(1, 0) || outside(0, -1) || outside(0, 1)
}

/// The depth of the pixel of `mask` nearest `(u, v)` within `reach` (Chebyshev distance, then
/// row-major), if one has a reading.
fn nearest_depth(
    request: &Request<'_>,
    mask: &Mask,
    (u, v): (u32, u32),
    reach: i64,
) -> Option<f64> {
    for ring in 1..=reach {
        let mut best: Option<f64> = None;
        for dv in -ring..=ring {
            for du in -ring..=ring {
                if du.abs().max(dv.abs()) != ring {
                    continue;
                }
                let (x, y) = (i64::from(u) + du, i64::from(v) + dv);
                let (Ok(x), Ok(y)) = (u32::try_from(x), u32::try_from(y)) else {
                    continue;
                };
                if x >= request.width || y >= request.height || !mask.contains(x, y) {
                    continue;
                }
                if let Some(depth) = request.depth_at(x, y) {
                    best = Some(best.map_or(depth, |b: f64| b.min(depth)));
                }
            }
        }
        if best.is_some() {
            return best;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_plugin_api::ErrorKind;

    #[test]
    fn the_manifest_is_valid() {
        let m = OcclusionOrder::manifest();
        assert_eq!(m.problems(), Vec::<String>::new());
        assert_eq!(m.name, NAME);
    }

    #[test]
    fn config_errors_name_the_key() {
        for (config, key) in [
            (json!({"contact": 0.02}), "'contact'"),
            (json!({"contact_m": 0}), "'contact_m'"),
            (
                json!({"occlusion_margin_m": "1 cm"}),
                "'occlusion_margin_m'",
            ),
            (json!({"min_boundary_px": 0}), "'min_boundary_px'"),
            (json!({"height_tie_m": -1}), "'height_tie_m'"),
            (json!({"colors": []}), "'colors'"),
        ] {
            let e = OcclusionOrder::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput, "{config}: {e}");
            assert!(e.message.contains(key), "{config}: '{e}' should name {key}");
        }
        OcclusionOrder::open(&json!({"contact_m": 0.03, "colors": {"toy": {"h_min": 10}}}))
            .expect("opens");
    }

    use trex_conformance::fixtures::{BoxObject, Frame, Scene};
    use trex_plugin_api::std_types::RStr;

    fn cube(name: &str, center: [f64; 3], yaw: f64, color: [u8; 3]) -> BoxObject {
        BoxObject::new(name, center, [0.05, 0.05, 0.05], yaw, color)
    }

    /// The relations the tool finds between `a` and `b` on `scene`: (a rests on b, b rests on
    /// a, a's nearer boundary pixels, b's).
    fn relations_of(scene: &Scene, a: &str, b: &str) -> (bool, bool, usize, usize) {
        let tool = OcclusionOrder::open(&json!({})).expect("opens");
        let frame: Frame = scene.render();
        let names = [RStr::from(a), RStr::from(b)];
        let request = frame.request(&names, "");
        let seen_a = tool.observe(&request, a).expect("a is seen");
        let seen_b = tool.observe(&request, b).expect("b is seen");
        let (a_nearer, b_nearer) = tool.boundary_votes(&request, &seen_a, &seen_b);
        (
            tool.rests_on(&seen_a, &seen_b),
            tool.rests_on(&seen_b, &seen_a),
            a_nearer,
            b_nearer,
        )
    }

    #[test]
    fn a_block_on_another_rests_on_it_and_blocks_side_by_side_do_not() {
        let stack = Scene::on_table(vec![
            cube("green block", [0.50, 0.0, 0.025], 0.0, [30, 170, 60]),
            cube("red block", [0.505, 0.005, 0.075], 0.3, [200, 30, 30]),
        ]);
        let (red_on_green, green_on_red, _, _) = relations_of(&stack, "red block", "green block");
        assert!(red_on_green && !green_on_red);
        let side = Scene::on_table(vec![
            cube("green block", [0.50, 0.0, 0.025], 0.0, [30, 170, 60]),
            cube("red block", [0.55, 0.0, 0.025], 0.0, [200, 30, 30]),
        ]);
        // Touching side by side, one behind the other along the camera's axis: their top faces
        // meet edge to edge, continuous in depth, so neither is in front of the other either.
        assert_eq!(
            relations_of(&side, "red block", "green block"),
            (false, false, 0, 0)
        );
        // Far apart: no boundary at all.
        let apart = Scene::on_table(vec![
            cube("green block", [0.45, 0.15, 0.025], 0.0, [30, 170, 60]),
            cube("red block", [0.50, -0.15, 0.025], 0.0, [200, 30, 30]),
        ]);
        assert_eq!(
            relations_of(&apart, "red block", "green block"),
            (false, false, 0, 0)
        );
    }

    #[test]
    fn the_nearer_object_wins_the_votes_along_a_hiding_boundary() {
        let scene = Scene::on_table(vec![
            BoxObject::new(
                "yellow box",
                [0.52, 0.0, 0.07],
                [0.05, 0.05, 0.14],
                0.0,
                [220, 190, 30],
            ),
            cube("blue block", [0.59, 0.0, 0.025], 0.0, [40, 60, 200]),
        ]);
        let (_, _, blue_nearer, yellow_nearer) = relations_of(&scene, "blue block", "yellow box");
        assert!(
            blue_nearer >= DEFAULT_MIN_BOUNDARY_PX as usize,
            "{blue_nearer}"
        );
        assert_eq!(yellow_nearer, 0);
    }

    #[test]
    fn regions_within_reach_are_near() {
        let roi = |x, y, width, height| Roi {
            x,
            y,
            width,
            height,
        };
        assert!(near(roi(0, 0, 10, 10), roi(11, 0, 5, 5), 2));
        assert!(!near(roi(0, 0, 10, 10), roi(13, 0, 5, 5), 2));
        assert!(near(roi(20, 20, 5, 5), roi(0, 0, 30, 30), 0));
    }
}

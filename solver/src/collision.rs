//! The collision world, in the world frame: analytic shapes (what a simulator knows), a point
//! cloud (what a depth frame gives) behind a distance grid, and the table plane. Queries are
//! signed distances of spheres, because everything the solver moves (gripper, held object,
//! arm links) is approximated by spheres.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// A solid shape in its own frame. Cylinders and capsules have their axis along local z.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    /// A ball centred on the origin.
    Sphere {
        /// Metres.
        radius: f64,
    },
    /// A box centred on the origin, its edges along the local axes.
    Box {
        /// Half the edge lengths along x, y, z, metres.
        half_extents: [f64; 3],
    },
    /// A cylinder centred on the origin.
    Cylinder {
        /// Metres.
        radius: f64,
        /// Half the length along z, metres.
        half_length: f64,
    },
    /// A capsule centred on the origin: a cylinder with hemispherical ends.
    Capsule {
        /// Metres.
        radius: f64,
        /// Half the straight part's length along z, metres.
        half_length: f64,
    },
}

impl Shape {
    /// Signed distance from a point given in the shape's frame: negative inside.
    pub fn signed_distance_local(&self, p: &Point3<f64>) -> f64 {
        match *self {
            Shape::Sphere { radius } => p.coords.norm() - radius,
            Shape::Box { half_extents: h } => {
                let q = Vector3::new(p.x.abs() - h[0], p.y.abs() - h[1], p.z.abs() - h[2]);
                let outside = q.map(|v| v.max(0.0)).norm();
                let inside = q.x.max(q.y).max(q.z).min(0.0);
                outside + inside
            }
            Shape::Cylinder {
                radius,
                half_length,
            } => {
                let radial = p.coords.xy().norm() - radius;
                let axial = p.z.abs() - half_length;
                let outside = (radial.max(0.0).powi(2) + axial.max(0.0).powi(2)).sqrt();
                outside + radial.max(axial).min(0.0)
            }
            Shape::Capsule {
                radius,
                half_length,
            } => {
                let z = p.z.clamp(-half_length, half_length);
                (p.coords - Vector3::new(0.0, 0.0, z)).norm() - radius
            }
        }
    }

    /// Radius of a sphere about the shape's origin that contains it.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Shape::Sphere { radius } => radius,
            Shape::Box { half_extents: h } => Vector3::from(h).norm(),
            Shape::Cylinder {
                radius,
                half_length,
            } => (radius * radius + half_length * half_length).sqrt(),
            Shape::Capsule {
                radius,
                half_length,
            } => radius + half_length,
        }
    }
}

/// One solid in the scene, optionally named after the object it is (so the solver can leave
/// out the object being grasped or held).
#[derive(Clone, Debug, PartialEq)]
pub struct SceneShape {
    /// The name of the object it is, if it is one.
    pub object: Option<String>,
    /// The shape's pose in the world.
    pub world_from_shape: Isometry3<f64>,
    /// The solid, in its own frame.
    pub shape: Shape,
}

impl SceneShape {
    /// Signed distance from the world point `p`: negative inside.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.shape
            .signed_distance_local(&self.world_from_shape.inverse_transform_point(p))
    }
}

/// A region the solver must ignore: the object being grasped (in its grasp stage) or held.
/// Shapes named after the object are dropped; so are cloud points within `radius` of any of
/// its spans.
#[derive(Clone, Debug, PartialEq)]
pub struct Exclusion {
    /// The object whose shapes are dropped.
    pub object: String,
    /// World segments, start to end, around which cloud points are dropped: the object's
    /// representation. A point is a span from itself to itself; a vector spans the length of
    /// the object it runs along, so a long object's middle goes with its ends.
    pub spans: Vec<(Point3<f64>, Point3<f64>)>,
    /// Metres.
    pub radius: f64,
}

impl Exclusion {
    /// An exclusion around single points (each a span of zero length).
    pub fn around_points(object: &str, points: &[Point3<f64>], radius: f64) -> Exclusion {
        Exclusion {
            object: object.to_string(),
            spans: points.iter().map(|p| (*p, *p)).collect(),
            radius,
        }
    }

    fn covers(&self, p: &Point3<f64>) -> bool {
        self.spans
            .iter()
            .any(|(a, b)| distance_squared_to_segment(p, a, b) <= self.radius * self.radius)
    }
}

fn distance_squared_to_segment(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ab = b - a;
    let length_squared = ab.norm_squared();
    let t = if length_squared > 0.0 {
        ((p - a).dot(&ab) / length_squared).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm_squared()
}

/// Everything the robot must not touch, in the world frame.
#[derive(Clone, Debug, Default)]
pub struct CollisionWorld {
    /// Height of the table top; everything below it is solid.
    pub table_height: Option<f64>,
    /// Known solids (what a simulator knows), world frame.
    pub shapes: Vec<SceneShape>,
    /// Observed points (e.g. a back-projected depth frame), world frame.
    pub cloud: Vec<Point3<f64>>,
    /// Cell size of the distance grid built over the cloud, metres.
    pub cloud_cell: f64,
}

impl CollisionWorld {
    /// No table, no shapes, no cloud (1 cm grid cells for a cloud added later).
    pub fn empty() -> CollisionWorld {
        CollisionWorld {
            cloud_cell: 0.01,
            ..Default::default()
        }
    }

    /// The world with a table top at `height` (world z, metres): everything below is solid.
    pub fn with_table(mut self, height: f64) -> CollisionWorld {
        self.table_height = Some(height);
        self
    }

    /// The world with one more solid, named after `object` if it is one.
    pub fn with_shape(
        mut self,
        object: Option<&str>,
        world_from_shape: Isometry3<f64>,
        shape: Shape,
    ) -> CollisionWorld {
        self.shapes.push(SceneShape {
            object: object.map(str::to_string),
            world_from_shape,
            shape,
        });
        self
    }

    /// The depth cloud as obstacles: the points within [`CLOUD_RANGE_M`] of the world origin
    /// (the robot's base); the rest cannot touch a tabletop arm.
    pub fn with_cloud(mut self, points: Vec<Point3<f64>>) -> CollisionWorld {
        self.cloud = points
            .into_iter()
            .filter(|p| p.coords.iter().all(|c| c.is_finite()) && p.coords.norm() <= CLOUD_RANGE_M)
            .collect();
        self
    }

    /// A copy with one object moved rigidly by the world motion `delta` (the solver putting
    /// it down elsewhere): its named shapes, unnamed shapes centred within the exclusion, and
    /// cloud points within it.
    pub fn moved_object(&self, object: &Exclusion, delta: &Isometry3<f64>) -> CollisionWorld {
        let mut moved = self.clone();
        for s in &mut moved.shapes {
            let named = s.object.as_deref() == Some(object.object.as_str());
            let unnamed_inside = s.object.is_none()
                && object.covers(&Point3::from(s.world_from_shape.translation.vector));
            if named || unnamed_inside {
                s.world_from_shape = delta * s.world_from_shape;
            }
        }
        for p in &mut moved.cloud {
            if object.covers(p) {
                *p = delta * *p;
            }
        }
        moved
    }

    /// The scene as one stage sees it: without the excluded objects, with the cloud behind a
    /// distance grid. Building the grid is the expensive part (milliseconds), so a plan builds
    /// one view per distinct exclusion set.
    pub fn view(&self, exclusions: &[Exclusion]) -> SceneView {
        self.view_with(exclusions, true)
    }

    /// Like [`CollisionWorld::view`], without the table: the solver's "keep clear of
    /// everything the hand has no business touching" scene.
    pub fn view_without_table(&self, exclusions: &[Exclusion]) -> SceneView {
        self.view_with(exclusions, false)
    }

    fn view_with(&self, exclusions: &[Exclusion], table: bool) -> SceneView {
        let shapes: Vec<SceneShape> = self
            .shapes
            .iter()
            .filter(|s: &&SceneShape| {
                !exclusions.iter().any(|e| {
                    s.object.as_deref() == Some(e.object.as_str())
                        || (s.object.is_none()
                            && e.covers(&Point3::from(s.world_from_shape.translation.vector)))
                })
            })
            .cloned()
            .collect();
        let kept: Vec<Point3<f64>> = self
            .cloud
            .iter()
            .filter(|p| !exclusions.iter().any(|e| e.covers(p)))
            .copied()
            .collect();
        let cell = if self.cloud_cell > 0.0 {
            self.cloud_cell
        } else {
            0.01
        };
        let bounds = shapes
            .iter()
            .map(|s: &SceneShape| {
                (
                    Point3::from(s.world_from_shape.translation.vector),
                    s.shape.bounding_radius(),
                )
            })
            .collect();
        SceneView {
            table_height: if table { self.table_height } else { None },
            shapes,
            bounds,
            grid: DistanceGrid::build(&kept, cell, CLOUD_PADDING),
        }
    }
}

/// The distance grid reaches this far beyond the cloud; no cost term looks further.
const CLOUD_PADDING: f64 = 0.25;

/// Cloud points farther than this from the world origin are dropped: no arm on a table reaches
/// them, and a frame with impossible intrinsics puts points at 1e297 m, which would make the
/// distance grid unbounded.
pub const CLOUD_RANGE_M: f64 = 10.0;

/// The scene for one stage: what signed-distance queries run against.
#[derive(Clone, Debug)]
pub struct SceneView {
    table_height: Option<f64>,
    shapes: Vec<SceneShape>,
    /// Bounding sphere (centre, radius) of each shape, for the broad phase.
    bounds: Vec<(Point3<f64>, f64)>,
    grid: Option<DistanceGrid>,
}

impl SceneView {
    /// The solids left in this stage's scene (excluded objects dropped).
    pub fn shapes(&self) -> &[SceneShape] {
        &self.shapes
    }

    /// Height of the table top (world z, metres), if there is a table.
    pub fn table_height(&self) -> Option<f64> {
        self.table_height
    }

    /// Nothing to collide with at all.
    pub fn is_empty(&self) -> bool {
        self.table_height.is_none() && self.shapes.is_empty() && self.grid.is_none()
    }

    /// Signed distance from a world point to the nearest solid (negative inside a shape or
    /// below the table; the cloud has no inside, so its distance is never negative).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        let mut d = f64::INFINITY;
        if let Some(h) = self.table_height {
            d = p.z - h;
        }
        d = d.min(self.shapes_distance(p, d));
        if let Some(grid) = &self.grid {
            d = d.min(grid.distance(p));
        }
        d
    }

    /// Nearest shape, or `bound` if none is nearer. A shape's bounding sphere bounds its
    /// distance from below, so most shapes cost one norm.
    fn shapes_distance(&self, p: &Point3<f64>, bound: f64) -> f64 {
        let mut d = bound;
        for (s, (centre, radius)) in self.shapes.iter().zip(&self.bounds) {
            if (p - centre).norm() - radius < d {
                d = d.min(s.signed_distance(p));
            }
        }
        d
    }

    /// Signed distance of a sphere: the gap between its surface and the scene.
    pub fn sphere_distance(&self, centre: &Point3<f64>, radius: f64) -> f64 {
        self.signed_distance(centre) - radius
    }

    /// Like `signed_distance`, ignoring the table: for links that stand on it (the base).
    pub fn signed_distance_above_table(&self, p: &Point3<f64>) -> f64 {
        let mut d = self.shapes_distance(p, f64::INFINITY);
        if let Some(grid) = &self.grid {
            d = d.min(grid.distance(p));
        }
        d
    }
}

/// Distance to the nearest cloud point through a grid: an exact Euclidean feature transform
/// (Felzenszwalb & Huttenlocher, carrying the nearest occupied cell) gives each cell its
/// nearest occupied cell; a query measures the true distance to the points of the occupied
/// cells nearest the 8 cells around it. O(1) a query. Never shorter than the truth (it is a
/// real point's distance); longer only when the nearest point lies in none of those cells —
/// on a depth-camera-dense cloud by under 2 mm within 3 cm of it (see the tests), more far
/// away, where no cost term looks.
#[derive(Clone, Debug)]
pub struct DistanceGrid {
    origin: Point3<f64>,
    cell: f64,
    dims: [usize; 3],
    /// Per grid cell, the occupied cell nearest it (index into `occupied`).
    nearest: Vec<u32>,
    /// Per occupied cell, its range in `points`.
    occupied: Vec<(u32, u32)>,
    points: Vec<Point3<f64>>,
    padding: f64,
}

/// Refuse grids larger than this many cells: the cell grows instead.
const MAX_GRID_CELLS: usize = 20_000_000;

impl DistanceGrid {
    /// `None` for an empty cloud (or one with a non-finite point, which no grid can hold). The
    /// grid spans the cloud's bounding box padded by `padding`, its cells grown as needed to
    /// stay within a fixed number; outside it the distance is bounded from below by the way to
    /// the box.
    pub fn build(points: &[Point3<f64>], cell: f64, padding: f64) -> Option<DistanceGrid> {
        let first = points.first()?;
        let (mut lo, mut hi) = (first.coords, first.coords);
        for p in points {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        let pad = Vector3::repeat(padding + cell);
        let origin = Point3::from(lo - pad);
        let extent = hi + pad - origin.coords;
        if !(extent.iter().all(|e| e.is_finite()) && cell > 0.0) {
            return None;
        }
        // Counted in f64, so that a huge extent grows the cells instead of overflowing.
        let cells_for = |cell: f64| [0, 1, 2].map(|a| (extent[a] / cell).ceil().max(1.0) + 1.0);
        let mut cell = cell;
        while cells_for(cell).iter().product::<f64>() > MAX_GRID_CELLS as f64 {
            cell *= 1.5;
        }
        let dims = cells_for(cell).map(|n| n as usize);
        let [nx, ny, _] = dims;
        let index = |p: &Point3<f64>| -> usize {
            let i = ((p.x - origin.x) / cell).round() as usize;
            let j = ((p.y - origin.y) / cell).round() as usize;
            let k = ((p.z - origin.z) / cell).round() as usize;
            (k * ny + j) * nx + i
        };
        let mut sorted: Vec<(usize, Point3<f64>)> = points.iter().map(|p| (index(p), *p)).collect();
        sorted.sort_by_key(|(c, _)| *c);
        let total: usize = dims.iter().product();
        let far = f32::MAX / 4.0;
        let mut sq = vec![far; total];
        let mut nearest = vec![u32::MAX; total];
        let mut occupied: Vec<(u32, u32)> = Vec::new();
        let mut start = 0usize;
        while start < sorted.len() {
            let c = sorted[start].0;
            let mut end = start;
            while end < sorted.len() && sorted[end].0 == c {
                end += 1;
            }
            sq[c] = 0.0;
            nearest[c] = occupied.len() as u32;
            occupied.push((start as u32, (end - start) as u32));
            start = end;
        }
        for axis in 0..3 {
            feature_transform_axis(&mut sq, &mut nearest, dims, axis);
        }
        Some(DistanceGrid {
            origin,
            cell,
            dims,
            nearest,
            occupied,
            points: sorted.into_iter().map(|(_, p)| p).collect(),
            padding,
        })
    }

    /// Distance from the world point `p` to the nearest cloud point (metres; never shorter
    /// than the truth, see the type's doc).
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        let rel = (p - self.origin) / self.cell;
        let [nx, ny, nz] = self.dims;
        let max = [nx as f64 - 1.0, ny as f64 - 1.0, nz as f64 - 1.0];
        let clamped = Vector3::new(
            rel.x.clamp(0.0, max[0]),
            rel.y.clamp(0.0, max[1]),
            rel.z.clamp(0.0, max[2]),
        );
        // Outside the grid, the cloud's bounding box (the grid less its padding) bounds the
        // distance from below.
        let outside = (rel - clamped).norm() * self.cell;
        if outside > 0.0 {
            return outside + self.padding;
        }
        let (i, j, k) = (
            (clamped.x.floor() as usize).min(nx.saturating_sub(2)),
            (clamped.y.floor() as usize).min(ny.saturating_sub(2)),
            (clamped.z.floor() as usize).min(nz.saturating_sub(2)),
        );
        let mut seen = [u32::MAX; 8];
        let mut best = f64::INFINITY;
        for (n, (di, dj, dk)) in CORNERS.iter().enumerate() {
            let (ii, jj, kk) = (
                (i + di).min(nx - 1),
                (j + dj).min(ny - 1),
                (k + dk).min(nz - 1),
            );
            let site = self.nearest[(kk * ny + jj) * nx + ii];
            if site == u32::MAX || seen[..n].contains(&site) {
                continue;
            }
            seen[n] = site;
            let (start, len) = self.occupied[site as usize];
            for q in &self.points[start as usize..(start + len) as usize] {
                best = best.min((p - q).norm_squared());
            }
        }
        best.sqrt()
    }
}

const CORNERS: [(usize, usize, usize); 8] = [
    (0, 0, 0),
    (1, 0, 0),
    (0, 1, 0),
    (1, 1, 0),
    (0, 0, 1),
    (1, 0, 1),
    (0, 1, 1),
    (1, 1, 1),
];

/// One pass of the 1-D squared distance transform along `axis` (distances in cells),
/// carrying with each value the occupied cell it comes from.
fn feature_transform_axis(sq: &mut [f32], nearest: &mut [u32], dims: [usize; 3], axis: usize) {
    let n = dims[axis];
    let stride = match axis {
        0 => 1,
        1 => dims[0],
        _ => dims[0] * dims[1],
    };
    let (outer_a, outer_b) = match axis {
        0 => (dims[1], dims[2]),
        1 => (dims[0], dims[2]),
        _ => (dims[0], dims[1]),
    };
    let mut f = vec![0f32; n];
    let mut feat = vec![0u32; n];
    let mut out = vec![0f32; n];
    let mut src = vec![0usize; n];
    let mut v = vec![0usize; n];
    let mut z = vec![0f32; n + 1];
    for b in 0..outer_b {
        for a in 0..outer_a {
            let base = match axis {
                0 => (b * dims[1] + a) * dims[0],
                1 => b * dims[0] * dims[1] + a,
                _ => b * dims[0] + a,
            };
            let mut any = false;
            for q in 0..n {
                f[q] = sq[base + q * stride];
                feat[q] = nearest[base + q * stride];
                any |= feat[q] != u32::MAX;
            }
            if !any {
                continue;
            }
            lower_envelope(&f, &mut out, &mut src, &mut v, &mut z);
            for q in 0..n {
                sq[base + q * stride] = out[q];
                nearest[base + q * stride] = feat[src[q]];
            }
        }
    }
}

/// The lower envelope of the parabolas (q − p)² + f(p): `out[q]` its value, `src[q]` the p
/// attaining it.
fn lower_envelope(f: &[f32], out: &mut [f32], src: &mut [usize], v: &mut [usize], z: &mut [f32]) {
    let n = f.len();
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f32::NEG_INFINITY;
    z[1] = f32::INFINITY;
    let intersect = |q: usize, p: usize| -> f32 {
        let (qf, pf) = (q as f32, p as f32);
        ((f[q] + qf * qf) - (f[p] + pf * pf)) / (2.0 * qf - 2.0 * pf)
    };
    for q in 1..n {
        let mut s = intersect(q, v[k]);
        while s <= z[k] {
            if k == 0 {
                break;
            }
            k -= 1;
            s = intersect(q, v[k]);
        }
        if s <= z[k] {
            // k == 0 and the new parabola dominates the first one everywhere.
            v[0] = q;
            z[1] = f32::INFINITY;
            continue;
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f32::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f32 {
            k += 1;
        }
        let d = q as f32 - v[k] as f32;
        *o = d * d + f[v[k]];
        src[q] = v[k];
    }
}

/// Back-projects a depth image (metres, 0 = no reading) through pinhole intrinsics into world
/// points, keeping every `stride`-th pixel in each direction.
#[allow(clippy::too_many_arguments)]
pub fn cloud_from_depth(
    depth_m: &[f32],
    width: usize,
    height: usize,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    world_from_camera: &Isometry3<f64>,
    stride: usize,
) -> Vec<Point3<f64>> {
    let stride = stride.max(1);
    let mut points = Vec::new();
    for v in (0..height).step_by(stride) {
        for u in (0..width).step_by(stride) {
            let Some(&z) = depth_m.get(v * width + u) else {
                continue;
            };
            if !(z.is_finite() && z > 0.0) {
                continue;
            }
            let z = z as f64;
            let camera = Point3::new((u as f64 - cx) * z / fx, (v as f64 - cy) * z / fy, z);
            points.push(world_from_camera * camera);
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// A camera.json with `cx: 1e300` put points at ~1e297 m; the grid builder then indexed
    /// out of bounds (a saturating cast and a wrapping `+ 1`) and the solver panicked.
    #[test]
    fn far_and_non_finite_points_neither_panic_nor_blow_up_the_grid() {
        let near = Point3::new(0.5, 0.0, 0.1);
        let far = [Point3::new(1e297, 0.0, 0.0), Point3::new(0.0, -1e297, 0.0)];
        let grid = DistanceGrid::build(&[near, far[0], far[1]], 0.01, 0.25).expect("a grid");
        assert!(grid.dims.iter().product::<usize>() <= MAX_GRID_CELLS);
        assert!(
            DistanceGrid::build(&[near, Point3::new(f64::NAN, 0.0, 0.0)], 0.01, 0.25).is_none()
        );
        let world = CollisionWorld::empty().with_cloud(vec![near, far[0], far[1]]);
        assert_eq!(world.cloud, vec![near]);
        let view = world.view(&[]);
        assert!((view.signed_distance(&Point3::new(0.5, 0.0, 0.2)) - 0.1).abs() < 0.02);
    }

    #[test]
    fn box_distance_is_signed_and_exact_on_faces_and_corners() {
        let b = Shape::Box {
            half_extents: [0.1, 0.2, 0.3],
        };
        assert!((b.signed_distance_local(&Point3::new(0.3, 0.0, 0.0)) - 0.2).abs() < 1e-12);
        assert!((b.signed_distance_local(&Point3::origin()) + 0.1).abs() < 1e-12);
        let corner = b.signed_distance_local(&Point3::new(0.2, 0.3, 0.3));
        assert!((corner - 2f64.sqrt() * 0.1).abs() < 1e-12);
    }

    #[test]
    fn cylinder_and_capsule_distances() {
        let c = Shape::Cylinder {
            radius: 0.05,
            half_length: 0.1,
        };
        assert!((c.signed_distance_local(&Point3::new(0.15, 0.0, 0.0)) - 0.1).abs() < 1e-12);
        assert!((c.signed_distance_local(&Point3::new(0.0, 0.0, 0.3)) - 0.2).abs() < 1e-12);
        assert!((c.signed_distance_local(&Point3::new(0.0, 0.0, 0.0)) + 0.05).abs() < 1e-12);
        let k = Shape::Capsule {
            radius: 0.05,
            half_length: 0.1,
        };
        assert!((k.signed_distance_local(&Point3::new(0.0, 0.0, 0.25)) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn posed_shapes_table_and_exclusions() {
        let pose = Isometry3::from_parts(
            Translation3::new(0.5, 0.0, 0.1),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let world = CollisionWorld::empty()
            .with_table(0.0)
            .with_shape(
                Some("block"),
                pose,
                Shape::Box {
                    half_extents: [0.2, 0.05, 0.05],
                },
            )
            .with_shape(
                None,
                Translation3::new(-0.5, 0.0, 0.1).into(),
                Shape::Sphere { radius: 0.05 },
            );
        let view = world.view(&[]);
        // Rotated 90° about z: the long side runs along world y.
        assert!((view.signed_distance(&Point3::new(0.5, 0.3, 0.1)) - 0.1).abs() < 1e-9);
        assert!((view.signed_distance(&Point3::new(0.0, 0.0, 0.5)) - 0.5).abs() < 1e-9);
        assert!(view.signed_distance(&Point3::new(0.0, 0.0, -0.01)) < 0.0);
        let without = world.view(&[Exclusion::around_points(
            "block",
            &[Point3::new(-0.5, 0.0, 0.1)],
            0.02,
        )]);
        assert_eq!(without.shapes().len(), 0);
    }

    #[test]
    fn distance_grid_matches_brute_force_near_the_cloud() {
        // A surface sampled like a depth camera's: a 30 cm patch every 3 mm, with a bump.
        let mut points = Vec::new();
        for a in 0..100 {
            for b in 0..100 {
                let (x, y) = (0.003 * a as f64, 0.003 * b as f64);
                let bump = 0.05 * (-((x - 0.15).powi(2) + (y - 0.15).powi(2)) / 0.002).exp();
                points.push(Point3::new(x, y, bump));
            }
        }
        let grid = DistanceGrid::build(&points, 0.01, 0.25).unwrap();
        use trex_geometry::SeededRng;
        let mut rng = trex_geometry::SplitMix64::new(9);
        let mut worst_near = 0.0f64;
        for _ in 0..2000 {
            let q = Point3::new(
                rng.uniform(-0.1, 0.4),
                rng.uniform(-0.1, 0.4),
                rng.uniform(-0.1, 0.2),
            );
            let exact = points
                .iter()
                .map(|p| (p - q).norm())
                .fold(f64::INFINITY, f64::min);
            let got = grid.distance(&q);
            // Never short of the truth (it is a real point's distance), rarely over it.
            assert!(got >= exact - 1e-12, "{q}: grid {got} < exact {exact}");
            assert!(
                got <= exact * 1.05 + 0.002,
                "{q}: grid {got} ≫ exact {exact}"
            );
            if exact < 0.03 {
                worst_near = worst_near.max(got - exact);
            }
        }
        assert!(
            worst_near < 2e-3,
            "near the cloud the grid is off by {worst_near}"
        );
        // Outside the grid only the bound from below is promised.
        let far = Point3::new(0.9, 0.9, 0.9);
        let exact = points
            .iter()
            .map(|p| (p - far).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(grid.distance(&far) <= exact && grid.distance(&far) > 0.25);
    }

    #[test]
    fn a_moved_object_takes_its_shapes_and_points_along() {
        let world = CollisionWorld::empty()
            .with_shape(
                Some("block"),
                Translation3::new(0.5, 0.0, 0.1).into(),
                Shape::Sphere { radius: 0.02 },
            )
            .with_shape(
                None,
                Translation3::new(-0.5, 0.0, 0.1).into(),
                Shape::Sphere { radius: 0.02 },
            )
            .with_cloud(vec![
                Point3::new(0.5, 0.0, 0.12),
                Point3::new(0.0, 0.0, 0.0),
            ]);
        let block = Exclusion::around_points("block", &[Point3::new(0.5, 0.0, 0.1)], 0.05);
        let delta = Isometry3::translation(0.0, 0.3, 0.0);
        let moved = world.moved_object(&block, &delta);
        assert_eq!(moved.shapes[0].world_from_shape.translation.vector.y, 0.3);
        assert_eq!(
            moved.shapes[1].world_from_shape,
            world.shapes[1].world_from_shape
        );
        assert_eq!(
            moved.cloud,
            vec![Point3::new(0.5, 0.3, 0.12), Point3::new(0.0, 0.0, 0.0)]
        );
    }

    #[test]
    fn excluded_cloud_points_leave_the_grid() {
        let world = CollisionWorld::empty().with_cloud(vec![Point3::new(0.5, 0.0, 0.1)]);
        let near = Point3::new(0.5, 0.0, 0.15);
        assert!(world.view(&[]).signed_distance(&near) < 0.06);
        let view = world.view(&[Exclusion::around_points(
            "thing",
            &[Point3::new(0.5, 0.0, 0.1)],
            0.03,
        )]);
        assert!(view.signed_distance(&near).is_infinite());
    }

    #[test]
    fn a_span_leaves_out_the_middle_of_a_long_object_not_what_lies_beyond_its_ends() {
        // A 16 cm slipper's cloud along x, its axis seen from 1 cm in at each end.
        let sole: Vec<Point3<f64>> = (0..=16)
            .map(|i| Point3::new(0.40 + 0.01 * f64::from(i), 0.0, 0.02))
            .collect();
        let beyond = Point3::new(0.62, 0.0, 0.02);
        let mut cloud = sole.clone();
        cloud.push(beyond);
        let world = CollisionWorld::empty().with_cloud(cloud);
        let (start, end) = (Point3::new(0.41, 0.0, 0.02), Point3::new(0.55, 0.0, 0.02));
        let by_ends = Exclusion::around_points("slipper", &[start, end], 0.03);
        let middle = Point3::new(0.48, 0.0, 0.02);
        assert!(world.view(&[by_ends]).signed_distance(&middle) < 0.01);
        let by_span = Exclusion {
            object: "slipper".into(),
            spans: vec![(start, end)],
            radius: 0.03,
        };
        let view = world.view(std::slice::from_ref(&by_span));
        assert!(view.signed_distance(&middle) > 0.03);
        // 7 cm past the end: still there.
        assert!(view.signed_distance(&beyond) < 0.001);
        let moved = world.moved_object(&by_span, &Translation3::new(0.0, 0.5, 0.0).into());
        assert!(sole.iter().all(|p| !moved.cloud.contains(p)));
        assert!(moved.cloud.contains(&beyond));
    }

    #[test]
    fn depth_back_projection_uses_the_camera_pose() {
        let depth = vec![0.0, 1.0, 0.0, 0.0];
        let pose: Isometry3<f64> = Translation3::new(0.0, 0.0, 1.0).into();
        let points = cloud_from_depth(&depth, 2, 2, 1.0, 1.0, 1.0, 0.0, &pose, 1);
        assert_eq!(points, vec![Point3::new(0.0, 0.0, 2.0)]);
    }
}

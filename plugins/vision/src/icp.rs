//! Rigid registration of a model point cloud to observed surface points: Kabsch (SVD),
//! point-to-point and point-to-plane ICP with outlier rejection, PCA-based initial guesses,
//! and a fitness measure.
//!
//! Correspondences run from the *scene* to the *model*: the scene is one partial view of the
//! object, so every scene point has a counterpart on the model but most model points have
//! none in the scene. Matching the other way would drag the model towards its hidden side.

use crate::cloud::{Pca, Vec3};
use crate::geometry;
use crate::kdtree::KdTree;
use nalgebra::{Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion, Vector6};

/// A rigid transform; for registration, `scene_from_model`.
pub type Pose = Isometry3<f64>;

/// A model cloud ready for registration: surface points with normals, and a k-d tree.
#[derive(Clone, Debug)]
pub struct Model {
    /// Surface points, in the model's own frame (metres).
    pub points: Vec<Vec3>,
    /// Unit normals, one per point (sign arbitrary).
    pub normals: Vec<Vec3>,
    tree: KdTree,
    /// The points' principal components, for initial guesses.
    pub pca: Pca,
    /// The largest distance of a point from the centroid.
    pub radius: f64,
    /// The typical distance between neighbouring model points (median nearest-neighbour
    /// distance).
    pub spacing: f64,
}

/// Why points cannot make a [`Model`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// Fewer than 10 points (how many there are).
    #[error("a model needs at least 10 points, this one has {0}")]
    TooFewPoints(usize),
    /// Normals were given, but not one per point.
    #[error("{normals} normals for {points} points")]
    NormalCount {
        /// How many points.
        points: usize,
        /// How many normals.
        normals: usize,
    },
    /// A point is NaN or infinite.
    #[error("the model has non-finite coordinates")]
    NotFinite,
}

/// Neighbours used to estimate a normal where the model has none.
const NORMAL_NEIGHBOURS: usize = 12;

impl Model {
    /// A model from points and, if known, their normals (else estimated from neighbours).
    pub fn new(points: Vec<Vec3>, normals: Option<Vec<Vec3>>) -> Result<Model, ModelError> {
        if points.len() < 10 {
            return Err(ModelError::TooFewPoints(points.len()));
        }
        if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(ModelError::NotFinite);
        }
        let tree = KdTree::new(&points);
        let normals = match normals {
            Some(n) if n.len() != points.len() => {
                return Err(ModelError::NormalCount {
                    points: points.len(),
                    normals: n.len(),
                });
            }
            Some(n) => n
                .iter()
                .zip(&points)
                .map(|(n, p)| {
                    n.try_normalize(1e-12)
                        .unwrap_or_else(|| estimate_normal(&tree, &points, p))
                })
                .collect(),
            None => points
                .iter()
                .map(|p| estimate_normal(&tree, &points, p))
                .collect(),
        };
        let pca = Pca::of(&points).ok_or(ModelError::TooFewPoints(points.len()))?;
        let radius = points
            .iter()
            .map(|p| (p - pca.mean).norm())
            .fold(0.0, f64::max);
        let mut gaps: Vec<f64> = crate::cloud::evenly(points.len(), 256)
            .into_iter()
            .filter_map(|i| tree.k_nearest(&points[i], 2).get(1).map(|x| x.1.sqrt()))
            .collect();
        let spacing = geometry::median(&mut gaps).unwrap_or(0.0);
        Ok(Model {
            points,
            normals,
            tree,
            pca,
            radius,
            spacing,
        })
    }

    /// The distance from `q` (model frame) to the model's surface near point `i` (its
    /// nearest point): to the tangent plane when `q` is within sampling distance of it, so
    /// that a flat face sampled every few millimetres is measured exactly, else to the point.
    pub fn surface_distance(&self, q: &Vec3, i: usize) -> f64 {
        let d = q - self.points[i];
        let d_point = d.norm();
        if d_point <= 1.5 * self.spacing {
            d.dot(&self.normals[i]).abs()
        } else {
            d_point
        }
    }

    /// The model point nearest `q` (model frame) and the distance to it.
    pub fn nearest(&self, q: &Vec3) -> Option<(usize, f64)> {
        self.nearest_within(q, f64::INFINITY)
    }

    /// The model point nearest `q` if it is within `max_m`, and the distance to it.
    pub fn nearest_within(&self, q: &Vec3, max_m: f64) -> Option<(usize, f64)> {
        self.tree
            .nearest_within(q, max_m * max_m)
            .map(|(i, d2)| (i, d2.sqrt()))
    }
}

/// The direction of least spread among a point's neighbours.
fn estimate_normal(tree: &KdTree, points: &[Vec3], p: &Vec3) -> Vec3 {
    let near: Vec<Vec3> = tree
        .k_nearest(p, NORMAL_NEIGHBOURS)
        .into_iter()
        .map(|(i, _)| points[i])
        .collect();
    Pca::of(&near).map_or(Vec3::z(), |pca| pca.axis(2))
}

/// The rigid transform that best maps `src[i]` onto `dst[i]` in the least-squares sense
/// (Kabsch/Umeyama without scale, SVD), or `None` for fewer than three pairs or a
/// degenerate SVD.
pub fn kabsch(src: &[Vec3], dst: &[Vec3]) -> Option<Pose> {
    let n = src.len().min(dst.len());
    if n < 3 {
        return None;
    }
    let cs: Vec3 = src[..n].iter().sum::<Vec3>() / n as f64;
    let cd: Vec3 = dst[..n].iter().sum::<Vec3>() / n as f64;
    let mut h = Matrix3::zeros();
    for (s, d) in src[..n].iter().zip(&dst[..n]) {
        h += (s - cs) * (d - cd).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let v = v_t.transpose();
    // A reflection is the best fit for degenerate (planar, mirrored) sets; flip the axis of
    // least singular value to get the best proper rotation instead.
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vec3::new(1.0, 1.0, d)) * u.transpose();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = cd - rotation * cs;
    Some(Isometry3::from_parts(Translation3::from(t), rotation))
}

/// What ICP minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// Distances between matched points: robust from far away, slow to slide along faces.
    PointToPoint,
    /// Distances to the model's tangent planes: converges in a few steps once close, and is
    /// exact on flat faces.
    PointToPlane,
}

/// ICP settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpParams {
    /// Most correspondence-and-alignment steps.
    pub max_iterations: usize,
    /// Correspondences longer than this are never used (metres).
    pub max_correspondence_m: f64,
    /// Correspondences longer than `reject_k` × the median correspondence length are
    /// outliers (mask bleed, another object, the table)…
    pub reject_k: f64,
    /// …but the threshold never drops below this (metres), or sensor noise would be cut.
    pub reject_floor_m: f64,
    /// What each step minimises.
    pub metric: Metric,
    /// Stop when a step moves less than this (metres, and radians).
    pub tolerance: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        IcpParams {
            max_iterations: 30,
            max_correspondence_m: 0.05,
            reject_k: 3.0,
            reject_floor_m: 0.004,
            metric: Metric::PointToPlane,
            tolerance: 1e-6,
        }
    }
}

/// The result of one ICP run.
#[derive(Clone, Debug, PartialEq)]
pub struct IcpResult {
    /// `scene_from_model` (camera_from_object when the scene is in the camera frame).
    pub pose: Pose,
    /// Steps taken.
    pub iterations: usize,
    /// RMS length of the inlier correspondences of the last step (metres).
    pub rmse: f64,
    /// Scene points used in the last step.
    pub inliers: usize,
}

/// Refines `init` (`scene_from_model`) so that the model's surface passes through `scene`.
pub fn icp(model: &Model, scene: &[Vec3], init: Pose, params: &IcpParams) -> IcpResult {
    let mut pose = init;
    let mut result = IcpResult {
        pose,
        iterations: 0,
        rmse: f64::INFINITY,
        inliers: 0,
    };
    let mut q = Vec::with_capacity(scene.len());
    let mut matches: Vec<(Vec3, usize, f64)> = Vec::with_capacity(scene.len());
    for iteration in 1..=params.max_iterations {
        // Work in the model frame: find the step D with D·q ≈ model, then pose ← pose·D⁻¹.
        let model_from_scene = pose.inverse();
        q.clear();
        q.extend(
            scene
                .iter()
                .map(|s| model_from_scene * nalgebra::Point3::from(*s)),
        );
        matches.clear();
        for p in &q {
            if let Some((i, d)) = model.nearest_within(&p.coords, params.max_correspondence_m) {
                matches.push((p.coords, i, d));
            }
        }
        let mut lengths: Vec<f64> = matches.iter().map(|m| m.2).collect();
        let Some(median) = geometry::median(&mut lengths) else {
            break;
        };
        let threshold = (params.reject_k * median).max(params.reject_floor_m);
        matches.retain(|m| m.2 <= threshold);
        if matches.len() < 6 {
            break;
        }
        let step = match params.metric {
            Metric::PointToPlane => point_to_plane_step(model, &matches),
            Metric::PointToPoint => None,
        }
        .or_else(|| {
            let src: Vec<Vec3> = matches.iter().map(|m| m.0).collect();
            let dst: Vec<Vec3> = matches.iter().map(|m| model.points[m.1]).collect();
            kabsch(&src, &dst)
        });
        let Some(step) = step else { break };
        pose *= step.inverse();
        let rmse = (matches.iter().map(|m| m.2 * m.2).sum::<f64>() / matches.len() as f64).sqrt();
        result = IcpResult {
            pose,
            iterations: iteration,
            rmse,
            inliers: matches.len(),
        };
        let moved = step.translation.vector.norm() + step.rotation.angle();
        if moved < params.tolerance {
            break;
        }
    }
    result
}

/// One Gauss–Newton step of point-to-plane ICP (small-angle linearisation), as a rigid
/// transform; `None` when the faces seen do not constrain every direction.
fn point_to_plane_step(model: &Model, matches: &[(Vec3, usize, f64)]) -> Option<Pose> {
    let mut a = Matrix6::<f64>::zeros();
    let mut b = Vector6::<f64>::zeros();
    for (q, i, _) in matches {
        let (m, n) = (model.points[*i], model.normals[*i]);
        let c = q.cross(&n);
        let row = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
        let r = (q - m).dot(&n);
        a += row * row.transpose();
        b += row * r;
    }
    // A single visible face leaves sliding along it unconstrained: detect it rather than
    // take a wild step.
    let eigen = a.symmetric_eigen();
    let (lo, hi) = eigen
        .eigenvalues
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
            (lo.min(e), hi.max(e))
        });
    if lo.is_nan() || lo <= 1e-9 * hi {
        return None;
    }
    let x = a.cholesky()?.solve(&(-b));
    let omega = Vec3::new(x[0], x[1], x[2]);
    let t = Vec3::new(x[3], x[4], x[5]);
    Some(Isometry3::new(t, omega))
}

/// How well a posed model explains scene points: the fraction of `scene` points within
/// `inlier_m` of the model surface, and their RMS distance.
pub fn fitness(model: &Model, scene: &[Vec3], pose: &Pose, inlier_m: f64) -> (f64, f64) {
    if scene.is_empty() {
        return (0.0, f64::INFINITY);
    }
    let inv = pose.inverse();
    let (mut n, mut sq) = (0usize, 0.0);
    for s in scene {
        let q = inv * nalgebra::Point3::from(*s);
        if let Some((i, _)) = model.nearest(&q.coords) {
            let d = model.surface_distance(&q.coords, i);
            if d <= inlier_m {
                n += 1;
                sq += d * d;
            }
        }
    }
    let rmse = if n > 0 {
        (sq / n as f64).sqrt()
    } else {
        f64::INFINITY
    };
    (n as f64 / scene.len() as f64, rmse)
}

/// The 24 rotations that map the coordinate axes onto (signed, permuted) coordinate axes.
pub fn axis_rotations() -> Vec<Matrix3<f64>> {
    let mut out = Vec::with_capacity(24);
    let perms = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    for p in perms {
        for signs in 0..8u8 {
            let mut m = Matrix3::zeros();
            for (row, &col) in p.iter().enumerate() {
                m[(row, col)] = if signs & (1 << row) != 0 { -1.0 } else { 1.0 };
            }
            if m.determinant() > 0.0 {
                out.push(m);
            }
        }
    }
    out
}

/// Initial guesses of `scene_from_model`: the model's principal axes laid onto the scene's,
/// in each of the 24 axis-to-axis correspondences (the sign and order of principal axes is
/// ambiguous, and a partial view can reorder them), each turned by `spin_deg` about the
/// scene's least-spread axis (often the normal of the face seen most), the centroids
/// matched.
pub fn pca_candidates(model: &Model, scene: &Pca, spins_deg: &[f64]) -> Vec<Pose> {
    let mut out = Vec::new();
    let model_axes = model.pca.axes;
    for spin in spins_deg {
        let turn = Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(scene.axis(2)),
            spin.to_radians(),
        );
        for p in axis_rotations() {
            let r = turn.matrix() * scene.axes * p * model_axes.transpose();
            let rotation =
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
            let t = scene.mean - rotation * model.pca.mean;
            out.push(Isometry3::from_parts(Translation3::from(t), rotation));
        }
    }
    out
}

/// `pose` turned half a turn about each of the model's principal axes (through its centroid):
/// the poses a nearly symmetric object is confused with. A front-to-back mirror-like object
/// (a toy whose snout is its only asymmetry) registers equally well either way round from
/// most starts; only a comparison of the two at full resolution tells them apart.
pub fn half_turns(model: &Model, pose: &Pose) -> [Pose; 3] {
    let centre = Translation3::from(model.pca.mean);
    let about = |axis: usize| {
        let turn = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(model.pca.axis(axis)),
            std::f64::consts::PI,
        );
        pose * centre * turn * centre.inverse()
    };
    [about(0), about(1), about(2)]
}

/// The angle of the rotation between two poses, radians.
pub fn rotation_angle(a: &Pose, b: &Pose) -> f64 {
    a.rotation.angle_to(&b.rotation)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points and normals on the surface of an axis-aligned box centred at the origin.
    fn box_model(size: [f64; 3], step: f64) -> (Vec<Vec3>, Vec<Vec3>) {
        let (mut points, mut normals) = (Vec::new(), Vec::new());
        let h = size.map(|s| s / 2.0);
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let (nu, nv) = (
                (size[u] / step).round() as i32,
                (size[v] / step).round() as i32,
            );
            for side in [-1.0, 1.0] {
                for i in 0..=nu {
                    for j in 0..=nv {
                        let mut p = Vec3::zeros();
                        p[axis] = side * h[axis];
                        p[u] = -h[u] + size[u] * f64::from(i) / f64::from(nu);
                        p[v] = -h[v] + size[v] * f64::from(j) / f64::from(nv);
                        let mut n = Vec3::zeros();
                        n[axis] = side;
                        points.push(p);
                        normals.push(n);
                    }
                }
            }
        }
        (points, normals)
    }

    #[test]
    fn half_turns_keep_the_centroid_and_undo_themselves() {
        let (points, normals) = box_model([0.12, 0.05, 0.03], 0.005);
        let model = Model::new(points, Some(normals)).expect("a model");
        let pose = truth();
        let centroid = pose * nalgebra::Point3::from(model.pca.mean);
        for (axis, twin) in half_turns(&model, &pose).iter().enumerate() {
            assert!((twin * nalgebra::Point3::from(model.pca.mean) - centroid).norm() < 1e-12);
            assert!((rotation_angle(twin, &pose) - std::f64::consts::PI).abs() < 1e-9);
            let back = half_turns(&model, twin)[axis];
            assert!(rotation_angle(&back, &pose) < 1e-9, "axis {axis}");
            assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
        }
    }

    fn truth() -> Pose {
        Isometry3::new(Vec3::new(0.05, -0.02, 0.7), Vec3::new(0.3, -0.5, 0.9))
    }

    #[test]
    fn kabsch_recovers_a_transform_exactly() {
        let (points, _) = box_model([0.1, 0.04, 0.02], 0.01);
        let moved: Vec<Vec3> = points
            .iter()
            .map(|p| (truth() * nalgebra::Point3::from(*p)).coords)
            .collect();
        let fit = kabsch(&points, &moved).expect("enough points");
        assert!((fit.translation.vector - truth().translation.vector).norm() < 1e-12);
        assert!(rotation_angle(&fit, &truth()) < 1e-9);
        assert_eq!(kabsch(&points[..2], &moved[..2]), None);
    }

    #[test]
    fn icp_pulls_a_nearby_guess_onto_a_partial_view() {
        let (points, normals) = box_model([0.12, 0.05, 0.03], 0.003);
        let model = Model::new(points.clone(), Some(normals)).expect("model");
        // The scene: the three faces with positive normals only (one view), posed.
        let scene: Vec<Vec3> = points
            .iter()
            .zip(&model.normals)
            .filter(|(_, n)| n.x + n.y + n.z > 0.5)
            .map(|(p, _)| (truth() * nalgebra::Point3::from(*p)).coords)
            .collect();
        let off = Isometry3::new(Vec3::new(0.008, -0.006, 0.01), Vec3::new(0.1, 0.05, -0.08));
        let guess = truth() * off;
        let error = |p: &Pose| {
            (
                (p.translation.vector - truth().translation.vector).norm(),
                rotation_angle(p, &truth()).to_degrees(),
            )
        };
        let (dt0, da0) = error(&guess);
        let run = |metric| {
            let params = IcpParams {
                metric,
                ..IcpParams::default()
            };
            icp(&model, &scene, guess, &params)
        };
        let r = run(Metric::PointToPlane);
        let (dt, da) = error(&r.pose);
        assert!(dt < 1e-3 && da < 0.5, "point to plane: {dt} m, {da}°");
        let (f, rmse) = fitness(&model, &scene, &r.pose, 0.003);
        assert!(f > 0.99 && rmse < 1e-3, "{f} {rmse}");
        // Point-to-point slides slowly along faces: it only has to get closer.
        let (dt, da) = error(&run(Metric::PointToPoint).pose);
        assert!(
            dt < dt0 / 2.0 && da < da0 / 2.0,
            "point to point: {dt} m, {da}°"
        );
    }

    #[test]
    fn estimated_normals_are_face_normals() {
        let (points, normals) = box_model([0.1, 0.1, 0.1], 0.005);
        let model = Model::new(points, None).expect("model");
        let agree = model
            .normals
            .iter()
            .zip(&normals)
            .filter(|(a, b)| a.dot(b).abs() > 0.95)
            .count();
        assert!(agree as f64 > 0.8 * normals.len() as f64, "{agree}");
    }

    #[test]
    fn candidates_and_models() {
        assert_eq!(axis_rotations().len(), 24);
        let (points, normals) = box_model([0.12, 0.05, 0.03], 0.01);
        let model = Model::new(points, Some(normals)).expect("model");
        let scene = model.pca.clone();
        let c = pca_candidates(&model, &scene, &[0.0, 30.0]);
        assert_eq!(c.len(), 48);
        assert!(c.iter().any(|p| p.rotation.angle() < 1e-9));
        assert!(Model::new(vec![Vec3::zeros(); 3], None).is_err());
    }
}

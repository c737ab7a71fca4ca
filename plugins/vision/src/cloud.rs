//! Point-cloud helpers: PCA, spacing-limited and farthest-point sampling, voxel
//! downsampling, k-means.
//!
//! Everything is deterministic: no randomness, ties broken by index, iteration in input
//! order. A tool that calls these on the same frame gets the same answer.

use nalgebra::{Matrix3, SymmetricEigen};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use trex_plugin_api::Point3;

/// A point or direction as the cloud helpers compute with it (the frame is the caller's:
/// the plugins' clouds are in the camera frame).
pub type Vec3 = nalgebra::Vector3<f64>;

/// The ABI's point as a [`Vec3`].
pub fn vec3(p: Point3) -> Vec3 {
    Vec3::new(p.x, p.y, p.z)
}

/// A [`Vec3`] as the ABI's point.
pub fn point3(v: Vec3) -> Point3 {
    Point3::new(v.x, v.y, v.z)
}

/// The centroid of `points`; `None` for no points.
pub fn mean(points: &[Vec3]) -> Option<Vec3> {
    if points.is_empty() {
        return None;
    }
    let sum: Vec3 = points.iter().sum();
    Some(sum / points.len() as f64)
}

/// Principal components of a point set.
#[derive(Clone, Debug, PartialEq)]
pub struct Pca {
    /// The centroid.
    pub mean: Vec3,
    /// Columns are the principal axes, by decreasing variance; a proper rotation (det +1).
    pub axes: Matrix3<f64>,
    /// The variance along each axis, decreasing.
    pub variances: [f64; 3],
}

impl Pca {
    /// `None` for fewer than three points.
    pub fn of(points: &[Vec3]) -> Option<Pca> {
        if points.len() < 3 {
            return None;
        }
        let mean = mean(points)?;
        let mut cov = Matrix3::zeros();
        for p in points {
            let d = p - mean;
            cov += d * d.transpose();
        }
        cov /= points.len() as f64;
        let eigen = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
        let mut axes = Matrix3::zeros();
        for (col, &i) in order.iter().enumerate() {
            let mut axis = eigen.eigenvectors.column(i).into_owned();
            // Eigenvectors have no sign; fix one so that the same cloud always gives the same
            // axes: the largest component positive.
            let imax = axis.iamax();
            if axis[imax] < 0.0 {
                axis = -axis;
            }
            axes.set_column(col, &axis);
        }
        if axes.determinant() < 0.0 {
            let third = -axes.column(2).into_owned();
            axes.set_column(2, &third);
        }
        let variances = order.map(|i| eigen.eigenvalues[i].max(0.0));
        Some(Pca {
            mean,
            axes,
            variances,
        })
    }

    /// Principal axis `i` (0: the largest variance), a unit vector.
    pub fn axis(&self, i: usize) -> Vec3 {
        self.axes.column(i).into_owned()
    }
}

/// A hasher for integer grid cells: a multiply-and-rotate mix per coordinate. The keys are
/// small integers produced by this crate, not attacker-chosen strings, so SipHash's DoS
/// resistance buys nothing and costs most of a grid lookup.
#[derive(Default)]
struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(23) ^ v).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

type Cells<V> = HashMap<(i64, i64, i64), V, BuildHasherDefault<CellHasher>>;

/// A hash grid of cells of side `cell`, holding point indices.
struct Grid {
    cell: f64,
    cells: Cells<Vec<usize>>,
}

impl Grid {
    fn new(cell: f64) -> Self {
        Grid {
            cell,
            cells: Cells::default(),
        }
    }

    fn key(&self, p: &Vec3) -> (i64, i64, i64) {
        let k = |x: f64| (x / self.cell).floor() as i64;
        (k(p.x), k(p.y), k(p.z))
    }

    fn insert(&mut self, p: &Vec3, index: usize) {
        self.cells.entry(self.key(p)).or_default().push(index);
    }

    /// Whether any indexed point lies within `radius` (≤ the cell size) of `p`.
    fn any_within(&self, points: &[Vec3], p: &Vec3, radius: f64) -> bool {
        let (x, y, z) = self.key(p);
        let r2 = radius * radius;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(cell) = self.cells.get(&(x + dx, y + dy, z + dz))
                        && cell.iter().any(|&j| (points[j] - p).norm_squared() < r2)
                    {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// A maximal subset of `points` no two of which are closer than `spacing`, chosen greedily
/// in input order: every point of the input is within `spacing` of a chosen one (so the
/// chosen points cover the surface uniformly at that spacing). Returns indices, in order.
pub fn spaced_subset(points: &[Vec3], spacing: f64) -> Vec<usize> {
    // NaN or non-positive: no spacing to keep.
    if spacing.is_nan() || spacing <= 0.0 {
        return (0..points.len()).collect();
    }
    let mut grid = Grid::new(spacing);
    let mut chosen = Vec::new();
    for (i, p) in points.iter().enumerate() {
        if !grid.any_within(points, p, spacing) {
            grid.insert(p, i);
            chosen.push(i);
        }
    }
    chosen
}

/// The centroid of the points in each occupied voxel of side `voxel`, in order of each
/// voxel's first point.
pub fn voxel_downsample(points: &[Vec3], voxel: f64) -> Vec<Vec3> {
    if voxel.is_nan() || voxel <= 0.0 {
        return points.to_vec();
    }
    let grid = Grid::new(voxel);
    let mut slot: Cells<usize> = Cells::default();
    let mut sums: Vec<(Vec3, usize)> = Vec::new();
    for p in points {
        let next = sums.len();
        let i = *slot.entry(grid.key(p)).or_insert(next);
        if i == next {
            sums.push((Vec3::zeros(), 0));
        }
        sums[i].0 += p;
        sums[i].1 += 1;
    }
    sums.into_iter().map(|(s, n)| s / n as f64).collect()
}

/// At most `max` indices out of `0..n`, evenly spread (all of them when `n <= max`).
pub fn evenly(n: usize, max: usize) -> Vec<usize> {
    if n <= max {
        return (0..n).collect();
    }
    (0..max).map(|k| k * n / max).collect()
}

/// At most `max` of `points`, evenly spread through them ([`evenly`]).
pub fn evenly_picked(points: &[Vec3], max: usize) -> Vec<Vec3> {
    evenly(points.len(), max)
        .into_iter()
        .map(|i| points[i])
        .collect()
}

/// Farthest-point sampling of `k` points in a `dim`-dimensional feature space (`features` is
/// row-major, one row per point), starting from row `first`. Each next pick is the row
/// farthest from every pick so far; ties go to the lower index.
pub fn farthest_point_sampling(features: &[f64], dim: usize, k: usize, first: usize) -> Vec<usize> {
    let n = features.len().checked_div(dim).unwrap_or(0);
    if n == 0 || k == 0 {
        return Vec::new();
    }
    let row = |i: usize| &features[i * dim..(i + 1) * dim];
    let mut picks = vec![first.min(n - 1)];
    let mut nearest: Vec<f64> = (0..n).map(|i| dist2(row(i), row(picks[0]))).collect();
    while picks.len() < k.min(n) {
        let (next, d) = nearest
            .iter()
            .enumerate()
            .fold((0, f64::NEG_INFINITY), |best, (i, &d)| {
                if d > best.1 { (i, d) } else { best }
            });
        if d <= 0.0 {
            break; // every remaining row duplicates a pick
        }
        picks.push(next);
        for (i, slot) in nearest.iter_mut().enumerate() {
            *slot = slot.min(dist2(row(i), row(next)));
        }
    }
    picks
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// The result of [`kmeans`].
#[derive(Clone, Debug, PartialEq)]
pub struct KMeans {
    /// Row-major cluster centres, `dim` values each.
    pub centers: Vec<f64>,
    /// The cluster of each input row.
    pub assignment: Vec<usize>,
    /// The number of values per row.
    pub dim: usize,
}

impl KMeans {
    /// The number of clusters.
    pub fn k(&self) -> usize {
        self.centers.len().checked_div(self.dim).unwrap_or(0)
    }

    /// The centre of cluster `c` (`dim` values); panics if there is no cluster `c`.
    pub fn center(&self, c: usize) -> &[f64] {
        &self.centers[c * self.dim..(c + 1) * self.dim]
    }

    /// The number of rows in each cluster.
    pub fn sizes(&self) -> Vec<usize> {
        let mut sizes = vec![0; self.k()];
        for &a in &self.assignment {
            sizes[a] += 1;
        }
        sizes
    }
}

/// Lloyd's k-means on row-major `features`, started from the rows `init` (e.g. from
/// [`farthest_point_sampling`]), for at most `iterations` rounds or until no row changes
/// cluster. An emptied cluster keeps its last centre.
pub fn kmeans(features: &[f64], dim: usize, init: &[usize], iterations: usize) -> KMeans {
    let n = features.len().checked_div(dim).unwrap_or(0);
    let row = |i: usize| &features[i * dim..(i + 1) * dim];
    let mut centers: Vec<f64> = init.iter().flat_map(|&i| row(i).to_vec()).collect();
    let k = init.len();
    let mut assignment = vec![usize::MAX; n];
    for _ in 0..iterations.max(1) {
        let mut changed = false;
        for (i, slot) in assignment.iter_mut().enumerate() {
            let best = (0..k)
                .map(|c| (c, dist2(row(i), &centers[c * dim..(c + 1) * dim])))
                .fold((0, f64::INFINITY), |b, x| if x.1 < b.1 { x } else { b })
                .0;
            if *slot != best {
                *slot = best;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        let mut sums = vec![0.0; k * dim];
        let mut counts = vec![0usize; k];
        for (i, &c) in assignment.iter().enumerate() {
            counts[c] += 1;
            for (s, x) in sums[c * dim..(c + 1) * dim].iter_mut().zip(row(i)) {
                *s += x;
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                for d in 0..dim {
                    centers[c * dim + d] = sums[c * dim + d] / counts[c] as f64;
                }
            }
        }
    }
    KMeans {
        centers,
        assignment,
        dim,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pca_of_a_rod_finds_its_axis() {
        let dir = Vec3::new(1.0, 2.0, 0.5).normalize();
        let side = dir.cross(&Vec3::z()).normalize();
        let points: Vec<Vec3> = (0..200)
            .map(|i| {
                let t = f64::from(i) / 200.0 - 0.5;
                Vec3::new(0.1, 0.2, 0.3) + dir * 0.3 * t + side * 0.01 * f64::from(i % 3)
            })
            .collect();
        let pca = Pca::of(&points).expect("points");
        assert!(pca.axis(0).dot(&dir).abs() > 0.999);
        assert!(pca.variances[0] > 100.0 * pca.variances[1]);
        assert!((pca.axes.determinant() - 1.0).abs() < 1e-9);
        assert!(Pca::of(&points[..2]).is_none());
    }

    #[test]
    fn spaced_subset_is_separated_and_covering() {
        let points: Vec<Vec3> = (0..50)
            .flat_map(|i| (0..50).map(move |j| Vec3::new(f64::from(i), f64::from(j), 0.0) * 0.002))
            .collect();
        let chosen = spaced_subset(&points, 0.02);
        for (a, &i) in chosen.iter().enumerate() {
            for &j in &chosen[..a] {
                assert!((points[i] - points[j]).norm() >= 0.02);
            }
        }
        for p in &points {
            let nearest = chosen
                .iter()
                .map(|&i| (points[i] - p).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 0.02);
        }
        assert_eq!(spaced_subset(&points, 0.02), chosen, "deterministic");
    }

    #[test]
    fn voxels_and_even_picks() {
        let points = vec![
            Vec3::new(0.001, 0.0, 0.0),
            Vec3::new(0.003, 0.0, 0.0),
            Vec3::new(0.011, 0.0, 0.0),
        ];
        let down = voxel_downsample(&points, 0.01);
        assert_eq!(down.len(), 2);
        assert!((down[0].x - 0.002).abs() < 1e-12);
        assert_eq!(evenly(10, 4), vec![0, 2, 5, 7]);
        assert_eq!(evenly(3, 4), vec![0, 1, 2]);
    }

    #[test]
    fn kmeans_separates_two_blobs() {
        let mut features = Vec::new();
        for i in 0..20 {
            let jitter = 0.01 * f64::from(i % 5);
            features.extend([jitter, 0.0]);
            features.extend([5.0 + jitter, 1.0]);
        }
        let init = farthest_point_sampling(&features, 2, 2, 0);
        assert_eq!(init.len(), 2);
        let km = kmeans(&features, 2, &init, 20);
        assert_eq!(km.sizes(), vec![20, 20]);
        assert!(km.assignment.chunks(2).all(|pair| pair[0] != pair[1]));
        assert_eq!(farthest_point_sampling(&[1.0, 1.0], 2, 5, 0), vec![0]);
    }
}

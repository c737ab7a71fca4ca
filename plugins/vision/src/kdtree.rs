//! A static 3D k-d tree for nearest-neighbour queries (ICP correspondences, normals).
//!
//! Built once over a point set (a model cloud at `open`), queried many times. The tree is
//! implicit: the points are reordered so that each range's median splits it, and only the
//! split axis of each median is stored. Ranges of eight points or fewer are scanned.

use crate::cloud::Vec3;

/// Ranges this small are scanned linearly: cheaper than descending further.
const LEAF: usize = 8;

/// A k-d tree over a fixed point set; queries answer with the points' input indices.
#[derive(Clone, Debug)]
pub struct KdTree {
    /// The points, reordered into tree order.
    points: Vec<[f64; 3]>,
    /// For each slot of `points`, the index it had in the input.
    original: Vec<usize>,
    /// For each slot that is the median of a range, the axis it splits on.
    axis: Vec<u8>,
}

impl KdTree {
    /// The tree over `points` (any number, none included).
    pub fn new(points: &[Vec3]) -> Self {
        let mut items: Vec<([f64; 3], usize)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| ([p.x, p.y, p.z], i))
            .collect();
        let mut axis = vec![0u8; items.len()];
        build(&mut items, &mut axis, 0);
        KdTree {
            points: items.iter().map(|(p, _)| *p).collect(),
            original: items.iter().map(|(_, i)| *i).collect(),
            axis,
        }
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the tree has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The input index of the point nearest `q` and its squared distance; `None` for an empty
    /// tree.
    pub fn nearest(&self, q: &Vec3) -> Option<(usize, f64)> {
        self.nearest_within(q, f64::INFINITY)
    }

    /// Like [`KdTree::nearest`], but only a point within `max_d2` (squared distance) of `q`:
    /// the bound prunes the search from the start, so a far query is cheap.
    pub fn nearest_within(&self, q: &Vec3, max_d2: f64) -> Option<(usize, f64)> {
        let q = [q.x, q.y, q.z];
        // The search keeps strictly nearer points: the bound's next float keeps one on it.
        let mut best = (usize::MAX, max_d2.next_up());
        self.search(0, self.points.len(), &q, &mut best);
        (best.0 != usize::MAX).then(|| (self.original[best.0], best.1))
    }

    /// The input indices of the `k` points nearest `q` with squared distances, nearest first.
    pub fn k_nearest(&self, q: &Vec3, k: usize) -> Vec<(usize, f64)> {
        let q = [q.x, q.y, q.z];
        let mut heap: Vec<(usize, f64)> = Vec::with_capacity(k + 1);
        if k > 0 {
            self.search_k(0, self.points.len(), &q, k, &mut heap);
        }
        heap.into_iter()
            .map(|(slot, d)| (self.original[slot], d))
            .collect()
    }

    fn search(&self, lo: usize, hi: usize, q: &[f64; 3], best: &mut (usize, f64)) {
        if hi - lo <= LEAF {
            for i in lo..hi {
                let d = dist2(&self.points[i], q);
                if d < best.1 {
                    *best = (i, d);
                }
            }
            return;
        }
        let mid = lo + (hi - lo) / 2;
        let d = dist2(&self.points[mid], q);
        if d < best.1 {
            *best = (mid, d);
        }
        let a = self.axis[mid] as usize;
        let diff = q[a] - self.points[mid][a];
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search(near.0, near.1, q, best);
        if diff * diff < best.1 {
            self.search(far.0, far.1, q, best);
        }
    }

    /// `heap` holds the best `k` so far, sorted by distance.
    fn search_k(&self, lo: usize, hi: usize, q: &[f64; 3], k: usize, heap: &mut Vec<(usize, f64)>) {
        let offer = |i: usize, heap: &mut Vec<(usize, f64)>| {
            let d = dist2(&self.points[i], q);
            if heap.len() < k || d < heap[heap.len() - 1].1 {
                let at = heap.partition_point(|&(_, e)| e <= d);
                heap.insert(at, (i, d));
                heap.truncate(k);
            }
        };
        if hi - lo <= LEAF {
            for i in lo..hi {
                offer(i, heap);
            }
            return;
        }
        let mid = lo + (hi - lo) / 2;
        offer(mid, heap);
        let a = self.axis[mid] as usize;
        let diff = q[a] - self.points[mid][a];
        let (near, far) = if diff < 0.0 {
            ((lo, mid), (mid + 1, hi))
        } else {
            ((mid + 1, hi), (lo, mid))
        };
        self.search_k(near.0, near.1, q, k, heap);
        let worst = if heap.len() < k {
            f64::INFINITY
        } else {
            heap[heap.len() - 1].1
        };
        if diff * diff < worst {
            self.search_k(far.0, far.1, q, k, heap);
        }
    }
}

/// Orders `items` (a range of the tree) so that its median splits it along the axis of
/// largest spread, and recurses into both halves. `offset` is where the range starts in the
/// whole tree, for `axis`.
fn build(items: &mut [([f64; 3], usize)], axis: &mut [u8], offset: usize) {
    let n = items.len();
    if n <= LEAF {
        return;
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (p, _) in items.iter() {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let a = (0..3)
        .max_by(|&x, &y| (hi[x] - lo[x]).total_cmp(&(hi[y] - lo[y])))
        .unwrap_or(0);
    let mid = n / 2;
    items.select_nth_unstable_by(mid, |x, y| x.0[a].total_cmp(&y.0[a]).then(x.1.cmp(&y.1)));
    axis[offset + mid] = a as u8;
    let (left, right) = items.split_at_mut(mid);
    build(left, axis, offset);
    build(&mut right[1..], axis, offset + mid + 1);
}

fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let (x, y, z) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    x * x + y * y + z * z
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic scatter of points.
    fn scatter(n: usize) -> Vec<Vec3> {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n).map(|_| Vec3::new(next(), next(), next())).collect()
    }

    #[test]
    fn nearest_within_is_nearest_inside_the_bound_and_none_beyond() {
        let points = scatter(500);
        let tree = KdTree::new(&points);
        for q in scatter(200) {
            let q = q * 1.3;
            let Some((i, d2)) = tree.nearest(&q) else {
                panic!("a full tree has a nearest point")
            };
            assert_eq!(tree.nearest_within(&q, d2), Some((i, d2)));
            assert_eq!(tree.nearest_within(&q, 2.0 * d2), Some((i, d2)));
            assert_eq!(tree.nearest_within(&q, 0.99 * d2), None);
        }
    }

    #[test]
    fn nearest_matches_brute_force() {
        let points = scatter(1000);
        let tree = KdTree::new(&points);
        assert_eq!(tree.len(), 1000);
        for q in scatter(200).iter().map(|p| p * 1.2 - Vec3::repeat(0.1)) {
            let (i, d) = tree.nearest(&q).expect("non-empty");
            let brute = points
                .iter()
                .map(|p| (p - q).norm_squared())
                .fold(f64::INFINITY, f64::min);
            assert!((d - brute).abs() < 1e-15, "{d} vs {brute}");
            assert!(((points[i] - q).norm_squared() - d).abs() < 1e-15);
            let knn = tree.k_nearest(&q, 5);
            let mut all: Vec<f64> = points.iter().map(|p| (p - q).norm_squared()).collect();
            all.sort_by(f64::total_cmp);
            let got: Vec<f64> = knn.iter().map(|x| x.1).collect();
            assert_eq!(got, all[..5].to_vec());
        }
        assert!(KdTree::new(&[]).nearest(&Vec3::zeros()).is_none());
    }
}

//! A binary mask over a rectangular region of the image, and morphology on it.
//!
//! Coordinates are always full-image pixel coordinates `(u, v)`; the mask only stores the
//! pixels of its region, so a mask over a small region of interest is small.

use trex_plugin_api::Roi;

/// A set of pixels inside `region`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    region: Roi,
    /// Row-major over `region`. `bool` rather than packed bits: the hot loops index it
    /// directly, and 300 KB for a full VGA frame is nothing.
    bits: Vec<bool>,
}

impl Mask {
    /// An empty mask over `region`.
    pub fn new(region: Roi) -> Self {
        let len = region.width as usize * region.height as usize;
        Mask {
            region,
            bits: vec![false; len],
        }
    }

    /// The mask of the pixels of `region` for which `inside(u, v)` holds, in one pass.
    pub fn from_fn(region: Roi, mut inside: impl FnMut(u32, u32) -> bool) -> Self {
        let mut bits = Vec::with_capacity(region.width as usize * region.height as usize);
        for v in region.y..region.y + region.height {
            for u in region.x..region.x + region.width {
                bits.push(inside(u, v));
            }
        }
        Mask { region, bits }
    }

    /// The region the mask covers.
    pub fn region(&self) -> Roi {
        self.region
    }

    /// The mask's row-major storage over [`Mask::region`].
    pub fn bits(&self) -> &[bool] {
        &self.bits
    }

    /// The rows of the mask, top to bottom, for filling it row by row.
    pub(crate) fn rows_mut(&mut self) -> impl Iterator<Item = &mut [bool]> {
        // chunks_exact_mut(0) panics; an empty region has no rows anyway.
        self.bits
            .chunks_exact_mut(self.region.width.max(1) as usize)
    }

    /// Whether pixel `(u, v)` is set; pixels outside the region are not.
    pub fn contains(&self, u: u32, v: u32) -> bool {
        self.index(u, v).is_some_and(|i| self.bits[i])
    }

    /// Sets or clears pixel `(u, v)`. Returns `false` (and changes nothing) outside the region.
    pub fn set(&mut self, u: u32, v: u32, value: bool) -> bool {
        match self.index(u, v) {
            Some(i) => {
                self.bits[i] = value;
                true
            }
            None => false,
        }
    }

    /// The number of set pixels.
    pub fn count(&self) -> usize {
        self.bits.iter().filter(|&&b| b).count()
    }

    /// Whether no pixel is set.
    pub fn is_empty(&self) -> bool {
        !self.bits.iter().any(|&b| b)
    }

    /// The set pixels, in row-major order.
    pub fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let (x0, y0, w) = (
            self.region.x,
            self.region.y,
            self.region.width.max(1) as usize,
        );
        self.bits
            .iter()
            .enumerate()
            .filter(|(_, b)| **b)
            .map(move |(i, _)| (x0 + (i % w) as u32, y0 + (i / w) as u32))
    }

    /// The smallest rectangle holding every set pixel, or `None` for an empty mask.
    pub fn bounding_box(&self) -> Option<Roi> {
        let w = self.region.width as usize;
        let mut rows = self
            .bits
            .chunks_exact(w.max(1))
            .enumerate()
            .filter(|(_, row)| row.contains(&true));
        let (first_row, _) = rows.next()?;
        let last_row = rows.next_back().map_or(first_row, |(r, _)| r);
        let (mut first_col, mut last_col) = (w, 0);
        for row in self
            .bits
            .chunks_exact(w)
            .skip(first_row)
            .take(last_row - first_row + 1)
        {
            if let Some(c) = row.iter().position(|&b| b) {
                first_col = first_col.min(c);
            }
            if let Some(c) = row.iter().rposition(|&b| b) {
                last_col = last_col.max(c);
            }
        }
        Some(Roi {
            x: self.region.x + first_col as u32,
            y: self.region.y + first_row as u32,
            width: (last_col - first_col + 1) as u32,
            height: (last_row - first_row + 1) as u32,
        })
    }

    /// The part of this mask inside `roi` (clipped to this mask's region).
    pub fn cropped(&self, roi: Roi) -> Mask {
        let region = intersect(self.region, roi);
        Mask::from_fn(region, |u, v| self.contains(u, v))
    }

    /// Erosion by a `(2r+1)²` square: a pixel stays set only if every pixel of its window
    /// inside the region is set. The window is clipped at the region's border rather than
    /// treating the outside as empty, so an object cut by the region of interest keeps its
    /// cut edge.
    pub fn erode(&self, radius: u32) -> Mask {
        self.square_filter(radius, Keep::All)
    }

    /// Dilation by a `(2r+1)²` square: a pixel becomes set if any pixel of its window is.
    pub fn dilate(&self, radius: u32) -> Mask {
        self.square_filter(radius, Keep::Any)
    }

    /// Morphological opening (erosion, then dilation) by a `(2r+1)²` square: removes specks
    /// and one-pixel bridges narrower than the square, keeps the shape of larger blobs.
    ///
    /// The result covers only the set pixels' bounding box grown by `radius` (clipped to the
    /// region): outside it nothing can be set, and with that margin the result equals the
    /// opening over the whole region. This keeps the cost proportional to the objects, not
    /// the frame.
    pub fn open(&self, radius: u32) -> Mask {
        let Some(bbox) = self.bounding_box() else {
            return self.clone();
        };
        if radius == 0 {
            return self.clone();
        }
        let trimmed = self.cropped(grow(bbox, radius));
        trimmed.erode(radius).dilate(radius)
    }

    fn index(&self, u: u32, v: u32) -> Option<usize> {
        let r = self.region;
        let inside = u >= r.x && v >= r.y && u - r.x < r.width && v - r.y < r.height;
        inside.then(|| (v - r.y) as usize * r.width as usize + (u - r.x) as usize)
    }

    /// A separable square min/max filter: rows, then columns. Each line is one sliding-window
    /// pass counting set pixels, so the cost is independent of the radius.
    fn square_filter(&self, radius: u32, keep: Keep) -> Mask {
        if radius == 0 {
            return self.clone();
        }
        let (w, h, r) = (
            self.region.width as usize,
            self.region.height as usize,
            radius as usize,
        );
        let mut rows = vec![false; self.bits.len()];
        for y in 0..h {
            let line = |k: usize| y * w + k;
            sweep_line(&self.bits, &mut rows, w, r, keep, line);
        }
        let mut out = vec![false; self.bits.len()];
        for x in 0..w {
            let line = |k: usize| k * w + x;
            sweep_line(&rows, &mut out, h, r, keep, line);
        }
        Mask {
            region: self.region,
            bits: out,
        }
    }
}

#[derive(Clone, Copy)]
enum Keep {
    /// Set if every in-bounds pixel of the window is set (erosion).
    All,
    /// Set if any pixel of the window is set (dilation).
    Any,
}

/// One line of a sliding-window filter of half-width `r`; `at(k)` maps the k-th element of
/// the line (of length `len`) to its index in `src`/`dst`.
fn sweep_line(
    src: &[bool],
    dst: &mut [bool],
    len: usize,
    r: usize,
    keep: Keep,
    at: impl Fn(usize) -> usize,
) {
    // The window of element k is [k - r, k + r] clipped to [0, len).
    let mut set = (0..r.min(len)).filter(|&k| src[at(k)]).count();
    for k in 0..len {
        if k + r < len && src[at(k + r)] {
            set += 1;
        }
        if k > r && src[at(k - r - 1)] {
            set -= 1;
        }
        let window = (k + r).min(len - 1) + 1 - k.saturating_sub(r);
        dst[at(k)] = match keep {
            Keep::All => set == window,
            Keep::Any => set > 0,
        };
    }
}

/// The overlap of two rectangles (possibly empty).
pub fn intersect(a: Roi, b: Roi) -> Roi {
    let x0 = a.x.max(b.x);
    let y0 = a.y.max(b.y);
    let x1 = (a.x + a.width).min(b.x + b.width);
    let y1 = (a.y + a.height).min(b.y + b.height);
    Roi {
        x: x0,
        y: y0,
        width: x1.saturating_sub(x0),
        height: y1.saturating_sub(y0),
    }
}

/// `roi` grown by `margin` pixels on every side (not clipped: intersect it with a region).
pub fn grow(roi: Roi, margin: u32) -> Roi {
    let x = roi.x.saturating_sub(margin);
    let y = roi.y.saturating_sub(margin);
    Roi {
        x,
        y,
        width: roi.x + roi.width + margin - x,
        height: roi.y + roi.height + margin - y,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roi(x: u32, y: u32, width: u32, height: u32) -> Roi {
        Roi {
            x,
            y,
            width,
            height,
        }
    }

    fn square(region: Roi, x0: u32, y0: u32, side: u32) -> Mask {
        Mask::from_fn(region, |u, v| {
            u >= x0 && u < x0 + side && v >= y0 && v < y0 + side
        })
    }

    #[test]
    fn coordinates_are_image_coordinates() {
        let mut m = Mask::new(roi(10, 20, 5, 5));
        assert!(m.set(12, 21, true));
        assert!(!m.set(0, 0, true), "outside the region");
        assert!(m.contains(12, 21));
        assert!(!m.contains(0, 0));
        assert_eq!(m.pixels().collect::<Vec<_>>(), vec![(12, 21)]);
        assert_eq!(m.bounding_box(), Some(roi(12, 21, 1, 1)));
        assert_eq!(m.count(), 1);
    }

    #[test]
    fn bounding_box_of_empty_mask_is_none() {
        assert_eq!(Mask::new(roi(0, 0, 8, 8)).bounding_box(), None);
        assert!(Mask::new(roi(0, 0, 8, 8)).is_empty());
    }

    #[test]
    fn opening_removes_specks_and_keeps_blobs() {
        let region = roi(0, 0, 40, 30);
        let mut m = square(region, 5, 5, 10);
        m.set(30, 20, true); // a speck
        m.set(31, 20, true);
        let opened = m.open(1);
        assert!(!opened.contains(30, 20) && !opened.contains(31, 20));
        assert_eq!(
            opened.count(),
            100,
            "a 10x10 square survives a 3x3 opening intact"
        );
        assert_eq!(opened.bounding_box(), Some(roi(5, 5, 10, 10)));
    }

    #[test]
    fn opening_over_trimmed_region_equals_full_opening() {
        let region = roi(0, 0, 50, 40);
        let mut m = square(region, 10, 10, 7);
        for k in 0..12 {
            m.set(20 + k, 12 + (k % 3), true); // a ragged arm
        }
        let full = m.erode(2).dilate(2);
        let trimmed = m.open(2);
        for v in 0..40 {
            for u in 0..50 {
                assert_eq!(full.contains(u, v), trimmed.contains(u, v), "at ({u}, {v})");
            }
        }
    }

    #[test]
    fn erosion_keeps_edges_cut_by_the_region() {
        // A blob touching the region's left border keeps its border column.
        let region = roi(0, 0, 10, 10);
        let m = Mask::from_fn(region, |u, v| u < 4 && (2..8).contains(&v));
        let eroded = m.erode(1);
        assert!(eroded.contains(0, 4));
        assert!(!eroded.contains(3, 4), "the inner edge erodes");
    }

    #[test]
    fn dilation_grows_by_the_radius() {
        let region = roi(0, 0, 11, 11);
        let mut m = Mask::new(region);
        m.set(5, 5, true);
        let d = m.dilate(2);
        assert_eq!(d.count(), 25);
        assert_eq!(d.bounding_box(), Some(roi(3, 3, 5, 5)));
    }

    #[test]
    fn intersect_and_grow() {
        assert_eq!(
            intersect(roi(0, 0, 10, 10), roi(5, 5, 10, 10)),
            roi(5, 5, 5, 5)
        );
        assert_eq!(intersect(roi(0, 0, 4, 4), roi(5, 5, 1, 1)).width, 0);
        assert_eq!(grow(roi(1, 1, 2, 2), 3), roi(0, 0, 6, 6));
    }
}

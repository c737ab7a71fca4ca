//! Connected components of a [`Mask`], with their area, bounding box and centroid.

use crate::mask::Mask;
use trex_plugin_api::Roi;

/// Which neighbours touch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Connectivity {
    /// Left, right, up, down.
    Four,
    /// The four plus the diagonals. The default: a thin diagonal edge of an object stays one
    /// component.
    #[default]
    Eight,
}

/// One connected component.
#[derive(Clone, Debug, PartialEq)]
pub struct Component {
    /// Its label in the [`Labeling`], from 1; labels follow row-major order of the first pixel.
    pub label: u32,
    /// Number of pixels.
    pub area: usize,
    /// Bounding box, full-image pixel coordinates.
    pub bbox: Roi,
    /// Mean pixel position `(u, v)`.
    pub centroid: (f64, f64),
}

/// The connected components of a mask: a label per pixel of the mask's region (0 for unset
/// pixels) and the components' statistics.
#[derive(Clone, Debug)]
pub struct Labeling {
    region: Roi,
    labels: Vec<u32>,
    components: Vec<Component>,
}

impl Labeling {
    /// Labels `mask` by flood fill with an explicit stack (no recursion, so a frame-sized blob
    /// cannot overflow the thread's stack). One stack is reused for every component.
    pub fn of(mask: &Mask, connectivity: Connectivity) -> Labeling {
        let region = mask.region();
        let (w, h) = (region.width as usize, region.height as usize);
        let bits = mask.bits();
        let mut labels = vec![0u32; bits.len()];
        let mut components = Vec::new();
        let mut stack = Vec::new();
        for start in 0..bits.len() {
            if !bits[start] || labels[start] != 0 {
                continue;
            }
            let label = components.len() as u32 + 1;
            let mut stats = Stats::new(start % w, start / w);
            labels[start] = label;
            stack.push(start);
            while let Some(i) = stack.pop() {
                let (x, y) = (i % w, i / w);
                stats.add(x, y);
                for_each_neighbour(x, y, w, h, connectivity, |j| {
                    if bits[j] && labels[j] == 0 {
                        labels[j] = label;
                        stack.push(j);
                    }
                });
            }
            components.push(stats.into_component(label, region));
        }
        Labeling {
            region,
            labels,
            components,
        }
    }

    /// Every component, in label order.
    pub fn components(&self) -> &[Component] {
        &self.components
    }

    /// The components of at least `min_area` pixels, in label order.
    pub fn at_least(&self, min_area: usize) -> impl Iterator<Item = &Component> {
        self.components.iter().filter(move |c| c.area >= min_area)
    }

    /// The largest component of at least `min_area` pixels; ties go to the lower label, so
    /// the answer is deterministic.
    pub fn largest(&self, min_area: usize) -> Option<&Component> {
        self.at_least(min_area)
            .fold(None, |best: Option<&Component>, c| match best {
                Some(b) if b.area >= c.area => Some(b),
                _ => Some(c),
            })
    }

    /// The label at pixel `(u, v)`: 0 for background or outside the region.
    pub fn label_at(&self, u: u32, v: u32) -> u32 {
        let r = self.region;
        let inside = u >= r.x && v >= r.y && u - r.x < r.width && v - r.y < r.height;
        if !inside {
            return 0;
        }
        self.labels[(v - r.y) as usize * r.width as usize + (u - r.x) as usize]
    }

    /// The pixels of `component`, row-major, scanning only its bounding box.
    pub fn pixels<'a>(&'a self, component: &Component) -> impl Iterator<Item = (u32, u32)> + 'a {
        let (label, b) = (component.label, component.bbox);
        (b.y..b.y + b.height)
            .flat_map(move |v| (b.x..b.x + b.width).map(move |u| (u, v)))
            .filter(move |&(u, v)| self.label_at(u, v) == label)
    }

    /// The pixels of `component` as a mask over its bounding box.
    pub fn mask_of(&self, component: &Component) -> Mask {
        Mask::from_fn(component.bbox, |u, v| {
            self.label_at(u, v) == component.label
        })
    }
}

/// Calls `f` with the index of every in-bounds neighbour of `(x, y)` in a `w`×`h` grid.
fn for_each_neighbour(
    x: usize,
    y: usize,
    w: usize,
    h: usize,
    connectivity: Connectivity,
    mut f: impl FnMut(usize),
) {
    let (left, right, up, down) = (x > 0, x + 1 < w, y > 0, y + 1 < h);
    let i = y * w + x;
    if left {
        f(i - 1);
    }
    if right {
        f(i + 1);
    }
    if up {
        f(i - w);
    }
    if down {
        f(i + w);
    }
    if connectivity == Connectivity::Eight {
        if up && left {
            f(i - w - 1);
        }
        if up && right {
            f(i - w + 1);
        }
        if down && left {
            f(i + w - 1);
        }
        if down && right {
            f(i + w + 1);
        }
    }
}

/// Running statistics of one component, in region coordinates.
struct Stats {
    area: usize,
    sum_x: u64,
    sum_y: u64,
    min: (usize, usize),
    max: (usize, usize),
}

impl Stats {
    fn new(x: usize, y: usize) -> Self {
        Stats {
            area: 0,
            sum_x: 0,
            sum_y: 0,
            min: (x, y),
            max: (x, y),
        }
    }

    fn add(&mut self, x: usize, y: usize) {
        self.area += 1;
        self.sum_x += x as u64;
        self.sum_y += y as u64;
        self.min = (self.min.0.min(x), self.min.1.min(y));
        self.max = (self.max.0.max(x), self.max.1.max(y));
    }

    fn into_component(self, label: u32, region: Roi) -> Component {
        let n = self.area as f64;
        Component {
            label,
            area: self.area,
            bbox: Roi {
                x: region.x + self.min.0 as u32,
                y: region.y + self.min.1 as u32,
                width: (self.max.0 - self.min.0 + 1) as u32,
                height: (self.max.1 - self.min.1 + 1) as u32,
            },
            centroid: (
                f64::from(region.x) + self.sum_x as f64 / n,
                f64::from(region.y) + self.sum_y as f64 / n,
            ),
        }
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

    /// A mask drawn from ASCII art: `#` is set. Its region starts at `(x0, y0)`.
    fn drawn(x0: u32, y0: u32, art: &[&str]) -> Mask {
        let region = roi(x0, y0, art[0].len() as u32, art.len() as u32);
        Mask::from_fn(region, |u, v| {
            art[(v - y0) as usize].as_bytes()[(u - x0) as usize] == b'#'
        })
    }

    #[test]
    fn diagonal_neighbours_join_only_with_eight_connectivity() {
        let m = drawn(0, 0, &["#...", ".#..", "..#.", "...#"]);
        assert_eq!(Labeling::of(&m, Connectivity::Four).components().len(), 4);
        assert_eq!(Labeling::of(&m, Connectivity::Eight).components().len(), 1);
    }

    #[test]
    fn statistics_are_in_image_coordinates() {
        let m = drawn(100, 50, &["##....", "##....", "....##", "....##", "....##"]);
        let l = Labeling::of(&m, Connectivity::Eight);
        let c = l.components();
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].area, 4);
        assert_eq!(c[0].bbox, roi(100, 50, 2, 2));
        assert_eq!(c[0].centroid, (100.5, 50.5));
        assert_eq!(c[1].area, 6);
        assert_eq!(c[1].bbox, roi(104, 52, 2, 3));
        assert_eq!(c[1].centroid, (104.5, 53.0));
        assert_eq!(l.label_at(104, 52), 2);
        assert_eq!(l.label_at(0, 0), 0);
        assert_eq!(l.pixels(&c[0]).count(), 4);
        assert_eq!(l.mask_of(&c[1]).count(), 6);
    }

    #[test]
    fn size_filter_and_largest() {
        let m = drawn(0, 0, &["#..###", "...###", "##....", "##...."]);
        let l = Labeling::of(&m, Connectivity::Four);
        assert_eq!(l.components().len(), 3);
        assert_eq!(l.at_least(4).count(), 2);
        assert_eq!(l.largest(1).map(|c| c.area), Some(6));
        assert_eq!(l.largest(7), None);
    }

    #[test]
    fn ties_go_to_the_first_component() {
        let m = drawn(0, 0, &["##..##"]);
        let l = Labeling::of(&m, Connectivity::Eight);
        assert_eq!(l.largest(0).map(|c| c.label), Some(1));
    }

    #[test]
    fn a_frame_sized_blob_does_not_overflow_the_stack() {
        let m = Mask::from_fn(roi(0, 0, 640, 480), |_, _| true);
        let l = Labeling::of(&m, Connectivity::Eight);
        assert_eq!(l.components().len(), 1);
        assert_eq!(l.components()[0].area, 640 * 480);
    }
}

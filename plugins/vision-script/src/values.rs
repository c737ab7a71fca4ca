//! The script's own types: masks and blobs, each holding shared (`Arc`) pixel data so that
//! passing them around a script copies nothing.

use std::fmt;
use std::sync::Arc;
use trex_plugin_api::Roi;
use trex_vision::Mask;

/// A set of pixels (`mask` in scripts).
#[derive(Clone)]
pub struct MaskVal(pub Arc<Mask>);

/// One connected component of a mask (`blob` in scripts): its pixels, over its bounding box,
/// and its statistics.
#[derive(Clone)]
pub struct Blob(pub Arc<BlobData>);

/// A blob's pixels and statistics, computed once when the blob is made.
pub struct BlobData {
    /// Over `bbox`; only the blob's pixels are set.
    pub mask: Mask,
    /// Pixels in the blob.
    pub area: usize,
    /// Mean pixel position `(u, v)`.
    pub centroid: (f64, f64),
    /// The bounding box, in full-image pixels.
    pub bbox: Roi,
}

impl MaskVal {
    /// Wraps `mask` for a script.
    pub fn new(mask: Mask) -> Self {
        MaskVal(Arc::new(mask))
    }
}

/// `[u_min, v_min, u_max, v_max]`, inclusive.
pub fn corners(r: Roi) -> [u32; 4] {
    [
        r.x,
        r.y,
        (r.x + r.width).saturating_sub(1),
        (r.y + r.height).saturating_sub(1),
    ]
}

impl fmt::Display for MaskVal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0.bounding_box() {
            Some(b) => write!(f, "mask({} px in {:?})", self.0.count(), corners(b)),
            None => write!(f, "mask(empty)"),
        }
    }
}

impl fmt::Display for Blob {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "blob({} px, centroid [{:.1}, {:.1}], bbox {:?})",
            self.0.area,
            self.0.centroid.0,
            self.0.centroid.1,
            corners(self.0.bbox)
        )
    }
}

impl fmt::Debug for MaskVal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

impl fmt::Debug for Blob {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

//! The operators a vision script can call: plain Rust functions grouped by family, each
//! taking typed arguments and returning a [`Result`], and one registration table
//! ([`table`]) that puts them into the sandboxed engine. `prelude.md` documents every one
//! for the VLM; keep the two in step (the tests call each documented operator).
//!
//! * [`frame`]: the image and what was asked (`image_size`, `depth_at`, …);
//! * [`masks`]: masks by colour, depth and height, and `top_face`;
//! * [`algebra`]: `&`, `|`, `-`, `!` and their named forms;
//! * [`morphology`]: opening, closing, dilation, erosion, `edges`;
//! * [`blobs`]: `components` and choosing among blobs;
//! * [`geometry`]: area, centroid, box, axis, elongation, extreme points;
//! * [`pixel`]: arithmetic on pixels.

mod algebra;
mod args;
mod blobs;
mod frame;
mod geometry;
mod masks;
mod morphology;
mod pixel;
mod table;
#[cfg(test)]
mod testing;

use crate::frame::ScriptFrame;
use crate::values::BlobData;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use trex_plugin_api::Roi;
use trex_vision::Mask;

pub(crate) use args::describe;
pub use blobs::DEFAULT_MIN_BLOB_PX;
pub use masks::DEFAULT_TOP_BAND_M;
pub use morphology::MAX_RADIUS_PX;
pub(crate) use table::register;

/// A pixel `(u, v)`, sub-pixel allowed.
pub(crate) type Pixel = (f64, f64);

/// An operator's failure; the text is the script error's message as the VLM reads it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub(crate) struct OpError(String);

impl OpError {
    pub(crate) fn new(message: impl Into<String>) -> OpError {
        OpError(message.into())
    }
}

pub(crate) type OpResult<T> = Result<T, OpError>;

/// What the operators of one run share: the frame and the pixel-work budget.
pub(crate) struct Context {
    pub frame: Arc<ScriptFrame>,
    pub budget: Budget,
    pub max_array_size: usize,
}

impl Context {
    /// Charges `pixels` of work to the run's budget, before doing it.
    fn charge(&self, pixels: u64) -> OpResult<()> {
        self.budget.charge(pixels)
    }
}

/// Native operators cost one "operation" each in Rhai's count however many pixels they
/// touch; this budget counts the pixels, so a loop of full-frame operators stops too.
pub(crate) struct Budget {
    used: AtomicU64,
    pub max: u64,
    exceeded: AtomicBool,
}

impl Budget {
    pub fn new(max: u64) -> Self {
        Budget {
            used: AtomicU64::new(0),
            max,
            exceeded: AtomicBool::new(false),
        }
    }

    pub fn used(&self) -> u64 {
        self.used.load(Ordering::Relaxed)
    }

    pub fn exceeded(&self) -> bool {
        self.exceeded.load(Ordering::Relaxed)
    }

    fn charge(&self, pixels: u64) -> OpResult<()> {
        let used = self.used.fetch_add(pixels, Ordering::Relaxed) + pixels;
        if used > self.max {
            self.exceeded.store(true, Ordering::Relaxed);
            return Err(OpError::new(format!(
                "the pixel-work limit ({}) is used up",
                self.max
            )));
        }
        Ok(())
    }
}

/// A mask or a blob: everything that takes a mask takes a blob too.
pub(crate) enum Shape {
    Mask(Arc<Mask>),
    Blob(Arc<BlobData>),
}

impl Shape {
    /// The pixels: a blob's cover its bounding box.
    fn mask(&self) -> &Mask {
        match self {
            Shape::Mask(m) => m,
            Shape::Blob(b) => &b.mask,
        }
    }
}

fn area_of(r: Roi) -> u64 {
    u64::from(r.width) * u64::from(r.height)
}

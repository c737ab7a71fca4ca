//! # trex-geometry: the vocabulary trex's crates share
//!
//! * [`rigid`]: rigid transforms are [`Isometry3<f64>`] everywhere past the plugin ABI; this
//!   module converts them to and from the row-major 4×4 form the ABI and the JSON files carry,
//!   with the rigidity check the frame reader applies.
//! * [`rng`]: the seeded generators ([`XorShift64`], [`SplitMix64`]) behind every randomised
//!   trial, restart and noise pattern, with uniform and normal samples ([`SeededRng`]).
//! * [`stats`]: robust statistics (median, quantile, MAD).
//!
//! nalgebra is re-exported so that a crate naming these types needs no nalgebra dependency of
//! its own (and cannot end up with a second, incompatible version).

pub mod rigid;
pub mod rng;
pub mod stats;

pub use nalgebra;
pub use nalgebra::{Isometry3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
pub use rigid::{
    RigidError, check_rigid, isometry_from_row_major, isometry_from_rows, row_major, rows,
};
pub use rng::{SeededRng, SplitMix64, XorShift64};
pub use stats::{MAD_TO_SIGMA, extent, median, median_and_mad, quantile};

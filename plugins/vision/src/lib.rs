//! # trex-vision: the vision code shared by trex's extractor plugins
//!
//! Small, dependency-light building blocks that operate directly on a borrowed
//! [`Request`](trex_plugin_api::Request):
//!
//! * [`color`]: RGB→HSV, named colour ranges for the common colour words, explicit HSV ranges
//!   from config, and a colour [`mask`](color::mask) over a region.
//! * [`mask`]: a bitmask over a region of the image, with morphological opening.
//! * [`components`]: connected components of a mask (4- or 8-connected) with area, bounding
//!   box and centroid, and size filtering.
//! * [`geometry`]: back-projection of pixels to camera-frame points, robust statistics
//!   (median, MAD), robust centroids and robust depth around a pixel.
//! * [`server`]: a blocking client for an open-vocabulary detector server (Grounding-DINO
//!   style, plain HTTP).
//!
//! Everything here is deterministic and allocation-conscious: the per-pixel loops allocate
//! nothing, so a plugin built from these parts stays within a few milliseconds on 640×480.

pub mod color;
pub mod components;
pub mod geometry;
pub mod mask;
pub mod server;

pub use color::{ColorRange, HsvRange, colour_in_name};
pub use components::{Component, Connectivity, Labeling};
pub use mask::Mask;

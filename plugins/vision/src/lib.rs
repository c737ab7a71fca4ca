//! # trex-vision: helpers for writing trex extractor plugins
//!
//! The building blocks every bundled classical tool is made of, public for third-party tools
//! the same way: depend on it beside `trex-plugin-api`
//! (`trex-vision = { path = "…/plugins/vision" }`); its version follows the plugin ABI's
//! (0.2). The default build has no network code; feature `server` adds the model-server
//! client (`server`, `oip`, `http`). Small, dependency-light, operating directly on a
//! borrowed [`Request`](trex_plugin_api::Request):
//!
//! * [`abi`]: the request's `world_from_camera` and the plugins' poses as nalgebra types,
//!   converted in this one place.
//! * [`color`]: RGB→HSV, named colour ranges for the common colour words, explicit HSV ranges
//!   from config, and a colour [`mask`](color::mask) over a region.
//! * [`mask`]: a bitmask over a region of the image, with morphological opening.
//! * [`components`]: connected components of a mask (4- or 8-connected) with area, bounding
//!   box and centroid, and size filtering.
//! * [`geometry`]: back-projection of pixels to camera-frame points, robust statistics
//!   (median, MAD), robust centroids and robust depth around a pixel.
//! * [`config`]: reading a tool's `[config]` table with errors naming the key.
//! * [`segment`]: one named object's pixels (colour word or configured range, largest
//!   component) and the 3D points of its visible surface — the segmentation every classical
//!   tool shares, with the same config keys.
//! * [`cloud`]: PCA, spacing-limited and farthest-point sampling, voxel downsampling,
//!   k-means.
//! * [`kdtree`]: a static 3D k-d tree for nearest neighbours.
//! * [`icp`]: Kabsch (SVD), point-to-point and point-to-plane ICP with outlier rejection,
//!   PCA-based initial guesses, fitness.
//! * [`ply`]: PLY point clouds and meshes (ASCII and binary), sampled into surface points.
//! * `server` (feature `server`): a blocking client for an open-vocabulary detector server,
//!   in the Open Inference Protocol (`oip`: Triton, KServe, MLServer) or Grounding-DINO-style
//!   JSON, and `server::DetectorConfig::from_config`, the registry keys for it.
//! * `http` (feature `server`): their transport: http or https (rustls; the platform store or
//!   a CA file), headers and a bearer token (never shown), bounded retries, no redirects.
//!
//! Everything here is deterministic and allocation-conscious: the per-pixel loops allocate
//! nothing, so a plugin built from these parts stays within a few milliseconds on 640×480.

pub mod abi;
pub mod cloud;
pub mod color;
pub mod components;
pub mod config;
pub mod geometry;
#[cfg(feature = "server")]
pub mod http;
pub mod icp;
pub mod kdtree;
pub mod mask;
#[cfg(feature = "server")]
pub mod oip;
pub mod ply;
pub mod segment;
#[cfg(feature = "server")]
pub mod server;

pub use color::{ColorRange, HsvRange, colour_in_name};
pub use components::{Component, Connectivity, Labeling};
pub use mask::Mask;
pub use segment::{Segment, Segmenter, SurfacePoints};

//! # trex-plugin-api: writing an extractor tool for trex
//!
//! A trex *tool* turns an RGB-D frame into a spatial representation of the objects it is
//! asked about: centre points, keypoints, direction vectors, 6D poses, sub-images, state
//! machines or orders. The host (`trex-host`) loads tools as shared libraries listed in
//! `registry.d/*.toml`, shows their manifests to the VLM that plans the task, times every
//! call, and converts results from the camera frame to the world frame.
//!
//! This crate is everything a tool needs. It is built on
//! [`abi_stable`](https://docs.rs/abi_stable), whose layout checks run when the host loads a
//! library, so a plugin built against an incompatible version is refused with a clear error
//! rather than crashing. You do not need `abi_stable` yourself.
//!
//! ## 1. The crate
//!
//! ```toml
//! [package]
//! name = "my-tool"
//! version = "0.1.0"
//! edition = "2024"
//!
//! [lib]
//! # cdylib is what the host loads; rlib lets your own tests call the tool directly.
//! crate-type = ["cdylib", "rlib"]
//!
//! [dependencies]
//! trex-plugin-api = { path = "…/plugin-api" }  # or the version you build against
//! serde_json = "1"
//! ```
//!
//! Do not set `panic = "abort"` in the profile you build the plugin with: the export macro
//! turns panics into errors by unwinding, which `abort` forbids. The macro records the
//! strategy ([`PanicStrategy`]); `trex-host` refuses to load an abort build into its own process
//! (only with `isolation = "process"`), and the conformance kit fails it.
//!
//! ## 2. The tool
//!
//! Implement [`Plugin`]: a [`Manifest`] (what the registry shows), `open` (parse the
//! `[config]` table once) and `extract` (one call per request). Then export it with
//! [`export_plugin!`]. A complete tool that reports the 3D point under the middle of each
//! object's region of interest:
//!
//! ```
//! use trex_plugin_api::{
//!     export_plugin, Extraction, Host, InputKind, Manifest, Plugin, PluginError,
//!     Representation, RepresentationKind, Request,
//! };
//!
//! pub struct MiddlePoint {
//!     /// From the registry TOML: `[config] min_depth_m = 0.1`.
//!     min_depth_m: f64,
//! }
//!
//! impl Plugin for MiddlePoint {
//!     fn manifest() -> Manifest {
//!         Manifest::new("MiddlePointExtractor", env!("CARGO_PKG_VERSION"))
//!             .inputs(&[InputKind::DepthImage, InputKind::ObjectList])
//!             .output(RepresentationKind::Points, "middle_points : the point under the middle of the search region, camera frame")
//!             .format(serde_json::json!([{"x": "float", "y": "float", "z": "float"}, "..."]))
//!             .summary("Back-projects the depth at the centre of the region of interest.")
//!             .prior_s(0.0001)
//!     }
//!
//!     fn open(config: &serde_json::Value) -> Result<Self, PluginError> {
//!         let min_depth_m = match config.get("min_depth_m") {
//!             None => 0.1,
//!             Some(v) => v.as_f64().ok_or_else(|| PluginError::bad_input("min_depth_m must be a number"))?,
//!         };
//!         Ok(MiddlePoint { min_depth_m })
//!     }
//!
//!     fn extract(&self, request: &Request<'_>, host: &Host<'_>) -> Result<Extraction, PluginError> {
//!         let region = request.search_region();
//!         let (u, v) = (region.x + region.width / 2, region.y + region.height / 2);
//!         // Object by object: one not found is reported missing, the others answered.
//!         Extraction::per_object(request.objects(), |object| {
//!             let point = request
//!                 .point_at(u, v)
//!                 .filter(|p| p.z >= self.min_depth_m)
//!                 .ok_or_else(|| PluginError::not_found(object, "no depth reading at the region's centre"))?;
//!             host.info(&format!("{object}: {point:?}"));
//!             Ok((Representation::Points(vec![point].into()), None))
//!         })
//!     }
//! }
//!
//! export_plugin!(MiddlePoint);
//!
//! // Your own tests can call the tool without a host:
//! # fn main() -> Result<(), PluginError> {
//! use trex_plugin_api::{Intrinsics, OfflineServices, Point3};
//! let (w, h) = (4u32, 2u32);
//! let rgb = vec![0u8; (w * h * 3) as usize];
//! let depth = vec![0.5f32; (w * h) as usize];
//! let objects = ["box".into()];
//! let request = trex_plugin_api::Request {
//!     width: w, height: h,
//!     rgb: rgb.as_slice().into(), depth: depth.as_slice().into(),
//!     intrinsics: Intrinsics { fx: 100.0, fy: 100.0, cx: 2.0, cy: 1.0 },
//!     world_from_camera: trex_plugin_api::IDENTITY,
//!     roi: None.into(),
//!     objects: objects.as_slice().into(),
//!     instruction: "".into(),
//! };
//! let services = OfflineServices;
//! let handle = services.handle();
//! let tool = MiddlePoint::open(&serde_json::json!({}))?;
//! let result = tool.extract(&request, &Host::new(&handle))?;
//! assert_eq!(result.get("box"), Some(&Representation::Points(vec![Point3::new(0.0, 0.0, 0.5)].into())));
//! # Ok(()) }
//! ```
//!
//! ## 3. The contract
//!
//! * **Frames.** [`Request`] borrows the host's frame: RGB8 and depth in metres, row-major,
//!   with pinhole [`Intrinsics`] (OpenCV convention: x right, y down, z forward). It has been
//!   checked before `extract` runs: sizes agree, intrinsics are finite. Depth `0` or NaN is "no
//!   reading"; [`Request::depth_at`] and [`Request::point_at`] return `None` there.
//! * **Answers** are in the camera frame, one [`ObjectRepresentation`] per object found, every
//!   one of the kind the manifest declares, and a [`MissingObject`] with the reason for each
//!   object asked for and not found ([`Extraction::per_object`] builds both). The host checks
//!   every answer ([`Manifest::answer_problems`]) and rejects non-finite numbers, objects
//!   neither answered nor missing, extra objects, a wrong kind, a pose that is not rigid, and
//!   a points count other than the declared [`Manifest::point_names`].
//! * **Named points.** A points tool whose points mean the same every call (a box's corners)
//!   names them with [`Manifest::point_names`]; constraint code reads them by name.
//! * **Errors.** An object that is not in the scene is missing (or, for a whole request, a
//!   [`PluginError::not_found`] naming it: the host then asks again for the other objects) —
//!   never a guess. [`PluginError::bad_input`] for a request or config you cannot serve;
//!   [`PluginError::internal`] for your own failures. A panic becomes an `Internal` error: it
//!   cannot crash the host, but it is reported as a bug.
//! * **Determinism.** The same request must give the same answer (the kit checks it). Seed
//!   any randomness from the input.
//! * **Crops.** Asked for fine granularity, the host runs the tool on a crop around each object,
//!   given as a frame of its own (the crop's intrinsics; a small crop enlarged by repeating
//!   pixels). Nothing is interpolated: every pixel's colour and depth are one real pixel's, so a
//!   tool taking extremes or edges sees no blend of an object and the table. Answer it like any
//!   frame, in its camera frame; the host maps the answer back to the full frame.
//! * **Host services.** [`Host::complete`] asks the host's VLM (the host owns the endpoint and
//!   key: a tool needs no HTTP client for it); [`Host::info`] and friends log through the host,
//!   to stderr as `level: Tool: message`: info and up by default, debug too with `trex-host
//!   -v`, warnings and errors only with `-q`.
//! * **Exit status.** `trex-host extract` exits 0 when every object was answered; 2 when one is
//!   missing or not found, or the tool refused the request or its config as bad input; 1 for an
//!   internal error — the tool's own, a panic (caught by the export glue), or, with
//!   `isolation = "process"`, an abort, a signal or a call past its timeout.
//! * **Config.** `open` gets the registry file's `[config]` table as JSON, plus keys the
//!   host adds, all named `trex_…`: [`REGISTRY_DIR_KEY`] is the registry file's directory,
//!   against which a tool resolves the relative paths in its config (model files, say). Ignore
//!   the `trex_…` keys you do not use; a tool that refuses unknown keys must accept these.
//! * **Time.** The host measures every call; the running mean is what the planner sees as
//!   `avg_historical_exec_time_s`. `prior_s` is shown until the first measurement. Time a
//!   release build: a debug build's calls are often tens of times slower (the library says
//!   which it is, [`debug_build`], and the kit's `timing` check says so of a debug build).
//!
//! ## 4. Registering and checking
//!
//! Build with `cargo build --release` and add `registry.d/my-tool.toml`:
//!
//! ```toml
//! library = "../target/release/libmy_tool.so"   # relative to this file
//! [config]
//! min_depth_m = 0.2
//! ```
//!
//! `trex-host --plugins registry.d tools` lists it; `trex-host --plugins registry.d check
//! MiddlePointExtractor` runs the conformance kit on it in a child process. From your own
//! `cargo test`, call the kit directly: `trex_conformance::check_library(path, &config)`.

#![allow(non_local_definitions)] // emitted by abi_stable's sabi_trait macro

mod elf;
mod error;
pub mod export;
pub mod format;
mod frame;
mod host;
mod loader;
mod manifest;
mod module;
mod repr;

pub use error::{ErrorKind, PluginError};
pub use export::Plugin;
pub use frame::{Intrinsics, Request, Roi};
pub use host::{
    CompletionRequest, Host, HostRef, HostServices, HostServices_TO, ImageInput, LogLevel,
    OfflineServices,
};
pub use loader::{
    DEBUG_BUILD_SYMBOL, LoadError, PANIC_STRATEGY_SYMBOL, abi_version, debug_build, load,
    panic_strategy,
};
pub use manifest::{InputKind, Manifest};
pub use module::{
    ABORT_BUILD, ABORT_BUILD_FIX, PanicStrategy, PluginMod, PluginModRef, Tool, Tool_TO, ToolBox,
};
pub use repr::{
    Extraction, MissingObject, ObjectRepresentation, Point3, Pose, Representation,
    RepresentationKind, StateMachine, SubImage, Transition, Vector3, rigid_transform_problem,
};

/// Re-exported for the code [`export_plugin!`] writes, and for hosts that build requests.
#[doc(hidden)]
pub use abi_stable as __abi;
pub use abi_stable::std_types;

/// The config key the host adds to every registered tool's config: the directory of the tool's
/// registry file, absolute. A relative path in a registry file is meant relative to that file,
/// as `library` is; the host's working directory is anyone's guess.
pub const REGISTRY_DIR_KEY: &str = "trex_registry_dir";

/// The identity transform, row-major.
pub const IDENTITY: [f64; 16] = [
    1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
];

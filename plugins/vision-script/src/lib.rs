//! # trex-vision-script: a sandboxed language for VLM-written vision code
//!
//! The paper's VLM tools (`VLMTaskPointExtractor`, `VLMTaskVectorExtractor`) prompt a VLM to
//! "generate extraction code that invokes multiple basic vision tools" — hue segmentation,
//! saturation and brightness thresholds, area filtering, edges — and run it locally. Here that
//! code is a **vision script**: Rhai, in the raw engine trex-sandbox builds (no file, network,
//! module, time or `eval` access), over a documented set of operators on the RGB-D frame in
//! pixel space ([`PRELUDE`], which the tools put in the VLM's prompt):
//!
//! * image masks: `color_mask("red")` (trex-vision's colour words), `hsv_mask`,
//!   `rgb_distance_mask`, `depth_mask`, `height_mask`, `top_face`;
//! * mask algebra (`&`, `|`, `-`, `!`) and morphology (`open_mask`, `close_mask`, …), `edges`;
//! * `components` → blobs (largest first), `filter_area`, `largest`, `nearest`;
//! * geometry of a mask or blob: `area`, `centroid`, `bbox`, `principal_axis`,
//!   `extreme_point`, `elongation`; the frame: `image_size`, `depth_at`, `objects`, ….
//!
//! Masks and blobs are script types holding `Arc`'d pixel data. The script's last expression
//! is its result ([`Run::value`], as JSON); [`shapes`] reads the per-object pixel results the
//! tools ask for and [`pixels`] back-projects them (median depth of a 5×5 window).
//!
//! Every run is bounded ([`Limits`]): Rhai's operation count (a `loop {}` stops), call and
//! expression depth, string, array and map sizes, and a pixel-work budget (Rhai counts a
//! native operator as one operation whatever it costs; the budget counts the pixels, so a
//! loop of full-frame operators stops too). A call to a function that does not exist —
//! `open("/etc/passwd")`, `read_file(…)` — is a compile error naming it and its line, found
//! before anything runs. Every failure is a [`ScriptError`] with the line at fault and a
//! message written to be sent back to the VLM.
//!
//! ```
//! use std::sync::Arc;
//! use trex_conformance::fixtures::Scene;
//! use trex_plugin_api::std_types::RStr;
//! use trex_vision_script::{Sandbox, ScriptFrame};
//!
//! let frame = Scene::blocks().render();
//! let names = [RStr::from("red block")];
//! let frame = Arc::new(ScriptFrame::from_request(&frame.request(&names, "")).unwrap());
//! let run = Sandbox::default()
//!     .run(&frame, r#"let b = largest(components(color_mask("red"))); #{"red block": [centroid(top_face(b))]}"#)
//!     .unwrap();
//! assert!(run.value["red block"][0][0].as_f64().is_some());
//! let e = Sandbox::default().run(&frame, "let t = open(\"/etc/passwd\");\nt").unwrap_err();
//! assert_eq!(e.line(), Some(1));
//! assert!(e.to_string().contains("unknown function `open`"));
//! ```
//!
//! [`vlm`] is the dialogue every VLM tool runs (a strict JSON schema, the frame's image, one
//! repair with the previous answer and its error), [`tool`] the script tools' shared
//! extraction, and [`testing`] an in-process scripted VLM for their tests and benches.

mod frame;
mod ops;
pub mod pixels;
mod sandbox;
pub mod shapes;
pub mod testing;
pub mod tool;
mod values;
pub mod vlm;

pub use frame::ScriptFrame;
pub use ops::{DEFAULT_MIN_BLOB_PX, DEFAULT_TOP_BAND_M, MAX_RADIUS_PX};
pub use sandbox::{Limits, Run, Sandbox, ScriptError};
pub use values::{Blob, BlobData, MaskVal};

/// The language reference the tools put in the VLM's prompt (markdown): the syntax, every
/// operator, the result, how pixels become 3D, an example.
pub const PRELUDE: &str = include_str!("prelude.md");

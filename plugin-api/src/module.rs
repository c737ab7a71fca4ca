//! The root module every plugin library exports, and the tool object it opens.

use crate::{Extraction, HostRef, Manifest, PluginError, Request};
use abi_stable::{
    StableAbi, declare_root_module_statics,
    library::RootModule,
    package_version_strings, sabi_trait,
    sabi_types::VersionStrings,
    std_types::{RBox, RResult, RStr},
};

/// The functions a plugin library exports. Written by [`crate::export_plugin!`]; hosts load it
/// with [`crate::load`].
#[repr(C)]
#[derive(StableAbi)]
#[sabi(kind(Prefix(prefix_ref = PluginModRef)))]
#[sabi(missing_field(panic))]
pub struct PluginMod {
    /// The tool's self-description.
    pub manifest: extern "C" fn() -> RResult<Manifest, PluginError>,
    /// Opens the tool with its registry `[config]` table as JSON text.
    pub open: extern "C" fn(config_json: RStr<'_>) -> RResult<ToolBox, PluginError>,
    /// Panics inside the plugin's panic guard and returns the resulting error: lets a host or
    /// the conformance kit prove the guard works in this binary (it does not when the library
    /// was built with `panic = "abort"`).
    #[sabi(last_prefix_field)]
    pub probe_panic_guard: extern "C" fn() -> RResult<(), PluginError>,
}

/// The panic strategy a plugin library was compiled with (its Cargo profile's `panic` key).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PanicStrategy {
    /// `panic = "unwind"` (the default): the export glue turns a panic into an `Internal`
    /// error.
    Unwind,
    /// `panic = "abort"` (or a strategy this version does not know): a panic ends the
    /// process; no guard can catch it.
    Abort,
}

/// What a library built with `panic = "abort"` does, for messages.
pub const ABORT_BUILD: &str = "was built with panic = \"abort\": a panic in it ends the process \
     that loaded it instead of coming back as an error";

/// What to do about it, for messages.
pub const ABORT_BUILD_FIX: &str = "build it with the default panic = \"unwind\" (remove \
     `panic = \"abort\"` from its Cargo profile), or set isolation = \"process\" in its \
     registry file to run it in a worker process of its own";

impl PanicStrategy {
    /// The strategy of the crate this is expanded in: [`crate::export_plugin!`] calls it in the
    /// plugin's own crate, whose profile decides.
    #[doc(hidden)]
    pub const fn of(unwinds: bool) -> PanicStrategy {
        if unwinds {
            PanicStrategy::Unwind
        } else {
            PanicStrategy::Abort
        }
    }

    /// The byte the library exports ([`crate::PANIC_STRATEGY_SYMBOL`]).
    pub const fn as_raw(self) -> u8 {
        match self {
            PanicStrategy::Unwind => 0,
            PanicStrategy::Abort => 1,
        }
    }

    /// The strategy a byte names; an unknown byte is taken for `Abort` (the safe reading).
    pub const fn from_raw(raw: u8) -> PanicStrategy {
        match raw {
            0 => PanicStrategy::Unwind,
            _ => PanicStrategy::Abort,
        }
    }
}

impl RootModule for PluginModRef {
    declare_root_module_statics! {PluginModRef}
    const BASE_NAME: &'static str = "trex_plugin";
    const NAME: &'static str = "trex_plugin";
    const VERSION_STRINGS: VersionStrings = package_version_strings!();
}

/// An opened tool, as the ABI sees it.
#[sabi_trait]
pub trait Tool: Send + Sync {
    #[sabi(last_prefix_field)]
    /// Answers one request. The wrapper [`crate::export_plugin!`] writes checks the frame
    /// ([`Request::check_frame`]) before the plugin's own code runs and turns its panics into
    /// errors; the host checks the answer with [`Extraction::problems`].
    fn extract(
        &self,
        request: &Request<'_>,
        host: &HostRef<'_>,
    ) -> RResult<Extraction, PluginError>;
}

/// An opened tool owned by the host.
pub type ToolBox = Tool_TO<'static, RBox<()>>;

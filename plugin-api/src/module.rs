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

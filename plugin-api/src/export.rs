//! The safe side of the ABI: the [`Plugin`] trait a tool implements and the glue
//! [`export_plugin!`](crate::export_plugin) writes around it.

use crate::{
    Extraction, Host, HostRef, InputKind, Manifest, PluginError, Request,
    module::{PluginMod, PluginModRef, Tool, Tool_TO, ToolBox},
};
use abi_stable::{
    prefix_type::PrefixTypeTrait,
    sabi_trait::TD_Opaque,
    std_types::{RResult, RStr},
};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// An extractor tool. Implement this and call [`export_plugin!`](crate::export_plugin).
pub trait Plugin: Send + Sync + Sized + 'static {
    /// The tool's self-description; called once when the host loads the library.
    fn manifest() -> Manifest;

    /// Opens the tool with its registry `[config]` table (an empty object when the TOML has
    /// none). Parse and check the config here, load models here: `open` runs once per host.
    fn open(config: &serde_json::Value) -> Result<Self, PluginError>;

    /// Extracts the representations asked for. The request has already been checked
    /// ([`Request::check_frame`]), and it names objects when the manifest declares
    /// `object_list`, `object` or `predefined_object_id`, and has an instruction when the
    /// manifest declares `instruction`.
    fn extract(&self, request: &Request<'_>, host: &Host<'_>) -> Result<Extraction, PluginError>;
}

/// Runs `f`, turning a panic into an `Internal` error. Every entry point goes through this:
/// a panic unwinding out of an `extern "C"` function would abort the host.
fn guard<T>(f: impl FnOnce() -> Result<T, PluginError>) -> RResult<T, PluginError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(result) => result.into(),
        Err(payload) => {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a non-string panic payload".to_string());
            RResult::RErr(PluginError::internal(format!("plugin panicked: {message}")))
        }
    }
}

/// What `extract` may assume about a request, derived once from the manifest.
struct Guarded<P> {
    plugin: P,
    needs_objects: bool,
    needs_instruction: bool,
}

impl<P: Plugin> Tool for Guarded<P> {
    fn extract(
        &self,
        request: &Request<'_>,
        host: &HostRef<'_>,
    ) -> RResult<Extraction, PluginError> {
        guard(|| {
            request.check_frame()?;
            if self.needs_objects && request.objects.is_empty() {
                return Err(PluginError::bad_input(
                    "no objects given; this tool needs an object list",
                ));
            }
            if self.needs_instruction && request.instruction().is_none() {
                return Err(PluginError::bad_input(
                    "no instruction given; this tool needs one",
                ));
            }
            self.plugin.extract(request, &Host::new(host))
        })
    }
}

extern "C" fn manifest_shim<P: Plugin>() -> RResult<Manifest, PluginError> {
    guard(|| Ok(P::manifest()))
}

extern "C" fn open_shim<P: Plugin>(config_json: RStr<'_>) -> RResult<ToolBox, PluginError> {
    guard(|| {
        let text = config_json.as_str();
        let config = if text.trim().is_empty() {
            serde_json::Value::Object(Default::default())
        } else {
            serde_json::from_str(text)
                .map_err(|e| PluginError::bad_input(format!("config is not JSON: {e}")))?
        };
        let manifest = P::manifest();
        let tool = Guarded {
            plugin: P::open(&config)?,
            needs_objects: manifest
                .input_kinds()
                .into_iter()
                .any(InputKind::names_objects),
            needs_instruction: manifest.needs(InputKind::Instruction),
        };
        Ok(Tool_TO::from_value(tool, TD_Opaque))
    })
}

extern "C" fn probe_panic_guard_shim() -> RResult<(), PluginError> {
    // resume_unwind skips the panic hook, so the probe prints nothing.
    guard(|| std::panic::resume_unwind(Box::new("panic-guard probe")))
}

/// The root module of plugin `P`. Called by the code [`export_plugin!`](crate::export_plugin)
/// writes; not meant to be called directly.
#[doc(hidden)]
pub fn root_module<P: Plugin>() -> PluginModRef {
    PluginMod {
        manifest: manifest_shim::<P>,
        open: open_shim::<P>,
        probe_panic_guard: probe_panic_guard_shim,
    }
    .leak_into_prefix()
}

/// Exports a [`Plugin`] as this library's root module. Use it once, at the crate root of a
/// `cdylib` crate:
///
/// ```ignore
/// trex_plugin_api::export_plugin!(MyTool);
/// ```
///
/// It writes what `abi_stable`'s `#[export_root_module]` would, with paths through this crate,
/// so a plugin needs no direct dependency on `abi_stable`.
#[macro_export]
macro_rules! export_plugin {
    ($plugin:ty) => {
        #[doc(hidden)]
        pub fn __trex_plugin_root_module() -> $crate::PluginModRef {
            $crate::export::root_module::<$plugin>()
        }

        // The library's panic strategy, as plain C data beside the root module (not a field of
        // it: abi_stable refuses a root module with fewer fields than the host's, so a field
        // would shut out every library built before it). cfg!(panic) here is the plugin
        // crate's, whose profile decides. The name is PANIC_STRATEGY_SYMBOL.
        #[doc(hidden)]
        #[allow(non_upper_case_globals)]
        #[unsafe(no_mangle)]
        pub static trex_plugin_panic_strategy: u8 =
            $crate::PanicStrategy::of(cfg!(panic = "unwind")).as_raw();

        // Whether the plugin crate was built with debug assertions (DEBUG_BUILD_SYMBOL), so
        // that the kit can say its times are a debug build's. Plain data, as above.
        #[doc(hidden)]
        #[allow(non_upper_case_globals)]
        #[unsafe(no_mangle)]
        pub static trex_plugin_debug_build: u8 = cfg!(debug_assertions) as u8;

        // The name is abi_stable's ROOT_MODULE_LOADER_NAME (a test in plugin-api checks it).
        #[doc(hidden)]
        #[unsafe(no_mangle)]
        pub static _1as_0lib_1header_0root_bmodule_bloader: $crate::__abi::library::LibHeader = {
            extern "C" fn erased_root_module() -> $crate::__abi::library::RootModuleResult {
                $crate::__abi::library::__call_root_module_loader(__trex_plugin_root_module)
            }
            unsafe {
                $crate::__abi::library::LibHeader::from_constructor::<$crate::PluginModRef>(
                    erased_root_module,
                    $crate::__abi::library::CheckTypeLayout::Yes,
                )
            }
        };
    };
}

#[cfg(test)]
mod tests {
    #[test]
    fn exported_symbol_is_abi_stables_root_module_name() {
        assert_eq!(
            abi_stable::library::ROOT_MODULE_LOADER_NAME,
            "_1as_0lib_1header_0root_bmodule_bloader"
        );
    }
}

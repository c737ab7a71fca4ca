//! A library that exports an `abi_stable` root module under trex's name ("trex_plugin") but
//! with a layout that is not trex's `PluginMod`: one function returning a number. The host's
//! loader must refuse it with `LoadError::Incompatible` instead of calling into it.

use abi_stable::{
    StableAbi, declare_root_module_statics, export_root_module, library::RootModule,
    package_version_strings, prefix_type::PrefixTypeTrait, sabi_types::VersionStrings,
};

#[repr(C)]
#[derive(StableAbi)]
#[sabi(kind(Prefix(prefix_ref = WrongModRef)))]
#[sabi(missing_field(panic))]
pub struct WrongMod {
    #[sabi(last_prefix_field)]
    pub answer: extern "C" fn() -> u32,
}

impl RootModule for WrongModRef {
    declare_root_module_statics! {WrongModRef}
    // The same names as trex's root module, so only the layout check can tell them apart.
    const BASE_NAME: &'static str = "trex_plugin";
    const NAME: &'static str = "trex_plugin";
    const VERSION_STRINGS: VersionStrings = package_version_strings!();
}

extern "C" fn answer() -> u32 {
    42
}

#[export_root_module]
pub fn wrong_root_module() -> WrongModRef {
    WrongMod { answer }.leak_into_prefix()
}

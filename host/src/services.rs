//! The services the host offers plugins during a call (plugin ABI `HostServices`).

use trex_frame::Frame;
use trex_plugin_api::{
    HostRef, HostServices, HostServices_TO, LogLevel, PluginError,
    std_types::{RResult, RStr, RString},
};

/// Services for one call of one tool. The frame is at hand so that a completion request can
/// show the model the image being served.
pub struct CallServices<'a> {
    tool: &'a str,
    #[allow(dead_code)] // read by the VLM client once one is configured (Chain of Grounding)
    frame: &'a Frame,
}

impl<'a> CallServices<'a> {
    pub fn new(tool: &'a str, frame: &'a Frame) -> Self {
        CallServices { tool, frame }
    }

    pub fn handle(&self) -> HostRef<'_> {
        HostServices_TO::from_ptr(self, trex_plugin_api::__abi::sabi_trait::TD_Opaque)
    }
}

impl HostServices for CallServices<'_> {
    fn complete(&self, _request: RStr<'_>) -> RResult<RString, PluginError> {
        RResult::RErr(PluginError::internal(format!(
            "{} asked for a VLM completion, but this host has no VLM configured",
            self.tool
        )))
    }

    fn log(&self, level: LogLevel, message: RStr<'_>) {
        let level = match level {
            LogLevel::Debug => "debug",
            LogLevel::Info => "info",
            LogLevel::Warn => "warning",
            LogLevel::Error => "error",
        };
        eprintln!("{level}: {}: {message}", self.tool);
    }
}

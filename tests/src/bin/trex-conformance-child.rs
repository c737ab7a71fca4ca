//! `trex-conformance-child LIBRARY [CONFIG_JSON]`: runs the conformance kit on one plugin
//! library in this process and prints the report for the parent (see
//! `trex_conformance::run_isolated`).

use std::path::Path;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<std::ffi::OsString> = std::env::args_os().skip(1).collect();
    let code = match args.as_slice() {
        [library] => trex_conformance::child_main(Path::new(library), ""),
        [library, config] => match config.to_str() {
            Some(config) => trex_conformance::child_main(Path::new(library), config),
            None => {
                eprintln!("trex-conformance-child: CONFIG_JSON is not valid UTF-8");
                2
            }
        },
        _ => {
            eprintln!("usage: trex-conformance-child LIBRARY [CONFIG_JSON]");
            2
        }
    };
    ExitCode::from(u8::try_from(code).unwrap_or(2))
}

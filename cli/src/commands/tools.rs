//! `trex-host tools`: the registry, as people read it or in the paper's JSON format.

use crate::Context;
use anyhow::Result;
use std::process::ExitCode;
use trex_host::Registry;

#[derive(clap::Args)]
pub struct Args {
    /// The paper's registry format: `{"tool_registry": [...]}`.
    #[arg(long)]
    json: bool,
}

/// Lists what loaded; exits 2 (bad input) when a registry file was skipped — each is named
/// on stderr — so a script that checks a registry with `tools` sees the broken file.
pub fn run(context: &Context, args: Args) -> Result<ExitCode> {
    let registry = context.registry()?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&registry.to_json())?);
    } else {
        print_text(registry);
    }
    Ok(if registry.problems.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

fn print_text(registry: &Registry) {
    if registry.tools.is_empty() {
        let dirs: Vec<String> = registry
            .dirs
            .iter()
            .map(|d| d.display().to_string())
            .collect();
        println!("no tools registered in {}", dirs.join(", "));
    }
    for tool in &registry.tools {
        let calls = registry.measured_calls(tool);
        let time = match registry.avg_exec_time_s(tool) {
            Some(t) if calls > 0 => format!("{t:.4} s ({calls} calls measured)"),
            Some(t) => format!("{t:.4} s (prior, not yet measured)"),
            None => "not yet measured".to_string(),
        };
        let m = &tool.manifest;
        let inputs: Vec<&str> = m.inputs.iter().map(|s| s.as_str()).collect();
        println!("{}  {}", m.name, m.version);
        println!("    output   {} — {}", m.output_kind, m.output_description);
        println!("    inputs   {}", inputs.join(", "));
        println!("    summary  {}", m.summary);
        println!("    time     {time}");
        println!("    library  {}", tool.library.display());
    }
}

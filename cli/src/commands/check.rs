//! `trex-host check`: the conformance kit on each plugin, in a child process of its own
//! (`__check-one`), so that a plugin that aborts or segfaults is a reported failure.

use crate::Context;
use anyhow::{Context as _, Result};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use trex_host::Registry;
use trex_host::registry::RegisteredTool;

#[derive(clap::Args)]
pub struct Args {
    /// Registered tool names or library paths [default: every registry entry].
    targets: Vec<String>,
    /// Also write the results as JUnit XML.
    #[arg(long)]
    junit: Option<PathBuf>,
    /// Seconds before a plugin's checks are abandoned.
    #[arg(long, default_value_t = 120)]
    timeout: u64,
}

/// What the parent hands the child.
#[derive(clap::Args)]
pub struct ChildArgs {
    library: PathBuf,
    config: String,
}

pub fn run(context: &Context, args: Args) -> Result<ExitCode> {
    let registry = context.registry_unwarned()?;
    let mut reports = Vec::new();
    let mut chosen = Vec::new();
    // A registry file that did not load has no library to check: listed once, by path (its
    // reason starts with the file), and a failing test case in the JUnit report.
    let skipped = if args.targets.is_empty() {
        chosen.extend(registry.tools.iter().map(Target::registered));
        registry.problems.as_slice()
    } else {
        &[]
    };
    for target in &args.targets {
        chosen.push(Target::resolve(registry, target)?);
    }
    let exe = std::env::current_exe().context("cannot find the trex-host executable to re-run")?;
    for target in chosen {
        let mut command = std::process::Command::new(&exe);
        command
            .arg("__check-one")
            .arg(&target.library)
            .arg(target.config.to_string());
        reports.push(trex_conformance::run_isolated(
            command,
            &target.name,
            &target.library,
            Duration::from_secs(args.timeout),
        ));
    }
    let mut stdout = std::io::stdout().lock();
    for problem in skipped {
        writeln!(stdout, "skipped {problem}")?;
    }
    for report in &reports {
        report.write_text(&mut stdout)?;
    }
    if let Some(path) = &args.junit {
        let mut all: Vec<trex_conformance::Report> = skipped
            .iter()
            .map(|p| {
                let file = p.file.display().to_string();
                trex_conformance::Report::crashed(&file, &p.file, p.error.to_string())
            })
            .collect();
        all.extend(reports.iter().cloned());
        super::write_atomically(path, trex_conformance::junit_xml(&all).as_bytes())?;
    }
    let failed = reports.iter().filter(|r| !r.passed()).count();
    let mut summary = format!("{} passed, {} failed", reports.len() - failed, failed);
    if !skipped.is_empty() {
        summary += &format!(", {} registry files skipped", skipped.len());
    }
    writeln!(stdout, "{summary}")?;
    Ok(super::status(failed == 0 && skipped.is_empty()))
}

/// The child: the kit on one library, its verdict as the exit status.
pub fn run_child(args: ChildArgs) -> Result<ExitCode> {
    let code = trex_conformance::child_main(&args.library, &args.config);
    Ok(ExitCode::from(code as u8))
}

/// What `check` runs on: a library and the config to open it with.
struct Target {
    name: String,
    library: PathBuf,
    config: serde_json::Value,
}

impl Target {
    /// A registered tool, with its `[conformance]` options handed to the kit under the key it
    /// reads (and strips before the plugin sees the config).
    fn registered(tool: &RegisteredTool) -> Target {
        let mut config = tool.plugin_config();
        if let (Some(options), Some(map)) = (&tool.conformance, config.as_object_mut()) {
            map.insert(trex_conformance::OPTIONS_KEY.to_string(), options.clone());
        }
        Target {
            name: tool.name().to_string(),
            library: tool.library.clone(),
            config,
        }
    }

    /// A tool by name, or a library by path (with an empty config).
    fn resolve(registry: &Registry, target: &str) -> Result<Target> {
        let looks_like_path = target.contains('/') || target.ends_with(".so");
        if !looks_like_path {
            return Ok(Target::registered(registry.get(target)?));
        }
        Ok(Target {
            name: target.to_string(),
            library: PathBuf::from(target),
            config: serde_json::Value::Object(Default::default()),
        })
    }
}

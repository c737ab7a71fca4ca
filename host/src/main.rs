//! `trex-host`: the command-line edge of the host. Library errors become one sentence on
//! stderr and an exit status: 0 success, 1 a check failed, 2 bad usage or bad input.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;
use trex_host::{Frame, Registry, registry::history};

#[derive(Parser)]
#[command(
    name = "trex-host",
    version,
    about = "Task-adaptive spatial representations for VLM-driven manipulation"
)]
struct Cli {
    /// Directory of registry files (one <tool>.toml per plugin).
    #[arg(long, global = true, default_value = "registry.d")]
    plugins: PathBuf,
    /// History of measured execution times [default: $XDG_STATE_HOME/trex/history.json].
    #[arg(long, global = true)]
    history: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the registered tools (the paper's registry format with --json).
    Tools {
        #[arg(long)]
        json: bool,
    },
    /// Run one tool on a frame directory and print its representations in the world frame.
    Extract {
        #[arg(long)]
        tool: String,
        #[arg(long)]
        frame: PathBuf,
        /// Comma-separated object names, e.g. "red block,green block".
        #[arg(long, value_delimiter = ',')]
        objects: Vec<String>,
        #[arg(long, default_value = "")]
        instruction: String,
        #[arg(long)]
        json: bool,
    },
    /// Run the conformance kit on registered tools (by name) or libraries (by path), each in
    /// a child process. With no arguments, on every registry entry.
    Check {
        targets: Vec<String>,
        /// Also write the results as JUnit XML.
        #[arg(long)]
        junit: Option<PathBuf>,
        /// Seconds before a plugin's checks are abandoned.
        #[arg(long, default_value_t = 120)]
        timeout: u64,
    },
    /// Internal: the child side of `check`.
    #[command(name = "__check-one", hide = true)]
    CheckOne { library: PathBuf, config: String },
}

/// An error that is the user's input's fault (exit 2) rather than a failed check (exit 1).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadInput(String);

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(error) => {
            eprintln!("error: {}", sentence(&error));
            if error.downcast_ref::<BadInput>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

fn sentence(error: &anyhow::Error) -> String {
    error
        .chain()
        .map(|e| e.to_string())
        .collect::<Vec<_>>()
        .join(": ")
}

fn run(cli: Cli) -> Result<ExitCode> {
    if let Command::CheckOne { library, config } = &cli.command {
        return Ok(ExitCode::from(
            trex_conformance::child_main(library, config) as u8,
        ));
    }
    let history_path = cli.history.clone().unwrap_or_else(history::default_path);
    let registry =
        Registry::load(&cli.plugins, &history_path).map_err(|e| BadInput(e.to_string()))?;
    if let Some(warning) = &registry.history_warning {
        eprintln!("warning: {warning}");
    }
    let code = match cli.command {
        Command::Tools { json } => tools(&registry, json)?,
        Command::Extract {
            tool,
            frame,
            objects,
            instruction,
            json,
        } => extract(&registry, &tool, &frame, &objects, &instruction, json)?,
        Command::Check {
            targets,
            junit,
            timeout,
        } => check(&registry, &targets, junit.as_deref(), timeout)?,
        Command::CheckOne { .. } => unreachable!("handled above"),
    };
    registry
        .flush_history()
        .context("cannot save the execution-time history")?;
    Ok(code)
}

fn warn_problems(registry: &Registry) {
    for problem in &registry.problems {
        eprintln!("warning: skipped {problem}");
    }
}

fn tools(registry: &Registry, json: bool) -> Result<ExitCode> {
    warn_problems(registry);
    if json {
        println!("{}", serde_json::to_string_pretty(&registry.to_json())?);
        return Ok(ExitCode::SUCCESS);
    }
    if registry.tools.is_empty() {
        println!("no tools registered in {}", registry.dir.display());
    }
    for tool in &registry.tools {
        let calls = registry.measured_calls(tool);
        let time = match registry.avg_exec_time_s(tool) {
            Some(t) if calls > 0 => format!("{:.4} s mean over {calls} calls", t),
            Some(t) => format!("{t:.4} s (prior, not yet measured)"),
            None => "not yet measured".to_string(),
        };
        let m = &tool.manifest;
        println!("{}  {}", m.name, m.version);
        println!("    output   {} — {}", m.output_kind, m.output_description);
        println!(
            "    inputs   {}",
            m.inputs
                .iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        println!("    summary  {}", m.summary);
        println!("    time     {time}");
        println!("    library  {}", tool.library.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn extract(
    registry: &Registry,
    tool: &str,
    frame_dir: &Path,
    objects: &[String],
    instruction: &str,
    json: bool,
) -> Result<ExitCode> {
    warn_problems(registry);
    let frame = Frame::load(frame_dir).map_err(|e| BadInput(e.to_string()))?;
    let objects: Vec<&str> = objects
        .iter()
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
        .collect();
    let result = registry
        .extract(tool, &frame, &objects, instruction)
        .map_err(|e| {
            if e.is_bad_input() {
                anyhow::Error::new(BadInput(e.to_string()))
            } else {
                anyhow::Error::new(e)
            }
        })?;
    if json {
        let value = result.world.to_json(&result.tool, result.elapsed_s);
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        println!(
            "{} in {:.2} ms (world frame):",
            result.tool,
            result.elapsed_s * 1e3
        );
        for (object, value) in &result.world.objects {
            println!("  {object}: {value}");
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// What `check` runs on: a library and the config to open it with.
struct Target {
    name: String,
    library: PathBuf,
    config: serde_json::Value,
}

fn check(
    registry: &Registry,
    targets: &[String],
    junit: Option<&Path>,
    timeout: u64,
) -> Result<ExitCode> {
    let mut reports = Vec::new();
    let mut chosen = Vec::new();
    if targets.is_empty() {
        for problem in &registry.problems {
            reports.push(trex_conformance::Report::crashed(
                &problem.file.display().to_string(),
                &problem.file,
                problem.message.clone(),
            ));
        }
        chosen.extend(registry.tools.iter().map(Target::registered));
    }
    for target in targets {
        chosen.push(resolve_target(registry, target)?);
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
            Duration::from_secs(timeout),
        ));
    }
    let mut stdout = std::io::stdout().lock();
    for report in &reports {
        report.write_text(&mut stdout)?;
    }
    if let Some(path) = junit {
        std::fs::write(path, trex_conformance::junit_xml(&reports))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let failed = reports.iter().filter(|r| !r.passed()).count();
    println!("{} passed, {} failed", reports.len() - failed, failed);
    Ok(if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

impl Target {
    /// A registered tool, with its `[conformance]` options handed to the kit under the key it
    /// reads (and strips before the plugin sees the config).
    fn registered(tool: &trex_host::registry::RegisteredTool) -> Target {
        let mut config = tool.config.clone();
        if let (Some(options), Some(map)) = (&tool.conformance, config.as_object_mut()) {
            map.insert(trex_conformance::OPTIONS_KEY.to_string(), options.clone());
        }
        Target {
            name: tool.name().to_string(),
            library: tool.library.clone(),
            config,
        }
    }
}

fn resolve_target(registry: &Registry, target: &str) -> Result<Target> {
    let looks_like_path = target.contains('/') || target.ends_with(".so");
    if !looks_like_path {
        let tool = registry.get(target).map_err(|e| BadInput(e.to_string()))?;
        return Ok(Target::registered(tool));
    }
    Ok(Target {
        name: target.to_string(),
        library: PathBuf::from(target),
        config: serde_json::Value::Object(Default::default()),
    })
}

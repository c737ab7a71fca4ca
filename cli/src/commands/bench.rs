//! `trex-host bench`: seeded trials of the bundled tasks, a table like the paper's Table 1.

use crate::Context;
use anyhow::Result;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use trex_host::bench::Bench;
use trex_host::pipeline::Pipeline;
use trex_host::planner::Planner;
use trex_host::tasks;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value_t = 10)]
    trials: u32,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Comma-separated task names [default: all bundled tasks].
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    /// The "w/o toolkit" ablation: every tool choice replaced by this tool.
    #[arg(long)]
    fixed_tool: Option<String>,
    /// Also write every trial's report and the table as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write each trial's products to OUT/<task>-<trial>/.
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    execution: super::LoopArgs,
}

pub fn run(context: &Context, args: Args) -> Result<ExitCode> {
    let registry = context.registry()?;
    let names: Vec<String> = if args.tasks.is_empty() {
        tasks::names().into_iter().map(String::from).collect()
    } else {
        args.tasks.clone()
    };
    let mut chosen = Vec::new();
    for name in &names {
        let task = tasks::load(name)?;
        let plan: Box<dyn Planner> = Box::new(task.plan()?);
        chosen.push((task, plan));
    }
    let mut pipeline = Pipeline::new(registry, args.fixed_tool.clone())?;
    args.execution.configure(&mut pipeline);
    let bench = Bench {
        pipeline,
        tasks: chosen,
        trials: args.trials,
        seed: args.seed,
        out: args.out.clone(),
    };
    let results = bench.run(&mut progress)?;
    if std::io::stderr().is_terminal() {
        eprintln!();
    }
    print!("{}", results.table(args.fixed_tool.as_deref()));
    if let Some(path) = &args.json {
        let value = results.to_json(args.trials, args.seed, args.fixed_tool.as_deref());
        let text = serde_json::to_string_pretty(&value)? + "\n";
        super::write_atomically(path, text.as_bytes())?;
    }
    Ok(ExitCode::SUCCESS)
}

/// A progress bar on a terminal; one line per trial otherwise (logs, CI).
fn progress(done: usize, total: usize, what: &str) {
    if !std::io::stderr().is_terminal() {
        if done < total {
            eprintln!("trial {}/{total}: {what}", done + 1);
        }
        return;
    }
    let width = 30;
    let filled = (done * width).checked_div(total).unwrap_or(width);
    eprint!(
        "\r[{}{}] {done}/{total} {what:<28}",
        "#".repeat(filled),
        "-".repeat(width - filled)
    );
    let _ = std::io::stderr().flush();
}

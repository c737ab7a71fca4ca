//! `trex-host demo [TASK]`: a bundled task (or a scene file) with its own plan, end to end in
//! the simulator.

use crate::Context;
use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;
use trex_host::pipeline::Pipeline;

#[derive(clap::Args)]
pub struct Args {
    /// A bundled task (see `bench`) or a scene file.
    #[arg(default_value = "stack-blocks")]
    task: String,
    #[arg(short = 'o', long = "out", default_value = "trex-out")]
    out: PathBuf,
    /// Randomise the scene with this seed (the scene as written when absent).
    #[arg(long)]
    seed: Option<u64>,
    #[command(flatten)]
    film: super::FilmArgs,
    #[command(flatten)]
    execution: super::LoopArgs,
}

pub fn run(context: &Context, args: Args) -> Result<ExitCode> {
    let registry = context.registry()?;
    let task = trex_host::tasks::load(&args.task)?;
    let plan = task.plan()?;
    let mut pipeline = Pipeline::new(registry, None)?;
    args.execution.configure(&mut pipeline);
    args.film.configure(&mut pipeline);
    let report = pipeline.run_scene(&task.scene, args.seed, &plan, Some(&args.out))?;
    Ok(super::run::finish(&report, &args.out))
}

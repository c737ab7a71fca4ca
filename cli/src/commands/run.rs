//! `trex-host run`: the pipeline on a simulated scene or a real frame directory, with a plan
//! file, the scene's own plan, or the CoG (`--vlm`).

use crate::Context;
use crate::context::{UsageError, usage};
use anyhow::Result;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use trex_cog::{Options, Prompts};
use trex_host::pipeline::{Pipeline, Report, render_scene, summary};
use trex_host::planner::{CogPlanner, Planner};
use trex_host::tasks::{self, Task};

#[derive(clap::Args)]
pub struct Args {
    /// A bundled task or a scene file.
    #[arg(long)]
    scene: Option<String>,
    /// A real frame: a directory (rgb.png, depth.png, camera.json) or a ROS 2 bag FILE.mcap
    /// [#N | @T]; needs --backend dry-run or --robot.
    #[arg(long)]
    frame: Option<PathBuf>,
    /// A plan file instead of asking the VLM [default with --scene: the task's plan].
    #[arg(long = "plan", value_name = "FILE")]
    plan_file: Option<PathBuf>,
    /// The instruction for the VLM [default: the scene's].
    #[arg(long)]
    instruction: Option<String>,
    #[arg(long, value_enum, default_value = "sim")]
    backend: Backend,
    #[arg(short = 'o', long = "out", default_value = "trex-out")]
    out: PathBuf,
    #[arg(long)]
    seed: Option<u64>,
    /// Replace every tool choice of the plan with this tool.
    #[arg(long)]
    fixed_tool: Option<String>,
    #[command(flatten)]
    film: super::FilmArgs,
    #[command(flatten)]
    execution: super::LoopArgs,
    #[command(flatten)]
    robot: super::robot::RobotArgs,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Backend {
    /// Execute in the simulator and check the task.
    Sim,
    /// Plan and write the trajectory only.
    DryRun,
}

pub fn run(context: &Context, args: Args) -> Result<ExitCode> {
    let registry = context.registry()?;
    let task = args.scene.as_deref().map(tasks::load).transpose()?;
    let planner = planner(context, &args, task.as_ref())?;
    let mut pipeline = Pipeline::new(registry, args.fixed_tool.clone())?;
    args.execution.configure(&mut pipeline);
    args.film.configure(&mut pipeline);
    let dry_run = args.backend == Backend::DryRun;
    let report = match (task, &args.frame) {
        (Some(_), Some(_)) => return usage("give --scene or --frame, not both"),
        (Some(_), None) if args.robot.robot.is_some() => {
            return usage("--robot executes a plan on a real frame: give --frame DIR, not --scene");
        }
        (Some(task), None) if !dry_run => {
            pipeline.run_scene(&task.scene, args.seed, planner.as_ref(), Some(&args.out))?
        }
        (Some(task), None) => {
            let frame = render_scene(&task.scene, args.seed)?;
            pipeline.run_frame(frame, planner.as_ref(), Some(&args.out))?
        }
        (None, Some(dir)) => {
            if !dry_run && args.robot.robot.is_none() {
                return usage(
                    "a real frame has no simulator to execute in: use --backend dry-run, or --robot ur://HOST",
                );
            }
            let frame = context.load_frame(dir)?;
            let report = pipeline.run_frame(frame, planner.as_ref(), Some(&args.out))?;
            if let Some(url) = args.robot.robot.as_deref().filter(|_| report.success) {
                // The plan's summary first; the robot's outcome decides the status.
                let _ = finish(&report, &args.out);
                return super::robot::execute(&args.robot, url, &args.out);
            }
            report
        }
        (None, None) => return usage("give --scene TASK|FILE or --frame DIR"),
    };
    Ok(finish(&report, &args.out))
}

/// `--plan FILE`, the CoG when a VLM is configured, else the scene's own plan.
fn planner<'a>(
    context: &'a Context,
    args: &Args,
    task: Option<&Task>,
) -> Result<Box<dyn Planner + 'a>> {
    // A VLM named on the command line plans; one in the environment plans unless a plan
    // file is given.
    let use_vlm = context.vlm_flag() || (args.plan_file.is_none() && context.vlm_configured());
    match (&args.plan_file, use_vlm) {
        (Some(_), true) => usage("give --plan or --vlm, not both"),
        (Some(file), false) => Ok(Box::new(tasks::read_plan(file)?)),
        (None, true) => {
            let instruction = args
                .instruction
                .clone()
                .or_else(|| {
                    task.and_then(|t| t.scene.task.as_ref())
                        .map(|t| t.instruction.clone())
                })
                .unwrap_or_default();
            if instruction.is_empty() {
                return usage("planning with the VLM needs --instruction (or a scene with one)");
            }
            let vlm = context.vlm(None)?.ok_or_else(|| {
                UsageError("--vlm URL --model M (or TREX_VLM_URL, TREX_VLM_MODEL) is needed".into())
            })?;
            Ok(Box::new(CogPlanner {
                registry: context.registry()?,
                vlm,
                prompts: Prompts::builtin(),
                options: Options::default(),
                instruction,
            }))
        }
        (None, false) => match task {
            Some(task) => Ok(Box::new(task.plan()?)),
            None => usage("run on a frame needs --plan FILE or --vlm URL"),
        },
    }
}

/// The summary, what was written, and exit status 0 only if the task succeeded.
pub fn finish(report: &Report, out: &Path) -> ExitCode {
    println!("{}", summary(report));
    let written: Vec<&str> = [
        "report.json",
        "animation.gif",
        "overlay.png",
        "frame/",
        "final/",
        "plan.json",
        "transcript.json",
        "representations.json",
        "trajectory.json",
    ]
    .into_iter()
    .filter(|f| out.join(f).exists())
    .collect();
    println!("  wrote    {}: {}", out.display(), written.join(", "));
    super::status(report.success)
}

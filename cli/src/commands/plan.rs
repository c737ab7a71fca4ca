//! `trex-host plan`: the CoG plans a task on a frame (or a hand-written plan is validated
//! against the registry), and plan.json is written with its transcript beside it.

use crate::Context;
use crate::context::{UsageError, usage};
use anyhow::{Context as _, Result};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;
use trex_cog::{Mode, Options, Prompts};
use trex_host::Plan;
use trex_host::planner::{self, CogPlanner, TranscriptText};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    instruction: String,
    /// A frame directory, or a ROS 2 bag: FILE.mcap (its first paired frame), FILE.mcap#N or
    /// FILE.mcap@T (seconds after the first).
    #[arg(long)]
    frame: PathBuf,
    /// Validate this plan against the registry instead of asking the VLM.
    #[arg(long = "plan", value_name = "FILE")]
    plan_file: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "single")]
    mode: ModeArg,
    /// The ablation: one simple prompt asking for the plan, no CoG phases.
    #[arg(long)]
    no_cog: bool,
    /// Calls allowed to repair an unreadable answer or an invalid plan (at most 16).
    #[arg(long, default_value_t = 2,
          value_parser = clap::value_parser!(u32).range(0..=i64::from(trex_cog::MAX_REPAIRS)))]
    repairs: u32,
    /// λ: how much one second of measured extraction time weighs against success.
    #[arg(long, default_value_t = 0.1, value_name = "λ", value_parser = super::finite)]
    latency_weight: f64,
    /// Seconds one VLM request may take.
    #[arg(long, default_value_t = 180, value_parser = clap::value_parser!(u64).range(1..))]
    vlm_timeout: u64,
    /// Seconds planning may take in all, every call and repair included.
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u64).range(1..))]
    plan_timeout: u64,
    /// A prompt directory to use instead of the built-in cog-v1 set.
    #[arg(long, value_name = "DIR")]
    prompts: Option<PathBuf>,
    #[arg(short = 'o', long, value_name = "plan.json")]
    output: PathBuf,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum ModeArg {
    /// One call whose answer holds the four phases in order.
    Single,
    /// Four calls, each phase's answer fed to the next.
    Staged,
}

pub fn run(context: &Context, args: Args) -> Result<ExitCode> {
    let registry = context.registry()?;
    let lambda = args.latency_weight;
    if lambda < 0.0 {
        return usage(format!(
            "--latency-weight must be a number ≥ 0, not {lambda}"
        ));
    }
    let frame = context.load_frame(&args.frame)?;
    let transcript_path = trex_cog::transcript::path_for(&args.output);
    let write_transcript = |transcript: &TranscriptText| {
        super::write_atomically(
            &transcript_path,
            (transcript.json.clone() + "\n").as_bytes(),
        )
    };

    if let Some(file) = &args.plan_file {
        if context.vlm_flag() {
            return usage("give --vlm or --plan, not both");
        }
        let plan = Plan::from_file(file)?;
        if plan.instruction != args.instruction {
            eprintln!(
                "warning: {} is for \"{}\", not for --instruction",
                file.display(),
                plan.instruction
            );
        }
        let origin = file.display().to_string();
        let (checked, transcript) =
            planner::check_plan(registry, &plan, &origin, &frame, &args.instruction);
        write_transcript(&transcript)?;
        checked?;
        return write_plan(&args.output, &plan, &transcript_path, &transcript);
    }

    let vlm = context
        .vlm(Some(Duration::from_secs(args.vlm_timeout)))?
        .ok_or_else(|| {
            UsageError(
            "plan needs --vlm URL --model M (or TREX_VLM_URL and TREX_VLM_MODEL), or --plan FILE"
                .into(),
        )
        })?;
    let prompts = match &args.prompts {
        Some(dir) => Prompts::from_dir(dir)?,
        None => Prompts::builtin(),
    };
    let cog = CogPlanner {
        registry,
        vlm,
        prompts,
        options: Options {
            mode: match args.mode {
                ModeArg::Single => Mode::Single,
                ModeArg::Staged => Mode::Staged,
            },
            no_cog: args.no_cog,
            repairs: args.repairs,
            deadline: Duration::from_secs(args.plan_timeout),
            latency_weight: lambda,
            ..Options::default()
        },
        instruction: args.instruction.clone(),
    };
    let (plan, transcript) = cog.plan_recorded(&frame);
    write_transcript(&transcript)?;
    let plan =
        plan.with_context(|| format!("no plan (transcript: {})", transcript_path.display()))?;
    write_plan(&args.output, &plan, &transcript_path, &transcript)
}

fn write_plan(
    path: &Path,
    plan: &Plan,
    transcript_path: &Path,
    transcript: &TranscriptText,
) -> Result<ExitCode> {
    let json = serde_json::to_string_pretty(plan)?;
    super::write_atomically(path, (json + "\n").as_bytes())?;
    println!(
        "{}: {} stage(s), {} VLM call(s) ({}); transcript {}",
        path.display(),
        plan.stages.len(),
        transcript.calls,
        transcript.mode,
        transcript_path.display()
    );
    for (i, stage) in plan.stages.iter().enumerate() {
        let tools: Vec<String> = stage
            .tools
            .iter()
            .map(|t| format!("{} ← {}", t.object, t.tool))
            .collect();
        println!("  {}. {}: {}", i + 1, stage.name, tools.join(", "));
    }
    Ok(ExitCode::SUCCESS)
}

//! `trex-host bench`: seeded trials of the bundled tasks, a table like the paper's Table 1:
//! plan variants side by side (`--variant`), or every trial planned by the CoG (`--vlm`).

use crate::Context;
use crate::context::{UsageError, usage};
use anyhow::Result;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use trex_cog::{Mode, Options, Prompts};
use trex_host::bench::{Bench, Entry, Planning};
use trex_host::pipeline::{Pipeline, render_scene};
use trex_host::planner::{CogPlanner, check_plan};
use trex_host::registry::Registry;
use trex_host::tasks::{self, Task, Variant, VariantPlan};
use trex_plan::Plan;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value_t = 10)]
    trials: u32,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Comma-separated task names [default: all bundled tasks].
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    /// Comma-separated plan variants, side by side: adaptive (the bundled plans), points-only
    /// (CenterPointExtractor only: the paper's "w/o Toolkit (SP)"), rekep
    /// (SemanticKeypointExtractor only) [default: adaptive].
    #[arg(long, value_delimiter = ',')]
    variant: Vec<String>,
    /// Every tool choice of each plan replaced by this tool; a plan whose code then reads a
    /// representation the tool does not give is a "cannot express" cell, not a trial.
    #[arg(long)]
    fixed_tool: Option<String>,
    /// With --vlm: one call for the four phases, or four calls.
    #[arg(long, value_enum)]
    mode: Option<super::plan::ModeArg>,
    /// With --vlm: the ablation, one simple prompt and no CoG phases.
    #[arg(long)]
    no_cog: bool,
    /// With --vlm: calls allowed to repair an answer (at most 16).
    #[arg(long,
          value_parser = clap::value_parser!(u32).range(0..=i64::from(trex_cog::MAX_REPAIRS)))]
    repairs: Option<u32>,
    /// Also write every trial's report and the table as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write each trial's products to OUT/<task>-<trial>/ (OUT/<task>.<variant>-<trial>/
    /// for a variant other than adaptive; with --vlm, each trial's transcript.json too).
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
    let variants = if args.variant.is_empty() {
        vec![Variant::Adaptive]
    } else {
        args.variant
            .iter()
            .map(|v| Variant::parse(v.trim()))
            .collect::<Result<Vec<_>, _>>()?
    };
    let vlm = context.vlm_flag();
    if !vlm && (args.mode.is_some() || args.no_cog || args.repairs.is_some()) {
        return usage("--mode, --no-cog and --repairs plan with the VLM: give --vlm URL --model M");
    }
    if vlm && (variants != [Variant::Adaptive] || args.fixed_tool.is_some()) {
        return usage(
            "--vlm plans every trial with the whole registry: --variant and --fixed-tool are for plans in hand",
        );
    }
    if let Some(tool) = &args.fixed_tool {
        registry.get(tool)?;
    }
    let mut chosen = Vec::new();
    for name in &names {
        let task = tasks::load(name)?;
        let entries = if vlm {
            vec![cog_entry(context, &args, &task)?]
        } else {
            let mut entries = Vec::new();
            for &variant in &variants {
                entries.push(Entry {
                    variant: variant.name().to_string(),
                    planning: planning(registry, &task, variant, args.fixed_tool.as_deref())?,
                });
            }
            entries
        };
        chosen.push((task, entries));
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

/// A variant's plan for `task`, checked against the registry on the task's first frame
/// before any trial (an invalid variant plan is bad input, naming its file); with
/// `fixed_tool`, the plan with every tool swapped, or "cannot express" when the swapped
/// plan no longer validates.
fn planning<'a>(
    registry: &Registry,
    task: &Task,
    variant: Variant,
    fixed_tool: Option<&str>,
) -> Result<Planning<'a>> {
    let mut plan = match task.variant(variant)? {
        VariantPlan::CannotExpress(reason) => return Ok(Planning::CannotExpress(reason)),
        VariantPlan::Plan(plan) => plan,
    };
    let frame = render_scene(&task.scene, None)?;
    let instruction = task
        .scene
        .task
        .as_ref()
        .map_or_else(|| plan.instruction.clone(), |t| t.instruction.clone());
    let origin = format!("the {} plan of {}", variant.name(), task.scene.name);
    check_plan(registry, &plan, &origin, &frame, &instruction).0?;
    if let Some(tool) = fixed_tool {
        swap_tools(&mut plan, tool);
        let origin = format!("{origin} with every tool {tool}");
        if let Err(e) = check_plan(registry, &plan, &origin, &frame, &instruction).0 {
            return Ok(Planning::CannotExpress(one_line(&e.to_string())));
        }
    }
    Ok(Planning::Planner(Box::new(plan)))
}

fn swap_tools(plan: &mut Plan, tool: &str) {
    for stage in &mut plan.stages {
        for choice in &mut stage.tools {
            choice.tool = tool.to_string();
        }
    }
}

fn one_line(text: &str) -> String {
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The CoG planning every trial of `task` on its own first frame.
fn cog_entry<'a>(context: &'a Context, args: &Args, task: &Task) -> Result<Entry<'a>> {
    let instruction = task
        .scene
        .task
        .as_ref()
        .map(|t| t.instruction.clone())
        .unwrap_or_default();
    if instruction.is_empty() {
        return usage(format!(
            "{}: planning with the VLM needs the scene's [task] instruction",
            task.scene.file.display()
        ));
    }
    let vlm = context.vlm(None)?.ok_or_else(|| {
        UsageError("--vlm URL --model M (or TREX_VLM_URL, TREX_VLM_MODEL) is needed".into())
    })?;
    let mode = match args.mode {
        Some(super::plan::ModeArg::Staged) => Mode::Staged,
        Some(super::plan::ModeArg::Single) | None => Mode::Single,
    };
    let variant = match (args.no_cog, mode) {
        (true, _) => "no-cog",
        (false, Mode::Staged) => "cog-staged",
        (false, _) => "cog-single",
    };
    let defaults = Options::default();
    Ok(Entry {
        variant: variant.to_string(),
        planning: Planning::Planner(Box::new(CogPlanner {
            registry: context.registry()?,
            vlm,
            prompts: Prompts::builtin(),
            options: Options {
                mode,
                no_cog: args.no_cog,
                repairs: args.repairs.unwrap_or(defaults.repairs),
                ..defaults
            },
            instruction,
        })),
    })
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

//! `demo`, `run` and `bench`: the pipeline (trex_host::pipeline) on simulated scenes or real
//! frames, with a bundled plan or the CoG.

use super::{BadInput, builtin_prompts, catalogue, vlm_client, warn_problems};
use anyhow::Result;
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use trex_cog::{Capabilities, Cog, Options, PngImage, Task, Transcript};
use trex_host::pipeline::{Pipeline, Planner, Report, summary};
use trex_host::{Frame, Registry, services};
use trex_plan::Plan;
use trex_sim::Scene;
use trex_sim::execute::ExecOptions;
use trex_solver::SolverOptions;

/// The bundled scenes: `host/assets/scenes/<task>.toml`.
pub fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes")
}

/// A task name (a bundled scene) or a scene file's path.
pub fn load_scene(task: &str) -> Result<Scene> {
    let path = if task.ends_with(".toml") || task.contains('/') {
        PathBuf::from(task)
    } else {
        scenes_dir().join(format!("{task}.toml"))
    };
    if !path.exists() {
        return Err(BadInput(format!(
            "no task '{task}' ({} does not exist); the bundled tasks are: {}",
            path.display(),
            task_names().join(", ")
        ))
        .into());
    }
    Scene::load(&path).map_err(|e| BadInput(e.to_string()).into())
}

/// The bundled tasks, by name.
pub fn task_names() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(scenes_dir())
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    names.sort();
    names
}

fn scene_plan_file(scene: &Scene) -> Result<PathBuf> {
    scene
        .task
        .as_ref()
        .and_then(|t| t.plan.clone())
        .ok_or_else(|| {
            BadInput(format!(
                "{} names no plan ([task] plan = \"…\"); give --plan FILE or --vlm",
                scene.file.display()
            ))
            .into()
        })
}

fn read_plan(file: &Path) -> Result<Plan> {
    let plan = Plan::from_file(file).map_err(|e| BadInput(e.to_string()))?;
    let problems: Vec<String> = plan.problems().iter().map(ToString::to_string).collect();
    if !problems.is_empty() {
        return Err(BadInput(format!("{}: {}", file.display(), problems.join("; "))).into());
    }
    Ok(plan)
}

fn pipeline<'a>(registry: &'a Registry, fixed_tool: Option<String>) -> Result<Pipeline<'a>> {
    if let Some(tool) = &fixed_tool {
        registry.get(tool).map_err(|e| BadInput(e.to_string()))?;
    }
    Ok(Pipeline {
        registry,
        fixed_tool,
        exec: ExecOptions::default(),
        solver: SolverOptions::default(),
    })
}

fn finish(report: &Report, out: Option<&Path>) -> ExitCode {
    println!("{}", summary(report));
    if let Some(out) = out {
        let written: Vec<&str> = [
            "report.json",
            "overlay.png",
            "frame/",
            "final/",
            "plan.json",
            "representations.json",
            "trajectory.json",
        ]
        .into_iter()
        .filter(|f| out.join(f).exists())
        .collect();
        println!("  wrote    {}: {}", out.display(), written.join(", "));
    }
    if report.success {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// `trex-host demo [TASK]`.
pub fn demo(registry: &Registry, task: &str, out: &Path, seed: Option<u64>) -> Result<ExitCode> {
    warn_problems(registry);
    let scene = load_scene(task)?;
    let plan = read_plan(&scene_plan_file(&scene)?)?;
    let planner = move |_: &Frame| Ok(plan.clone());
    let report = pipeline(registry, None)?
        .run_scene(&scene, seed, &planner, Some(out))
        .map_err(|e| BadInput(e.to_string()))?;
    Ok(finish(&report, Some(out)))
}

pub struct RunArgs {
    pub scene: Option<String>,
    pub frame: Option<PathBuf>,
    pub plan: Option<PathBuf>,
    pub instruction: Option<String>,
    pub dry_run: bool,
    pub out: PathBuf,
    pub seed: Option<u64>,
    pub fixed_tool: Option<String>,
}

/// `trex-host run`.
pub fn run(
    registry: &Registry,
    args: RunArgs,
    vlm_url: Option<String>,
    vlm_model: Option<String>,
) -> Result<ExitCode> {
    warn_problems(registry);
    let scene = args.scene.as_deref().map(load_scene).transpose()?;
    let instruction = args
        .instruction
        .clone()
        .or_else(|| {
            scene
                .as_ref()
                .and_then(|s| s.task.as_ref().map(|t| t.instruction.clone()))
        })
        .unwrap_or_default();
    let use_vlm =
        vlm_url.is_some() || (args.plan.is_none() && std::env::var_os("TREX_VLM_URL").is_some());
    let planner: Box<Planner<'_>> = match (&args.plan, use_vlm) {
        (Some(_), true) if vlm_url.is_some() => {
            return Err(BadInput("give --plan or --vlm, not both".into()).into());
        }
        (Some(file), _) => {
            let plan = read_plan(file)?;
            Box::new(move |_: &Frame| Ok(plan.clone()))
        }
        (None, true) => {
            if instruction.is_empty() {
                return Err(BadInput(
                    "planning with the VLM needs --instruction (or a scene with one)".into(),
                )
                .into());
            }
            Box::new(cog_planner(
                registry,
                instruction,
                vlm_url.clone(),
                vlm_model.clone(),
                args.out.clone(),
            )?)
        }
        (None, false) => match &scene {
            Some(s) => {
                let plan = read_plan(&scene_plan_file(s)?)?;
                Box::new(move |_: &Frame| Ok(plan.clone()))
            }
            None => {
                return Err(
                    BadInput("run on a frame needs --plan FILE or --vlm URL".into()).into(),
                );
            }
        },
    };
    // Plugins that ask the host for completions get the same VLM.
    if vlm_url.is_some() || std::env::var_os("TREX_VLM_URL").is_some() {
        super::serve_plugins_vlm(vlm_url, vlm_model);
    }
    let pipeline = pipeline(registry, args.fixed_tool.clone())?;
    let report = match (scene, &args.frame) {
        (Some(_), Some(_)) => {
            return Err(BadInput("give --scene or --frame, not both".into()).into());
        }
        (Some(scene), None) if !args.dry_run => {
            pipeline.run_scene(&scene, args.seed, planner.as_ref(), Some(&args.out))
        }
        (Some(scene), None) => {
            let frame = trex_host::pipeline::render_scene(&scene, args.seed)
                .map_err(|e| BadInput(e.to_string()))?;
            pipeline.run_frame(frame, planner.as_ref(), Some(&args.out))
        }
        (None, Some(dir)) => {
            if !args.dry_run {
                return Err(BadInput(
                    "a real frame has no simulator to execute in: use --backend dry-run (a robot backend is not built yet)".into(),
                )
                .into());
            }
            let frame = Frame::load(dir).map_err(|e| BadInput(e.to_string()))?;
            pipeline.run_frame(frame, planner.as_ref(), Some(&args.out))
        }
        (None, None) => return Err(BadInput("give --scene TASK|FILE or --frame DIR".into()).into()),
    }
    .map_err(|e| BadInput(e.to_string()))?;
    Ok(finish(&report, Some(&args.out)))
}

/// A planner that asks the VLM through the CoG for each frame; transcripts go to `out`.
fn cog_planner<'a>(
    registry: &'a Registry,
    instruction: String,
    vlm_url: Option<String>,
    vlm_model: Option<String>,
    out: PathBuf,
) -> Result<impl Fn(&Frame) -> Result<Plan, String> + 'a> {
    let client = vlm_client(vlm_url, vlm_model, None)?.ok_or_else(|| {
        BadInput("--vlm URL --model M (or TREX_VLM_URL, TREX_VLM_MODEL) is needed".into())
    })?;
    let prompts = builtin_prompts()?;
    let catalogue = catalogue(registry);
    Ok(move |frame: &Frame| {
        let engine = trex_constraints::Engine::default();
        let png = services::frame_png(frame)?;
        let task = Task {
            instruction: instruction.clone(),
            image: PngImage::from_png_bytes(&png),
            capabilities: Capabilities::frame(frame.width, frame.height, &instruction),
        };
        let cog = Cog {
            vlm: client.as_ref(),
            prompts: &prompts,
            catalogue: &catalogue,
            engine: &engine,
        };
        let mut transcript = Transcript::default();
        let result = cog.plan(&task, &Options::default(), &mut transcript);
        let path = out.join("transcript.json");
        if let Err(e) = std::fs::create_dir_all(&out)
            .map_err(|e| e.to_string())
            .and_then(|_| {
                transcript
                    .write(&path, &|t| client.redact(t))
                    .map_err(|e| e.to_string())
            })
        {
            eprintln!("warning: cannot write {}: {e}", path.display());
        }
        result.map_err(|e| {
            format!(
                "the CoG found no plan: {e} (transcript: {})",
                path.display()
            )
        })
    })
}

pub struct BenchArgs {
    pub trials: u32,
    pub seed: u64,
    pub tasks: Vec<String>,
    pub fixed_tool: Option<String>,
    pub json: Option<PathBuf>,
    pub out: Option<PathBuf>,
}

/// `trex-host bench`: seeded trials per task, a Table-1-like summary.
pub fn bench(registry: &Registry, args: BenchArgs) -> Result<ExitCode> {
    warn_problems(registry);
    let tasks = if args.tasks.is_empty() {
        task_names()
    } else {
        args.tasks.clone()
    };
    let scenes: Vec<Scene> = tasks.iter().map(|t| load_scene(t)).collect::<Result<_>>()?;
    let plans: Vec<Plan> = scenes
        .iter()
        .map(|s| scene_plan_file(s).and_then(|f| read_plan(&f)))
        .collect::<Result<_>>()?;
    let pipeline = pipeline(registry, args.fixed_tool.clone())?;
    let total = scenes.len() * args.trials as usize;
    let mut done = 0;
    let mut rows = Vec::new();
    let mut all_reports = Vec::new();
    for (scene, plan) in scenes.iter().zip(&plans) {
        let mut reports = Vec::new();
        for trial in 0..args.trials {
            let seed = args.seed.wrapping_add(u64::from(trial));
            progress(done, total, &scene.name);
            let planner = |_: &Frame| Ok(plan.clone());
            let out = args
                .out
                .as_ref()
                .map(|d| d.join(format!("{}-{trial}", scene.name)));
            let report = pipeline
                .run_scene(scene, Some(seed), &planner, out.as_deref())
                .map_err(|e| BadInput(e.to_string()))?;
            done += 1;
            reports.push(report);
        }
        rows.push(Row::of(&scene.name, &reports));
        all_reports.extend(reports);
    }
    progress(done, total, "done");
    if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        eprintln!();
    }
    print_table(&rows, args.fixed_tool.as_deref());
    for r in all_reports.iter().filter(|r| !r.success) {
        if let Some(f) = &r.failure {
            println!(
                "  {} seed {}: {:?}: {}",
                r.task,
                r.seed.unwrap_or(0),
                f.phase,
                f.reason
            );
        }
    }
    if let Some(path) = &args.json {
        let value = json!({
            "trials": args.trials,
            "seed": args.seed,
            "fixed_tool": args.fixed_tool,
            "tasks": rows.iter().map(Row::to_json).collect::<Vec<_>>(),
            "reports": all_reports,
        });
        let text = serde_json::to_string_pretty(&value)? + "\n";
        trex_host::fsutil::write_atomically(path, text.as_bytes())
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// A progress bar on a terminal; one line per trial otherwise (logs, CI).
fn progress(done: usize, total: usize, what: &str) {
    use std::io::IsTerminal;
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

struct Row {
    task: String,
    successes: usize,
    trials: usize,
    planning_s: f64,
    execution_s: f64,
}

impl Row {
    fn of(task: &str, reports: &[Report]) -> Row {
        let n = reports.len().max(1) as f64;
        Row {
            task: task.to_string(),
            successes: reports.iter().filter(|r| r.success).count(),
            trials: reports.len(),
            planning_s: reports.iter().map(|r| r.times.planning_s).sum::<f64>() / n,
            execution_s: reports.iter().map(|r| r.times.execution_sim_s).sum::<f64>() / n,
        }
    }

    fn to_json(&self) -> serde_json::Value {
        json!({"task": self.task, "successes": self.successes, "trials": self.trials,
               "mean_planning_s": self.planning_s, "mean_execution_sim_s": self.execution_s})
    }
}

fn print_table(rows: &[Row], fixed_tool: Option<&str>) {
    if let Some(tool) = fixed_tool {
        println!("w/o toolkit: every tool choice replaced by {tool}");
    }
    println!(
        "{:<28} {:>9} {:>14} {:>16}",
        "task", "success", "planning (s)", "execution (s)"
    );
    for r in rows {
        println!(
            "{:<28} {:>4}/{:<4} {:>14.2} {:>16.1}",
            r.task, r.successes, r.trials, r.planning_s, r.execution_s
        );
    }
    let successes: usize = rows.iter().map(|r| r.successes).sum();
    let trials: usize = rows.iter().map(|r| r.trials).sum();
    let n = rows.len().max(1) as f64;
    println!(
        "{:<28} {:>4}/{:<4} {:>14.2} {:>16.1}",
        "total",
        successes,
        trials,
        rows.iter().map(|r| r.planning_s).sum::<f64>() / n,
        rows.iter().map(|r| r.execution_s).sum::<f64>() / n
    );
}

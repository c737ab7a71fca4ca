//! `trex-host`: the command-line edge of the host. Library errors become one sentence on
//! stderr and an exit status: 0 success, 1 a check failed, 2 bad usage or bad input.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;
use trex_cog::{
    Capabilities, Catalogue, CatalogueTool, Cog, Mode, Options, Plan, PngImage, Prompts, Task,
    Transcript, VlmClient, VlmConfig,
};
use trex_host::{Frame, Granularity, Registry, registry::history, services};

mod sim_commands;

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
    /// History of measured execution times [default: $XDG_STATE_HOME/trex/history.json, or
    /// history-debug.json for a debug build of the host].
    #[arg(long, global = true)]
    history: Option<PathBuf>,
    /// An OpenAI-compatible VLM server, e.g. http://localhost:11434/v1, for `plan` and for
    /// plugins that ask the host for completions [default: $TREX_VLM_URL]. The key comes from
    /// $TREX_VLM_API_KEY or $OPENAI_API_KEY.
    #[arg(long, global = true, value_name = "URL")]
    vlm: Option<String>,
    /// The VLM's model name [default: $TREX_VLM_MODEL].
    #[arg(long, global = true)]
    model: Option<String>,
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
        /// coarse: the tool on the whole frame; fine: per object, on the crop the fastest
        /// sub_image tool cuts around it.
        #[arg(long, value_enum, default_value = "coarse")]
        granularity: GranularityArg,
        /// Write sub-images (and fine granularity's crops) here as frame directories; their
        /// `path` (rgb.png) is in the --json output.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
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
    /// Plan a task with the Chain of Grounding (or validate a hand-written plan with --plan)
    /// and write plan.json, with its transcript beside it.
    Plan {
        #[arg(long)]
        instruction: String,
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
        /// Calls allowed to repair an unreadable answer or an invalid plan.
        #[arg(long, default_value_t = 2)]
        repairs: u32,
        /// λ: how much one second of measured extraction time weighs against success.
        #[arg(long, default_value_t = 0.1, value_name = "λ")]
        latency_weight: f64,
        /// Seconds one VLM request may take.
        #[arg(long, default_value_t = 180)]
        vlm_timeout: u64,
        /// A prompt directory to use instead of the built-in cog-v1 set.
        #[arg(long, value_name = "DIR")]
        prompts: Option<PathBuf>,
        #[arg(short = 'o', long, value_name = "plan.json")]
        output: PathBuf,
    },
    /// Solve a plan's stages into an end-effector trajectory (trajectory.json) for the UR5e,
    /// avoiding the table and, with --frame, everything the frame's depth sees.
    Solve {
        #[arg(long = "plan")]
        plan_file: PathBuf,
        /// Representations: `extract --json` output, or an array of such results.
        #[arg(long)]
        reps: PathBuf,
        #[arg(long)]
        frame: Option<PathBuf>,
        /// Joint positions to start from (radians, comma-separated) [default: the home pose].
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        start: Option<Vec<f64>>,
        /// Height of the table top in the world frame; `none` for no table.
        #[arg(long, default_value = "0")]
        table_height: String,
        #[arg(short = 'o', long = "output")]
        output: PathBuf,
    },
    /// The whole job in the simulator, offline: render the task's scene → extract with the
    /// registered plugins → solve → execute → check. Writes OUT/ (frame, plan, representations,
    /// trajectory, overlay.png, final frame, report.json); exits 0 only if the task succeeded.
    Demo {
        /// A bundled task (see `bench`) or a scene file.
        #[arg(default_value = "stack-blocks")]
        task: String,
        #[arg(short = 'o', long = "out", default_value = "trex-out")]
        out: PathBuf,
        /// Randomise the scene with this seed (the scene as written when absent).
        #[arg(long)]
        seed: Option<u64>,
    },
    /// The pipeline on a simulated scene or a real frame directory, with a plan file or the
    /// VLM (--vlm).
    Run {
        /// A bundled task or a scene file.
        #[arg(long)]
        scene: Option<String>,
        /// A real frame directory (rgb.png, depth.png, camera.json); needs --backend dry-run.
        #[arg(long)]
        frame: Option<PathBuf>,
        /// A plan file instead of asking the VLM [default with --scene: the task's plan].
        #[arg(long = "plan", value_name = "FILE")]
        plan_file: Option<PathBuf>,
        /// The instruction for the VLM [default: the scene's].
        #[arg(long)]
        instruction: Option<String>,
        #[arg(long, value_enum, default_value = "sim")]
        backend: BackendArg,
        #[arg(short = 'o', long = "out", default_value = "trex-out")]
        out: PathBuf,
        #[arg(long)]
        seed: Option<u64>,
        /// Replace every tool choice of the plan with this tool.
        #[arg(long)]
        fixed_tool: Option<String>,
    },
    /// Seeded randomised trials of the bundled tasks and a table like the paper's Table 1.
    Bench {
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
    },
    /// Internal: the child side of `check`.
    #[command(name = "__check-one", hide = true)]
    CheckOne { library: PathBuf, config: String },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum GranularityArg {
    Coarse,
    Fine,
}

impl From<GranularityArg> for Granularity {
    fn from(g: GranularityArg) -> Self {
        match g {
            GranularityArg::Coarse => Granularity::Coarse,
            GranularityArg::Fine => Granularity::Fine,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum BackendArg {
    /// Execute in the simulator and check the task.
    Sim,
    /// Plan and write the trajectory only.
    DryRun,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ModeArg {
    /// One call whose answer holds the four phases in order.
    Single,
    /// Four calls, each phase's answer fed to the next.
    Staged,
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

/// The error and its causes, joined. Library errors keep their cause as `source()` and also
/// show its text in their own message, so a cause whose text the message before it already
/// holds is not repeated.
fn sentence(error: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for text in error.chain().map(|e| e.to_string()) {
        if !parts
            .last()
            .is_some_and(|previous| previous.contains(&text))
        {
            parts.push(text);
        }
    }
    parts.join(": ")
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
    let (vlm_url, vlm_model) = (cli.vlm.clone(), cli.model.clone());
    let code = match cli.command {
        Command::Tools { json } => tools(&registry, json)?,
        Command::Extract {
            tool,
            frame,
            objects,
            instruction,
            granularity,
            out,
            json,
        } => {
            serve_plugins_vlm(vlm_url, vlm_model);
            let args = ExtractArgs {
                tool: &tool,
                frame_dir: &frame,
                objects: &objects,
                instruction: &instruction,
                granularity: granularity.into(),
                out: out.as_deref(),
                json,
            };
            extract(&registry, &args)?
        }
        Command::Plan {
            instruction,
            frame,
            plan_file,
            mode,
            no_cog,
            repairs,
            latency_weight,
            vlm_timeout,
            prompts,
            output,
        } => {
            let args = PlanArgs {
                instruction,
                frame,
                plan_file,
                options: Options {
                    mode: match mode {
                        ModeArg::Single => Mode::Single,
                        ModeArg::Staged => Mode::Staged,
                    },
                    no_cog,
                    repairs,
                    latency_weight,
                    ..Options::default()
                },
                vlm_timeout: Duration::from_secs(vlm_timeout),
                prompts,
                output,
            };
            plan(&registry, args, vlm_url, vlm_model)?
        }
        Command::Check {
            targets,
            junit,
            timeout,
        } => check(&registry, &targets, junit.as_deref(), timeout)?,
        Command::Solve {
            plan_file,
            reps,
            frame,
            start,
            table_height,
            output,
        } => solve(
            &plan_file,
            &reps,
            frame.as_deref(),
            start,
            &table_height,
            &output,
        )?,
        Command::Demo { task, out, seed } => sim_commands::demo(&registry, &task, &out, seed)?,
        Command::Run {
            scene,
            frame,
            plan_file,
            instruction,
            backend,
            out,
            seed,
            fixed_tool,
        } => sim_commands::run(
            &registry,
            sim_commands::RunArgs {
                scene,
                frame,
                plan: plan_file,
                instruction,
                dry_run: backend == BackendArg::DryRun,
                out,
                seed,
                fixed_tool,
            },
            vlm_url,
            vlm_model,
        )?,
        Command::Bench {
            trials,
            seed,
            tasks,
            fixed_tool,
            json,
            out,
        } => sim_commands::bench(
            &registry,
            sim_commands::BenchArgs {
                trials,
                seed,
                tasks,
                fixed_tool,
                json,
                out,
            },
        )?,
        Command::CheckOne { .. } => unreachable!("handled above"),
    };
    registry
        .flush_history()
        .context("cannot save the execution-time history")?;
    Ok(code)
}

fn solve(
    plan_file: &Path,
    reps: &Path,
    frame: Option<&Path>,
    start: Option<Vec<f64>>,
    table_height: &str,
    output: &Path,
) -> Result<ExitCode> {
    use trex_host::solve::{SolveSetup, solve_files};
    let table_height =
        match table_height {
            "none" => None,
            text => Some(text.parse::<f64>().map_err(|_| {
                BadInput(format!("--table-height '{text}' is not a number or 'none'"))
            })?),
        };
    let setup = SolveSetup {
        start,
        table_height,
        ..SolveSetup::default()
    };
    let trajectory =
        solve_files(plan_file, reps, frame, &setup).map_err(|e| BadInput(e.to_string()))?;
    write_atomically(output, trajectory.to_json().as_bytes())?;
    for stage in &trajectory.stages {
        let status = serde_json::to_value(stage.status)?
            .as_str()
            .unwrap_or("?")
            .to_string();
        println!(
            "{:<28} {:<11} {:>3} waypoints  {:.1} ms",
            stage.name,
            status,
            stage.waypoints.len(),
            stage.report.solve_time_s * 1e3
        );
        if let Some(reason) = &stage.report.reason {
            println!("    {reason}");
        }
    }
    println!("wrote {}", output.display());
    Ok(if trajectory.complete {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Writes `bytes` to `path` so that a reader never sees half of it.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    trex_host::fsutil::write_atomically(path, bytes)
        .with_context(|| format!("cannot write {}", path.display()))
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

struct ExtractArgs<'a> {
    tool: &'a str,
    frame_dir: &'a Path,
    objects: &'a [String],
    instruction: &'a str,
    granularity: Granularity,
    out: Option<&'a Path>,
    json: bool,
}

fn extract(registry: &Registry, args: &ExtractArgs<'_>) -> Result<ExitCode> {
    warn_problems(registry);
    let frame = Frame::load(args.frame_dir).map_err(|e| BadInput(e.to_string()))?;
    let objects: Vec<&str> = args
        .objects
        .iter()
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
        .collect();
    let result = registry
        .extract_at(
            args.tool,
            &frame,
            &objects,
            args.instruction,
            args.granularity,
        )
        .map_err(|e| {
            if e.is_bad_input() {
                anyhow::Error::new(BadInput(e.to_string()))
            } else {
                anyhow::Error::new(e)
            }
        })?;
    let value = match args.out {
        Some(dir) => result
            .write_files(&frame, dir)
            .context("cannot write the sub-images")?,
        None => result.to_json(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        let fine = if result.granularity == Granularity::Fine {
            let crop_s: f64 = result.crops.iter().map(|c| c.elapsed_s).sum();
            format!(", fine: on crops cut in {:.2} ms", crop_s * 1e3)
        } else {
            String::new()
        };
        println!(
            "{} in {:.2} ms{fine} (world frame):",
            result.tool,
            result.elapsed_s * 1e3
        );
        if let Some(objects) = value["objects"].as_object() {
            for (object, value) in objects {
                println!("  {object}: {value}");
            }
        }
        if let Some(crops) = value["crops"].as_array() {
            for crop in crops.iter().filter_map(|c| c["path"].as_str()) {
                println!("  crop written: {crop}");
            }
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
        write_atomically(path, trex_conformance::junit_xml(&reports).as_bytes())?;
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

/// The VLM configured by --vlm/--model or the environment, if any.
fn vlm_client(
    url: Option<String>,
    model: Option<String>,
    timeout: Option<Duration>,
) -> Result<Option<Arc<VlmClient>>> {
    let config = VlmConfig::resolve(url, model).map_err(|e| BadInput(e.to_string()))?;
    let Some(mut config) = config else {
        return Ok(None);
    };
    if let Some(timeout) = timeout {
        config.timeout = timeout;
    }
    let client = VlmClient::new(config).map_err(|e| BadInput(e.to_string()))?;
    Ok(Some(Arc::new(client)))
}

/// Lets plugins ask the host's VLM, when one is configured. A bad configuration is only a
/// warning here: most tools never ask.
fn serve_plugins_vlm(url: Option<String>, model: Option<String>) {
    match vlm_client(url, model, None) {
        Ok(Some(client)) => {
            services::set_vlm(client);
        }
        Ok(None) => {}
        Err(e) => eprintln!("warning: plugins get no VLM: {e}"),
    }
}

struct PlanArgs {
    instruction: String,
    frame: PathBuf,
    plan_file: Option<PathBuf>,
    options: Options,
    vlm_timeout: Duration,
    prompts: Option<PathBuf>,
    output: PathBuf,
}

/// The prompt set compiled into the binary, so that it plans from any directory.
fn builtin_prompts() -> Result<Prompts> {
    macro_rules! files {
        ($($name:literal),*) => {
            [$(($name, include_str!(concat!("../assets/prompts/cog-v1/", $name)))),*]
        };
    }
    let files = files!(
        "system.md",
        "single.md",
        "phase1.md",
        "phase2.md",
        "phase3.md",
        "phase4.md",
        "no-cog.md",
        "repair.md",
        "reanswer.md",
        "examples.md"
    );
    Ok(Prompts::from_files("cog-v1", &files)?)
}

/// The live registry as CoG validates against it and shows it to the VLM.
fn catalogue(registry: &Registry) -> Catalogue {
    let tools = registry
        .tools
        .iter()
        .map(|t| CatalogueTool {
            name: t.name().to_string(),
            inputs: t.manifest.inputs.iter().map(|i| i.to_string()).collect(),
            output_kind: t.manifest.output_kind.to_string(),
        })
        .collect();
    Catalogue::new(tools, registry.to_json())
}

fn plan(
    registry: &Registry,
    args: PlanArgs,
    vlm_url: Option<String>,
    vlm_model: Option<String>,
) -> Result<ExitCode> {
    warn_problems(registry);
    let lambda = args.options.latency_weight;
    if !(lambda.is_finite() && lambda >= 0.0) {
        return Err(BadInput(format!(
            "--latency-weight must be a number ≥ 0, not {lambda}"
        ))
        .into());
    }
    let frame = Frame::load(&args.frame).map_err(|e| BadInput(e.to_string()))?;
    let capabilities = Capabilities::frame(frame.width, frame.height, &args.instruction);
    let catalogue = catalogue(registry);
    let engine = trex_constraints::Engine::default();
    let transcript_path = trex_cog::transcript::path_for(&args.output);
    let mut transcript = Transcript::default();
    let write_transcript = |transcript: &Transcript, redact: &dyn Fn(&str) -> String| {
        transcript
            .write(&transcript_path, redact)
            .with_context(|| format!("cannot write {}", transcript_path.display()))
    };

    if let Some(file) = &args.plan_file {
        if vlm_url.is_some() {
            return Err(BadInput("give --vlm or --plan, not both".into()).into());
        }
        let plan = Plan::from_file(file).map_err(|e| BadInput(e.to_string()))?;
        if plan.instruction != args.instruction {
            eprintln!(
                "warning: {} is for \"{}\", not for --instruction",
                file.display(),
                plan.instruction
            );
        }
        let problems =
            trex_cog::check_plan(&plan, &catalogue, &capabilities, &engine, &mut transcript);
        write_transcript(&transcript, &|t| t.to_string())?;
        if !problems.is_empty() {
            let list: Vec<String> = problems.iter().map(|p| format!("  {p}")).collect();
            return Err(BadInput(format!(
                "{}: {} problem(s):\n{}",
                file.display(),
                problems.len(),
                list.join("\n")
            ))
            .into());
        }
        return write_plan(&args.output, &plan, &transcript_path, &transcript);
    }

    let client = vlm_client(vlm_url, vlm_model, Some(args.vlm_timeout))?.ok_or_else(|| {
        BadInput(
            "plan needs --vlm URL --model M (or TREX_VLM_URL and TREX_VLM_MODEL), or --plan FILE"
                .into(),
        )
    })?;
    let prompts = match &args.prompts {
        Some(dir) => Prompts::from_dir(dir).map_err(|e| BadInput(e.to_string()))?,
        None => builtin_prompts()?,
    };
    let png = services::frame_png(&frame).map_err(anyhow::Error::msg)?;
    let task = Task {
        instruction: args.instruction.clone(),
        image: PngImage::from_png_bytes(&png),
        capabilities,
    };
    let cog = Cog {
        vlm: client.as_ref(),
        prompts: &prompts,
        catalogue: &catalogue,
        engine: &engine,
    };
    let result = cog.plan(&task, &args.options, &mut transcript);
    write_transcript(&transcript, &|t| client.redact(t))?;
    let plan =
        result.with_context(|| format!("no plan (transcript: {})", transcript_path.display()))?;
    write_plan(&args.output, &plan, &transcript_path, &transcript)
}

fn write_plan(
    path: &Path,
    plan: &Plan,
    transcript_path: &Path,
    transcript: &Transcript,
) -> Result<ExitCode> {
    let json = serde_json::to_string_pretty(plan)?;
    write_atomically(path, (json + "\n").as_bytes())?;
    println!(
        "{}: {} stage(s), {} VLM call(s) ({}); transcript {}",
        path.display(),
        plan.stages.len(),
        transcript.calls.len(),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_the_message_already_shows_is_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let plan = trex_plan::Plan::from_file(Path::new("/nonexistent/plan.json")).unwrap_err();
        let shown = plan.to_string();
        let error = anyhow::Error::new(plan).context("loading the plan");
        assert_eq!(sentence(&error), format!("loading the plan: {shown}"));
        // A cause that is not in the message is still told.
        let error = anyhow::Error::new(io).context("reading x");
        assert_eq!(sentence(&error), "reading x: no such file");
    }
}

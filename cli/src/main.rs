//! `trex-host`: the command line over the `trex-host` library. One file per command in
//! `commands/`; this file holds the global options and turns errors into one sentence on
//! stderr and an exit status: 0 success, 1 a failed task or check or a runtime failure,
//! 2 bad usage or bad input.

mod commands;
mod context;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

pub use context::{Context, GlobalArgs, UsageError};

#[derive(Parser)]
#[command(
    name = "trex-host",
    version,
    about = "Task-adaptive spatial representations for VLM-driven manipulation"
)]
struct Cli {
    #[command(flatten)]
    global: GlobalArgs,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the registered tools (the paper's registry format with --json).
    Tools(commands::tools::Args),
    /// Run one tool on a frame directory and print its representations in the world frame.
    Extract(commands::extract::Args),
    /// Run the conformance kit on registered tools (by name) or libraries (by path), each in
    /// a child process. With no arguments, on every registry entry.
    Check(commands::check::Args),
    /// Plan a task with the Chain of Grounding (or validate a hand-written plan with --plan)
    /// and write plan.json, with its transcript beside it.
    Plan(commands::plan::Args),
    /// Solve a plan's stages into an end-effector trajectory (trajectory.json) for the UR5e,
    /// avoiding the table and, with --frame, everything the frame's depth sees.
    Solve(commands::solve::Args),
    /// The whole job in the simulator, offline: render the task's scene → extract with the
    /// registered plugins → solve → execute → check. Writes OUT/ (frame, plan, representations,
    /// trajectory, overlay.png, final frame, report.json); exits 0 only if the task succeeded.
    Demo(commands::demo::Args),
    /// The pipeline on a simulated scene or a real frame directory, with a plan file or the
    /// VLM (--vlm).
    Run(commands::run::Args),
    /// Seeded randomised trials of the bundled tasks and a table like the paper's Table 1.
    Bench(commands::bench::Args),
    /// A scene's self-test: `scene check TASK|FILE` (in view; checks fail untouched and pass
    /// at the goal).
    Scene(commands::scene::Args),
    /// Frames out of ROS 2 bags (MCAP): `frames export FILE.mcap -o DIR`.
    Frames(commands::frames::Args),
    /// Write a new plugin crate (a minimal working tool of the given kind, its registry file,
    /// a conformance test and a README) that builds and passes `check` as it is.
    NewPlugin(commands::new_plugin::Args),
    /// The child side of `check` (one plugin, isolated); not for people.
    #[command(name = "__check-one", hide = true)]
    CheckOne(commands::check::ChildArgs),
    /// A worker process serving one isolated plugin (`isolation = "process"`) to its host on
    /// inherited descriptors; not for people.
    #[command(name = "__plugin-worker", hide = true)]
    PluginWorker,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let context = Context::new(cli.global);
    let result = match cli.command {
        Command::Tools(args) => commands::tools::run(&context, args),
        Command::Extract(args) => commands::extract::run(&context, args),
        Command::Check(args) => commands::check::run(&context, args),
        Command::Plan(args) => commands::plan::run(&context, args),
        Command::Solve(args) => commands::solve::run(&context, args),
        Command::Demo(args) => commands::demo::run(&context, args),
        Command::Run(args) => commands::run::run(&context, args),
        Command::Bench(args) => commands::bench::run(&context, args),
        Command::Scene(args) => commands::scene::run(args),
        Command::Frames(args) => commands::frames::run(&context, args),
        Command::NewPlugin(args) => commands::new_plugin::run(args),
        Command::CheckOne(args) => commands::check::run_child(args),
        // A worker has no registry or history of its own: nothing else of main applies.
        Command::PluginWorker => return trex_host::isolation::serve(),
    };
    // Measured calls count whether or not the command went on to succeed.
    let saved = context.save_history();
    match result.and_then(|code| saved.map(|()| code)) {
        Ok(code) => code,
        Err(error) => {
            eprintln!("error: {}", sentence(&error));
            ExitCode::from(exit_code(&error))
        }
    }
}

/// The error and its causes, outermost first, as one line.
fn sentence(error: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for cause in error.chain() {
        // A cause may carry a parser's echo of its input in full; the messages before it
        // repeat only its start (`trex_plan::shorten`), and so does this line.
        let text = trex_plan::shorten(&cause.to_string());
        // Library errors keep their cause as `source()` and also show its text in their own
        // message (and a transparent wrapper repeats it): say it once.
        if parts.last().is_none_or(|last| !last.contains(&text)) {
            parts.push(text);
        }
    }
    parts.join(": ")
}

/// 2 for bad usage or input, 1 for a runtime failure (README, "Exit status").
fn exit_code(error: &anyhow::Error) -> u8 {
    if error.chain().any(|e| e.is::<UsageError>()) {
        return trex_host::ErrorKind::BadInput.exit_code();
    }
    trex_host::error::kind_of(error.as_ref()).exit_code()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_the_message_already_shows_is_not_repeated() {
        let plan =
            trex_plan::Plan::from_file(std::path::Path::new("/nonexistent/plan.json")).unwrap_err();
        let shown = plan.to_string();
        let error = anyhow::Error::new(plan).context("loading the plan");
        assert_eq!(sentence(&error), format!("loading the plan: {shown}"));
        // A cause that is not in the message is still told.
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let error = anyhow::Error::new(io).context("reading x");
        assert_eq!(sentence(&error), "reading x: no such file");
    }
}

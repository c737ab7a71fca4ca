//! `trex-host solve`: a plan and its representations (and optionally the frame, whose depth
//! becomes obstacles) solved into trajectory.json.

use crate::Context;
use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;
use trex_host::solve::{SolveSetup, solve_files};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long = "plan")]
    plan_file: PathBuf,
    /// Representations: `extract --json` output, or an array of such results.
    #[arg(long)]
    reps: PathBuf,
    /// A frame directory, or a ROS 2 bag: FILE.mcap (its first paired frame), FILE.mcap#N or
    /// FILE.mcap@T (seconds after the first).
    #[arg(long)]
    frame: Option<PathBuf>,
    /// Joint positions to start from (radians, comma-separated) [default: the home pose].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = super::finite)]
    start: Option<Vec<f64>>,
    /// Height of the table top in the world frame; `none` for no table.
    #[arg(long, default_value = "0", value_parser = table_height)]
    table_height: TableHeight,
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
}

/// `--table-height`: metres, or `none`.
#[derive(Clone, Copy)]
struct TableHeight(Option<f64>);

fn table_height(text: &str) -> Result<TableHeight, String> {
    match text {
        "none" => Ok(TableHeight(None)),
        _ => super::finite(text)
            .map(|h| TableHeight(Some(h)))
            .map_err(|e| format!("{e} (nor 'none')")),
    }
}

pub fn run(context: &Context, args: Args) -> Result<ExitCode> {
    let setup = SolveSetup {
        start: args.start,
        table_height: args.table_height.0,
        frame_limits: context.frame_limits(),
        bag: context.bag_options(),
        ..SolveSetup::default()
    };
    let (trajectory, self_filter) =
        solve_files(&args.plan_file, &args.reps, args.frame.as_deref(), &setup)?;
    crate::context::tell_self_filter(&self_filter);
    super::write_atomically(&args.output, trajectory.to_json().as_bytes())?;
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
    println!("wrote {}", args.output.display());
    Ok(super::status(trajectory.complete))
}

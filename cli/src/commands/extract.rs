//! `trex-host extract`: one tool on one frame, its representations in the world frame.

use crate::Context;
use crate::context::UsageError;
use anyhow::{Context as _, Result};
use std::path::PathBuf;
use std::process::ExitCode;
use trex_host::{Granularity, ToolResult};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    tool: String,
    /// A frame directory, or a ROS 2 bag: FILE.mcap (its first paired frame), FILE.mcap#N or
    /// FILE.mcap@T (seconds after the first).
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

pub fn run(context: &Context, args: Args) -> Result<ExitCode> {
    let registry = context.registry()?;
    let frame = context.load_frame(&args.frame)?;
    let objects: Vec<&str> = args
        .objects
        .iter()
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
        .collect();
    for object in &objects {
        if let Some(why) = trex_plan::too_long_name(object) {
            let start: String = object.chars().take(40).collect();
            return Err(UsageError(format!("--objects: '{start}…' {why}")).into());
        }
    }
    let result = registry.extract_at(
        &args.tool,
        &frame,
        &objects,
        &args.instruction,
        args.granularity.into(),
    )?;
    let value = match &args.out {
        Some(dir) => result
            .write_files(&frame, dir)
            .context("cannot write the sub-images")?,
        None => result.to_json(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print_text(&result, &value);
    }
    // A partial result is printed, then counts as what a whole not-found is: bad input
    // (an object asked for is not in the scene), exit 2.
    for (object, why) in &result.world.missing {
        eprintln!("{}: not found ({object}): {why}", result.tool);
    }
    Ok(if result.world.missing.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

fn print_text(result: &ToolResult, value: &serde_json::Value) {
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
    for (object, why) in &result.world.missing {
        println!("  {object}: not found: {why}");
    }
    if let Some(crops) = value["crops"].as_array() {
        for crop in crops.iter().filter_map(|c| c["path"].as_str()) {
            println!("  crop written: {crop}");
        }
    }
}

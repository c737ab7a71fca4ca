//! `trex-host frames`: frames out of ROS 2 bags (MCAP), as frame directories.

use crate::Context;
use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;
use trex_bag::Bag;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Write every paired colour + depth frame of a bag as a frame directory: DIR/000000/, …
    /// (topics, base frame and pairing from the global --color-topic, --depth-topic,
    /// --info-topic, --base-frame, --pair-tolerance-ms).
    Export {
        /// The bag (FILE.mcap).
        bag: PathBuf,
        #[arg(short = 'o', long = "out", value_name = "DIR")]
        out: PathBuf,
    },
}

pub fn run(context: &Context, args: Args) -> Result<ExitCode> {
    match args.command {
        Command::Export { bag, out } => {
            let bag = Bag::open(&bag, &context.bag_options(), &context.frame_limits())?;
            let [color, depth, info] = bag.chosen_topics();
            println!(
                "{}: colour {color}, depth {depth}, camera info {info}",
                bag.path().display()
            );
            let written = bag.export(&out)?;
            println!("wrote {} frames to {}:", written.len(), out.display());
            for frame in &written {
                let s = frame.stamps;
                println!(
                    "  {}  stamp {}.{:09} s  (depth {:+.1} ms)",
                    frame.dir.display(),
                    s.color_ns.div_euclid(1_000_000_000),
                    s.color_ns.rem_euclid(1_000_000_000),
                    (s.depth_ns - s.color_ns) as f64 / 1e6
                );
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

//! One module per subcommand: its `Args` and a `run` over library calls.

pub mod bench;
pub mod check;
pub mod demo;
pub mod extract;
pub mod frames;
pub mod new_plugin;
pub mod plan;
pub mod robot;
pub mod run;
pub mod scene;
pub mod solve;
pub mod tools;

use anyhow::{Context as _, Result};
use std::path::Path;
use trex_host::pipeline::RecordingSink;

/// Writes `bytes` to `path` so that a reader never sees half of it.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    trex_host::fsutil::write_atomically(path, bytes)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// What a simulated run leaves to watch: the animation, and a Rerun recording.
#[derive(clap::Args)]
pub struct FilmArgs {
    /// Do not film the run (`OUT/animation.gif`, 10 frames a second of simulated time).
    #[arg(long)]
    no_anim: bool,
    /// Write a Rerun recording of the run (frames, point cloud, representations, plan, the
    /// arm along the executed joints, events, report) to FILE.rrd; open it with `rerun
    /// FILE.rrd`. Needs a host built with `--features rerun`.
    #[arg(long, value_name = "FILE.rrd")]
    rerun: Option<std::path::PathBuf>,
    /// Stream the same recording, as the run goes, to a running Rerun viewer at its gRPC
    /// address, e.g. rerun+http://127.0.0.1:9876/proxy (what `rerun` listens on by default).
    /// Needs a host built with `--features rerun`.
    #[arg(long, value_name = "URL")]
    rerun_connect: Option<String>,
}

impl FilmArgs {
    /// Sets the pipeline's animation and recording.
    pub fn configure(&self, pipeline: &mut trex_host::pipeline::Pipeline<'_>) {
        pipeline.animate = !self.no_anim;
        let file = self.rerun.clone().map(RecordingSink::File);
        let viewer = self.rerun_connect.clone().map(RecordingSink::Connect);
        pipeline.recordings = file.into_iter().chain(viewer).collect();
    }
}

/// How a simulated run executes: the flags `demo`, `run` and `bench` share.
#[derive(clap::Args)]
pub struct LoopArgs {
    /// Perceive once and play the whole trajectory blind (the paper's system; for comparing
    /// with the default closed loop, which looks again at every stage and while moving).
    #[arg(long)]
    open_loop: bool,
    /// Recoveries allowed in the closed loop: a slip or a missed grasp goes back to the stage
    /// that grasps the object.
    #[arg(long, default_value_t = 2)]
    retries: u32,
    /// Disturb each run: one of the scene's [[disturbance]]s, picked by the seed, or else the
    /// carrying stage's target (or, when that is fixed, the object to grasp) moved 5–10 cm
    /// when its stage starts.
    #[arg(long)]
    disturb: bool,
}

impl LoopArgs {
    /// Sets the pipeline's execution mode and disturbances.
    pub fn configure(&self, pipeline: &mut trex_host::pipeline::Pipeline<'_>) {
        use trex_host::closed_loop::LoopOptions;
        use trex_host::pipeline::Execution;
        pipeline.execution = if self.open_loop {
            Execution::OpenLoop
        } else {
            Execution::ClosedLoop(LoopOptions {
                retries: self.retries,
                ..LoopOptions::default()
            })
        };
        pipeline.disturb = self.disturb;
    }
}

/// A number flag's parser: finite numbers only (`nan` or `inf` would silently disable what the
/// number bounds — a table at height NaN is no table at all).
pub fn finite(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(_) => Err(format!("'{text}' is not a finite number")),
        Err(_) => Err(format!("'{text}' is not a number")),
    }
}

/// Exit status 0 when `ok`, else 1 (a failed task or check).
pub fn status(ok: bool) -> std::process::ExitCode {
    if ok {
        std::process::ExitCode::SUCCESS
    } else {
        std::process::ExitCode::from(1)
    }
}

//! The trex host inside another program (a ROS node, a cell controller): load the registry the
//! way `trex-host` does, run one tool on a frame, then a whole task through the pipeline in
//! the simulator, and record the measured times.
//!
//! ```sh
//! cargo build --release --workspace && cargo run --release -p trex-host --example embed
//! ```

use std::error::Error;
use trex_host::pipeline::{Pipeline, render_scene, summary};
use trex_host::registry::{discover, history};
use trex_host::{Registry, tasks};

fn main() -> Result<(), Box<dyn Error>> {
    // --plugins, $TREX_PLUGIN_PATH, ./registry.d, the user's, the installation's.
    let dirs = discover::registry_dirs(None)?;
    let registry = Registry::load(&dirs, &history::default_path())?;
    for problem in &registry.problems {
        eprintln!("skipped {problem}");
    }

    // Perception alone, on a frame of your own (here the simulator's first frame of a task):
    // the result is in the world frame, the call's time goes into the history.
    let task = tasks::load("stack-blocks")?;
    let frame = render_scene(&task.scene, Some(3))?;
    let result = registry.extract("CenterPointExtractor", &frame, &["red block"], "")?;
    println!(
        "{} in {:.1} ms: {}",
        result.tool,
        result.elapsed_s * 1e3,
        result.world.to_json(&result.tool, result.elapsed_s)["objects"]
    );

    // The whole job: perceive, solve, execute in the simulator, judge.
    let plan = task.plan()?;
    let report = Pipeline::new(&registry, None)?.run_scene(&task.scene, Some(3), &plan, None)?;
    println!("{}", summary(&report));

    // Nothing is written behind your back: the measured times are saved when you say so.
    registry.save_history()?;
    Ok(())
}

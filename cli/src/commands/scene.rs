//! `trex-host scene check`: a scene file's self-test, before a run depends on it.

use anyhow::Result;
use std::process::ExitCode;
use trex_host::tasks;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Load a scene (a bundled task or a file), render it, and judge its [[check]]s on the
    /// untouched scene (each must fail there; `unmoved` guards must pass) and on its [[goal]]
    /// state (each must pass). Exits 1 if anything is not as it should be, 2 if it does not
    /// load.
    Check {
        /// A bundled task or a scene file.
        scene: String,
    },
}

pub fn run(args: Args) -> Result<ExitCode> {
    match args.command {
        Command::Check { scene } => {
            let task = tasks::load(&scene)?;
            let audit = trex_sim::audit::audit(&task.scene);
            for finding in &audit.findings {
                println!(
                    "{} {}",
                    if finding.ok { "ok  " } else { "FAIL" },
                    finding.what
                );
            }
            if audit.ok() {
                println!("{}: the scene is sound", task.scene.name);
            } else {
                let problems = audit.problems().count();
                println!("{}: {problems} problem(s)", task.scene.name);
            }
            Ok(super::status(audit.ok()))
        }
    }
}

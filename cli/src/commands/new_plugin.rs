//! `trex-host new-plugin NAME --kind KIND`: a plugin crate that builds and passes `check`.

use crate::context::usage;
use anyhow::Result;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use trex_plugin_api::RepresentationKind;
use trex_scaffold::{ScaffoldError, Spec};

#[derive(clap::Args)]
pub struct Args {
    /// The crate's name (lowercase, digits, '-'); the tool is named after it in CamelCase.
    name: String,
    /// What the tool answers: points, vectors, pose, sub_image, state_machine or order.
    #[arg(long, value_parser = kind)]
    kind: RepresentationKind,
    /// Where the crate directory NAME is created (default: the current directory).
    #[arg(long, value_name = "DIR", default_value = ".")]
    dir: PathBuf,
    /// The trex source checkout whose plugin-api and conformance kit the crate depends on by
    /// path (default: the checkout this trex-host was built from, if it is still there).
    #[arg(long, value_name = "DIR")]
    trex: Option<PathBuf>,
}

fn kind(name: &str) -> Result<RepresentationKind, String> {
    RepresentationKind::parse(name).ok_or_else(|| {
        let kinds: Vec<&str> = RepresentationKind::ALL.iter().map(|k| k.as_str()).collect();
        format!("'{name}' is not a kind; one of {}", kinds.join(", "))
    })
}

pub fn run(args: Args) -> Result<ExitCode> {
    let trex = match args.trex {
        Some(dir) => dir,
        None => built_from()?,
    };
    let trex = std::path::absolute(&trex).unwrap_or(trex);
    let spec = Spec {
        name: args.name.clone(),
        kind: args.kind,
        plugin_api: trex.join("plugin-api"),
        conformance: trex.join("tests"),
        vision: trex.join("plugins/vision"),
    };
    let dir = args.dir.join(&args.name);
    let written = match trex_scaffold::write(&dir, &spec) {
        Ok(written) => written,
        // Only a failed write is the machine's fault; the rest is what was asked.
        Err(e @ ScaffoldError::Write { .. }) => return Err(e.into()),
        Err(e) => return usage(e.to_string()),
    };
    let tool = trex_scaffold::camel_case(&args.name);
    println!("wrote {} ({tool}, output {}):", dir.display(), args.kind);
    for file in &written {
        println!("  {}", file.strip_prefix(&dir).unwrap_or(file).display());
    }
    println!("next:");
    println!("  cd {}", dir.display());
    println!("  cargo test            # the conformance kit, in process and in a child process");
    println!("  cargo build --release");
    println!("  trex-host --plugins registry.d check {tool}");
    Ok(ExitCode::SUCCESS)
}

/// The checkout this binary was compiled from, if it still has the two crates.
fn built_from() -> Result<PathBuf> {
    let cli = Path::new(env!("CARGO_MANIFEST_DIR"));
    match cli.parent() {
        Some(root) if root.join("plugin-api/Cargo.toml").is_file() => Ok(root.to_path_buf()),
        _ => usage(format!(
            "the trex checkout this trex-host was built from ({}) is gone; say where one is \
             with --trex DIR",
            cli.parent().unwrap_or(cli).display()
        )),
    }
}

//! What every command may need: the global options, the registry (loaded on first use, with
//! the VLM if one is configured) and the VLM client.

use anyhow::{Context as _, Result};
use std::cell::OnceCell;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use trex_cog::{VlmClient, VlmConfig};
use trex_host::Registry;
use trex_host::registry::{RegistryOptions, discover, history};
use trex_plugin_api::LogLevel;

/// Options every command takes.
#[derive(clap::Args)]
pub struct GlobalArgs {
    /// Directory of registry files (one <tool>.toml per plugin) [default: $TREX_PLUGIN_PATH,
    /// else ./registry.d, else $XDG_CONFIG_HOME/trex/registry.d, else the installed
    /// PREFIX/share/trex/registry.d].
    #[arg(long, global = true, value_name = "DIR")]
    plugins: Option<PathBuf>,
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
    /// The most pixels a frame's images may have; larger frames are refused from their
    /// headers, before decoding [default: 4096×4096 = 16777216].
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    max_frame_pixels: Option<u64>,
    /// Seconds the VLM requests one tool call makes may take in all [default: 120].
    #[arg(long, global = true, value_name = "SECS", value_parser = clap::value_parser!(u64).range(1..))]
    completion_timeout: Option<u64>,
    /// Run every plugin in a worker process of its own, as if each registry file said
    /// `isolation = "process"`: a plugin that aborts, segfaults or hangs fails its call only.
    #[arg(long, global = true)]
    isolate_all: bool,
    /// Show plugins' debug messages too (by default: info, warnings and errors).
    #[arg(short, long, global = true, conflicts_with = "quiet")]
    verbose: bool,
    /// Show only plugins' warnings and errors.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// How a ROS 2 bag given as a frame (`--frame FILE.mcap`) is read.
    #[command(flatten)]
    bag: BagArgs,
}

/// Where a bag's frames are: topics, the base frame, the pairing tolerance (the library's
/// [`trex_bag::BagOptions`]; its defaults choose topics by message type).
#[derive(clap::Args)]
pub struct BagArgs {
    /// A bag's colour topic (Image or CompressedImage) [default: the one with a colour encoding].
    #[arg(long, global = true, value_name = "TOPIC")]
    color_topic: Option<String>,
    /// A bag's depth topic, aligned to colour [default: the one with a depth encoding].
    #[arg(long, global = true, value_name = "TOPIC")]
    depth_topic: Option<String>,
    /// A bag's CameraInfo topic [default: the only one, else the colour topic's sibling camera_info].
    #[arg(long, global = true, value_name = "TOPIC")]
    info_topic: Option<String>,
    /// The tf frame a bag's camera pose is given in: the robot base, the world [default: base_link].
    #[arg(long, global = true, value_name = "FRAME")]
    base_frame: Option<String>,
    /// How far apart a bag's colour and depth stamps may be to pair, milliseconds [default: 20].
    #[arg(long, global = true, value_name = "MS", value_parser = pair_tolerance)]
    pair_tolerance_ms: Option<f64>,
    /// A bag's JointState topic, the arm's joints for the self filter [default: /joint_states,
    /// else the only JointState topic].
    #[arg(long, global = true, value_name = "TOPIC")]
    joint_topic: Option<String>,
}

fn pair_tolerance(text: &str) -> Result<f64, String> {
    match crate::commands::finite(text)? {
        ms if ms >= 0.0 => Ok(ms),
        ms => Err(format!("{ms} ms is not a tolerance (≥ 0)")),
    }
}

/// Says on stderr what the self filter did to a frame the user gave, if the source recorded
/// the arm's joints: a line when it filtered, a warning when it could not.
pub fn tell_self_filter(filter: &trex_host::frames::SelfFilter) {
    use trex_host::frames::SelfFilter;
    match filter {
        SelfFilter::NoJoints => {}
        SelfFilter::Filtered { .. } => eprintln!("{filter}"),
        SelfFilter::Skipped(_) => eprintln!("warning: {filter}"),
    }
}

/// Bad usage: flags that do not go together, a missing one (exit status 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Shorthand for a usage error.
pub fn usage<T>(message: impl Into<String>) -> Result<T> {
    Err(UsageError(message.into()).into())
}

/// The global options and what is made of them on first use.
pub struct Context {
    args: GlobalArgs,
    registry: OnceCell<Registry>,
}

impl Context {
    /// The context of one invocation; nothing is loaded until a command asks for it.
    pub fn new(args: GlobalArgs) -> Context {
        Context {
            args,
            registry: OnceCell::new(),
        }
    }

    /// The registry, loaded on first use from `--plugins` or the search path, and given the
    /// configured VLM (a bad VLM configuration is only a warning here: most tools never ask).
    /// Skipped registry files are warned about on stderr.
    pub fn registry(&self) -> Result<&Registry> {
        let registry = self.registry_unwarned()?;
        for problem in &registry.problems {
            eprintln!("warning: skipped {problem}");
        }
        Ok(registry)
    }

    /// The registry, for a command that reports skipped files itself (`check`).
    pub fn registry_unwarned(&self) -> Result<&Registry> {
        if let Some(registry) = self.registry.get() {
            return Ok(registry);
        }
        let dirs = discover::registry_dirs(self.args.plugins.as_deref())?;
        let history = self
            .args
            .history
            .clone()
            .unwrap_or_else(history::default_path);
        let options = RegistryOptions::default().isolate_all(self.args.isolate_all);
        let mut registry = Registry::load_with(&dirs, &history, options)?;
        if let Some(secs) = self.args.completion_timeout {
            registry = registry.with_completion_deadline(Duration::from_secs(secs));
        }
        registry = registry.with_min_log(match (self.args.verbose, self.args.quiet) {
            (true, _) => LogLevel::Debug,
            (_, true) => LogLevel::Warn,
            _ => LogLevel::Info,
        });
        if let Some(warning) = &registry.history_warning {
            eprintln!("warning: {warning}");
        }
        match self.vlm(None) {
            Ok(Some(client)) => registry = registry.with_vlm(client),
            Ok(None) => {}
            Err(e) => eprintln!("warning: plugins get no VLM: {e:#}"),
        }
        Ok(self.registry.get_or_init(|| registry))
    }

    /// What a frame directory may hold (`--max-frame-pixels`).
    pub fn frame_limits(&self) -> trex_frame::FrameLimits {
        let mut limits = trex_frame::FrameLimits::default();
        if let Some(n) = self.args.max_frame_pixels {
            limits.max_pixels = n;
        }
        limits
    }

    /// How a bag is read (`--color-topic`, `--depth-topic`, `--info-topic`, `--base-frame`,
    /// `--pair-tolerance-ms`, `--joint-topic`).
    pub fn bag_options(&self) -> trex_bag::BagOptions {
        let bag = &self.args.bag;
        let defaults = trex_bag::BagOptions::default();
        trex_bag::BagOptions {
            color_topic: bag.color_topic.clone(),
            depth_topic: bag.depth_topic.clone(),
            info_topic: bag.info_topic.clone(),
            base_frame: bag.base_frame.clone().unwrap_or(defaults.base_frame),
            pair_tolerance_s: bag
                .pair_tolerance_ms
                .map_or(defaults.pair_tolerance_s, |ms| ms / 1e3),
            joint_topic: bag.joint_topic.clone(),
        }
    }

    /// The frame `--frame` names: a frame directory, or a bag `FILE.mcap` (its first paired
    /// frame), `FILE.mcap#N` or `FILE.mcap@T` ([`trex_bag::load_frame`]).
    ///
    /// A bag that records the arm's joints (JointState) has the arm cut out of the frame's
    /// depth ([`trex_host::frames::load`]); stderr says what the filter did.
    pub fn load_frame(&self, path: &std::path::Path) -> Result<trex_frame::Frame> {
        let loaded = trex_host::frames::load(
            path,
            &self.bag_options(),
            &self.frame_limits(),
            &trex_robot::Robot::ur5e(),
        )?;
        tell_self_filter(&loaded.filter);
        Ok(loaded.frame)
    }

    /// Whether a VLM is configured, by flag or environment.
    pub fn vlm_configured(&self) -> bool {
        self.args.vlm.is_some() || std::env::var_os(trex_cog::client::URL_VAR).is_some()
    }

    /// Whether `--vlm` was given on the command line.
    pub fn vlm_flag(&self) -> bool {
        self.args.vlm.is_some()
    }

    /// The VLM configured by --vlm/--model or the environment, if any; `timeout` overrides
    /// the per-request default.
    pub fn vlm(&self, timeout: Option<Duration>) -> Result<Option<Arc<VlmClient>>> {
        let config = VlmConfig::resolve(self.args.vlm.clone(), self.args.model.clone())?;
        let Some(mut config) = config else {
            return Ok(None);
        };
        if let Some(timeout) = timeout {
            config.timeout = timeout;
        }
        Ok(Some(Arc::new(VlmClient::new(config)?)))
    }

    /// Writes the calls measured by this command to the history file.
    pub fn save_history(&self) -> Result<()> {
        match self.registry.get() {
            Some(registry) => registry
                .save_history()
                .context("cannot save the execution-time history"),
            None => Ok(()),
        }
    }
}

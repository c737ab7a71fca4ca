//! The tool registry: `registry.d/*.toml` → loaded plugins, their manifests, and the measured
//! history of execution times.
//!
//! State is explicit: the VLM that serves plugins' completion requests is handed over with
//! [`Registry::with_vlm`], and measured times reach the history file only when
//! [`Registry::save_history`] is called.

pub mod discover;
pub mod entry;
pub mod granularity;
pub mod history;
pub mod track;

use crate::isolation::WorkerCommand;
use crate::isolation::process::{IsolatedTool, StartError};
use crate::services::CallServices;
use crate::world::WorldExtraction;
pub use entry::{Entry, EntryError, Isolation};
pub use granularity::{Crop, Granularity, GranularityError};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};
use trex_cog::Vlm;
use trex_frame::Frame;
use trex_plugin_api::{
    ErrorKind, Extraction, LogLevel, Manifest, MissingObject, PanicStrategy, PluginError,
    PluginModRef, REGISTRY_DIR_KEY, ToolBox,
    std_types::{RStr, RString},
};

/// A registered tool: its manifest, where it came from, and (once used) the opened instance.
pub struct RegisteredTool {
    /// What the plugin says it is.
    pub manifest: Manifest,
    /// The registry file that registered it.
    pub file: PathBuf,
    /// The library loaded.
    pub library: PathBuf,
    /// The registry file's `[config]` table, as JSON.
    pub config: Value,
    /// The registry file's `[conformance]` options for `check`.
    pub conformance: Option<Value>,
    /// Where the tool runs: in this process, or in a worker process of its own.
    pub isolation: Isolation,
    backend: Backend,
}

/// How a tool's calls are made.
enum Backend {
    /// The library is loaded here; the tool is opened on first use and the result kept.
    InProcess {
        module: PluginModRef,
        opened: OnceLock<Result<ToolBox, PluginError>>,
    },
    /// The library lives in a worker process (which opens the tool on its first call).
    Process(Box<IsolatedTool>),
}

/// How a registry is loaded: options that hold for every registry file.
#[derive(Clone, Debug, Default)]
pub struct RegistryOptions {
    /// Run every tool in a worker process, whatever its file's `isolation` says (the
    /// command line's `--isolate-all`).
    pub isolate_all: bool,
    /// What runs a worker process; `None` is [`WorkerCommand::current_exe`], right for the
    /// `trex-host` binary (see [`crate::isolation::serve`] for a program of your own).
    pub worker: Option<WorkerCommand>,
}

impl RegistryOptions {
    /// Sets [`RegistryOptions::isolate_all`].
    pub fn isolate_all(mut self, isolate_all: bool) -> RegistryOptions {
        self.isolate_all = isolate_all;
        self
    }

    /// Sets [`RegistryOptions::worker`].
    pub fn worker(mut self, command: WorkerCommand) -> RegistryOptions {
        self.worker = Some(command);
        self
    }
}

impl RegisteredTool {
    /// The tool's name, as plans and the CoG use it.
    pub fn name(&self) -> &str {
        &self.manifest.name
    }

    /// The config the plugin is opened with: the registry file's `[config]` and
    /// [`REGISTRY_DIR_KEY`], the file's directory (absolute), against which the plugin
    /// resolves relative paths.
    pub fn plugin_config(&self) -> Value {
        let mut config = self.config.clone();
        let dir = self.file.parent().unwrap_or(Path::new("."));
        let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
        if let Some(map) = config.as_object_mut() {
            map.insert(
                REGISTRY_DIR_KEY.to_string(),
                Value::String(dir.display().to_string()),
            );
        }
        config
    }

    /// One call of the tool on `frame` and its duration, the time the caller waited for the
    /// answer (for an isolated tool, the round trip to its worker). The outer error is the
    /// in-process tool's failure to open, before any call is timed.
    fn call(
        &self,
        frame: &Frame,
        objects: &[&str],
        instruction: &str,
        services: &CallServices<'_>,
    ) -> Result<(Result<Extraction, PluginError>, f64), PluginError> {
        match &self.backend {
            Backend::InProcess { module, opened } => {
                let tool = opened
                    .get_or_init(|| {
                        let config = self.plugin_config().to_string();
                        (module.open())(RStr::from_str(&config))
                            .into_result()
                            .map_err(|e| open_failed(&self.file, e))
                    })
                    .as_ref()
                    .map_err(Clone::clone)?;
                let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from_str(o)).collect();
                let request = frame.request(&names, instruction);
                let handle = services.handle();
                let start = Instant::now();
                let result = tool.extract(&request, &handle).into_result();
                Ok((result, start.elapsed().as_secs_f64()))
            }
            Backend::Process(isolated) => {
                let start = Instant::now();
                let result = isolated.extract(frame, objects, instruction, services);
                Ok((result, start.elapsed().as_secs_f64()))
            }
        }
    }
}

/// A tool's refusal to open, naming the registry file whose `[config]` it was opened with
/// (a plugin that refuses its config names the key in its own message).
pub(crate) fn open_failed(file: &Path, e: PluginError) -> PluginError {
    PluginError {
        message: format!(
            "the tool refused to open with the [config] of {}: {}",
            file.display(),
            e.message
        )
        .into(),
        ..e
    }
}

/// A registry file that could not be used, with the reason. The rest of the registry works.
#[derive(Debug)]
pub struct Problem {
    /// The registry file.
    pub file: PathBuf,
    /// Why it was skipped (its message starts with the file).
    pub error: EntryError,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.error.fmt(f)
    }
}

/// Why the registry could not be loaded or a tool call failed.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// A registry directory cannot be listed.
    #[error("{dir}: cannot read the registry directory: {source}")]
    Dir {
        /// The directory.
        dir: PathBuf,
        /// The I/O failure.
        source: std::io::Error,
    },
    /// No tool of that name is registered.
    #[error("no tool named '{name}' in the registry (registered: {known})")]
    UnknownTool {
        /// The name asked for.
        name: String,
        /// The registered names, comma-separated.
        known: String,
    },
    /// The tool refused the call or failed (its kind says whose fault).
    #[error("{tool}: {error}")]
    Plugin {
        /// The tool.
        tool: String,
        /// Its error.
        error: PluginError,
    },
    /// The tool answered with something the ABI's contract forbids.
    #[error("{tool} returned an unusable result: {}", problems.join("; "))]
    Garbage {
        /// The tool.
        tool: String,
        /// What is wrong with its answer.
        problems: Vec<String>,
    },
    /// The history file could not be read or written.
    #[error(transparent)]
    History(#[from] history::HistoryError),
    /// Fine granularity could not be served.
    #[error(transparent)]
    Granularity(#[from] GranularityError),
}

impl RegistryError {
    /// True when the caller (its frame, objects or config) is at fault, not the tool.
    pub fn is_bad_input(&self) -> bool {
        match self {
            RegistryError::UnknownTool { .. } | RegistryError::Dir { .. } => true,
            RegistryError::Plugin { error, .. } => error.kind != ErrorKind::Internal,
            RegistryError::Granularity(e) => e.is_bad_input(),
            _ => false,
        }
    }
}

/// The loaded tools, their measured times, and the services they are given.
pub struct Registry {
    /// The registry directories, in the order they were read.
    pub dirs: Vec<PathBuf>,
    /// The tools that loaded, in file-name order (directory by directory).
    pub tools: Vec<RegisteredTool>,
    /// The registry files that could not be used.
    pub problems: Vec<Problem>,
    history_path: PathBuf,
    history: Mutex<history::History>,
    /// Samples not yet written to the history file.
    pending: Mutex<Vec<(String, f64)>>,
    /// Warnings from reading the history (e.g. a corrupt file set aside).
    pub history_warning: Option<String>,
    /// Serves plugins' completion requests; without it they are told no VLM is configured.
    vlm: Option<Arc<dyn Vlm>>,
    /// How long one call's completion requests may take in all, from the call's start.
    completion_deadline: Duration,
    /// The least severe plugin log message shown.
    min_log: LogLevel,
    options: RegistryOptions,
}

/// How long the completion requests of one tool call may take in all, by default: a VLM
/// tool asks once or twice, and a server that never answers must not hold a stage for the
/// client's retries (ARCHITECTURE.md, "Registry files").
pub const COMPLETION_DEADLINE: Duration = Duration::from_secs(120);

/// One timed call (or, at fine granularity, one call per object on its crop): the result in
/// the camera frame and in the world frame.
pub struct ToolResult {
    /// The tool called.
    pub tool: String,
    /// The tool's own time (at fine granularity, the sum over its calls on the crops).
    pub elapsed_s: f64,
    /// Its answer as the plugin gave it, in the camera frame.
    pub camera: Extraction,
    /// The answer in the world frame.
    pub world: WorldExtraction,
    /// How it was called.
    pub granularity: Granularity,
    /// Fine granularity's crops, one per object it could crop, in order; empty for coarse.
    pub crops: Vec<Crop>,
}

impl Registry {
    /// Loads every `*.toml` of each of `dirs`, in file-name order; where two files register
    /// the same tool name, the first stands. Bad entries are kept as [`Problem`]s; only an
    /// unreadable directory or history file is an error. [`discover::registry_dirs`] finds the
    /// directories the way the command line does.
    pub fn load<P: AsRef<Path>>(
        dirs: &[P],
        history_path: &Path,
    ) -> Result<Registry, RegistryError> {
        Self::load_with(dirs, history_path, RegistryOptions::default())
    }

    /// [`Registry::load`] with `options` (isolation of every tool, the worker command).
    pub fn load_with<P: AsRef<Path>>(
        dirs: &[P],
        history_path: &Path,
        options: RegistryOptions,
    ) -> Result<Registry, RegistryError> {
        let mut files = Vec::new();
        let mut unreadable = Vec::new();
        for dir in dirs {
            let (found, bad) = toml_files(dir.as_ref())?;
            files.extend(found);
            unreadable.extend(bad);
        }
        let loaded = history::load(history_path)?;
        let mut registry = Registry {
            dirs: dirs.iter().map(|d| d.as_ref().to_path_buf()).collect(),
            tools: Vec::new(),
            problems: Vec::new(),
            history_path: history_path.to_path_buf(),
            history: Mutex::new(loaded.history),
            pending: Mutex::new(Vec::new()),
            history_warning: loaded.warning,
            vlm: None,
            completion_deadline: COMPLETION_DEADLINE,
            min_log: LogLevel::Info,
            options,
        };
        registry.problems.extend(unreadable);
        for file in files {
            match registry.load_entry(&file) {
                Ok(tool) => registry.tools.push(tool),
                Err(error) => registry.problems.push(Problem { file, error }),
            }
        }
        Ok(registry)
    }

    fn load_entry(&self, file: &Path) -> Result<RegisteredTool, EntryError> {
        let entry = Entry::read(file)?;
        let library = entry.resolve_library()?;
        let isolation = if self.options.isolate_all {
            Isolation::Process
        } else {
            entry.isolation
        };
        let (manifest, backend) = match isolation {
            Isolation::None => load_in_process(file, &library)?,
            Isolation::Process => self.start_isolated(&entry, &library)?,
        };
        let problems = manifest.problems();
        if !problems.is_empty() {
            return Err(EntryError::InvalidManifest {
                file: file.to_path_buf(),
                library,
                problems,
            });
        }
        if let Some(other) = self.tools.iter().find(|t| t.manifest.name == manifest.name) {
            return Err(EntryError::Duplicate {
                file: file.to_path_buf(),
                name: manifest.name.to_string(),
                first: other.file.clone(),
            });
        }
        let mut tool = RegisteredTool {
            manifest,
            file: file.to_path_buf(),
            library,
            config: entry.config,
            conformance: entry.conformance,
            isolation,
            backend,
        };
        // The worker opens the tool with the same config an in-process open would get.
        let config = tool.plugin_config().to_string();
        if let Backend::Process(isolated) = &mut tool.backend {
            isolated.set_open(crate::isolation::process::OpenWith {
                config,
                file: file.to_path_buf(),
            });
        }
        Ok(tool)
    }

    /// Starts a worker process for the library and reads the manifest there: the host never
    /// maps an isolated library, so even a crash in `manifest()` only fails this file.
    fn start_isolated(
        &self,
        entry: &Entry,
        library: &Path,
    ) -> Result<(Manifest, Backend), EntryError> {
        let file = || entry.file.clone();
        let command = match &self.options.worker {
            Some(command) => command.clone(),
            None => WorkerCommand::current_exe().map_err(|e| EntryError::Worker {
                file: file(),
                reason: format!("cannot find this executable to run the plugin's worker: {e}"),
            })?,
        };
        let timeout = Duration::from_secs_f64(
            entry
                .call_timeout_s
                .unwrap_or(entry::DEFAULT_CALL_TIMEOUT_S),
        );
        match IsolatedTool::start(library, &command, timeout) {
            Ok((manifest, tool)) => Ok((manifest, Backend::Process(Box::new(tool)))),
            Err(StartError::Manifest(reason)) => Err(EntryError::Manifest {
                file: file(),
                reason,
            }),
            Err(StartError::Refused(reason) | StartError::Worker(reason)) => {
                Err(EntryError::Worker {
                    file: file(),
                    reason,
                })
            }
        }
    }

    /// Plugins' completion requests are served by `vlm` from now on.
    pub fn with_vlm(mut self, vlm: Arc<dyn Vlm>) -> Registry {
        self.vlm = Some(vlm);
        self
    }

    /// One call's completion requests must be answered within `deadline` of the call's
    /// start (default [`COMPLETION_DEADLINE`]).
    pub fn with_completion_deadline(mut self, deadline: Duration) -> Registry {
        self.completion_deadline = deadline;
        self
    }

    /// Plugins' log messages less severe than `level` are dropped (default
    /// [`LogLevel::Info`]: a tool's debug detail is shown only when asked for).
    pub fn with_min_log(mut self, level: LogLevel) -> Registry {
        self.min_log = level;
        self
    }

    /// The VLM plugins are served by, if any.
    pub fn vlm(&self) -> Option<&Arc<dyn Vlm>> {
        self.vlm.as_ref()
    }

    /// The registered tool called `name`.
    pub fn get(&self, name: &str) -> Result<&RegisteredTool, RegistryError> {
        self.tools
            .iter()
            .find(|t| t.name() == name)
            .ok_or_else(|| RegistryError::UnknownTool {
                name: name.to_string(),
                known: self
                    .tools
                    .iter()
                    .map(|t| t.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// The measured mean for `tool`, else its manifest's prior.
    pub fn avg_exec_time_s(&self, tool: &RegisteredTool) -> Option<f64> {
        let history = self.history.lock().unwrap_or_else(|e| e.into_inner());
        history
            .tools
            .get(tool.name())
            .and_then(|s| s.mean_s())
            .or(tool.manifest.exec_time_prior_s.into_option())
    }

    /// How many calls the mean of `tool` is over.
    pub fn measured_calls(&self, tool: &RegisteredTool) -> u64 {
        let history = self.history.lock().unwrap_or_else(|e| e.into_inner());
        history.tools.get(tool.name()).map_or(0, |s| s.calls)
    }

    /// The registry in the paper's format, `{"tool_registry": [...]}`.
    pub fn to_json(&self) -> Value {
        let tools: Vec<Value> = self
            .tools
            .iter()
            .map(|t| {
                let mut entry = json!({
                    "tool_name": t.name(),
                    "output": t.manifest.output_description.as_str(),
                    "output_format": t.manifest.format_json().unwrap_or(Value::Null),
                    "input": t.manifest.inputs.iter().map(RString::as_str).collect::<Vec<_>>(),
                    "implementation_summary": t.manifest.summary.as_str(),
                    "avg_historical_exec_time_s": self.avg_exec_time_s(t),
                });
                // Only where there are some: the paper's entries have no such field.
                if !t.manifest.point_names.is_empty() {
                    let names: Vec<&str> =
                        t.manifest.point_names.iter().map(RString::as_str).collect();
                    entry["point_names"] = json!(names);
                }
                entry
            })
            .collect();
        json!({ "tool_registry": tools })
    }

    /// Runs `name` on `frame`, timed, checked and converted to the world frame. The time is
    /// recorded for calls that did the tool's work (an answer or `not found`); calls refused as
    /// bad input or failed internally say nothing about the tool's cost.
    ///
    /// Partial results: a tool may answer some objects and report the others missing. One
    /// that instead fails a request for several objects as `not found` naming one of them is
    /// asked again without that object (one more call per object it cannot find), so every
    /// tool gives partial results to its callers.
    pub fn extract(
        &self,
        name: &str,
        frame: &Frame,
        objects: &[&str],
        instruction: &str,
    ) -> Result<ToolResult, RegistryError> {
        let registered = self.get(name)?;
        let names_objects = registered
            .manifest
            .input_kinds()
            .into_iter()
            .any(|k| k.names_objects());
        // Each name once: a tool is asked for distinct objects.
        let mut asking: Vec<&str> = Vec::with_capacity(objects.len());
        for object in objects {
            if !asking.contains(object) {
                asking.push(object);
            }
        }
        let mut given_up: Vec<MissingObject> = Vec::new();
        let mut elapsed_s = 0.0;
        let mut camera = loop {
            let (answer, call_s) = self.call_checked(registered, frame, &asking, instruction)?;
            elapsed_s += call_s;
            match answer {
                // A whole request failed on one object: that one is missing; ask for the rest.
                // (Alone, the tool's own error stands as it is.)
                Err(error)
                    if error.kind == ErrorKind::NotFound
                        && names_objects
                        && (asking.len() > 1 || !given_up.is_empty())
                        && error.object().is_some_and(|o| asking.contains(&o)) =>
                {
                    let object = error.object().unwrap_or_default().to_string();
                    asking.retain(|a| *a != object);
                    given_up.push(MissingObject {
                        object: object.as_str().into(),
                        reason: error.message,
                    });
                    if asking.is_empty() {
                        // All of them: `tool_result` says so, with every reason.
                        break Extraction::new();
                    }
                }
                Err(error) => {
                    return Err(RegistryError::Plugin {
                        tool: name.to_string(),
                        error,
                    });
                }
                Ok(camera) => break camera,
            }
        };
        camera.missing.extend(given_up);
        self.tool_result(
            name,
            frame,
            camera,
            elapsed_s,
            (Granularity::Coarse, Vec::new()),
        )
    }

    /// `camera`, the answer of `name` on `frame`, as a [`ToolResult`] — or, when it found
    /// nothing, the `not found` that means.
    pub(crate) fn tool_result(
        &self,
        name: &str,
        frame: &Frame,
        camera: Extraction,
        elapsed_s: f64,
        (granularity, crops): (Granularity, Vec<Crop>),
    ) -> Result<ToolResult, RegistryError> {
        if let Some(error) = nothing_found(name, &camera) {
            return Err(error);
        }
        let world = self.to_world(name, &camera, &frame.world_from_camera);
        Ok(ToolResult {
            tool: name.to_string(),
            elapsed_s,
            camera,
            world,
            granularity,
            crops,
        })
    }

    /// One timed call of `registered` for `objects`: the plugin's answer, checked against its
    /// manifest, or its own error, and the call's seconds. The outer error is a failure of the
    /// call itself (a dead worker) or an unusable answer.
    fn call_checked(
        &self,
        registered: &RegisteredTool,
        frame: &Frame,
        objects: &[&str],
        instruction: &str,
    ) -> Result<(Result<Extraction, PluginError>, f64), RegistryError> {
        let name = registered.name();
        let services = CallServices::new(name, frame, self.vlm.clone())
            .with_deadline(Instant::now() + self.completion_deadline)
            .with_min_log(self.min_log);
        let (result, elapsed_s) = registered
            .call(frame, objects, instruction, &services)
            .map_err(|error| RegistryError::Plugin {
                tool: name.to_string(),
                error,
            })?;
        if result
            .as_ref()
            .map_or_else(|e| e.kind == ErrorKind::NotFound, |_| true)
        {
            self.note_sample(name, elapsed_s);
        }
        let Ok(camera) = result else {
            return Ok((result, elapsed_s));
        };
        let names_objects = registered
            .manifest
            .input_kinds()
            .into_iter()
            .any(|k| k.names_objects());
        let asked: &[&str] = if names_objects { objects } else { &[] };
        let problems = registered.manifest.answer_problems(&camera, asked);
        if !problems.is_empty() {
            return Err(RegistryError::Garbage {
                tool: name.to_string(),
                problems,
            });
        }
        Ok((Ok(camera), elapsed_s))
    }

    /// `camera`, an answer of the tool `name`, in the world frame (with the tool's point
    /// names).
    pub(crate) fn to_world(
        &self,
        name: &str,
        camera: &Extraction,
        world_from_camera: &trex_geometry::Isometry3<f64>,
    ) -> WorldExtraction {
        let names = self
            .get(name)
            .map(|t| t.manifest.point_names.as_slice())
            .unwrap_or_default();
        WorldExtraction::from_camera(camera, names, world_from_camera)
    }

    fn note_sample(&self, tool: &str, seconds: f64) {
        let mut history = self.history.lock().unwrap_or_else(|e| e.into_inner());
        history
            .tools
            .entry(tool.to_string())
            .or_default()
            .add(seconds);
        self.pending
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push((tool.to_string(), seconds));
    }

    /// Writes the samples taken since the last save to the history file (merged with what
    /// other processes wrote meanwhile). Nothing else writes it: call this when the calls
    /// you made should count (the command line does after every command).
    pub fn save_history(&self) -> Result<(), RegistryError> {
        let samples = std::mem::take(&mut *self.pending.lock().unwrap_or_else(|e| e.into_inner()));
        if samples.is_empty() {
            return Ok(());
        }
        let merged = history::record(&self.history_path, &samples)?;
        *self.history.lock().unwrap_or_else(|e| e.into_inner()) = merged.history;
        Ok(())
    }

    /// The history file this registry reads and writes.
    pub fn history_path(&self) -> &Path {
        &self.history_path
    }

    /// Calls measured since the last [`Registry::save_history`].
    pub fn unsaved_samples(&self) -> usize {
        self.pending.lock().unwrap_or_else(|e| e.into_inner()).len()
    }
}

/// An answer that found none of the objects, as the `not found` error it means (a tool may
/// say so either way; callers see one): the first object's, with every object's reason.
fn nothing_found(tool: &str, answer: &Extraction) -> Option<RegistryError> {
    if !answer.objects.is_empty() {
        return None;
    }
    let first = answer.missing.first()?;
    let reasons: Vec<String> = answer
        .missing
        .iter()
        .skip(1)
        .map(|m| format!("{}: {}", m.object, m.reason))
        .collect();
    let message = if reasons.is_empty() {
        first.reason.to_string()
    } else {
        format!("{} (also not found: {})", first.reason, reasons.join("; "))
    };
    Some(RegistryError::Plugin {
        tool: tool.to_string(),
        error: PluginError::not_found(&first.object, message),
    })
}

/// Loads the library into this process and reads its manifest.
fn load_in_process(file: &Path, library: &Path) -> Result<(Manifest, Backend), EntryError> {
    let module = trex_plugin_api::load(library).map_err(|source| EntryError::Load {
        file: file.to_path_buf(),
        source,
    })?;
    // Checked before calling into the library at all: in an abort build even manifest()'s
    // panic would end the host. (load() ran none of the plugin's code.)
    if trex_plugin_api::panic_strategy(library) == Some(PanicStrategy::Abort) {
        return Err(EntryError::AbortBuild {
            file: file.to_path_buf(),
            library: library.to_path_buf(),
        });
    }
    let manifest = (module.manifest())()
        .into_result()
        .map_err(|reason| EntryError::Manifest {
            file: file.to_path_buf(),
            reason,
        })?;
    let backend = Backend::InProcess {
        module,
        opened: OnceLock::new(),
    };
    Ok((manifest, backend))
}

/// The `*.toml` regular files of `dir`, sorted, and a problem for each `*.toml` that is not
/// one (a dangling link, a symlink loop, a FIFO — reading a FIFO would block).
fn toml_files(dir: &Path) -> Result<(Vec<PathBuf>, Vec<Problem>), RegistryError> {
    let read = std::fs::read_dir(dir).map_err(|source| RegistryError::Dir {
        dir: dir.to_path_buf(),
        source,
    })?;
    let mut paths: Vec<PathBuf> = read
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    let (mut files, mut problems) = (Vec::new(), Vec::new());
    for file in paths {
        match std::fs::metadata(&file) {
            Ok(m) if m.is_file() => files.push(file),
            Ok(m) if m.is_dir() => {}
            Ok(_) => problems.push(Problem {
                error: EntryError::Invalid {
                    file: file.clone(),
                    reason: "not a regular file".into(),
                },
                file,
            }),
            Err(source) => problems.push(Problem {
                error: EntryError::Read {
                    file: file.clone(),
                    source,
                },
                file,
            }),
        }
    }
    Ok((files, problems))
}

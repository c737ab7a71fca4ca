//! The host's side: starting a worker process for one plugin, talking to it, and turning its
//! death or silence into an error for the call.

use super::protocol::{self, Call, FromWorker, MEMORY_FD, SOCKET_FD, ToWorker};
use super::shm::SharedMemory;
use super::wire::{Bits, WireError, bits_of};
use super::worker::PARENT_VAR;
use std::ffi::OsString;
use std::io;
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::net::UnixStream;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use trex_frame::Frame;
use trex_plugin_api::{Extraction, HostServices, LogLevel, Manifest, PluginError, std_types::RStr};

/// The hidden command of the `trex-host` binary that runs [`super::serve`].
pub const WORKER_COMMAND: &str = "__plugin-worker";

/// How long a worker that closed its socket gets to finish dying before it is killed.
const DEATH_GRACE: Duration = Duration::from_secs(2);

/// The program (and arguments, and extra environment) that runs [`super::serve`]. By default
/// the running executable with [`WORKER_COMMAND`], which is right for `trex-host`; a program
/// that embeds the host either handles that argument by calling [`super::serve`] or names a
/// worker executable of its own here.
#[derive(Clone, Debug, PartialEq)]
pub struct WorkerCommand {
    program: PathBuf,
    args: Vec<OsString>,
    env: Vec<(OsString, OsString)>,
}

impl WorkerCommand {
    /// Runs `program` with no arguments.
    pub fn new(program: impl Into<PathBuf>) -> WorkerCommand {
        WorkerCommand {
            program: program.into(),
            args: Vec::new(),
            env: Vec::new(),
        }
    }

    /// The running executable with [`WORKER_COMMAND`].
    pub fn current_exe() -> io::Result<WorkerCommand> {
        Ok(WorkerCommand::new(std::env::current_exe()?).arg(WORKER_COMMAND))
    }

    /// Adds an argument.
    pub fn arg(mut self, arg: impl Into<OsString>) -> WorkerCommand {
        self.args.push(arg.into());
        self
    }

    /// Sets an environment variable for the worker (on top of the host's environment).
    pub fn env(mut self, key: impl Into<OsString>, value: impl Into<OsString>) -> WorkerCommand {
        self.env.push((key.into(), value.into()));
        self
    }

    /// The program run.
    pub fn program(&self) -> &Path {
        &self.program
    }
}

/// Why a worker is unusable: it died, hung, or spoke nonsense. It has been killed and reaped
/// by the time this is seen; the text says what happened, for the tool's error.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerFailure(pub String);

/// One running worker process.
pub struct Worker {
    child: Child,
    socket: UnixStream,
    memory: SharedMemory,
    /// The tool's `open` result in this worker, once asked.
    opened: Option<Result<(), PluginError>>,
}

impl Worker {
    /// Starts a worker with its socket and frame memory on the agreed descriptors.
    pub fn spawn(command: &WorkerCommand) -> Result<Worker, WorkerFailure> {
        let cannot = |what: &str, e: io::Error| {
            WorkerFailure(format!(
                "cannot start the plugin's worker process ({what}): {e}"
            ))
        };
        let (host_end, worker_end) = UnixStream::pair().map_err(|e| cannot("socketpair", e))?;
        let memory = SharedMemory::create().map_err(|e| cannot("memfd", e))?;
        let socket_fd = worker_end.as_raw_fd();
        let memory_fd = memory.fd().as_raw_fd();
        let mut process = Command::new(&command.program);
        process
            .args(&command.args)
            .envs(command.env.iter().map(|(k, v)| (k, v)))
            .env(PARENT_VAR, std::process::id().to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        // SAFETY: the closure only calls async-signal-safe functions (fcntl, dup2).
        unsafe {
            process.pre_exec(move || place_descriptors(socket_fd, memory_fd));
        }
        let child = process
            .spawn()
            .map_err(|e| cannot(&command.program.display().to_string(), e))?;
        // The worker has its own copy; ours would keep the socket open after it dies.
        drop(worker_end);
        Ok(Worker {
            child,
            socket: host_end,
            memory,
            opened: None,
        })
    }

    /// Has the worker load `library`: its manifest, or the plugin's error from `manifest()`
    /// (outer error: the worker failed, or the loader refused the library — its message).
    pub fn load(
        &mut self,
        library: &Path,
        timeout: Duration,
    ) -> Result<Result<Manifest, PluginError>, LoadFailure> {
        let deadline = Deadline::new(timeout);
        let load = ToWorker::Load {
            library: library.to_path_buf(),
        };
        match self.ask(
            &load,
            &deadline,
            "while loading the library and reading its manifest",
        ) {
            Ok(FromWorker::Loaded(manifest)) => {
                Ok(manifest.map(Manifest::from).map_err(PluginError::from))
            }
            Ok(FromWorker::LoadFailed(reason)) => Err(LoadFailure::Refused(reason)),
            Ok(other) => Err(LoadFailure::Worker(self.garbled(&other))),
            Err(failure) => Err(LoadFailure::Worker(failure)),
        }
    }

    /// Opens the tool as `with` says in this worker, once; later calls see the same result.
    fn ensure_open(
        &mut self,
        with: &OpenWith,
        deadline: &Deadline,
    ) -> Result<Result<(), PluginError>, WorkerFailure> {
        if let Some(opened) = &self.opened {
            return Ok(opened.clone());
        }
        let open = ToWorker::Open {
            config: with.config.clone(),
        };
        let opened = match self.ask(&open, deadline, "while opening the tool")? {
            FromWorker::Opened(result) => result
                .map_err(PluginError::from)
                .map_err(|e| crate::registry::open_failed(&with.file, e)),
            other => return Err(self.garbled(&other)),
        };
        self.opened = Some(opened.clone());
        Ok(opened)
    }

    /// Runs one call on `frame`; the plugin's `complete` and `log` requests are served by
    /// `services` meanwhile. The outer error means the worker is dead (killed and reaped).
    pub fn call(
        &mut self,
        open: &OpenWith,
        frame: &Frame,
        objects: &[&str],
        instruction: &str,
        services: &dyn HostServices,
        timeout: Duration,
    ) -> Result<Result<Extraction, PluginError>, WorkerFailure> {
        let mut deadline = Deadline::new(timeout);
        if let Err(e) = self.ensure_open(open, &deadline)? {
            return Ok(Err(e));
        }
        let call = self.place_frame(frame, objects, instruction)?;
        self.send(&ToWorker::Call(Box::new(call)), "during the call")?;
        loop {
            match self.receive(&deadline, "during the call")? {
                FromWorker::Answer(answer) => {
                    return Ok(match answer {
                        Ok(wire) => Extraction::try_from(wire).map_err(PluginError::internal),
                        Err(e) => Err(PluginError::from(e)),
                    });
                }
                FromWorker::Complete(request) => {
                    // The model's time is the host's, not the plugin's: it does not count
                    // against the call's timeout.
                    let started = Instant::now();
                    let answer = services
                        .complete(RStr::from_str(&request))
                        .into_result()
                        .map(String::from)
                        .map_err(|e| WireError::from(&e));
                    deadline.extend(started.elapsed());
                    self.send(&ToWorker::Completed(answer), "during the call")?;
                }
                FromWorker::Log { level, message } => {
                    services.log(log_level(&level), RStr::from_str(&message));
                }
                other => return Err(self.garbled(&other)),
            }
        }
    }

    /// Copies the frame's pixels into the shared memory and describes the call.
    fn place_frame(
        &mut self,
        frame: &Frame,
        objects: &[&str],
        instruction: &str,
    ) -> Result<Call, WorkerFailure> {
        let rgb_len = frame.rgb.len();
        let depth_offset = rgb_len.next_multiple_of(std::mem::align_of::<f32>());
        let depth_bytes = frame.depth.len() * std::mem::size_of::<f32>();
        let needed = depth_offset + depth_bytes;
        if let Err(e) = self.memory.grow_to(needed) {
            let failure = WorkerFailure(format!("cannot grow the frame memory: {e}"));
            return Err(self.fail(failure));
        }
        // SAFETY: the f32s' own bytes, for as long as `frame` is borrowed; u8 has no alignment
        // or validity requirement. One memcpy instead of a conversion per value.
        let depth =
            unsafe { std::slice::from_raw_parts(frame.depth.as_ptr().cast::<u8>(), depth_bytes) };
        let memory = self.memory.bytes_mut();
        memory[..rgb_len].copy_from_slice(&frame.rgb);
        memory[depth_offset..needed].copy_from_slice(depth);
        let k = frame.intrinsics;
        Ok(Call {
            width: frame.width,
            height: frame.height,
            intrinsics: bits_of([k.fx, k.fy, k.cx, k.cy]),
            world_from_camera: trex_geometry::row_major(&frame.world_from_camera).map(Bits::from),
            objects: objects.iter().map(|o| o.to_string()).collect(),
            instruction: instruction.to_string(),
            rgb_len,
            depth_offset,
            depth_len: frame.depth.len(),
            memory_len: self.memory.len(),
        })
    }

    /// Sends `message` and reads the one answer.
    fn ask(
        &mut self,
        message: &ToWorker,
        deadline: &Deadline,
        during: &str,
    ) -> Result<FromWorker, WorkerFailure> {
        self.send(message, during)?;
        self.receive(deadline, during)
    }

    fn send(&mut self, message: &ToWorker, during: &str) -> Result<(), WorkerFailure> {
        match protocol::send(&self.socket, message) {
            Ok(()) => Ok(()),
            Err(_) => Err(self.died(during)),
        }
    }

    /// The next message, or the failure: the worker died, or did not answer by `deadline`.
    fn receive(&mut self, deadline: &Deadline, during: &str) -> Result<FromWorker, WorkerFailure> {
        let wait = deadline.remaining();
        if wait.is_zero() {
            return Err(self.timed_out(deadline, during));
        }
        if self.socket.set_read_timeout(Some(wait)).is_err() {
            return Err(self.died(during));
        }
        match protocol::receive(&self.socket) {
            Ok(message) => Ok(message),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                Err(self.timed_out(deadline, during))
            }
            Err(e) if e.kind() == io::ErrorKind::InvalidData => Err(self.fail(WorkerFailure(
                format!("the plugin's worker process sent an unreadable message {during}: {e}"),
            ))),
            Err(_) => Err(self.died(during)),
        }
    }

    /// The worker closed its socket: it is dying or dead. Says how it ended.
    fn died(&mut self, during: &str) -> WorkerFailure {
        let status = self.reap_within(DEATH_GRACE);
        let how = match status {
            Some(status) => ending(status),
            None => "closed its socket and was killed".to_string(),
        };
        WorkerFailure(format!("the plugin's worker process {how} {during}"))
    }

    fn timed_out(&mut self, deadline: &Deadline, during: &str) -> WorkerFailure {
        self.kill();
        WorkerFailure(format!(
            "the plugin's worker process did not answer within {} s (call_timeout_s) {during} \
             and was killed",
            deadline.timeout.as_secs_f64()
        ))
    }

    fn garbled(&mut self, message: &FromWorker) -> WorkerFailure {
        let what = match message {
            FromWorker::Refused(why) => format!("refused the request: {why}"),
            other => format!("answered out of turn: {other:?}"),
        };
        self.fail(WorkerFailure(format!("the plugin's worker process {what}")))
    }

    /// Kills the worker (it is unusable) and passes `failure` on.
    fn fail(&mut self, failure: WorkerFailure) -> WorkerFailure {
        self.kill();
        failure
    }

    /// Waits up to `grace` for the worker to exit; kills it if it has not. `None` when it had
    /// to be killed.
    fn reap_within(&mut self, grace: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + grace;
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => return Some(status),
                Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(2)),
                _ => {
                    self.kill();
                    return None;
                }
            }
        }
    }

    /// Kills and reaps the worker (no zombie is left).
    fn kill(&mut self) {
        // Either fails only when it has already been reaped.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Why a library could not be loaded in its worker.
#[derive(Debug, Clone, PartialEq)]
pub enum LoadFailure {
    /// The plugin loader refused it (its message: not a plugin, incompatible ABI, …).
    Refused(String),
    /// The worker died or hung.
    Worker(WorkerFailure),
}

/// How a process ended, in words: "was killed by SIGSEGV (segmentation fault)".
fn ending(status: ExitStatus) -> String {
    match (status.signal(), status.code()) {
        (Some(signal), _) => format!("was killed by {}", signal_name(signal)),
        (None, Some(code)) => format!("exited with status {code}"),
        (None, None) => format!("ended ({status})"),
    }
}

/// A signal's name and, for the ones a crash raises, what it means.
pub fn signal_name(signal: i32) -> String {
    let name = match signal {
        libc::SIGABRT => "SIGABRT (abort)",
        libc::SIGSEGV => "SIGSEGV (segmentation fault)",
        libc::SIGBUS => "SIGBUS (bus error)",
        libc::SIGILL => "SIGILL (illegal instruction)",
        libc::SIGFPE => "SIGFPE (arithmetic exception)",
        libc::SIGTRAP => "SIGTRAP (trap)",
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGHUP => "SIGHUP",
        libc::SIGPIPE => "SIGPIPE",
        other => return format!("signal {other}"),
    };
    name.to_string()
}

fn log_level(name: &str) -> LogLevel {
    match name {
        "debug" => LogLevel::Debug,
        "warn" => LogLevel::Warn,
        "error" => LogLevel::Error,
        _ => LogLevel::Info,
    }
}

/// Puts the socket at [`SOCKET_FD`] and the memory at [`MEMORY_FD`] in the child, open across
/// `exec`. Runs between fork and exec. Each is first copied above both targets, so that one
/// placed first cannot overwrite the other where it happens to sit (the socket at 4, say).
fn place_descriptors(socket: RawFd, memory: RawFd) -> io::Result<()> {
    const ABOVE_TARGETS: RawFd = 10;
    // SAFETY: plain descriptor calls on descriptors this process owns; the copies are
    // close-on-exec, the targets (made by dup2) are not.
    unsafe {
        let socket = libc::fcntl(socket, libc::F_DUPFD_CLOEXEC, ABOVE_TARGETS);
        let memory = libc::fcntl(memory, libc::F_DUPFD_CLOEXEC, ABOVE_TARGETS);
        if socket < 0
            || memory < 0
            || libc::dup2(socket, SOCKET_FD) < 0
            || libc::dup2(memory, MEMORY_FD) < 0
        {
            return Err(io::Error::last_os_error());
        }
    }
    Ok(())
}

/// When a call must have been answered by.
struct Deadline {
    timeout: Duration,
    until: Instant,
}

impl Deadline {
    fn new(timeout: Duration) -> Deadline {
        Deadline {
            timeout,
            until: Instant::now() + timeout,
        }
    }

    fn remaining(&self) -> Duration {
        self.until.saturating_duration_since(Instant::now())
    }

    fn extend(&mut self, by: Duration) {
        self.until += by;
    }
}

/// What a worker opens its tool with: the config JSON, and the registry file it comes from
/// (named when the tool refuses it).
#[derive(Clone, Debug, Default)]
pub struct OpenWith {
    /// The config JSON.
    pub config: String,
    /// The registry file.
    pub file: PathBuf,
}

/// A tool that runs in a worker process: the worker (started at load for the manifest, and
/// again after it dies), one call at a time.
pub struct IsolatedTool {
    name: String,
    library: PathBuf,
    open: OpenWith,
    command: WorkerCommand,
    timeout: Duration,
    worker: Mutex<Option<Worker>>,
}

impl IsolatedTool {
    /// Starts a worker for `library` and reads its manifest. The worker is kept for the calls.
    pub fn start(
        library: &Path,
        command: &WorkerCommand,
        timeout: Duration,
    ) -> Result<(Manifest, IsolatedTool), StartError> {
        let mut worker = Worker::spawn(command).map_err(|f| StartError::Worker(f.0))?;
        let manifest = match worker.load(library, timeout) {
            Ok(Ok(manifest)) => manifest,
            Ok(Err(plugin)) => return Err(StartError::Manifest(plugin)),
            Err(LoadFailure::Refused(reason)) => return Err(StartError::Refused(reason)),
            Err(LoadFailure::Worker(f)) => return Err(StartError::Worker(f.0)),
        };
        let tool = IsolatedTool {
            name: manifest.name.to_string(),
            library: library.to_path_buf(),
            open: OpenWith::default(),
            command: command.clone(),
            timeout,
            worker: Mutex::new(Some(worker)),
        };
        Ok((manifest, tool))
    }

    /// What the tool is opened with in each worker.
    pub fn set_open(&mut self, open: OpenWith) {
        self.open = open;
    }

    /// Runs one call in the worker, starting a new worker first if the last one died. A dead
    /// or silent worker is an `internal` error naming how it ended.
    pub fn extract(
        &self,
        frame: &Frame,
        objects: &[&str],
        instruction: &str,
        services: &dyn HostServices,
    ) -> Result<Extraction, PluginError> {
        let mut slot = self.worker.lock().unwrap_or_else(|e| e.into_inner());
        let mut worker = match slot.take() {
            Some(worker) => worker,
            None => self.restart().map_err(|f| PluginError::internal(f.0))?,
        };
        match worker.call(
            &self.open,
            frame,
            objects,
            instruction,
            services,
            self.timeout,
        ) {
            Ok(answer) => {
                *slot = Some(worker);
                answer
            }
            // The worker has been killed and reaped; the slot stays empty until the next call.
            Err(failure) => Err(PluginError::internal(format!(
                "{}; the next call starts a new worker",
                failure.0
            ))),
        }
    }

    /// A fresh worker with the library loaded (the manifest read again, and checked to be
    /// the same tool's).
    fn restart(&self) -> Result<Worker, WorkerFailure> {
        let mut worker = Worker::spawn(&self.command)?;
        match worker.load(&self.library, self.timeout) {
            Ok(Ok(manifest)) if manifest.name == self.name.as_str() => Ok(worker),
            Ok(Ok(manifest)) => Err(WorkerFailure(format!(
                "the restarted worker's library is now the tool '{}'",
                manifest.name
            ))),
            Ok(Err(e)) => Err(WorkerFailure(format!(
                "the restarted worker's manifest() failed: {e}"
            ))),
            Err(LoadFailure::Refused(reason)) => Err(WorkerFailure(format!(
                "the restarted worker cannot load the library: {reason}"
            ))),
            Err(LoadFailure::Worker(failure)) => Err(failure),
        }
    }
}

/// Why an isolated tool did not start.
#[derive(Debug)]
pub enum StartError {
    /// The worker could not be started, died or hung while loading (how, in words).
    Worker(String),
    /// The loader refused the library (its message).
    Refused(String),
    /// The plugin's `manifest()` returned an error.
    Manifest(PluginError),
}

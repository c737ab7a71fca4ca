//! The worker process's side: load one plugin library, answer its manifest, open the tool and
//! serve calls until the host closes the socket.

use super::protocol::{self, Call, FromWorker, MEMORY_FD, SOCKET_FD, ToWorker};
use super::shm::SharedMemory;
use super::wire::{WireError, WireExtraction, WireManifest, f64s_of};
use std::io;
use std::os::fd::{FromRawFd, OwnedFd};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Duration;
use trex_plugin_api::{
    HostServices, HostServices_TO, Intrinsics, LogLevel, PluginError, PluginModRef, Request,
    ToolBox,
    std_types::{ROption, RResult, RStr, RString},
};

/// The environment variable through which the host tells the worker its process id, so that
/// the worker notices being orphaned even while a plugin call hangs.
pub const PARENT_VAR: &str = "TREX_PLUGIN_WORKER_PARENT";

/// How often the worker checks that its host is alive.
const ORPHAN_POLL: Duration = Duration::from_millis(250);

/// Runs the worker loop on the descriptors the host set up ([`SOCKET_FD`], [`MEMORY_FD`]).
/// A program that embeds the host and isolates plugins calls this when started as its
/// worker (the `trex-host` binary does for its hidden `__plugin-worker` command).
pub fn serve() -> ExitCode {
    let Some((socket, memory)) = inherited_descriptors() else {
        eprintln!(
            "this is the trex plugin worker; the host starts it with its socket on fd \
             {SOCKET_FD} and its frame memory on fd {MEMORY_FD}"
        );
        return ExitCode::from(2);
    };
    // A plugin may print to stdout; the protocol is on its own socket, and the host's
    // stdout (a command's JSON answer) must not receive the plugin's chatter either.
    // SAFETY: dup2 on the standard descriptors; failure leaves stdout as it was.
    unsafe { libc::dup2(2, 1) };
    watch_parent();
    let mut worker = Worker {
        socket,
        memory,
        module: None,
        tool: None,
    };
    match worker.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("trex plugin worker: {e}");
            ExitCode::from(1)
        }
    }
}

/// The socket and memfd at their agreed numbers, if both are open.
fn inherited_descriptors() -> Option<(UnixStream, SharedMemory)> {
    let open = |fd| {
        // SAFETY: F_GETFD only reads the descriptor's flags.
        unsafe { libc::fcntl(fd, libc::F_GETFD) >= 0 }
    };
    if !open(SOCKET_FD) || !open(MEMORY_FD) {
        return None;
    }
    // SAFETY: the host passed these descriptors for this process's exclusive use.
    let (socket, memory) = unsafe {
        (
            OwnedFd::from_raw_fd(SOCKET_FD),
            OwnedFd::from_raw_fd(MEMORY_FD),
        )
    };
    Some((UnixStream::from(socket), SharedMemory::inherited(memory)))
}

/// Exits when the host is gone, checked on a thread of its own: a plugin call that never
/// returns must not leave the worker running forever. (`PR_SET_PDEATHSIG` would fire when the
/// host's *thread* that spawned the worker ends, which is not the host's end.)
fn watch_parent() {
    let parent: Option<i32> = std::env::var(PARENT_VAR).ok().and_then(|p| p.parse().ok());
    let Some(parent) = parent else {
        return;
    };
    std::thread::spawn(move || {
        loop {
            // SAFETY: getppid has no preconditions.
            if unsafe { libc::getppid() } != parent {
                // Not `exit`: the plugin's threads and destructors may be in any state.
                // SAFETY: ends the process at once.
                unsafe { libc::_exit(3) };
            }
            std::thread::sleep(ORPHAN_POLL);
        }
    });
}

struct Worker {
    socket: UnixStream,
    memory: SharedMemory,
    module: Option<PluginModRef>,
    tool: Option<ToolBox>,
}

impl Worker {
    /// Serves messages until the host closes the socket.
    fn run(&mut self) -> io::Result<()> {
        loop {
            let message = match protocol::receive::<ToWorker>(&self.socket) {
                Ok(message) => message,
                Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => return Ok(()),
                Err(e) => return Err(e),
            };
            let answer = match message {
                ToWorker::Load { library } => self.load(&library),
                ToWorker::Open { config } => self.open(&config),
                ToWorker::Call(call) => self.call(&call),
                ToWorker::Completed(_) => {
                    FromWorker::Refused("a completion answer outside a completion".into())
                }
            };
            protocol::send(&self.socket, &answer)?;
        }
    }

    fn load(&mut self, library: &Path) -> FromWorker {
        let module = match trex_plugin_api::load(library) {
            Ok(module) => module,
            Err(e) => return FromWorker::LoadFailed(e.to_string()),
        };
        self.module = Some(module);
        let manifest = (module.manifest())().into_result();
        FromWorker::Loaded(
            manifest
                .as_ref()
                .map(WireManifest::from)
                .map_err(WireError::from),
        )
    }

    fn open(&mut self, config: &str) -> FromWorker {
        let Some(module) = self.module else {
            return FromWorker::Refused("open before load".into());
        };
        let opened = (module.open())(RStr::from_str(config)).into_result();
        FromWorker::Opened(match opened {
            Ok(tool) => {
                self.tool = Some(tool);
                Ok(())
            }
            Err(e) => Err(WireError::from(&e)),
        })
    }

    fn call(&mut self, call: &Call) -> FromWorker {
        if let Err(e) = self.memory.map_at_least(call.memory_len) {
            return FromWorker::Refused(format!("cannot map the frame memory: {e}"));
        }
        let Some(tool) = &self.tool else {
            return FromWorker::Refused("call before open".into());
        };
        let rgb = self.memory.bytes().get(..call.rgb_len);
        let depth = self.memory.f32s(call.depth_offset, call.depth_len);
        let (Some(rgb), Some(depth)) = (rgb, depth) else {
            return FromWorker::Refused("the frame lies outside the frame memory".into());
        };
        let objects: Vec<RStr<'_>> = call.objects.iter().map(|o| RStr::from_str(o)).collect();
        let [fx, fy, cx, cy] = f64s_of(call.intrinsics);
        let request = Request {
            width: call.width,
            height: call.height,
            rgb: rgb.into(),
            depth: depth.into(),
            intrinsics: Intrinsics { fx, fy, cx, cy },
            world_from_camera: f64s_of(call.world_from_camera),
            roi: ROption::RNone,
            objects: objects.as_slice().into(),
            instruction: RStr::from_str(&call.instruction),
        };
        let relay = Relay {
            socket: Mutex::new(&self.socket),
        };
        let handle =
            HostServices_TO::from_ptr(&relay, trex_plugin_api::__abi::sabi_trait::TD_Opaque);
        let answer = tool.extract(&request, &handle).into_result();
        FromWorker::Answer(
            answer
                .as_ref()
                .map(WireExtraction::from)
                .map_err(WireError::from),
        )
    }
}

/// The host's services as the plugin sees them in the worker: each request goes over the
/// socket to the host's own services, one at a time.
struct Relay<'a> {
    socket: Mutex<&'a UnixStream>,
}

impl Relay<'_> {
    fn ask(&self, request: &str) -> Result<String, PluginError> {
        let socket = self.socket.lock().unwrap_or_else(|e| e.into_inner());
        let lost = |e: io::Error| PluginError::internal(format!("lost the host: {e}"));
        protocol::send(*socket, &FromWorker::Complete(request.to_string())).map_err(lost)?;
        match protocol::receive::<ToWorker>(*socket).map_err(lost)? {
            ToWorker::Completed(answer) => answer.map_err(PluginError::from),
            other => Err(PluginError::internal(format!(
                "the host answered a completion with {other:?}"
            ))),
        }
    }
}

impl HostServices for Relay<'_> {
    fn complete(&self, request: RStr<'_>) -> RResult<RString, PluginError> {
        self.ask(request.as_str()).map(RString::from).into()
    }

    fn log(&self, level: LogLevel, message: RStr<'_>) {
        let level = match level {
            LogLevel::Debug => "debug",
            LogLevel::Info => "info",
            LogLevel::Warn => "warn",
            LogLevel::Error => "error",
        };
        let socket = self.socket.lock().unwrap_or_else(|e| e.into_inner());
        let log = FromWorker::Log {
            level: level.to_string(),
            message: message.to_string(),
        };
        // A lost host ends the worker at the next receive; a log line is not worth more.
        let _ = protocol::send(*socket, &log);
    }
}

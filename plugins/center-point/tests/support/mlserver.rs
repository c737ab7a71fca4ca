//! Seldon MLServer on loopback ports serving the colour-detector runtime in
//! `plugins/vision/tests/oip/`, for the OIP test and bench.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The model the runtime serves.
pub const MODEL: &str = "colour-detector";

/// An `mlserver start` on loopback ports, killed when dropped.
pub struct MlServer {
    child: Child,
    /// The REST endpoint, `http://127.0.0.1:PORT`.
    pub url: String,
    /// The copy of the model directory MLServer serves (it writes caches beside the runtime).
    _models: tempfile::TempDir,
}

impl Drop for MlServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

impl MlServer {
    /// Starts `executable` (an `mlserver`) and waits until the model is ready (at most 90 s).
    pub fn start(executable: &std::ffi::OsStr) -> MlServer {
        let models = tempfile::tempdir().expect("a temp dir");
        let source = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../vision/tests/oip")
            .join(MODEL);
        let dir = models.path().join(MODEL);
        std::fs::create_dir(&dir).expect("model dir");
        for file in ["model-settings.json", "colour_detector.py"] {
            std::fs::copy(source.join(file), dir.join(file)).expect("copy the model");
        }
        let http = free_port();
        let child = Command::new(executable)
            .arg("start")
            .arg(models.path())
            .env("MLSERVER_HOST", "127.0.0.1")
            .env("MLSERVER_HTTP_PORT", http.to_string())
            .env("MLSERVER_GRPC_PORT", free_port().to_string())
            .env("MLSERVER_METRICS_PORT", free_port().to_string())
            // In-process inference: MLServer 1.7's worker pool fails under the uvloop pip picks.
            .env("MLSERVER_PARALLEL_WORKERS", "0")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start mlserver");
        let server = MlServer {
            child,
            url: format!("http://127.0.0.1:{http}"),
            _models: models,
        };
        let deadline = Instant::now() + Duration::from_secs(90);
        while Instant::now() < deadline {
            if model_ready(http) {
                return server;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        panic!("mlserver did not get the model ready within 90 s");
    }
}

/// `GET /v2/models/MODEL/ready` answers 200.
fn model_ready(port: u16) -> bool {
    let Ok(mut stream) = TcpStream::connect(("127.0.0.1", port)) else {
        return false;
    };
    let request =
        format!("GET /v2/models/{MODEL}/ready HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n");
    let mut answer = String::new();
    stream.write_all(request.as_bytes()).is_ok()
        && stream.read_to_string(&mut answer).is_ok()
        && answer.starts_with("HTTP/1.1 200")
}

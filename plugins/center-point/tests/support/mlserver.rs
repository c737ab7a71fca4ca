//! Seldon MLServer on loopback ports serving the colour-detector runtime in
//! `plugins/vision/tests/oip/`, for the OIP test and bench.

use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use trex_vision::http::Connection;
use trex_vision::oip::{OipClient, OipModel};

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
        let log_path = models.path().join("mlserver.log");
        let log = std::fs::File::create(&log_path).expect("a log file");
        // Run in the copy, and keep MLServer's metrics there too: nothing lands in the tree.
        let child = Command::new(executable)
            .arg("start")
            .arg(models.path())
            .current_dir(models.path())
            .env("MLSERVER_HOST", "127.0.0.1")
            .env("MLSERVER_HTTP_PORT", http.to_string())
            .env("MLSERVER_GRPC_PORT", free_port().to_string())
            .env("MLSERVER_METRICS_PORT", free_port().to_string())
            .env("MLSERVER_METRICS_DIR", models.path())
            // In-process inference: MLServer 1.7's worker pool fails under the uvloop pip picks.
            .env("MLSERVER_PARALLEL_WORKERS", "0")
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("start mlserver");
        let mut server = MlServer {
            child,
            url: format!("http://127.0.0.1:{http}"),
            _models: models,
        };
        // The client under test answers readiness: /v2/health/ready is 200 once every model
        // has loaded.
        let model = OipModel {
            name: MODEL.to_string(),
            version: None,
        };
        let client = OipClient::new(
            &server.url,
            model,
            &Connection::default(),
            Duration::from_secs(2),
        )
        .expect("a client");
        let deadline = Instant::now() + Duration::from_secs(90);
        while Instant::now() < deadline {
            if client.ready().unwrap_or(false) {
                return server;
            }
            if let Ok(Some(status)) = server.child.try_wait() {
                let log = std::fs::read_to_string(&log_path).unwrap_or_default();
                let tail: Vec<&str> = log.lines().rev().take(15).collect();
                panic!(
                    "mlserver exited ({status}) before the model was ready:\n{}",
                    tail.into_iter().rev().collect::<Vec<_>>().join("\n")
                );
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        panic!("mlserver did not get the model ready within 90 s");
    }
}

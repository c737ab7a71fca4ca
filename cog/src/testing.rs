//! A scripted OpenAI-compatible server on loopback, for tests (feature `fake-server`).
//!
//! It answers each request with the next scripted [`Reply`], records what it received, and
//! closes every connection after one exchange. Scripts are finite and a hang is bounded, so a
//! test cannot leave it running: dropping the server stops its thread.

use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// One scripted answer.
#[derive(Clone, Debug)]
pub enum Reply {
    /// A status, extra headers and a body.
    Raw {
        /// The HTTP status code.
        status: u16,
        /// Headers besides the ones the server always sends (name, value).
        headers: Vec<(String, String)>,
        /// The body, as sent.
        body: String,
    },
    /// Read the request, then say nothing for this long and close.
    Hang(Duration),
}

impl Reply {
    /// A successful chat completion whose message content is `content`.
    pub fn content(content: &str) -> Reply {
        Reply::completion(json!({"role": "assistant", "content": content}), "stop")
    }

    /// A chat completion with this message object and finish reason, and token usage.
    pub fn completion(message: Value, finish_reason: &str) -> Reply {
        Reply::json(
            200,
            json!({
                "id": "chatcmpl-fake", "object": "chat.completion", "model": "fake",
                "choices": [{"index": 0, "message": message, "finish_reason": finish_reason}],
                "usage": {"prompt_tokens": 100, "completion_tokens": 20, "total_tokens": 120}
            }),
        )
    }

    /// A refusal, as OpenAI structured output reports it.
    pub fn refusal(text: &str) -> Reply {
        Reply::completion(
            json!({"role": "assistant", "content": null, "refusal": text}),
            "stop",
        )
    }

    /// An OpenAI-style error body with `status`.
    pub fn error(status: u16, message: &str) -> Reply {
        Reply::json(
            status,
            json!({"error": {"message": message, "type": "fake"}}),
        )
    }

    /// `body` as JSON, with `status` and `Content-Type: application/json`.
    pub fn json(status: u16, body: Value) -> Reply {
        Reply::Raw {
            status,
            headers: vec![("Content-Type".into(), "application/json".into())],
            body: body.to_string(),
        }
    }

    /// The reply with one more header; a [`Reply::Hang`] is unchanged.
    pub fn with_header(self, name: &str, value: &str) -> Reply {
        match self {
            Reply::Raw {
                status,
                mut headers,
                body,
            } => {
                headers.push((name.to_string(), value.to_string()));
                Reply::Raw {
                    status,
                    headers,
                    body,
                }
            }
            hang => hang,
        }
    }
}

/// What the server received.
#[derive(Clone, Debug)]
pub struct Received {
    /// The request method (`POST`).
    pub method: String,
    /// The request target: the path and any query.
    pub path: String,
    /// Header names lower-cased.
    pub headers: Vec<(String, String)>,
    /// The body, as received.
    pub body: String,
    /// When it arrived, from the server's start.
    pub at: Duration,
}

impl Received {
    /// The value of header `name` (any case), if it was sent.
    pub fn header(&self, name: &str) -> Option<&str> {
        let name = name.to_lowercase();
        self.headers
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| v.as_str())
    }

    /// The body as JSON; `Null` when it is not JSON.
    pub fn json(&self) -> Value {
        serde_json::from_str(&self.body).unwrap_or(Value::Null)
    }
}

/// The scripted server, listening on a loopback port; dropping it stops it.
pub struct FakeVlm {
    port: u16,
    received: Arc<Mutex<Vec<Received>>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl FakeVlm {
    /// Starts serving `replies` in order; requests beyond the script get a 500 that says so.
    pub fn start(replies: Vec<Reply>) -> FakeVlm {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind a loopback port");
        let port = listener.local_addr().expect("local address").port();
        let received = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let received = Arc::clone(&received);
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || serve(listener, replies, &received, &stop))
        };
        FakeVlm {
            port,
            received,
            stop,
            thread: Some(thread),
        }
    }

    /// The base URL, as a user passes it to `--vlm`.
    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/v1", self.port)
    }

    /// The requests received so far, in order.
    pub fn received(&self) -> Vec<Received> {
        self.received
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

impl Drop for FakeVlm {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wake the accept() with a connection of our own.
        let _ = TcpStream::connect(("127.0.0.1", self.port));
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn serve(
    listener: TcpListener,
    replies: Vec<Reply>,
    received: &Mutex<Vec<Received>>,
    stop: &AtomicBool,
) {
    let started = Instant::now();
    let mut replies = replies.into_iter();
    for stream in listener.incoming() {
        if stop.load(Ordering::SeqCst) {
            return;
        }
        let Ok(mut stream) = stream else { continue };
        let _ = stream.set_read_timeout(Some(Duration::from_secs(10)));
        let Some(mut request) = read_request(&stream) else {
            continue;
        };
        request.at = started.elapsed();
        received
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(request);
        match replies.next() {
            Some(Reply::Hang(duration)) => hang(duration, stop),
            Some(Reply::Raw {
                status,
                headers,
                body,
            }) => write_response(&mut stream, status, &headers, &body),
            None => write_response(
                &mut stream,
                500,
                &[],
                "{\"error\": {\"message\": \"the fake server's script is exhausted\"}}",
            ),
        }
    }
}

/// Sleeps `duration` in small steps, so that dropping the server ends a hang early.
fn hang(duration: Duration, stop: &AtomicBool) {
    let until = Instant::now() + duration;
    while Instant::now() < until && !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn read_request(stream: &TcpStream) -> Option<Received> {
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    reader.read_line(&mut line).ok()?;
    let mut parts = line.split_whitespace();
    let method = parts.next()?.to_string();
    let path = parts.next()?.to_string();
    let mut headers = Vec::new();
    loop {
        let mut header = String::new();
        if reader.read_line(&mut header).ok()? == 0 {
            return None;
        }
        let header = header.trim_end();
        if header.is_empty() {
            break;
        }
        if let Some((name, value)) = header.split_once(':') {
            headers.push((name.trim().to_lowercase(), value.trim().to_string()));
        }
    }
    let length: usize = headers
        .iter()
        .find(|(n, _)| n == "content-length")
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(0);
    let mut body = vec![0; length];
    reader.read_exact(&mut body).ok()?;
    Some(Received {
        method,
        path,
        headers,
        body: String::from_utf8_lossy(&body).into_owned(),
        at: Duration::ZERO,
    })
}

fn write_response(stream: &mut TcpStream, status: u16, headers: &[(String, String)], body: &str) {
    let mut head = format!(
        "HTTP/1.1 {status} {}\r\nContent-Length: {}\r\nConnection: close\r\n",
        reason(status),
        body.len()
    );
    for (name, value) in headers {
        head.push_str(&format!("{name}: {value}\r\n"));
    }
    head.push_str("\r\n");
    let _ = stream.write_all(head.as_bytes());
    let _ = stream.write_all(body.as_bytes());
    let _ = stream.flush();
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        401 => "Unauthorized",
        404 => "Not Found",
        429 => "Too Many Requests",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "Status",
    }
}

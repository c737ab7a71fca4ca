//! The messages between the host and a plugin's worker process, and how they are framed on
//! the socket: a little-endian `u32` length, then that many bytes of JSON. The frame's pixels
//! never travel here; they are in the shared memory ([`super::shm`]), and a [`Call`] says where.

use super::wire::{Bits, WireError, WireExtraction, WireManifest};
use serde::{Deserialize, Serialize, de::DeserializeOwned};
use std::io::{self, Read, Write};
use std::path::PathBuf;

/// The file descriptor the worker finds its end of the socket at.
pub const SOCKET_FD: i32 = 3;
/// The file descriptor the worker finds the shared frame memory at.
pub const MEMORY_FD: i32 = 4;

/// A message is refused above this size: a corrupt length must not make a side allocate
/// gigabytes.
const MAX_MESSAGE: usize = 256 << 20;

/// What the host asks of the worker.
#[derive(Serialize, Deserialize, Debug)]
pub enum ToWorker {
    /// Load the library and answer its manifest ([`FromWorker::Loaded`] or
    /// [`FromWorker::LoadFailed`]).
    Load {
        /// The plugin library.
        library: PathBuf,
    },
    /// Open the tool with this config JSON ([`FromWorker::Opened`]).
    Open {
        /// The registry file's `[config]` plus the host's keys, as JSON text.
        config: String,
    },
    /// Run the opened tool on the frame in the shared memory ([`FromWorker::Answer`], after
    /// any number of [`FromWorker::Complete`] and [`FromWorker::Log`]).
    Call(Box<Call>),
    /// The host's answer to a [`FromWorker::Complete`].
    Completed(Result<String, WireError>),
}

/// One call: everything of the plugin's `Request` except the pixels, and where the pixels are.
#[derive(Serialize, Deserialize, Debug)]
pub struct Call {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// `fx, fy, cx, cy`.
    pub intrinsics: [Bits; 4],
    /// Row-major 4×4 camera pose.
    pub world_from_camera: [Bits; 16],
    /// The objects asked for.
    pub objects: Vec<String>,
    /// The instruction (empty for none).
    pub instruction: String,
    /// The RGB8 bytes are at offset 0 of the shared memory, this many.
    pub rgb_len: usize,
    /// The f32 depth values start at this byte offset (a multiple of 4).
    pub depth_offset: usize,
    /// How many depth values.
    pub depth_len: usize,
    /// The shared memory's size now (the host grows it; the worker maps this much).
    pub memory_len: usize,
}

/// What the worker tells the host.
#[derive(Serialize, Deserialize, Debug)]
pub enum FromWorker {
    /// The library loaded; its `manifest()` answered this.
    Loaded(Result<WireManifest, WireError>),
    /// The library could not be loaded (the loader's message).
    LoadFailed(String),
    /// The tool's `open` answered this.
    Opened(Result<(), WireError>),
    /// The plugin asks the host's VLM (a `CompletionRequest` as JSON); the host answers with
    /// [`ToWorker::Completed`].
    Complete(String),
    /// The plugin logs a line through the host.
    Log {
        /// `debug`, `info`, `warn` or `error`.
        level: String,
        /// The line.
        message: String,
    },
    /// The call's answer.
    Answer(Result<WireExtraction, WireError>),
    /// The worker could not serve the request (a protocol error on its side).
    Refused(String),
}

/// Writes one framed message.
pub fn send<T: Serialize>(mut to: impl Write, message: &T) -> io::Result<()> {
    let body = serde_json::to_vec(message).map_err(io::Error::other)?;
    let len = u32::try_from(body.len())
        .ok()
        .filter(|&n| n as usize <= MAX_MESSAGE)
        .ok_or_else(|| io::Error::other(format!("a {} byte message is too long", body.len())))?;
    let mut framed = Vec::with_capacity(4 + body.len());
    framed.extend_from_slice(&len.to_le_bytes());
    framed.extend_from_slice(&body);
    to.write_all(&framed)
}

/// Reads one framed message; `UnexpectedEof` when the other side has gone.
pub fn receive<T: DeserializeOwned>(mut from: impl Read) -> io::Result<T> {
    let mut len = [0u8; 4];
    from.read_exact(&mut len)?;
    let len = u32::from_le_bytes(len) as usize;
    if len > MAX_MESSAGE {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("a message claims {len} bytes"),
        ));
    }
    let mut body = vec![0u8; len];
    from.read_exact(&mut body)?;
    serde_json::from_slice(&body).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_arrive_whole_and_a_corrupt_length_is_refused() {
        let (a, b) = std::os::unix::net::UnixStream::pair().unwrap();
        send(&a, &FromWorker::Complete("{\"prompt\": \"p\"}".into())).unwrap();
        match receive::<FromWorker>(&b).unwrap() {
            FromWorker::Complete(request) => assert_eq!(request, "{\"prompt\": \"p\"}"),
            other => panic!("{other:?}"),
        }
        (&a).write_all(&u32::MAX.to_le_bytes()).unwrap();
        let err = receive::<FromWorker>(&b).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidData, "{err}");
        drop(a);
        let gone = receive::<FromWorker>(&b).unwrap_err();
        assert_eq!(gone.kind(), io::ErrorKind::UnexpectedEof, "{gone}");
    }
}

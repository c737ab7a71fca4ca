//! The RTDE protocol (Universal Robots' *Real-Time Data Exchange* guide, protocol version 2)
//! and a client for it.
//!
//! Every package is a header — `u16` big-endian size of the whole package (header included)
//! and a `u8` type — and a payload. The client asks for protocol version 2
//! ([`REQUEST_PROTOCOL_VERSION`], `'V'`), reads the controller's version
//! ([`GET_URCONTROL_VERSION`], `'v'`), sets up an output recipe (frequency as `f64`, then the
//! variable names comma-separated; `'O'`) and input recipes (names; `'I'`) — the controller
//! answers with a recipe id and the variables' types, `NOT_FOUND` for a name it does not know
//! and `IN_USE` for an input another client or a fieldbus holds — then starts
//! ([`START`], `'S'`) the synchronisation: the controller sends a data package
//! ([`DATA_PACKAGE`], `'U'`: recipe id, then the values big-endian) every period, and the client
//! sends data packages for its input recipes. [`TEXT_MESSAGE`] (`'M'`) carries the controller's
//! log lines. The same codec serves the emulator ([`crate::emulator`]).

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

/// `RTDE_REQUEST_PROTOCOL_VERSION`: payload `u16` version; answer `u8` accepted.
pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
/// `RTDE_GET_URCONTROL_VERSION`: no payload; answer four `u32`: major, minor, bugfix, build.
pub const GET_URCONTROL_VERSION: u8 = b'v';
/// `RTDE_TEXT_MESSAGE`: `u8` length, message, `u8` length, source, `u8` warning level.
pub const TEXT_MESSAGE: u8 = b'M';
/// `RTDE_DATA_PACKAGE`: `u8` recipe id, then the recipe's values big-endian.
pub const DATA_PACKAGE: u8 = b'U';
/// `RTDE_CONTROL_PACKAGE_SETUP_OUTPUTS`: `f64` frequency, names; answer id and types.
pub const SETUP_OUTPUTS: u8 = b'O';
/// `RTDE_CONTROL_PACKAGE_SETUP_INPUTS`: names; answer id and types.
pub const SETUP_INPUTS: u8 = b'I';
/// `RTDE_CONTROL_PACKAGE_START`: no payload; answer `u8` accepted.
pub const START: u8 = b'S';
/// `RTDE_CONTROL_PACKAGE_PAUSE`: no payload; answer `u8` accepted.
pub const PAUSE: u8 = b'P';
/// The protocol version this client speaks.
pub const PROTOCOL_VERSION: u16 = 2;
/// The controller's RTDE port.
pub const DEFAULT_PORT: u16 = 30004;
/// The largest package the protocol can frame (its size is a `u16`).
pub const MAX_PACKAGE: usize = u16::MAX as usize;

/// Why an RTDE exchange failed.
#[derive(Debug, thiserror::Error)]
pub enum RtdeError {
    /// Could not connect (refused, unreachable, timed out).
    #[error("cannot connect to RTDE at {addr}: {why}")]
    Connect {
        /// `host:port`.
        addr: String,
        /// What the system said.
        why: String,
    },
    /// The connection failed or was closed.
    #[error("RTDE connection to {addr}: {why}")]
    Io {
        /// `host:port`.
        addr: String,
        /// What happened.
        why: String,
    },
    /// Nothing arrived in time.
    #[error("RTDE {addr}: no {what} within {ms} ms")]
    Timeout {
        /// `host:port`.
        addr: String,
        /// What was awaited.
        what: String,
        /// How long was waited.
        ms: u128,
    },
    /// The controller refused a request or answered something the protocol does not allow.
    #[error("RTDE {addr}: {why}")]
    Protocol {
        /// `host:port`.
        addr: String,
        /// What was wrong.
        why: String,
    },
}

/// An RTDE data type, as the controller names it in a recipe answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Type {
    /// `BOOL`: one byte, 0 or 1.
    Bool,
    /// `UINT8`.
    Uint8,
    /// `UINT32`, big-endian.
    Uint32,
    /// `UINT64`, big-endian.
    Uint64,
    /// `INT32`, big-endian.
    Int32,
    /// `DOUBLE`: IEEE 754 `f64`, big-endian.
    Double,
    /// `VECTOR3D`: three doubles.
    Vector3d,
    /// `VECTOR6D`: six doubles.
    Vector6d,
    /// `VECTOR6INT32`: six `INT32`.
    Vector6Int32,
    /// `VECTOR6UINT32`: six `UINT32`.
    Vector6Uint32,
}

impl Type {
    /// The type named `name` in a recipe answer (`None` for `NOT_FOUND`, `IN_USE` or another).
    pub fn parse(name: &str) -> Option<Type> {
        Some(match name {
            "BOOL" => Type::Bool,
            "UINT8" => Type::Uint8,
            "UINT32" => Type::Uint32,
            "UINT64" => Type::Uint64,
            "INT32" => Type::Int32,
            "DOUBLE" => Type::Double,
            "VECTOR3D" => Type::Vector3d,
            "VECTOR6D" => Type::Vector6d,
            "VECTOR6INT32" => Type::Vector6Int32,
            "VECTOR6UINT32" => Type::Vector6Uint32,
            _ => return None,
        })
    }

    /// The name the protocol gives the type.
    pub fn name(self) -> &'static str {
        match self {
            Type::Bool => "BOOL",
            Type::Uint8 => "UINT8",
            Type::Uint32 => "UINT32",
            Type::Uint64 => "UINT64",
            Type::Int32 => "INT32",
            Type::Double => "DOUBLE",
            Type::Vector3d => "VECTOR3D",
            Type::Vector6d => "VECTOR6D",
            Type::Vector6Int32 => "VECTOR6INT32",
            Type::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// Bytes one value takes on the wire.
    pub fn size(self) -> usize {
        match self {
            Type::Bool | Type::Uint8 => 1,
            Type::Uint32 | Type::Int32 => 4,
            Type::Uint64 | Type::Double => 8,
            Type::Vector3d => 24,
            Type::Vector6d => 48,
            Type::Vector6Int32 | Type::Vector6Uint32 => 24,
        }
    }
}

/// One value of a data package.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `BOOL`.
    Bool(bool),
    /// `UINT8`.
    Uint8(u8),
    /// `UINT32`.
    Uint32(u32),
    /// `UINT64`.
    Uint64(u64),
    /// `INT32`.
    Int32(i32),
    /// `DOUBLE`.
    Double(f64),
    /// `VECTOR3D`.
    Vector3d([f64; 3]),
    /// `VECTOR6D`.
    Vector6d([f64; 6]),
    /// `VECTOR6INT32`.
    Vector6Int32([i32; 6]),
    /// `VECTOR6UINT32`.
    Vector6Uint32([u32; 6]),
}

impl Value {
    /// The value's type.
    pub fn kind(&self) -> Type {
        match self {
            Value::Bool(_) => Type::Bool,
            Value::Uint8(_) => Type::Uint8,
            Value::Uint32(_) => Type::Uint32,
            Value::Uint64(_) => Type::Uint64,
            Value::Int32(_) => Type::Int32,
            Value::Double(_) => Type::Double,
            Value::Vector3d(_) => Type::Vector3d,
            Value::Vector6d(_) => Type::Vector6d,
            Value::Vector6Int32(_) => Type::Vector6Int32,
            Value::Vector6Uint32(_) => Type::Vector6Uint32,
        }
    }

    /// The value as a number, when it is a scalar.
    pub fn as_f64(&self) -> Option<f64> {
        Some(match *self {
            Value::Bool(b) => f64::from(u8::from(b)),
            Value::Uint8(v) => f64::from(v),
            Value::Uint32(v) => f64::from(v),
            Value::Uint64(v) => v as f64,
            Value::Int32(v) => f64::from(v),
            Value::Double(v) => v,
            _ => return None,
        })
    }

    /// The value as six doubles, when it is a `VECTOR6D`.
    pub fn as_vector6(&self) -> Option<[f64; 6]> {
        match self {
            Value::Vector6d(v) => Some(*v),
            _ => None,
        }
    }

    /// Appends the value's wire form.
    pub fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Value::Bool(b) => out.push(u8::from(*b)),
            Value::Uint8(v) => out.push(*v),
            Value::Uint32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Uint64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Vector3d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Uint32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }

    /// Reads one value of type `kind` from the front of `bytes`; `None` when too short.
    pub fn decode(kind: Type, bytes: &[u8]) -> Option<Value> {
        let b = bytes.get(..kind.size())?;
        let f = |i: usize| f64::from_be_bytes(array(&b[i * 8..i * 8 + 8]));
        let i32_at = |i: usize| i32::from_be_bytes(array(&b[i * 4..i * 4 + 4]));
        let u32_at = |i: usize| u32::from_be_bytes(array(&b[i * 4..i * 4 + 4]));
        Some(match kind {
            Type::Bool => Value::Bool(b[0] != 0),
            Type::Uint8 => Value::Uint8(b[0]),
            Type::Uint32 => Value::Uint32(u32_at(0)),
            Type::Uint64 => Value::Uint64(u64::from_be_bytes(array(b))),
            Type::Int32 => Value::Int32(i32_at(0)),
            Type::Double => Value::Double(f(0)),
            Type::Vector3d => Value::Vector3d([f(0), f(1), f(2)]),
            Type::Vector6d => Value::Vector6d([f(0), f(1), f(2), f(3), f(4), f(5)]),
            Type::Vector6Int32 => Value::Vector6Int32(std::array::from_fn(i32_at)),
            Type::Vector6Uint32 => Value::Vector6Uint32(std::array::from_fn(u32_at)),
        })
    }
}

/// A fixed-size array from a slice of exactly that length (the callers slice it so).
fn array<const N: usize>(b: &[u8]) -> [u8; N] {
    let mut out = [0u8; N];
    out.copy_from_slice(&b[..N]);
    out
}

/// One package: its type byte and payload.
#[derive(Debug, Clone, PartialEq)]
pub struct Package {
    /// The type byte (`'U'`, `'M'`, …).
    pub kind: u8,
    /// The payload, header removed.
    pub payload: Vec<u8>,
}

/// The wire form of a package: size (`u16` BE, header included), type, payload. `None` when
/// the payload is too large to frame.
pub fn frame(kind: u8, payload: &[u8]) -> Option<Vec<u8>> {
    let size = u16::try_from(payload.len() + 3).ok()?;
    let mut out = Vec::with_capacity(payload.len() + 3);
    out.extend_from_slice(&size.to_be_bytes());
    out.push(kind);
    out.extend_from_slice(payload);
    Some(out)
}

/// Takes one whole package from the front of `buf`, if one is there. `Err` when the header
/// announces a size below the header's own (the stream cannot be resynchronised).
pub fn take_package(buf: &mut Vec<u8>) -> Result<Option<Package>, String> {
    if buf.len() < 3 {
        return Ok(None);
    }
    let size = usize::from(u16::from_be_bytes([buf[0], buf[1]]));
    if size < 3 {
        return Err(format!(
            "a package announced {size} bytes, less than its header"
        ));
    }
    if buf.len() < size {
        return Ok(None);
    }
    let kind = buf[2];
    let payload = buf[3..size].to_vec();
    buf.drain(..size);
    Ok(Some(Package { kind, payload }))
}

/// A text message (`'M'`, protocol version 2).
#[derive(Debug, Clone, PartialEq)]
pub struct TextMessage {
    /// The message.
    pub message: String,
    /// Who sent it.
    pub source: String,
    /// 0 exception, 1 error, 2 warning, 3 info.
    pub level: u8,
}

impl TextMessage {
    /// The version-2 payload.
    pub fn encode(&self) -> Vec<u8> {
        let message = truncate(&self.message);
        let source = truncate(&self.source);
        let mut out = Vec::with_capacity(message.len() + source.len() + 3);
        out.push(message.len() as u8);
        out.extend_from_slice(message);
        out.push(source.len() as u8);
        out.extend_from_slice(source);
        out.push(self.level);
        out
    }

    /// Reads a version-2 payload.
    pub fn decode(payload: &[u8]) -> Option<TextMessage> {
        let n = usize::from(*payload.first()?);
        let message = payload.get(1..1 + n)?;
        let m = usize::from(*payload.get(1 + n)?);
        let source = payload.get(2 + n..2 + n + m)?;
        let level = *payload.get(2 + n + m)?;
        Some(TextMessage {
            message: String::from_utf8_lossy(message).into_owned(),
            source: String::from_utf8_lossy(source).into_owned(),
            level,
        })
    }
}

/// At most 255 bytes (a length byte frames it).
fn truncate(s: &str) -> &[u8] {
    let b = s.as_bytes();
    &b[..b.len().min(255)]
}

/// A recipe the controller accepted: its id, the variables and their types.
#[derive(Debug, Clone, PartialEq)]
pub struct Recipe {
    /// The id data packages carry.
    pub id: u8,
    /// The variable names, in order.
    pub names: Vec<String>,
    /// Their types.
    pub types: Vec<Type>,
}

impl Recipe {
    /// The index of variable `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// A data package's payload (recipe id, values). `Err` when a value's type is not the
    /// recipe's.
    pub fn encode(&self, values: &[Value]) -> Result<Vec<u8>, String> {
        if values.len() != self.types.len() {
            return Err(format!(
                "recipe {} has {} variables, {} values given",
                self.id,
                self.types.len(),
                values.len()
            ));
        }
        let mut out = vec![self.id];
        for ((value, kind), name) in values.iter().zip(&self.types).zip(&self.names) {
            if value.kind() != *kind {
                return Err(format!(
                    "{name} is {}, given {}",
                    kind.name(),
                    value.kind().name()
                ));
            }
            value.encode(&mut out);
        }
        Ok(out)
    }

    /// The values of a data package's payload (after checking its recipe id).
    pub fn decode(&self, payload: &[u8]) -> Result<Vec<Value>, String> {
        match payload.first() {
            Some(&id) if id == self.id => {}
            Some(id) => return Err(format!("data package of recipe {id}, expected {}", self.id)),
            None => return Err("an empty data package".into()),
        }
        let expected: usize = self.types.iter().map(|t| t.size()).sum();
        if payload.len() != expected + 1 {
            return Err(format!(
                "data package of recipe {} has {} bytes of values, the recipe needs {expected}",
                self.id,
                payload.len() - 1
            ));
        }
        let mut at = 1;
        let mut out = Vec::with_capacity(self.types.len());
        for &kind in &self.types {
            out.push(Value::decode(kind, &payload[at..]).ok_or("short data package")?);
            at += kind.size();
        }
        Ok(out)
    }
}

/// Reads a recipe answer (`u8` id, then comma-separated types) for `names`, naming the
/// variables the controller did not know (`NOT_FOUND`) or holds for another (`IN_USE`).
pub fn parse_recipe_answer(names: &[String], payload: &[u8]) -> Result<Recipe, String> {
    let (&id, types) = payload.split_first().ok_or("an empty recipe answer")?;
    let types = String::from_utf8_lossy(types);
    let types: Vec<&str> = types.split(',').collect();
    if types.len() != names.len() {
        return Err(format!(
            "asked for {} variables, the controller answered {} types ({})",
            names.len(),
            types.len(),
            types.join(",")
        ));
    }
    let mut problems = Vec::new();
    let mut parsed = Vec::new();
    for (name, t) in names.iter().zip(&types) {
        match (*t, Type::parse(t)) {
            (_, Some(kind)) => parsed.push(kind),
            ("NOT_FOUND", None) => problems.push(format!(
                "{name} is not a variable this controller knows (NOT_FOUND)"
            )),
            ("IN_USE", None) => problems.push(format!(
                "{name} is in use by another RTDE client or a fieldbus (IN_USE)"
            )),
            (other, None) => problems.push(format!(
                "{name} has a type this client does not read ({other})"
            )),
        }
    }
    if !problems.is_empty() {
        return Err(problems.join("; "));
    }
    if id == 0 {
        return Err("the controller answered recipe id 0 (refused)".into());
    }
    Ok(Recipe {
        id,
        names: names.to_vec(),
        types: parsed,
    })
}

/// The controller's software version.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControllerVersion {
    /// 3 for CB3, 5 for e-Series (PolyScope 5), 10 for PolyScope X.
    pub major: u32,
    /// Minor.
    pub minor: u32,
    /// Bug fix.
    pub bugfix: u32,
    /// Build.
    pub build: u32,
}

impl std::fmt::Display for ControllerVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}.{}.{}.{}",
            self.major, self.minor, self.bugfix, self.build
        )
    }
}

/// Connects to `host:port` within `timeout`, trying every address the name resolves to.
pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<TcpStream, RtdeError> {
    let addr = format!("{host}:{port}");
    let fail = |why: String| RtdeError::Connect {
        addr: addr.clone(),
        why,
    };
    let addrs: Vec<SocketAddr> = (host, port)
        .to_socket_addrs()
        .map_err(|e| fail(format!("cannot resolve the host: {e}")))?
        .collect();
    let mut last = String::from("the host resolved to no address");
    for a in addrs {
        match TcpStream::connect_timeout(&a, timeout) {
            Ok(s) => {
                // Small packages every period: send each at once.
                let _ = s.set_nodelay(true);
                return Ok(s);
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                last = format!("no answer within {} ms (unreachable?)", timeout.as_millis())
            }
            Err(e) => last = e.to_string(),
        }
    }
    Err(fail(last))
}

/// Writes one package of `kind` to `stream` (a [`RtdeClient::writer`]) by `deadline`. The
/// client's reads switch the shared socket to non-blocking for a moment, so a write that
/// would block is retried rather than failed.
pub fn write_package(
    stream: &mut TcpStream,
    kind: u8,
    payload: &[u8],
    deadline: Instant,
) -> std::io::Result<()> {
    let bytes = frame(kind, payload)
        .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "too large"))?;
    let mut rest = &bytes[..];
    while !rest.is_empty() {
        match stream.write(rest) {
            Ok(0) => return Err(std::io::ErrorKind::WriteZero.into()),
            Ok(n) => rest = &rest[n..],
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted
                ) =>
            {
                if Instant::now() >= deadline {
                    return Err(std::io::ErrorKind::TimedOut.into());
                }
                std::thread::yield_now();
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// An RTDE client: the negotiation, recipes, start/pause, and data packages both ways.
pub struct RtdeClient {
    stream: TcpStream,
    addr: String,
    buf: Vec<u8>,
    /// How long an answer to a request may take.
    pub answer_timeout: Duration,
    output: Option<Recipe>,
    messages: Vec<TextMessage>,
}

impl RtdeClient {
    /// Connects to the controller's RTDE port and negotiates protocol version 2.
    pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<RtdeClient, RtdeError> {
        let stream = connect(host, port, timeout)?;
        let mut client = RtdeClient {
            stream,
            addr: format!("{host}:{port}"),
            buf: Vec::new(),
            answer_timeout: timeout,
            output: None,
            messages: Vec::new(),
        };
        let accepted = client.request(REQUEST_PROTOCOL_VERSION, &PROTOCOL_VERSION.to_be_bytes())?;
        if accepted.payload.first() != Some(&1) {
            return Err(client.protocol("the controller refused RTDE protocol version 2"));
        }
        Ok(client)
    }

    /// `host:port`.
    pub fn addr(&self) -> &str {
        &self.addr
    }

    fn protocol(&self, why: impl Into<String>) -> RtdeError {
        RtdeError::Protocol {
            addr: self.addr.clone(),
            why: why.into(),
        }
    }

    fn io(&self, why: impl std::fmt::Display) -> RtdeError {
        RtdeError::Io {
            addr: self.addr.clone(),
            why: why.to_string(),
        }
    }

    /// Sends one package.
    pub fn send(&mut self, kind: u8, payload: &[u8]) -> Result<(), RtdeError> {
        let bytes = frame(kind, payload).ok_or_else(|| self.protocol("a package too large"))?;
        self.stream.write_all(&bytes).map_err(|e| self.io(e))
    }

    /// Reads into the buffer until it holds a whole package or `deadline` passes.
    fn next_package(&mut self, deadline: Instant, what: &str) -> Result<Package, RtdeError> {
        let mut chunk = [0u8; 4096];
        loop {
            match take_package(&mut self.buf) {
                Ok(Some(p)) => return Ok(p),
                Ok(None) => {}
                Err(e) => return Err(self.protocol(e)),
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(self.timeout(what, deadline, now));
            }
            self.stream
                .set_read_timeout(Some(deadline - now))
                .map_err(|e| self.io(e))?;
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err(self.io("the controller closed the connection")),
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    let now = Instant::now();
                    if now >= deadline {
                        return Err(self.timeout(what, deadline, now));
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.io(e)),
            }
        }
    }

    fn timeout(&self, what: &str, _deadline: Instant, _now: Instant) -> RtdeError {
        RtdeError::Timeout {
            addr: self.addr.clone(),
            what: what.to_string(),
            ms: self.answer_timeout.as_millis(),
        }
    }

    /// Reads whatever the socket holds now without waiting.
    fn drain_available(&mut self) -> Result<(), RtdeError> {
        self.stream.set_nonblocking(true).map_err(|e| self.io(e))?;
        let mut chunk = [0u8; 4096];
        let result = loop {
            match self.stream.read(&mut chunk) {
                Ok(0) => break Err(self.io("the controller closed the connection")),
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => break Err(self.io(e)),
            }
        };
        self.stream.set_nonblocking(false).map_err(|e| self.io(e))?;
        result
    }

    /// Sends a request and waits for the answer of the same type (text messages meanwhile are
    /// kept, data packages dropped).
    fn request(&mut self, kind: u8, payload: &[u8]) -> Result<Package, RtdeError> {
        self.send(kind, payload)?;
        let deadline = Instant::now() + self.answer_timeout;
        let what = format!("answer to '{}'", kind as char);
        loop {
            let p = self.next_package(deadline, &what)?;
            if p.kind == kind {
                return Ok(p);
            }
            if p.kind == TEXT_MESSAGE
                && let Some(m) = TextMessage::decode(&p.payload)
            {
                self.messages.push(m);
            }
        }
    }

    /// The controller's version.
    pub fn controller_version(&mut self) -> Result<ControllerVersion, RtdeError> {
        let p = self.request(GET_URCONTROL_VERSION, &[])?;
        if p.payload.len() != 16 {
            return Err(self.protocol(format!(
                "a controller version of {} bytes (16 expected)",
                p.payload.len()
            )));
        }
        let u = |i: usize| u32::from_be_bytes(array(&p.payload[i * 4..i * 4 + 4]));
        Ok(ControllerVersion {
            major: u(0),
            minor: u(1),
            bugfix: u(2),
            build: u(3),
        })
    }

    /// Sets up the output recipe: `names` at `frequency` Hz.
    pub fn setup_outputs(&mut self, frequency: f64, names: &[&str]) -> Result<Recipe, RtdeError> {
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        let mut payload = frequency.to_be_bytes().to_vec();
        payload.extend_from_slice(names.join(",").as_bytes());
        let p = self.request(SETUP_OUTPUTS, &payload)?;
        let recipe = parse_recipe_answer(&names, &p.payload)
            .map_err(|e| self.protocol(format!("output recipe refused: {e}")))?;
        self.output = Some(recipe.clone());
        Ok(recipe)
    }

    /// Sets up an input recipe of `names`.
    pub fn setup_inputs(&mut self, names: &[&str]) -> Result<Recipe, RtdeError> {
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        let p = self.request(SETUP_INPUTS, names.join(",").as_bytes())?;
        parse_recipe_answer(&names, &p.payload)
            .map_err(|e| self.protocol(format!("input recipe refused: {e}")))
    }

    /// Starts the synchronisation: data packages flow from now on.
    pub fn start(&mut self) -> Result<(), RtdeError> {
        let p = self.request(START, &[])?;
        if p.payload.first() != Some(&1) {
            return Err(self.protocol("the controller refused to start the synchronisation"));
        }
        Ok(())
    }

    /// Pauses the synchronisation.
    pub fn pause(&mut self) -> Result<(), RtdeError> {
        let p = self.request(PAUSE, &[])?;
        if p.payload.first() != Some(&1) {
            return Err(self.protocol("the controller refused to pause the synchronisation"));
        }
        Ok(())
    }

    /// The newest output data package: the newest already received if any, else the next
    /// to arrive within `timeout`. Older ones are dropped (as the reference client does).
    pub fn receive(&mut self, timeout: Duration) -> Result<Vec<Value>, RtdeError> {
        let recipe = self.output_recipe("receive")?;
        let mut newest = self.newest_buffered()?;
        let deadline = Instant::now() + timeout;
        while newest.is_none() {
            let p = self
                .next_package(deadline, "data package")
                .map_err(|e| match e {
                    RtdeError::Timeout { addr, what, .. } => RtdeError::Timeout {
                        addr,
                        what,
                        ms: timeout.as_millis(),
                    },
                    e => e,
                })?;
            self.keep(p, &mut newest);
        }
        let p = newest.ok_or_else(|| self.protocol("no data package"))?;
        recipe.decode(&p.payload).map_err(|e| self.protocol(e))
    }

    /// The output recipe, which `what` needs set up first.
    fn output_recipe(&self, what: &str) -> Result<Recipe, RtdeError> {
        self.output
            .clone()
            .ok_or_else(|| self.protocol(format!("{what} before an output recipe was set up")))
    }

    /// Reads what the socket holds now and keeps the newest data package of it (text
    /// messages kept aside, older data packages dropped).
    fn newest_buffered(&mut self) -> Result<Option<Package>, RtdeError> {
        self.drain_available()?;
        let mut newest: Option<Package> = None;
        loop {
            match take_package(&mut self.buf) {
                Ok(Some(p)) => self.keep(p, &mut newest),
                Ok(None) => return Ok(newest),
                Err(e) => return Err(self.protocol(e)),
            }
        }
    }

    fn keep(&mut self, p: Package, newest: &mut Option<Package>) {
        match p.kind {
            DATA_PACKAGE => *newest = Some(p),
            TEXT_MESSAGE => {
                if let Some(m) = TextMessage::decode(&p.payload) {
                    self.messages.push(m);
                }
            }
            _ => {}
        }
    }

    /// The newest output data package already received, without waiting; `None` if none
    /// came since the last one read.
    pub fn poll(&mut self) -> Result<Option<Vec<Value>>, RtdeError> {
        let recipe = self.output_recipe("poll")?;
        self.newest_buffered()?
            .map(|p| recipe.decode(&p.payload).map_err(|e| self.protocol(e)))
            .transpose()
    }

    /// A second handle on the connection for writing data packages from another thread
    /// ([`write_package`]); reading stays with this client.
    pub fn writer(&self) -> Result<TcpStream, RtdeError> {
        self.stream.try_clone().map_err(|e| self.io(e))
    }

    /// Text messages received so far, taken.
    pub fn take_messages(&mut self) -> Vec<TextMessage> {
        std::mem::take(&mut self.messages)
    }

    /// Sends a text message to the controller's log.
    pub fn send_message(&mut self, message: &TextMessage) -> Result<(), RtdeError> {
        self.send(TEXT_MESSAGE, &message.encode())
    }

    /// Closes both directions of the connection.
    pub fn shutdown(&self) {
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
    }
}

//! A loopback UR controller for tests and benches: an RTDE server that speaks protocol
//! version 2 (negotiation, recipes with `NOT_FOUND` / `IN_USE`, start/pause, data packages at
//! 500 Hz from its own thread), a secondary-interface listener that records the scripts it is
//! sent, a Robotiq URCap socket, joints that follow the servo targets (rate-limited at the
//! joints' top speed times the speed scaling), and injectable [`Fault`]s.
//!
//! It cannot run URScript. When a script that defines [`crate::script::PROGRAM_NAME`] arrives
//! (and the emulated arm is in remote control, running and not stopped), the emulator behaves
//! as that program specifies: it follows the target registers whenever the sequence counter
//! changes, `stopj`s and reports [`crate::script::STATE_WATCHDOG`] when the counter has not
//! changed for [`crate::script::WATCHDOG_S`], and stops on [`crate::script::COMMAND_STOP`].
//!
//! Every listener binds `127.0.0.1` port 0; [`Emulator::address`] says where.

use crate::UrAddress;
use crate::robot::{
    ROBOT_MODE_RUNNING, RUNTIME_PLAYING, SAFETY_NORMAL, SAFETY_PROTECTIVE_STOP,
    SAFETY_ROBOT_EMERGENCY_STOP, pose_to_ur,
};
use crate::rtde::{self, ControllerVersion, Recipe, TextMessage, Type, Value};
use crate::script;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The emulated controller's period (e-Series: 500 Hz).
pub const PERIOD_S: f64 = 0.002;
/// `runtime_state` STOPPED.
const RUNTIME_STOPPED: u32 = 1;

/// How the emulated controller starts.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// The joints at start, radians.
    pub initial_q: [f64; 6],
    /// The fastest a joint follows its target, rad/s (the UR5e's joints: π).
    pub max_joint_speed: f64,
    /// The version the controller reports.
    pub version: ControllerVersion,
    /// Whether the arm is in remote control (scripts on port 30002 run); `false` records them
    /// and runs nothing, as a real controller in local mode does.
    pub remote_control: bool,
    /// `robot_mode` (7: RUNNING).
    pub robot_mode: i32,
    /// Something between the gripper's pads this wide, metres; `None`: nothing.
    pub object_width_m: Option<f64>,
    /// Input variables some other client holds (their setup answers `IN_USE`).
    pub inputs_in_use: Vec<String>,
    /// The gripper's stroke, metres.
    pub gripper_stroke_m: f64,
    /// Microseconds before each tick that the controller thread stops sleeping and yields
    /// until the tick instead (a steadier clock for benches, at the cost of CPU); 0: sleep.
    pub spin_us: u64,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        EmulatorConfig {
            initial_q: {
                use std::f64::consts::FRAC_PI_2 as H;
                [0.0, -H, H, -H, -H, 0.0]
            },
            max_joint_speed: std::f64::consts::PI,
            version: ControllerVersion {
                major: 5,
                minor: 11,
                bugfix: 0,
                build: 0,
            },
            remote_control: true,
            robot_mode: ROBOT_MODE_RUNNING,
            object_width_m: None,
            inputs_in_use: Vec::new(),
            gripper_stroke_m: 0.085,
            spin_us: 0,
        }
    }
}

/// A fault to inject.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// Safety mode PROTECTIVE_STOP: the arm halts, the program stops.
    ProtectiveStop,
    /// Safety mode ROBOT_EMERGENCY_STOP: the arm halts, the program stops.
    EmergencyStop,
    /// The speed scaling (the pendant's slider, a reduced mode), 0–1.
    SpeedScaling(f64),
    /// Every RTDE connection is closed.
    Disconnect,
    /// Data packages stop, the connections stay open (a hung controller or network).
    Silence,
}

struct OutputRecipe {
    recipe: Recipe,
    every: u64,
}

struct Conn {
    id: usize,
    writer: Arc<Mutex<TcpStream>>,
    output: Option<OutputRecipe>,
    inputs: HashMap<u8, Recipe>,
    started: bool,
}

struct Program {
    first: i32,
    last: i32,
    idle_ticks: u32,
}

struct Gripper {
    activated: bool,
    pos: f64,
    requested: u32,
    pre: u32,
    moving: bool,
    obj: u32,
    speed: u32,
}

struct State {
    config: EmulatorConfig,
    tick: u64,
    q: [f64; 6],
    qd: [f64; 6],
    target: [f64; 6],
    safety_mode: i32,
    robot_mode: i32,
    runtime_state: u32,
    speed_scaling: f64,
    program: Option<Program>,
    in_int: [i32; 48],
    in_double: [f64; 48],
    out_int: [i32; 48],
    scripts: Vec<String>,
    messages: Vec<TextMessage>,
    commands: Vec<u8>,
    watchdog_fired: bool,
    silent: bool,
    conns: Vec<Conn>,
    next_conn: usize,
    gripper: Gripper,
    gripper_commands: Vec<String>,
}

struct Shared {
    state: Mutex<State>,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panicked emulator thread leaves the data consistent enough for a test's report.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A running emulated controller; dropped, it stops its threads and closes its sockets.
pub struct Emulator {
    shared: Arc<Shared>,
    address: UrAddress,
    threads: Vec<JoinHandle<()>>,
}

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
#[error("the emulator cannot listen: {0}")]
pub struct EmulatorError(String);

impl Emulator {
    /// Starts the emulator on loopback ports of its own.
    pub fn start(config: EmulatorConfig) -> Result<Emulator, EmulatorError> {
        let bind = || {
            let l = TcpListener::bind("127.0.0.1:0").map_err(|e| EmulatorError(e.to_string()))?;
            l.set_nonblocking(true)
                .map_err(|e| EmulatorError(e.to_string()))?;
            let port = l
                .local_addr()
                .map_err(|e| EmulatorError(e.to_string()))?
                .port();
            Ok::<_, EmulatorError>((l, port))
        };
        let (rtde_l, rtde_port) = bind()?;
        let (script_l, script_port) = bind()?;
        let (gripper_l, gripper_port) = bind()?;
        let state = State::new(config);
        let shared = Arc::new(Shared {
            state: Mutex::new(state),
            stop: AtomicBool::new(false),
        });
        let spawn = |f: Box<dyn FnOnce() + Send>| std::thread::spawn(f);
        let threads = vec![
            spawn(Box::new({
                let s = shared.clone();
                move || control_loop(&s)
            })),
            spawn(Box::new({
                let s = shared.clone();
                move || accept_loop(&s, rtde_l, serve_rtde)
            })),
            spawn(Box::new({
                let s = shared.clone();
                move || accept_loop(&s, script_l, serve_script)
            })),
            spawn(Box::new({
                let s = shared.clone();
                move || accept_loop(&s, gripper_l, serve_gripper)
            })),
        ];
        Ok(Emulator {
            shared,
            address: UrAddress {
                host: "127.0.0.1".into(),
                rtde_port,
                script_port,
                gripper_port,
            },
            threads,
        })
    }

    /// Where the emulator listens.
    pub fn address(&self) -> UrAddress {
        self.address.clone()
    }

    /// The joints now.
    pub fn joints(&self) -> [f64; 6] {
        self.shared.lock().q
    }

    /// The scripts received on the secondary interface, in order.
    pub fn scripts(&self) -> Vec<String> {
        self.shared.lock().scripts.clone()
    }

    /// The package types received over RTDE, in order (data packages included).
    pub fn commands(&self) -> Vec<u8> {
        self.shared.lock().commands.clone()
    }

    /// Text messages clients sent.
    pub fn messages(&self) -> Vec<TextMessage> {
        self.shared.lock().messages.clone()
    }

    /// Lines received on the gripper socket, in order.
    pub fn gripper_commands(&self) -> Vec<String> {
        self.shared.lock().gripper_commands.clone()
    }

    /// Whether the emulated program's watchdog has stopped the arm.
    pub fn watchdog_fired(&self) -> bool {
        self.shared.lock().watchdog_fired
    }

    /// Whether the emulated control program runs.
    pub fn program_running(&self) -> bool {
        self.shared.lock().program.is_some()
    }

    /// `output_int_register_24`: the program's state.
    pub fn program_state(&self) -> i32 {
        self.shared.lock().out_int[script::STATE_REGISTER as usize]
    }

    /// The gripper's position, 0 (open) – 255 (closed).
    pub fn gripper_position(&self) -> f64 {
        self.shared.lock().gripper.pos
    }

    /// Puts something this wide between the pads, or takes it away.
    pub fn set_object(&self, width_m: Option<f64>) {
        self.shared.lock().config.object_width_m = width_m;
    }

    /// Injects a fault.
    pub fn inject(&self, fault: Fault) {
        let mut s = self.shared.lock();
        match fault {
            Fault::ProtectiveStop | Fault::EmergencyStop => {
                s.safety_mode = if fault == Fault::ProtectiveStop {
                    SAFETY_PROTECTIVE_STOP
                } else {
                    SAFETY_ROBOT_EMERGENCY_STOP
                };
                s.program = None;
                s.runtime_state = RUNTIME_STOPPED;
                s.target = s.q;
            }
            Fault::SpeedScaling(f) => s.speed_scaling = f.clamp(0.0, 1.0),
            Fault::Disconnect => {
                for c in s.conns.drain(..) {
                    if let Ok(w) = c.writer.lock() {
                        let _ = w.shutdown(Shutdown::Both);
                    }
                }
            }
            Fault::Silence => s.silent = true,
        }
    }

    /// Clears the safety stop, the speed scaling and a silence (a recovered controller; the
    /// program stays stopped).
    pub fn clear_faults(&self) {
        let mut s = self.shared.lock();
        s.safety_mode = SAFETY_NORMAL;
        s.speed_scaling = 1.0;
        s.silent = false;
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for c in self.shared.lock().conns.drain(..) {
            if let Ok(w) = c.writer.lock() {
                let _ = w.shutdown(Shutdown::Both);
            }
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Accepts connections until stopped, each served on a thread of its own.
fn accept_loop(shared: &Arc<Shared>, listener: TcpListener, serve: fn(Arc<Shared>, TcpStream)) {
    while !shared.stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let _ = stream.set_nodelay(true);
                let s = shared.clone();
                std::thread::spawn(move || serve(s, stream));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// The controller's clock: one step every [`PERIOD_S`], then the data packages.
fn control_loop(shared: &Arc<Shared>) {
    let period = Duration::from_secs_f64(PERIOD_S);
    let spin = Duration::from_micros(shared.lock().config.spin_us);
    let mut next = Instant::now();
    while !shared.stop.load(Ordering::SeqCst) {
        next += period;
        let now = Instant::now();
        if next > now {
            if next - now > spin {
                std::thread::sleep(next - now - spin);
            }
            while Instant::now() < next {
                std::thread::yield_now();
            }
        } else if now - next > period * 5 {
            // Far behind (the machine was busy): resume from now rather than burst.
            next = now;
        }
        let sends = {
            let mut s = shared.lock();
            step(&mut s);
            packages(&mut s)
        };
        let mut dead = Vec::new();
        for (id, writer, bytes) in sends {
            let ok = writer
                .lock()
                .map(|mut w| w.write_all(&bytes).is_ok())
                .unwrap_or(false);
            if !ok {
                dead.push(id);
            }
        }
        if !dead.is_empty() {
            shared.lock().conns.retain(|c| !dead.contains(&c.id));
        }
    }
}

/// One controller period: the program, the joints, the gripper.
fn step(s: &mut State) {
    s.tick += 1;
    let seq_reg = script::SEQUENCE_REGISTER as usize;
    let cmd_reg = script::COMMAND_REGISTER as usize;
    let state_reg = script::STATE_REGISTER as usize;
    let stop_now = |s: &mut State, state: i32| {
        s.target = s.q;
        s.out_int[state_reg] = state;
        s.program = None;
        s.runtime_state = RUNTIME_STOPPED;
    };
    if s.program.is_some() {
        let seq = s.in_int[seq_reg];
        if s.in_int[cmd_reg] == script::COMMAND_STOP {
            stop_now(s, script::STATE_STOPPED);
        } else if let Some(p) = s.program.as_mut() {
            if seq != p.last {
                p.last = seq;
                p.idle_ticks = 0;
                let mut target = [0.0; 6];
                for (t, r) in target.iter_mut().zip(script::TARGET_REGISTERS) {
                    *t = s.in_double[r as usize];
                }
                s.target = target;
                s.out_int[state_reg] = script::STATE_SERVOING;
                s.out_int[script::SEEN_REGISTER as usize] = seq;
            } else if p.last != p.first {
                p.idle_ticks += 1;
                if f64::from(p.idle_ticks) * PERIOD_S >= script::WATCHDOG_S - 1e-9 {
                    s.watchdog_fired = true;
                    stop_now(s, script::STATE_WATCHDOG);
                }
            }
        }
    }
    let moving = s.safety_mode == SAFETY_NORMAL || s.safety_mode == crate::SAFETY_REDUCED;
    let limit = s.config.max_joint_speed * s.speed_scaling * PERIOD_S;
    for i in 0..6 {
        let d = if moving {
            (s.target[i] - s.q[i]).clamp(-limit, limit)
        } else {
            0.0
        };
        s.q[i] += d;
        s.qd[i] = d / PERIOD_S;
    }
    let g = &mut s.gripper;
    if g.moving {
        let rate = 510.0 * f64::from(g.speed.max(25)) / 255.0 * PERIOD_S;
        let goal = f64::from(g.pre);
        let contact = s
            .config
            .object_width_m
            .map(|w| 255.0 * (1.0 - (w / s.config.gripper_stroke_m).clamp(0.0, 1.0)));
        let closing = goal > g.pos;
        let next = if closing {
            (g.pos + rate).min(goal)
        } else {
            (g.pos - rate).max(goal)
        };
        match contact {
            Some(c) if closing && next >= c && goal > c => {
                g.pos = c;
                g.moving = false;
                g.obj = 2;
            }
            _ if (next - goal).abs() < 1e-9 => {
                g.pos = goal;
                g.moving = false;
                g.obj = 3;
            }
            _ => g.pos = next,
        }
    }
}

/// The value of output variable `name` now.
fn output_value(s: &State, name: &str) -> Option<Value> {
    if let Some(n) = register(name, "output_int_register_") {
        return Some(Value::Int32(s.out_int[n]));
    }
    if let Some(n) = register(name, "input_int_register_") {
        return Some(Value::Int32(s.in_int[n]));
    }
    if let Some(n) = register(name, "input_double_register_") {
        return Some(Value::Double(s.in_double[n]));
    }
    if register(name, "output_double_register_").is_some() {
        return Some(Value::Double(0.0));
    }
    Some(match name {
        "timestamp" => Value::Double(s.tick as f64 * PERIOD_S),
        "actual_q" | "target_q" => Value::Vector6d(if name == "actual_q" { s.q } else { s.target }),
        "actual_qd" => Value::Vector6d(s.qd),
        "actual_TCP_pose" => Value::Vector6d(pose_to_ur(&ur5e_fk(&s.q))),
        "robot_mode" => Value::Int32(s.robot_mode),
        "safety_mode" | "safety_status" => Value::Int32(s.safety_mode),
        "runtime_state" => Value::Uint32(s.runtime_state),
        "speed_scaling" | "target_speed_fraction" => Value::Double(s.speed_scaling),
        "robot_status_bits" | "safety_status_bits" => Value::Uint32(0),
        "actual_digital_input_bits" | "actual_digital_output_bits" => Value::Uint64(0),
        "joint_mode" => Value::Vector6Int32([0; 6]),
        "actual_TCP_force" | "actual_TCP_speed" => Value::Vector6d([0.0; 6]),
        "tool_output_mode" => Value::Uint8(0),
        "is_power_on_robot" => Value::Bool(s.robot_mode >= 4),
        _ => return None,
    })
}

/// The type of input variable `name`, if there is one.
fn input_type(name: &str) -> Option<Type> {
    if register(name, "input_int_register_").is_some() {
        return Some(Type::Int32);
    }
    if register(name, "input_double_register_").is_some() {
        return Some(Type::Double);
    }
    Some(match name {
        "speed_slider_mask" => Type::Uint32,
        "speed_slider_fraction" => Type::Double,
        "standard_digital_output_mask" | "standard_digital_output" => Type::Uint8,
        _ => return None,
    })
}

/// `n` when `name` is `prefix` followed by a register number 0–47.
fn register(name: &str, prefix: &str) -> Option<usize> {
    name.strip_prefix(prefix)
        .and_then(|n| n.parse::<usize>().ok())
        .filter(|&n| n < 48)
}

/// The data packages due this tick.
fn packages(s: &mut State) -> Vec<(usize, Arc<Mutex<TcpStream>>, Vec<u8>)> {
    if s.silent {
        return Vec::new();
    }
    let mut out = Vec::new();
    for c in &s.conns {
        let Some(o) = c.output.as_ref().filter(|_| c.started) else {
            continue;
        };
        if !s.tick.is_multiple_of(o.every) {
            continue;
        }
        let values: Vec<Value> = o
            .recipe
            .names
            .iter()
            .map(|n| output_value(s, n).unwrap_or(Value::Double(0.0)))
            .collect();
        if let Some(bytes) = o
            .recipe
            .encode(&values)
            .ok()
            .and_then(|p| rtde::frame(rtde::DATA_PACKAGE, &p))
        {
            out.push((c.id, c.writer.clone(), bytes));
        }
    }
    out
}

/// One RTDE connection: answers requests, takes input data packages.
fn serve_rtde(shared: Arc<Shared>, stream: TcpStream) {
    let Ok(writer) = stream.try_clone() else {
        return;
    };
    let writer = Arc::new(Mutex::new(writer));
    let id = {
        let mut s = shared.lock();
        let id = s.next_conn;
        s.next_conn += 1;
        s.conns.push(Conn {
            id,
            writer: writer.clone(),
            output: None,
            inputs: HashMap::new(),
            started: false,
        });
        id
    };
    let mut stream = stream;
    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    'conn: while !shared.stop.load(Ordering::SeqCst) {
        match stream.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                // A dropped connection (Fault::Disconnect) is no longer listed.
                if !shared.lock().conns.iter().any(|c| c.id == id) {
                    break;
                }
                continue;
            }
            Err(_) => break,
        }
        loop {
            let package = match rtde::take_package(&mut buf) {
                Ok(Some(p)) => p,
                Ok(None) => break,
                Err(_) => break 'conn,
            };
            let answer = {
                let mut s = shared.lock();
                s.commands.push(package.kind);
                answer(&mut s, id, &package)
            };
            if let Some(bytes) = answer.and_then(|(k, p)| rtde::frame(k, &p)) {
                let ok = writer
                    .lock()
                    .map(|mut w| w.write_all(&bytes).is_ok())
                    .unwrap_or(false);
                if !ok {
                    break 'conn;
                }
            }
        }
    }
    shared.lock().conns.retain(|c| c.id != id);
    let _ = stream.shutdown(Shutdown::Both);
}

/// The answer to one package from connection `id`, if it has one.
fn answer(s: &mut State, id: usize, p: &rtde::Package) -> Option<(u8, Vec<u8>)> {
    let claimed: Vec<String> = s
        .conns
        .iter()
        .filter(|c| c.id != id)
        .flat_map(|c| c.inputs.values().flat_map(|r| r.names.clone()))
        .chain(s.config.inputs_in_use.iter().cloned())
        .collect();
    let version = s.config.version;
    let conn = s.conns.iter_mut().find(|c| c.id == id)?;
    let ok = |b: bool| Some((p.kind, vec![u8::from(b)]));
    match p.kind {
        rtde::REQUEST_PROTOCOL_VERSION => {
            let v = p.payload.get(..2).map(|b| u16::from_be_bytes([b[0], b[1]]));
            ok(matches!(v, Some(1 | 2)))
        }
        rtde::GET_URCONTROL_VERSION => {
            let mut out = Vec::new();
            for v in [version.major, version.minor, version.bugfix, version.build] {
                out.extend_from_slice(&v.to_be_bytes());
            }
            Some((p.kind, out))
        }
        rtde::SETUP_OUTPUTS => {
            let frequency = p
                .payload
                .get(..8)
                .map(|b| f64::from_be_bytes(b.try_into().unwrap_or([0; 8])))
                .unwrap_or(0.0);
            let names = names(p.payload.get(8..).unwrap_or(&[]));
            let probe = State::probe();
            let types: Vec<Option<Type>> = names
                .iter()
                .map(|n| output_value(&probe, n).map(|v| v.kind()))
                .collect();
            let valid = frequency > 0.0 && frequency <= 500.0 && types.iter().all(Option::is_some);
            let text: Vec<&str> = types
                .iter()
                .map(|t| t.map(Type::name).unwrap_or("NOT_FOUND"))
                .collect();
            if valid {
                conn.output = Some(OutputRecipe {
                    recipe: Recipe {
                        id: 1,
                        names: names.clone(),
                        types: types.into_iter().flatten().collect(),
                    },
                    every: (500.0 / frequency).round().max(1.0) as u64,
                });
            }
            let mut out = vec![u8::from(valid)];
            out.extend_from_slice(text.join(",").as_bytes());
            Some((p.kind, out))
        }
        rtde::SETUP_INPUTS => {
            let names = names(&p.payload);
            let text: Vec<&str> = names
                .iter()
                .map(|n| match input_type(n) {
                    None => "NOT_FOUND",
                    Some(_) if claimed.contains(n) => "IN_USE",
                    Some(t) => t.name(),
                })
                .collect();
            let valid = !names.is_empty() && text.iter().all(|t| Type::parse(t).is_some());
            let mut out = vec![0u8];
            if valid {
                let rid = u8::try_from(conn.inputs.len() + 1).unwrap_or(255);
                conn.inputs.insert(
                    rid,
                    Recipe {
                        id: rid,
                        names: names.clone(),
                        types: text.iter().filter_map(|t| Type::parse(t)).collect(),
                    },
                );
                out[0] = rid;
            }
            out.extend_from_slice(text.join(",").as_bytes());
            Some((p.kind, out))
        }
        rtde::START => {
            conn.started = true;
            ok(true)
        }
        rtde::PAUSE => {
            conn.started = false;
            ok(true)
        }
        rtde::DATA_PACKAGE => {
            let recipe = p
                .payload
                .first()
                .and_then(|rid| conn.inputs.get(rid))?
                .clone();
            if !conn.started {
                return None;
            }
            let values = recipe.decode(&p.payload).ok()?;
            for (name, value) in recipe.names.iter().zip(values) {
                if let Some(n) = register(name, "input_int_register_")
                    && let Value::Int32(v) = value
                {
                    s.in_int[n] = v;
                } else if let Some(n) = register(name, "input_double_register_")
                    && let Value::Double(v) = value
                {
                    s.in_double[n] = v;
                }
            }
            None
        }
        rtde::TEXT_MESSAGE => {
            if let Some(m) = TextMessage::decode(&p.payload) {
                s.messages.push(m);
            }
            None
        }
        _ => None,
    }
}

impl State {
    /// A state to ask output variables' types of.
    fn probe() -> State {
        State::new(EmulatorConfig::default())
    }

    /// The controller at power-on: joints at rest, no program.
    fn new(config: EmulatorConfig) -> State {
        State {
            tick: 0,
            q: config.initial_q,
            qd: [0.0; 6],
            target: config.initial_q,
            safety_mode: SAFETY_NORMAL,
            robot_mode: config.robot_mode,
            runtime_state: RUNTIME_STOPPED,
            speed_scaling: 1.0,
            program: None,
            in_int: [0; 48],
            in_double: [0.0; 48],
            out_int: [0; 48],
            scripts: Vec::new(),
            messages: Vec::new(),
            commands: Vec::new(),
            watchdog_fired: false,
            silent: false,
            conns: Vec::new(),
            next_conn: 0,
            gripper: Gripper {
                activated: false,
                pos: 0.0,
                requested: 0,
                pre: 0,
                moving: false,
                obj: 3,
                speed: 255,
            },
            gripper_commands: Vec::new(),
            config,
        }
    }
}

/// Comma-separated names.
fn names(bytes: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(bytes)
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

/// The secondary interface: records what it is sent; a trex program starts running.
fn serve_script(shared: Arc<Shared>, mut stream: TcpStream) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let mut text = Vec::new();
    let mut chunk = [0u8; 4096];
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline && !shared.stop.load(Ordering::SeqCst) {
        match stream.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => text.extend_from_slice(&chunk[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => break,
        }
    }
    let text = String::from_utf8_lossy(&text).into_owned();
    let mut s = shared.lock();
    let runs = s.config.remote_control
        && s.robot_mode == ROBOT_MODE_RUNNING
        && s.safety_mode == SAFETY_NORMAL
        && text.contains(&format!("def {}():", script::PROGRAM_NAME));
    s.scripts.push(text);
    if runs {
        let seq = s.in_int[script::SEQUENCE_REGISTER as usize];
        s.program = Some(Program {
            first: seq,
            last: seq,
            idle_ticks: 0,
        });
        s.target = s.q;
        s.out_int[script::STATE_REGISTER as usize] = script::STATE_RUNNING;
        s.runtime_state = RUNTIME_PLAYING;
    }
}

/// The Robotiq URCap's line protocol.
fn serve_gripper(shared: Arc<Shared>, stream: TcpStream) {
    let Ok(mut writer) = stream.try_clone() else {
        return;
    };
    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    while !shared.stop.load(Ordering::SeqCst) {
        match reader.read_line(&mut line) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue;
            }
            Err(_) => break,
        }
        if !line.ends_with('\n') {
            continue;
        }
        let command = line.trim().to_string();
        line.clear();
        let answer = {
            let mut s = shared.lock();
            s.gripper_commands.push(command.clone());
            gripper_answer(&mut s, &command)
        };
        if writer.write_all(format!("{answer}\n").as_bytes()).is_err() {
            break;
        }
    }
}

fn gripper_answer(s: &mut State, command: &str) -> String {
    let words: Vec<&str> = command.split_whitespace().collect();
    let g = &mut s.gripper;
    match words.as_slice() {
        ["SET", var, value] => {
            let Ok(v) = value.parse::<u32>() else {
                return "?".into();
            };
            match *var {
                "ACT" => g.activated = v == 1,
                "POS" => g.requested = v.min(255),
                "SPE" => g.speed = v.min(255),
                "FOR" => {}
                "GTO" if v == 1 && g.activated => {
                    g.pre = g.requested;
                    g.moving = true;
                    g.obj = 0;
                }
                "GTO" => {}
                _ => return "?".into(),
            }
            "ack".into()
        }
        ["GET", var] => {
            let v = match *var {
                "POS" => g.pos.round() as u32,
                "OBJ" => g.obj,
                "PRE" => g.pre,
                "STA" => {
                    if g.activated {
                        3
                    } else {
                        0
                    }
                }
                "ACT" => u32::from(g.activated),
                "GTO" => u32::from(g.moving),
                _ => return "?".into(),
            };
            format!("{var} {v}")
        }
        _ => "?".into(),
    }
}

/// The UR5e's flange in its base frame at joints `q` (the published DH parameters).
pub fn ur5e_fk(q: &[f64; 6]) -> Isometry3<f64> {
    use std::f64::consts::FRAC_PI_2;
    const D: [f64; 6] = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996];
    const A: [f64; 6] = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0];
    const ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];
    let mut t = Isometry3::identity();
    for i in 0..6 {
        let rot_z = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i]);
        let rot_x = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), ALPHA[i]);
        let link = Isometry3::from_parts(Translation3::new(0.0, 0.0, D[i]), rot_z)
            * Isometry3::from_parts(Translation3::new(A[i], 0.0, 0.0), rot_x);
        t *= link;
    }
    t
}

//! [`UrRobot`]: a UR arm as a [`trex_cell::Robot`] over RTDE and the control program.

use crate::gripper::{Gripper, Motion, NoGripper, Robotiq, RobotiqConfig};
use crate::rtde::{DATA_PACKAGE, Recipe, RtdeClient, RtdeError, Value, write_package};
use crate::script::{self, COMMAND_SERVO, COMMAND_STOP};
use crate::{UrAddress, UrError};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::io::Write;
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use trex_cell::{Grip, Notice, Robot, RobotError, RobotState};

/// The output recipe: what the controller reports every period.
pub const OUTPUTS: [&str; 10] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "speed_scaling",
    "output_int_register_24",
    "output_int_register_25",
];

/// The input recipe: the six targets, the sequence counter, the command.
pub const INPUTS: [&str; 8] = [
    "input_double_register_24",
    "input_double_register_25",
    "input_double_register_26",
    "input_double_register_27",
    "input_double_register_28",
    "input_double_register_29",
    "input_int_register_24",
    "input_int_register_25",
];

/// `robot_mode`: RUNNING (powered, brakes released).
pub const ROBOT_MODE_RUNNING: i32 = 7;
/// `safety_mode`: NORMAL.
pub const SAFETY_NORMAL: i32 = 1;
/// `safety_mode`: REDUCED (still moving, slower).
pub const SAFETY_REDUCED: i32 = 2;
/// `safety_mode`: PROTECTIVE_STOP.
pub const SAFETY_PROTECTIVE_STOP: i32 = 3;
/// `safety_mode`: ROBOT_EMERGENCY_STOP.
pub const SAFETY_ROBOT_EMERGENCY_STOP: i32 = 7;
/// `runtime_state`: PLAYING (a program runs).
pub const RUNTIME_PLAYING: u32 = 2;

/// The name of a `robot_mode` value.
pub fn robot_mode_name(mode: i32) -> &'static str {
    match mode {
        -1 => "NO_CONTROLLER",
        0 => "DISCONNECTED",
        1 => "CONFIRM_SAFETY",
        2 => "BOOTING",
        3 => "POWER_OFF",
        4 => "POWER_ON",
        5 => "IDLE",
        6 => "BACKDRIVE",
        7 => "RUNNING",
        8 => "UPDATING_FIRMWARE",
        _ => "UNKNOWN",
    }
}

/// The name of a `runtime_state` value.
pub fn runtime_state_name(state: u32) -> &'static str {
    match state {
        0 => "STOPPING",
        1 => "STOPPED",
        2 => "PLAYING",
        3 => "PAUSING",
        4 => "PAUSED",
        5 => "RESUMING",
        _ => "UNKNOWN",
    }
}

/// One output package, read.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// The controller's clock, seconds since it started.
    pub timestamp: f64,
    /// Joint positions, radians.
    pub q: [f64; 6],
    /// Joint velocities, rad/s.
    pub qd: [f64; 6],
    /// The TCP in the base frame.
    pub tcp: Isometry3<f64>,
    /// `robot_mode`.
    pub robot_mode: i32,
    /// `safety_mode`.
    pub safety_mode: i32,
    /// `runtime_state`.
    pub runtime_state: u32,
    /// `speed_scaling`, 0–1.
    pub speed_scaling: f64,
    /// The control program's state ([`script::STATE_RUNNING`] …).
    pub program_state: i32,
    /// The last sequence number the program servoed to.
    pub seen: i32,
}

impl Status {
    /// Reads the values of an [`OUTPUTS`] package.
    pub fn from_values(recipe: &Recipe, values: &[Value]) -> Result<Status, String> {
        let get = |name: &str| -> Result<&Value, String> {
            recipe
                .index(name)
                .and_then(|i| values.get(i))
                .ok_or_else(|| format!("the output package has no {name}"))
        };
        let num = |name: &str| -> Result<f64, String> {
            get(name)?
                .as_f64()
                .ok_or_else(|| format!("{name} is not a number"))
        };
        let vec6 = |name: &str| -> Result<[f64; 6], String> {
            get(name)?
                .as_vector6()
                .ok_or_else(|| format!("{name} is not a VECTOR6D"))
        };
        let pose = vec6("actual_TCP_pose")?;
        Ok(Status {
            timestamp: num("timestamp")?,
            q: vec6("actual_q")?,
            qd: vec6("actual_qd")?,
            tcp: pose_from_ur(pose),
            robot_mode: num("robot_mode")? as i32,
            safety_mode: num("safety_mode")? as i32,
            runtime_state: num("runtime_state")? as u32,
            speed_scaling: num("speed_scaling")?,
            program_state: num("output_int_register_24")? as i32,
            seen: num("output_int_register_25")? as i32,
        })
    }
}

/// A UR pose `[x, y, z, rx, ry, rz]` (metres, rotation vector) as an isometry.
pub fn pose_from_ur(p: [f64; 6]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(p[3], p[4], p[5])),
    )
}

/// An isometry as a UR pose `[x, y, z, rx, ry, rz]`.
pub fn pose_to_ur(pose: &Isometry3<f64>) -> [f64; 6] {
    let t = pose.translation.vector;
    let r = pose.rotation.scaled_axis();
    [t.x, t.y, t.z, r.x, r.y, r.z]
}

/// Which gripper the arm carries.
#[derive(Debug, Clone, PartialEq)]
pub enum GripperChoice {
    /// A Robotiq 2F over its URCap socket (the address's gripper port).
    Robotiq(RobotiqConfig),
    /// None: closing holds nothing.
    None,
}

/// How the arm is driven.
#[derive(Debug, Clone, PartialEq)]
pub struct UrConfig {
    /// The fastest any joint target may move, rad/s (`--max-speed`); a faster step is refused.
    pub max_speed_rad_s: f64,
    /// The farthest a target may be from the measured joints, radians; farther is a jump,
    /// refused.
    pub max_jump_rad: f64,
    /// How long connecting to each port may take.
    pub connect_timeout: Duration,
    /// With no output package for this long the connection counts as dropped.
    pub package_timeout: Duration,
    /// How long the control program may take to report that it runs.
    pub program_timeout: Duration,
    /// How long a gripper motion may take.
    pub gripper_timeout: Duration,
    /// While the host sends no target of its own (it perceives, solves, waits on something),
    /// a keep-alive thread sends its last one again whenever nothing was written for a
    /// period and a half, for at most this long, so that the control program's watchdog does
    /// not stop an arm the host holds still; past it the watchdog stops the arm. The default,
    /// 15 s, outlasts the solver's per-stage deadline (10 s). Zero: no keep-alive (the
    /// watchdog stops the arm [`script::WATCHDOG_S`] after the host's last target).
    pub hold_limit: Duration,
    /// The output rate, Hz; `None`: 500 on e-Series (controller major ≥ 5), 125 on CB3.
    pub frequency: Option<f64>,
    /// The gripper.
    pub gripper: GripperChoice,
}

impl Default for UrConfig {
    fn default() -> Self {
        UrConfig {
            max_speed_rad_s: 1.0,
            max_jump_rad: 0.2,
            connect_timeout: Duration::from_secs(2),
            package_timeout: Duration::from_millis(300),
            program_timeout: Duration::from_secs(3),
            gripper_timeout: Duration::from_secs(5),
            hold_limit: Duration::from_secs(15),
            frequency: None,
            gripper: GripperChoice::Robotiq(RobotiqConfig::default()),
        }
    }
}

/// Why servoing ended, kept so that every later call says the same.
#[derive(Debug, Clone)]
enum Latched {
    Stopped(String),
    Disconnected(String),
}

impl Latched {
    fn error(&self) -> RobotError {
        match self {
            Latched::Stopped(s) => RobotError::Stopped(s.clone()),
            Latched::Disconnected(s) => RobotError::Disconnected(s.clone()),
        }
    }
}

/// The input package the host and the keep-alive thread both write: the targets, the
/// counter, the command, and the connection's write half.
struct Feed {
    writer: TcpStream,
    inputs: Recipe,
    target: [f64; 6],
    seq: i32,
    command: i32,
    /// When a package was last written, by either.
    written: Instant,
    /// When the host last sent a target of its own; `None` before its first, and once the
    /// host has given up on the arm (nothing is held for it then).
    sent: Option<Instant>,
    write_timeout: Duration,
    /// Why a write failed, by either: a package may have gone out in part, so nothing more
    /// is written (another would be read misframed, targets included).
    broken: Option<String>,
}

impl Feed {
    fn write(&mut self) -> Result<(), String> {
        if let Some(why) = &self.broken {
            return Err(why.clone());
        }
        let mut values: Vec<Value> = self.target.iter().map(|&q| Value::Double(q)).collect();
        values.push(Value::Int32(self.seq));
        values.push(Value::Int32(self.command));
        let payload = self.inputs.encode(&values)?;
        let deadline = Instant::now() + self.write_timeout;
        if let Err(e) = write_package(&mut self.writer, DATA_PACKAGE, &payload, deadline) {
            let why = format!("writing the targets: {e}");
            self.broken = Some(why.clone());
            return Err(why);
        }
        self.written = Instant::now();
        Ok(())
    }
}

/// The feed, locked. A panic elsewhere while it was held cannot leave it half-written (each
/// field is plain data set whole), so a poisoned lock is taken as it is.
fn lock(feed: &Mutex<Feed>) -> MutexGuard<'_, Feed> {
    feed.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Sends the host's last target again (the counter moved, so the program's watchdog stays
/// fed) whenever the host has written nothing for a period and a half, until the host's own
/// last target is `hold` old, the command is no longer to servo, or `stop` is set.
fn keep_alive(feed: Arc<Mutex<Feed>>, stop: Arc<AtomicBool>, period: Duration, hold: Duration) {
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(period);
        let mut f = lock(&feed);
        let Some(sent) = f.sent else { continue };
        let now = Instant::now();
        let quiet = now.duration_since(f.written) >= period * 3 / 2;
        if f.command != COMMAND_SERVO || !quiet || now.duration_since(sent) > hold {
            continue;
        }
        f.seq = f.seq.wrapping_add(1);
        // A failed write is kept in the feed: the host's next write reports it.
        if f.write().is_err() {
            return;
        }
    }
}

/// The keep-alive thread and its stop flag.
struct KeepAlive {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

/// A UR arm driven through RTDE and the control program ([`script::control_program`]).
///
/// The host streams one target per period ([`Robot::servo`]); while it sends none (it
/// perceives or solves between two), a keep-alive thread holds the arm at the last one for
/// up to [`UrConfig::hold_limit`]. Past that, or if the process or the link dies, the control
/// program's watchdog stops the arm within [`script::WATCHDOG_S`].
pub struct UrRobot {
    rtde: RtdeClient,
    outputs: Recipe,
    feed: Arc<Mutex<Feed>>,
    keep_alive: Option<KeepAlive>,
    address: UrAddress,
    config: UrConfig,
    period_s: f64,
    /// The controller's timestamp when the cell was set up.
    t0: f64,
    status: Status,
    gripper: Box<dyn Gripper>,
    /// The opening the gripper last reported at the end of a motion (none before the first).
    opening_m: Option<f64>,
    latched: Option<Latched>,
    /// The speed scaling last reported in a notice.
    scaling: f64,
    program: String,
}

impl UrRobot {
    /// Connects: RTDE (negotiation, recipes, start), checks the arm runs, starts the
    /// gripper, sends the control program and waits until it reports that it runs.
    pub fn connect(address: &UrAddress, config: UrConfig) -> Result<UrRobot, UrError> {
        let rtde_err = |e: RtdeError| UrError::Rtde(e.to_string());
        let mut rtde =
            RtdeClient::connect(&address.host, address.rtde_port, config.connect_timeout)
                .map_err(rtde_err)?;
        let version = rtde.controller_version().map_err(rtde_err)?;
        let frequency = config
            .frequency
            .unwrap_or(if version.major >= 5 { 500.0 } else { 125.0 });
        let outputs = rtde.setup_outputs(frequency, &OUTPUTS).map_err(rtde_err)?;
        let inputs = rtde.setup_inputs(&INPUTS).map_err(rtde_err)?;
        rtde.start().map_err(rtde_err)?;
        let status = receive(&mut rtde, &outputs, config.connect_timeout).map_err(rtde_err)?;
        if status.robot_mode != ROBOT_MODE_RUNNING {
            return Err(UrError::NotReady(format!(
                "{}: robot mode is {} ({}), not RUNNING: power the arm on and release the brakes",
                address,
                robot_mode_name(status.robot_mode),
                status.robot_mode
            )));
        }
        if let Some(fault) = safety_fault(status.safety_mode, 0.0) {
            return Err(UrError::NotReady(format!("{address}: {fault}")));
        }
        let period_s = 1.0 / frequency;
        let writer = rtde.writer().map_err(rtde_err)?;
        // Bounded, so that neither the host nor the keep-alive can block on a stalled link
        // while holding the feed.
        writer
            .set_write_timeout(Some(config.package_timeout))
            .map_err(|e| UrError::Rtde(format!("{}: {e}", rtde.addr())))?;
        let feed = Feed {
            writer,
            inputs,
            target: status.q,
            seq: 0,
            command: COMMAND_SERVO,
            written: Instant::now(),
            sent: None,
            write_timeout: config.package_timeout,
            broken: None,
        };
        let mut robot = UrRobot {
            rtde,
            outputs,
            feed: Arc::new(Mutex::new(feed)),
            keep_alive: None,
            address: address.clone(),
            period_s,
            t0: status.timestamp,
            scaling: 1.0,
            status,
            gripper: Box::new(NoGripper),
            opening_m: None,
            latched: None,
            program: script::control_program(period_s),
            config,
        };
        // The first package: the counter the program starts from, the arm where it stands.
        lock(&robot.feed)
            .write()
            .map_err(|e| UrError::Rtde(format!("{}: {e}", robot.rtde.addr())))?;
        robot.gripper = match &robot.config.gripper {
            GripperChoice::Robotiq(c) => Box::new(
                Robotiq::connect(&address.host, address.gripper_port, c.clone())
                    .map_err(|e| UrError::Gripper(e.to_string()))?,
            ),
            GripperChoice::None => Box::new(NoGripper),
        };
        robot.send_program()?;
        robot.wait_for_program()?;
        if !robot.config.hold_limit.is_zero() {
            let stop = Arc::new(AtomicBool::new(false));
            let (feed, flag) = (robot.feed.clone(), stop.clone());
            let period = Duration::from_secs_f64(period_s);
            let hold = robot.config.hold_limit;
            let thread = std::thread::Builder::new()
                .name("ur-keep-alive".into())
                .spawn(move || keep_alive(feed, flag, period, hold))
                .map_err(|e| UrError::Rtde(format!("cannot start the keep-alive thread: {e}")))?;
            robot.keep_alive = Some(KeepAlive { stop, thread });
        }
        Ok(robot)
    }

    /// The control program this robot runs.
    pub fn program(&self) -> &str {
        &self.program
    }

    /// The newest output package.
    pub fn status(&self) -> &Status {
        &self.status
    }

    /// The TCP in the base frame, as the controller measures it.
    pub fn tcp(&self) -> Isometry3<f64> {
        self.status.tcp
    }

    /// The address connected to.
    pub fn address(&self) -> &UrAddress {
        &self.address
    }

    /// The host's last target (the feed's: the keep-alive only re-sends it).
    fn target(&self) -> [f64; 6] {
        lock(&self.feed).target
    }

    /// Sends `target` as the host's, with the next counter value and `command`.
    fn write_inputs(&mut self, target: [f64; 6], command: i32) -> Result<(), String> {
        let mut f = lock(&self.feed);
        f.target = target;
        f.seq = f.seq.wrapping_add(1);
        f.command = command;
        f.sent = Some(Instant::now());
        f.write().map_err(|e| format!("{}: {e}", self.rtde.addr()))
    }

    /// Nothing more is held for the host: the keep-alive stops, and the watchdog stops the
    /// arm unless the host sends a stop first.
    fn release(&self) {
        lock(&self.feed).sent = None;
    }

    fn send_program(&mut self) -> Result<(), UrError> {
        let host = &self.address.host;
        let port = self.address.script_port;
        let fail = |why: String| UrError::Script(format!("{host}:{port}: {why}"));
        let mut stream = crate::rtde::connect(host, port, self.config.connect_timeout)
            .map_err(|e| fail(e.to_string()))?;
        stream
            .set_write_timeout(Some(self.config.connect_timeout))
            .map_err(|e| fail(e.to_string()))?;
        stream
            .write_all(self.program.as_bytes())
            .and_then(|_| stream.flush())
            .map_err(|e| fail(format!("sending the control program: {e}")))?;
        let _ = stream.shutdown(std::net::Shutdown::Write);
        Ok(())
    }

    fn wait_for_program(&mut self) -> Result<(), UrError> {
        let deadline = Instant::now() + self.config.program_timeout;
        loop {
            let s = &self.status;
            if s.runtime_state == RUNTIME_PLAYING && s.program_state == script::STATE_RUNNING {
                return Ok(());
            }
            if Instant::now() >= deadline {
                return Err(UrError::NotReady(format!(
                    "the control program sent to {}:{} did not report running within {} ms \
                     (runtime state {}, program state {}): is the robot in remote control mode \
                     (e-Series: the pendant's top right) and no other program running?",
                    self.address.host,
                    self.address.script_port,
                    self.config.program_timeout.as_millis(),
                    runtime_state_name(s.runtime_state),
                    s.program_state
                )));
            }
            self.status = receive(&mut self.rtde, &self.outputs, self.config.package_timeout)
                .map_err(|e| UrError::Rtde(e.to_string()))?;
        }
    }

    fn time(&self) -> f64 {
        self.status.timestamp - self.t0
    }

    /// The stop or fault the status shows, if any.
    fn fault(&self) -> Option<String> {
        let s = &self.status;
        let t = self.time();
        if let Some(f) = safety_fault(s.safety_mode, t) {
            return Some(f);
        }
        if s.robot_mode != ROBOT_MODE_RUNNING {
            return Some(format!(
                "robot mode {} at t={t:.3} s",
                robot_mode_name(s.robot_mode)
            ));
        }
        match s.program_state {
            script::STATE_WATCHDOG => {
                let hold = self.config.hold_limit;
                let why = if hold.is_zero() {
                    String::new()
                } else {
                    format!(
                        ": the host had sent no target of its own for {} ms, the longest it is held, or the link stalled",
                        hold.as_millis()
                    )
                };
                return Some(format!(
                    "the control program's watchdog stopped the arm at t={t:.3} s (no new target for {} s{why})",
                    script::WATCHDOG_S
                ));
            }
            script::STATE_STOPPED => {
                return Some(format!(
                    "the control program stopped on command at t={t:.3} s"
                ));
            }
            _ => {}
        }
        if s.runtime_state != RUNTIME_PLAYING {
            return Some(format!(
                "the control program stopped at t={t:.3} s (runtime state {})",
                runtime_state_name(s.runtime_state)
            ));
        }
        None
    }

    fn latch(&mut self, l: Latched) -> RobotError {
        self.release();
        let e = l.error();
        self.latched = Some(l);
        e
    }

    /// Sends the current target again (the counter moves, so the watchdog stays fed) and
    /// waits a period.
    fn hold(&mut self) -> Result<Vec<Notice>, RobotError> {
        let q = self.target();
        self.servo(&q)
    }

    /// Runs a gripper motion, holding the arm meanwhile.
    fn grip(&mut self, close: bool) -> Result<Motion, RobotError> {
        if let Some(l) = &self.latched {
            return Err(l.error());
        }
        let started = if close {
            self.gripper.start_close()
        } else {
            self.gripper.start_open()
        };
        started.map_err(|e| RobotError::Disconnected(e.to_string()))?;
        let deadline = Instant::now() + self.config.gripper_timeout;
        let mut k = 0usize;
        loop {
            self.hold()?;
            k += 1;
            if k.is_multiple_of(5) {
                let m = self
                    .gripper
                    .motion()
                    .map_err(|e| RobotError::Disconnected(e.to_string()))?;
                if let Motion::Stalled { width_m } | Motion::Reached { width_m } = m {
                    self.opening_m = Some(width_m);
                }
                if m != Motion::Moving {
                    return Ok(m);
                }
                if Instant::now() >= deadline {
                    return Err(RobotError::Stopped(format!(
                        "the gripper did not finish {} within {} ms",
                        if close { "closing" } else { "opening" },
                        self.config.gripper_timeout.as_millis()
                    )));
                }
            }
        }
    }
}

/// The stop a `safety_mode` means, if it is one.
fn safety_fault(mode: i32, t: f64) -> Option<String> {
    let what = match mode {
        SAFETY_NORMAL | SAFETY_REDUCED => return None,
        SAFETY_PROTECTIVE_STOP => "protective stop",
        4 => "safety recovery mode",
        5 | 12 => "safeguard stop",
        6 => "system emergency stop",
        SAFETY_ROBOT_EMERGENCY_STOP => "emergency stop",
        8 => "safety violation",
        9 => "safety fault",
        13 => "three-position enabling stop",
        _ => "safety mode not normal",
    };
    Some(format!("{what} at t={t:.3} s (safety mode {mode})"))
}

fn receive(
    rtde: &mut RtdeClient,
    outputs: &Recipe,
    timeout: Duration,
) -> Result<Status, RtdeError> {
    let values = rtde.receive(timeout)?;
    Status::from_values(outputs, &values).map_err(|why| RtdeError::Protocol {
        addr: rtde.addr().to_string(),
        why,
    })
}

impl Robot for UrRobot {
    fn period_s(&self) -> f64 {
        self.period_s
    }

    fn state(&self) -> RobotState {
        RobotState {
            q: self.status.q.to_vec(),
            time_s: self.time(),
            held: None,
            gripper_opening_m: self.opening_m,
        }
    }

    fn servo(&mut self, q: &[f64]) -> Result<Vec<Notice>, RobotError> {
        if let Some(l) = &self.latched {
            return Err(l.error());
        }
        if q.len() != 6 || q.iter().any(|x| !x.is_finite()) {
            return Err(RobotError::Refused(format!(
                "a UR target is six finite joint angles, given {q:?}"
            )));
        }
        // Packages that came while the host was away are read first: the jump check is then
        // against where the arm is now, a fault meanwhile stops here, and the package read
        // after the write is the controller's answer to it (but for one already in flight),
        // not an old one that would let the next target follow within the same controller
        // period.
        match self.rtde.poll() {
            Ok(Some(values)) => match Status::from_values(&self.outputs, &values) {
                Ok(s) => self.status = s,
                Err(why) => return Err(self.latch(Latched::Disconnected(why))),
            },
            Ok(None) => {}
            Err(e) => return Err(self.latch(Latched::Disconnected(e.to_string()))),
        }
        if let Some(f) = self.fault() {
            return Err(self.latch(Latched::Stopped(f)));
        }
        let last_target = self.target();
        for (i, ((&to, &measured), &last)) in
            q.iter().zip(&self.status.q).zip(&last_target).enumerate()
        {
            let off = (to - measured).abs();
            if off > self.config.max_jump_rad {
                return Err(RobotError::Refused(format!(
                    "joint {} target {to:.4} rad is {off:.4} rad from the measured {measured:.4} rad \
                     (a jump: more than {} rad)",
                    i + 1,
                    self.config.max_jump_rad
                )));
            }
            let speed = (to - last).abs() / self.period_s;
            if speed > self.config.max_speed_rad_s * (1.0 + 1e-6) + 1e-9 {
                return Err(RobotError::Refused(format!(
                    "joint {} would move at {speed:.3} rad/s, more than --max-speed {} rad/s",
                    i + 1,
                    self.config.max_speed_rad_s
                )));
            }
        }
        let target = std::array::from_fn(|i| q[i]);
        if let Err(e) = self.write_inputs(target, COMMAND_SERVO) {
            return Err(self.latch(Latched::Disconnected(e)));
        }
        match receive(&mut self.rtde, &self.outputs, self.config.package_timeout) {
            Ok(s) => self.status = s,
            Err(e) => return Err(self.latch(Latched::Disconnected(e.to_string()))),
        }
        if let Some(f) = self.fault() {
            return Err(self.latch(Latched::Stopped(f)));
        }
        let mut notices = Vec::new();
        let time_s = self.time();
        let s = self.status.speed_scaling;
        if (s - self.scaling).abs() > 0.01 {
            self.scaling = s;
            notices.push(Notice {
                time_s,
                what: if s < 0.99 {
                    format!(
                        "speed scaling {:.0}%: the arm runs slower than the trajectory (speed slider or reduced mode)",
                        s * 100.0
                    )
                } else {
                    format!("speed scaling back to {:.0}%", s * 100.0)
                },
            });
        }
        for m in self.rtde.take_messages() {
            notices.push(Notice {
                time_s,
                what: format!("controller: {}: {}", m.source, m.message),
            });
        }
        Ok(notices)
    }

    fn close_gripper(&mut self) -> Result<Grip, RobotError> {
        Ok(match self.grip(true)? {
            Motion::Stalled { width_m } => Grip::Holding {
                object: None,
                width_m,
            },
            _ => Grip::Empty,
        })
    }

    fn open_gripper(&mut self) -> Result<Option<String>, RobotError> {
        self.grip(false)?;
        Ok(None)
    }

    fn stop(&mut self) {
        let here = self.status.q;
        if matches!(self.latched, Some(Latched::Disconnected(_))) {
            // Best effort, not waited for: the link may still carry a stop.
            let _ = self.write_inputs(here, COMMAND_STOP);
            self.release();
            return;
        }
        if self.write_inputs(here, COMMAND_STOP).is_ok()
            && let Ok(s) = receive(&mut self.rtde, &self.outputs, self.config.package_timeout)
        {
            self.status = s;
        }
        if self.latched.is_none() {
            self.latched = Some(Latched::Stopped("stopped on request".into()));
        }
    }
}

impl Drop for UrRobot {
    fn drop(&mut self) {
        self.stop();
        if let Some(k) = self.keep_alive.take() {
            k.stop.store(true, Ordering::Relaxed);
            let _ = k.thread.join();
        }
        let _ = self.rtde.pause();
        self.rtde.shutdown();
    }
}

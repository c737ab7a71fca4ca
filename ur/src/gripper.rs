//! Grippers a UR arm carries: the [`Gripper`] trait, the Robotiq 2F over its URCap socket
//! ([`Robotiq`], port 63352), and [`NoGripper`].
//!
//! The Robotiq URCap serves a line protocol: `SET ACT 1`, `SET GTO 1`, `SET POS n` (0 open …
//! 255 closed), `SET SPE n`, `SET FOR n` are answered `ack`; `GET POS` is answered `POS n`,
//! `GET OBJ` `OBJ n` (0 moving, 1 stopped on an object while opening, 2 stopped on an object
//! while closing, 3 at the requested position with nothing in the way), `GET STA` `STA n`
//! (3 once activated), `GET PRE` `PRE n` (the position requested).

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::time::Duration;

/// The Robotiq URCap's port.
pub const ROBOTIQ_PORT: u16 = 63352;

/// Why the gripper failed.
#[derive(Debug, thiserror::Error)]
pub enum GripperError {
    /// Could not connect.
    #[error("cannot connect to the gripper at {addr}: {why}")]
    Connect {
        /// `host:port`.
        addr: String,
        /// What the system said.
        why: String,
    },
    /// The connection failed, or an answer was not what the protocol says.
    #[error("gripper at {addr}: {why}")]
    Protocol {
        /// `host:port`.
        addr: String,
        /// What happened.
        why: String,
    },
}

/// Where a commanded motion is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// The fingers are moving.
    Moving,
    /// The fingers stopped on something this wide (metres).
    Stalled {
        /// The opening.
        width_m: f64,
    },
    /// The fingers reached the commanded position with nothing in the way.
    Reached {
        /// The opening.
        width_m: f64,
    },
}

/// A gripper that closes and opens on command and reports where its motion is. Commands
/// return at once: the arm keeps streaming while the fingers move.
pub trait Gripper {
    /// Starts closing.
    fn start_close(&mut self) -> Result<(), GripperError>;
    /// Starts opening.
    fn start_open(&mut self) -> Result<(), GripperError>;
    /// Where the last commanded motion is.
    fn motion(&mut self) -> Result<Motion, GripperError>;
}

/// No gripper: closing holds nothing, opening does nothing.
pub struct NoGripper;

impl Gripper for NoGripper {
    fn start_close(&mut self) -> Result<(), GripperError> {
        Ok(())
    }
    fn start_open(&mut self) -> Result<(), GripperError> {
        Ok(())
    }
    fn motion(&mut self) -> Result<Motion, GripperError> {
        Ok(Motion::Reached { width_m: 0.0 })
    }
}

/// How a Robotiq gripper is driven.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotiqConfig {
    /// The stroke: the opening at position 0, metres (0.085 for the 2F-85, 0.14 for the 2F-140).
    pub stroke_m: f64,
    /// Speed, 0–255.
    pub speed: u8,
    /// Force, 0–255.
    pub force: u8,
    /// How long an answer may take.
    pub timeout: Duration,
}

impl Default for RobotiqConfig {
    fn default() -> Self {
        RobotiqConfig {
            stroke_m: 0.085,
            speed: 255,
            force: 100,
            timeout: Duration::from_secs(2),
        }
    }
}

/// A Robotiq 2F gripper over the URCap's socket.
pub struct Robotiq {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
    addr: String,
    config: RobotiqConfig,
}

impl Robotiq {
    /// Connects to the URCap at `host:port`, activates the gripper and sets speed and force.
    pub fn connect(host: &str, port: u16, config: RobotiqConfig) -> Result<Robotiq, GripperError> {
        let addr = format!("{host}:{port}");
        let stream = crate::rtde::connect(host, port, config.timeout).map_err(|e| {
            GripperError::Connect {
                addr: addr.clone(),
                why: match e {
                    crate::rtde::RtdeError::Connect { why, .. } => why,
                    e => e.to_string(),
                },
            }
        })?;
        let fail = |why: std::io::Error| GripperError::Connect {
            addr: addr.clone(),
            why: why.to_string(),
        };
        stream
            .set_read_timeout(Some(config.timeout))
            .map_err(fail)?;
        let writer = stream.try_clone().map_err(fail)?;
        let mut gripper = Robotiq {
            reader: BufReader::new(stream),
            writer,
            addr,
            config,
        };
        gripper.set("ACT", 1)?;
        gripper.set("SPE", u32::from(gripper.config.speed))?;
        gripper.set("FOR", u32::from(gripper.config.force))?;
        Ok(gripper)
    }

    fn error(&self, why: impl Into<String>) -> GripperError {
        GripperError::Protocol {
            addr: self.addr.clone(),
            why: why.into(),
        }
    }

    /// Sends one line and reads the answer line.
    fn ask(&mut self, line: &str) -> Result<String, GripperError> {
        self.writer
            .write_all(format!("{line}\n").as_bytes())
            .map_err(|e| self.error(format!("sending {line:?}: {e}")))?;
        let mut answer = String::new();
        match self.reader.read_line(&mut answer) {
            Ok(0) => Err(self.error(format!("the connection closed after {line:?}"))),
            Ok(_) => Ok(answer.trim().to_string()),
            Err(e) => Err(self.error(format!("no answer to {line:?}: {e}"))),
        }
    }

    /// `SET VAR n`, expecting `ack`.
    fn set(&mut self, var: &str, value: u32) -> Result<(), GripperError> {
        let line = format!("SET {var} {value}");
        let answer = self.ask(&line)?;
        if answer != "ack" {
            return Err(self.error(format!("{line:?} was answered {answer:?}, not \"ack\"")));
        }
        Ok(())
    }

    /// `GET VAR`, expecting `VAR n`.
    fn get(&mut self, var: &str) -> Result<u32, GripperError> {
        let answer = self.ask(&format!("GET {var}"))?;
        answer
            .strip_prefix(var)
            .and_then(|rest| rest.trim().parse().ok())
            .ok_or_else(|| self.error(format!("\"GET {var}\" was answered {answer:?}")))
    }

    /// The opening at position `pos`.
    fn width(&self, pos: u32) -> f64 {
        self.config.stroke_m * (1.0 - f64::from(pos.min(255)) / 255.0)
    }

    /// Requests position `pos` and waits until the gripper echoes the request (`GET PRE`),
    /// so that a later `GET OBJ` reports this motion, not the previous one.
    fn go(&mut self, pos: u32) -> Result<(), GripperError> {
        self.set("POS", pos)?;
        self.set("GTO", 1)?;
        let deadline = std::time::Instant::now() + self.config.timeout;
        loop {
            if self.get("PRE")? == pos {
                return Ok(());
            }
            if std::time::Instant::now() >= deadline {
                return Err(self.error(format!(
                    "the gripper did not take position request {pos} within {} ms",
                    self.config.timeout.as_millis()
                )));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl Gripper for Robotiq {
    fn start_close(&mut self) -> Result<(), GripperError> {
        self.go(255)
    }

    fn start_open(&mut self) -> Result<(), GripperError> {
        self.go(0)
    }

    fn motion(&mut self) -> Result<Motion, GripperError> {
        let obj = self.get("OBJ")?;
        if obj == 0 {
            return Ok(Motion::Moving);
        }
        let pos = self.get("POS")?;
        let width_m = self.width(pos);
        Ok(match obj {
            1 | 2 => Motion::Stalled { width_m },
            3 => Motion::Reached { width_m },
            n => return Err(self.error(format!("OBJ {n} is not a status (0–3)"))),
        })
    }
}

//! A Universal Robots arm (UR5e, e-Series) as a [`trex_cell::Robot`].
//!
//! - [`rtde`]: the RTDE protocol as Universal Robots' guide publishes it (version 2) and a
//!   client for it.
//! - [`script`]: the URScript control program sent to the secondary interface (port 30002):
//!   it `servoj`s to the targets in input registers at the controller's rate and stops when
//!   they stop coming (the watchdog).
//! - [`UrRobot`]: the arm: one target per period into the registers, the state from the output
//!   package, faults (protective stop, emergency stop, a stopped program, a dropped
//!   connection) as errors, speed scaling as notices; a [`gripper`] (Robotiq over its URCap
//!   socket by default).
//! - [`emulator`]: a loopback controller that speaks the same protocols, for tests and
//!   benches. Nothing here has been run against a real controller by this crate's tests.

pub mod emulator;
pub mod gripper;
mod robot;
pub mod rtde;
pub mod script;

pub use robot::{
    GripperChoice, INPUTS, OUTPUTS, ROBOT_MODE_RUNNING, RUNTIME_PLAYING, SAFETY_NORMAL,
    SAFETY_PROTECTIVE_STOP, SAFETY_REDUCED, SAFETY_ROBOT_EMERGENCY_STOP, Status, UrConfig, UrRobot,
    pose_from_ur, pose_to_ur, robot_mode_name, runtime_state_name,
};

/// The secondary interface's port, where URScript programs are sent.
pub const SCRIPT_PORT: u16 = 30002;

/// Why the arm could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum UrError {
    /// A `ur://` address that does not parse.
    #[error("bad robot address {0}")]
    Address(String),
    /// RTDE failed (connection, negotiation, recipes).
    #[error("{0}")]
    Rtde(String),
    /// The control program could not be sent.
    #[error("cannot send the control program to {0}")]
    Script(String),
    /// The gripper could not be set up.
    #[error("{0}")]
    Gripper(String),
    /// The arm is not ready to be driven (not running, stopped, not in remote control).
    #[error("the robot is not ready: {0}")]
    NotReady(String),
}

/// Where the controller is: a host and its three ports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UrAddress {
    /// Host name or address.
    pub host: String,
    /// RTDE ([`rtde::DEFAULT_PORT`], 30004).
    pub rtde_port: u16,
    /// The secondary interface ([`SCRIPT_PORT`], 30002).
    pub script_port: u16,
    /// The gripper's socket ([`gripper::ROBOTIQ_PORT`], 63352).
    pub gripper_port: u16,
}

impl UrAddress {
    /// `host` with the production ports.
    pub fn new(host: &str) -> UrAddress {
        UrAddress {
            host: host.to_string(),
            rtde_port: rtde::DEFAULT_PORT,
            script_port: SCRIPT_PORT,
            gripper_port: gripper::ROBOTIQ_PORT,
        }
    }

    /// Parses `ur://HOST[?rtde=PORT&script=PORT&gripper=PORT]`.
    pub fn parse(text: &str) -> Result<UrAddress, UrError> {
        let bad = |why: &str| UrError::Address(format!("{text:?}: {why}"));
        let rest = text
            .strip_prefix("ur://")
            .ok_or_else(|| bad("it must start with ur://"))?;
        let (host, query) = match rest.split_once('?') {
            Some((h, q)) => (h, Some(q)),
            None => (rest, None),
        };
        let host = host.trim_end_matches('/');
        if host.is_empty() || host.contains(['/', ' ']) {
            return Err(bad("no host"));
        }
        let mut address = UrAddress::new(host);
        for pair in query.into_iter().flat_map(|q| q.split('&')) {
            let (key, value) = pair
                .split_once('=')
                .ok_or_else(|| bad(&format!("{pair:?} is not KEY=PORT")))?;
            let port: u16 = value
                .parse()
                .map_err(|_| bad(&format!("{value:?} is not a port")))?;
            match key {
                "rtde" => address.rtde_port = port,
                "script" => address.script_port = port,
                "gripper" => address.gripper_port = port,
                _ => return Err(bad(&format!("unknown key {key:?} (rtde, script, gripper)"))),
            }
        }
        Ok(address)
    }
}

impl std::fmt::Display for UrAddress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "ur://{}?rtde={}&script={}&gripper={}",
            self.host, self.rtde_port, self.script_port, self.gripper_port
        )
    }
}

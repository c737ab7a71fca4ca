//! Robot models for trex: serial chains read from URDF, forward kinematics, the closed-form
//! inverse kinematics of the Universal Robots family and a numerical IK for any chain.
//!
//! Frames: the chain's base link is the world (z up, metres, radians); [`Robot::fk`] gives the
//! tip (for the bundled UR5e: the gripper's TCP, z out of the gripper, y the finger-closing
//! direction) in that frame.
//!
//! ```
//! use trex_robot::Robot;
//! let robot = Robot::ur5e();
//! let target = robot.fk(&robot.home());
//! let solution = robot.ik(&target, &robot.home()).unwrap();
//! assert!(solution.position_error < 1e-9);
//! ```

mod closed_form;
mod error;
mod ik;
mod model;
mod ur;

use std::sync::OnceLock;

pub use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
/// The seeded generator of IK restarts and random joint configurations (see trex-geometry).
pub use trex_geometry::{SeededRng, XorShift64};

pub use error::{IkError, RobotError};
pub use ik::{IkOptions, IkSolution};
pub use model::{CollisionShape, FingerTravel, LinkCollision, Robot};
pub use ur::{UrParams, dh_fk, dh_fk_ur5e};

/// The bundled UR5e + parallel gripper URDF (`robot/assets/ur5e.urdf`), compiled in.
pub const UR5E_URDF: &str = include_str!("../assets/ur5e.urdf");

impl Robot {
    /// The bundled UR5e with its gripper, chain `base_link` → `tcp`, closed-form IK enabled,
    /// home [0, −π/2, π/2, −π/2, −π/2, 0] (the arm up and bent, the gripper pointing down).
    /// Parsed once per process, then cloned.
    pub fn ur5e() -> Robot {
        static UR5E: OnceLock<Robot> = OnceLock::new();
        UR5E.get_or_init(|| {
            use std::f64::consts::FRAC_PI_2;
            // The URDF is compiled in and the tests load it this same way: failing here is a
            // broken build, not bad input.
            Robot::from_urdf_str(UR5E_URDF, "base_link", "tcp")
                .and_then(|r| r.with_ur_closed_form(UrParams::UR5E))
                .and_then(|r| {
                    r.with_home(vec![
                        0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0,
                    ])
                })
                .expect("the bundled UR5e URDF is valid")
        })
        .clone()
    }
}

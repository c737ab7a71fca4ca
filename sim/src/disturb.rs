//! Disturbances: the world changing under the robot, for testing a closed loop. A scene lists
//! them as `[[disturbance]]` tables; `bench --disturb` picks one per trial, or makes one.
//!
//! ```toml
//! [[disturbance]]
//! stage = "place red block on green block"   # when this stage starts (or: time_s = 2.5)
//! object = "green block"                      # move this object
//! offset = [0.06, 0.0, 0.0]                   # by this much, metres, world frame
//! yaw_deg = 20                                # and turn it about the world z axis
//!
//! [[disturbance]]
//! time_s = 3.0
//! knock = true                                # or knock the held object out of the grip
//! ```

use crate::world::World;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

/// A `[[disturbance]]` table as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSpec {
    /// When the stage of this name starts.
    #[serde(default)]
    pub stage: Option<String>,
    /// At this simulated time, seconds.
    #[serde(default)]
    pub time_s: Option<f64>,
    /// The object to move.
    #[serde(default)]
    pub object: Option<String>,
    /// How far to move it (world frame, metres).
    #[serde(default)]
    pub offset: [f64; 3],
    /// How far to turn it about world z, degrees.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Knock whatever the gripper holds out of it.
    #[serde(default)]
    pub knock: bool,
}

/// When a disturbance happens.
#[derive(Debug, Clone, PartialEq)]
pub enum When {
    /// As the named stage starts.
    Stage(String),
    /// At this simulated time.
    Time(f64),
}

/// What a disturbance does.
#[derive(Debug, Clone, PartialEq)]
pub enum What {
    /// Moves an object by a world offset and a turn about z (about its own position).
    Move {
        /// The object.
        object: String,
        /// Metres, world frame.
        offset: Vector3<f64>,
        /// Radians about world z.
        yaw: f64,
    },
    /// Whatever the gripper holds falls out of it.
    Knock,
}

/// One disturbance, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Disturbance {
    /// When.
    pub when: When,
    /// What.
    pub what: What,
}

impl DisturbanceSpec {
    /// Checks the table: one of `stage`/`time_s`, one of `object`/`knock`, an object among
    /// `movable` (free objects: a fixed or jointed one cannot be teleported), finite numbers.
    /// The error is the field at fault and why.
    pub fn check(&self, movable: &[&str]) -> Result<Disturbance, (String, String)> {
        let when = match (&self.stage, self.time_s) {
            (Some(stage), None) => When::Stage(stage.clone()),
            (None, Some(t)) if t.is_finite() && t >= 0.0 => When::Time(t),
            (None, Some(t)) => return Err(("time_s".into(), format!("{t} is not a time ≥ 0"))),
            _ => {
                return Err((
                    "stage".into(),
                    "give exactly one of `stage` (when it starts) or `time_s`".into(),
                ));
            }
        };
        let numbers = self.offset.iter().chain(std::iter::once(&self.yaw_deg));
        if numbers.into_iter().any(|v| !v.is_finite()) {
            return Err(("offset".into(), "offset and yaw_deg must be finite".into()));
        }
        let what = match (&self.object, self.knock) {
            (Some(object), false) => {
                if !movable.contains(&object.as_str()) {
                    return Err((
                        "object".into(),
                        format!(
                            "no object a disturbance may move is called '{object}' (free objects no `unmoved` check guards: {})",
                            movable.join(", ")
                        ),
                    ));
                }
                What::Move {
                    object: object.clone(),
                    offset: Vector3::from(self.offset),
                    yaw: self.yaw_deg.to_radians(),
                }
            }
            (None, true) => What::Knock,
            _ => {
                return Err((
                    "object".into(),
                    "give exactly one of `object` (to move) or `knock = true`".into(),
                ));
            }
        };
        Ok(Disturbance { when, what })
    }
}

impl Disturbance {
    /// Makes it happen in `world`; what happened, in words.
    pub fn apply(&self, world: &mut World) -> String {
        match &self.what {
            What::Move {
                object,
                offset,
                yaw,
            } => {
                let Some(pose) = world.pose_of(object) else {
                    return format!("disturbance: no object '{object}' to move");
                };
                let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), *yaw);
                let moved = Isometry3::from_parts(
                    Translation3::from(pose.translation.vector + offset),
                    turned * pose.rotation,
                );
                world.teleport(object, &moved);
                format!(
                    "disturbance: {object} moved {:.0} mm and turned {:.0}°",
                    offset.norm() * 1e3,
                    yaw.to_degrees()
                )
            }
            // The grip lets go (the fingers open): what the hand held falls.
            What::Knock => match world.open_gripper() {
                Some(object) => format!("disturbance: {object} knocked out of the grip"),
                None => "disturbance: nothing held to knock out".to_string(),
            },
        }
    }
}

//! The robot's own body as the camera sees it: its URDF collision geometry at a joint state,
//! as [`Drawable`]s the renderer draws (the simulator shows the arm in every frame), and the
//! **self filter** that cuts the same geometry, slightly inflated, out of a depth image, so
//! that neither a tool nor the collision world takes the arm for an object.
//!
//! A real camera sees the arm too: the filter needs only the measured joints, the robot's URDF
//! and where its base stands, so it runs on real frames exactly as on simulated ones.

use crate::Drawable;
use parry3d_f64::shape::SharedShape;
use trex_frame::Frame;
use trex_geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use trex_robot::{CollisionShape, Robot};

/// The arm's links: UR's light blue-grey. Its saturation (0.2) lies between what the colour
/// words call grey (≤ 0.15) and blue (≥ 0.30), so no colour word picks the arm up.
pub const LINK_COLOR: [u8; 3] = [160, 180, 200];

/// How much the self filter grows every shape, metres: depth noise and calibration error put
/// the arm's measured surface a little off its model.
pub const SELF_FILTER_INFLATION_M: f64 = 0.01;

/// Which of the robot's shapes [`parts`] gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shapes {
    /// Every collision shape, those hung from an off-chain joint included: a parallel
    /// gripper's fingers with their pads `gripper_opening_m` apart (`None`: fully open, where
    /// the URDF's zero puts them; see [`trex_robot::FingerTravel`]).
    All {
        /// The measured opening between the pads, metres, if the back-end knows it.
        gripper_opening_m: Option<f64>,
    },
    /// Only the shapes the chain alone places: a caller that draws the fingers where they
    /// really are (the simulator, which knows the opening) leaves the frozen ones out.
    ChainOnly,
}

/// The robot's collision shapes at joints `q`, in the world (`world_from_base` places the
/// robot's base), each grown by `inflate` metres, in `color`.
///
/// # Panics
/// If `q.len() != robot.dof()`, like [`Robot::fk`].
pub fn parts(
    robot: &Robot,
    world_from_base: &Isometry3<f64>,
    q: &[f64],
    which: Shapes,
    inflate: f64,
    color: [u8; 3],
) -> Vec<Drawable> {
    let frames = robot.link_frames(q);
    let opening = match which {
        Shapes::All { gripper_opening_m } => gripper_opening_m,
        Shapes::ChainOnly => None,
    };
    robot
        .collision()
        .iter()
        .filter(|c| which != Shapes::ChainOnly || c.frozen_joint.is_none())
        .filter_map(|c| {
            let (shape, local) = shape(&c.shape, inflate)?;
            let chain = frames.get(c.chain_index)?;
            Some(Drawable {
                shape,
                pose: world_from_base * chain * c.origin_at_opening(opening) * local,
                color,
            })
        })
        .collect()
}

/// A parry shape for a URDF primitive grown by `inflate`, and the pose of parry's shape in
/// the primitive's frame (parry's cylinders run along y, URDF's along z).
fn shape(s: &CollisionShape, inflate: f64) -> Option<(SharedShape, Isometry3<f64>)> {
    let along_z = Isometry3::from_parts(
        Default::default(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    );
    let positive = |x: f64| (x.is_finite() && x > 0.0).then_some(x);
    Some(match *s {
        CollisionShape::Sphere { radius } => (
            SharedShape::ball(positive(radius + inflate)?),
            Isometry3::identity(),
        ),
        CollisionShape::Box { half_extents } => {
            let h = half_extents.add_scalar(inflate);
            positive(h.min())?;
            (SharedShape::cuboid(h.x, h.y, h.z), Isometry3::identity())
        }
        CollisionShape::Cylinder {
            radius,
            half_length,
        } => (
            SharedShape::cylinder(
                positive(half_length + inflate)?,
                positive(radius + inflate)?,
            ),
            along_z,
        ),
        CollisionShape::Capsule {
            radius,
            half_length,
        } => (
            SharedShape::capsule(
                Point3::new(0.0, 0.0, -half_length),
                Point3::new(0.0, 0.0, half_length),
                positive(radius + inflate)?,
            ),
            Isometry3::identity(),
        ),
    })
}

/// Which pixels of a frame the self filter took for the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotMask {
    /// Row-major, one per pixel: its depth reading lay inside the robot and was removed.
    pub mask: Vec<bool>,
    /// How many are set.
    pub removed: usize,
}

impl RobotMask {
    /// Whether pixel `(u, v)` saw the robot (false outside the image).
    pub fn at(&self, u: i64, v: i64, width: u32) -> bool {
        let w = i64::from(width);
        (0..w).contains(&u)
            && v >= 0
            && v.checked_mul(w)
                .and_then(|i| usize::try_from(i + u).ok())
                .and_then(|i| self.mask.get(i).copied())
                .unwrap_or(false)
    }
}

/// Removes from `frame`'s depth every reading that lies inside one of `shapes` (the arm,
/// inflated: see [`self_filter`]) and says which. Colour is kept (a person still sees the
/// arm); the depth becomes 0, "no reading", which every tool and the collision world skip.
pub fn remove_inside(frame: &mut Frame, shapes: &[Drawable]) -> RobotMask {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let k = frame.intrinsics;
    let camera = crate::Camera::of(frame);
    // Each shape in the camera frame, so that a pixel's point needs no transform.
    let camera_from_world = frame.world_from_camera.inverse();
    let mut removed = 0;
    let mut mask = vec![false; w * h];
    for part in shapes {
        let Some((u0, u1, v0, v1)) = crate::screen_rect(&camera, part) else {
            continue;
        };
        let pose = camera_from_world * part.pose;
        for v in v0..v1.min(h) {
            let y = (v as f64 - k.cy) / k.fy;
            for u in u0..u1.min(w) {
                let i = v * w + u;
                let z = f64::from(frame.depth[i]);
                if z <= 0.0 || !z.is_finite() {
                    continue;
                }
                let p = Point3::new((u as f64 - k.cx) / k.fx * z, y * z, z);
                if part.shape.contains_point(&pose, &p) {
                    frame.depth[i] = 0.0;
                    mask[i] = true;
                    removed += 1;
                }
            }
        }
    }
    RobotMask { mask, removed }
}

/// The self filter: removes the depth of every pixel that sees the robot at joints `q` (its
/// collision geometry grown by [`SELF_FILTER_INFLATION_M`], the fingers at the gripper's
/// measured opening, or fully open when the back-end does not say), and says which.
///
/// # Panics
/// If `q.len() != robot.dof()`, like [`Robot::fk`].
pub fn self_filter(
    frame: &mut Frame,
    robot: &Robot,
    world_from_base: &Isometry3<f64>,
    q: &[f64],
    gripper_opening_m: Option<f64>,
) -> RobotMask {
    let shapes = parts(
        robot,
        world_from_base,
        q,
        Shapes::All { gripper_opening_m },
        SELF_FILTER_INFLATION_M,
        LINK_COLOR,
    );
    remove_inside(frame, &shapes)
}

//! The simulated RGB-D camera: the scene's table, the floor around it and the world's parts,
//! ray-cast by the shared renderer ([`trex_render`]) into a [`Frame`] like a real camera's
//! (8-bit RGB with Lambert shading, 16-bit depth in mm, intrinsics, world_from_camera).

use crate::scene::TableSpec;
use crate::world::Drawable;
use trex_frame::Frame;
use trex_geometry::{Isometry3, SeededRng, Vector3};
use trex_render::{Extent, Look, Plane};

pub use trex_render::{Camera, DEPTH_SCALE};

/// The floor under the table, seen past its edges.
const FLOOR_DROP: f64 = 0.75;
const FLOOR_COLOR: [u8; 3] = [72, 70, 68];

/// How the simulator's scenes look: a dark background, the light mostly from above and a
/// little from the camera's side, faces lit alike from both sides (a mesh seen from inside
/// is not black), and a D435's range: nothing is seen beyond 6 m.
fn look() -> Look {
    Look {
        // (30, 30, 34) lit like the table top, as the simulator's frames have always shown it.
        background: [29, 29, 33],
        light_towards: Vector3::new(0.35, 0.15, 1.0),
        two_sided: true,
        max_range_m: 6.0,
    }
}

/// The arm at joints `q` as the camera sees it: its links from the URDF's collision geometry.
/// The gripper's fingers are left out here: the world draws them at their real opening
/// ([`crate::World::drawables`] with the gripper).
pub fn arm(
    robot: &trex_robot::Robot,
    world_from_base: &Isometry3<f64>,
    q: &[f64],
) -> Vec<Drawable> {
    trex_render::arm::parts(
        robot,
        world_from_base,
        q,
        trex_render::arm::Shapes::ChainOnly,
        0.0,
        trex_render::arm::LINK_COLOR,
    )
}

/// Renders `parts` on the table from `camera`; with `noise`, depth gets Gaussian noise of
/// that many metres drawn from the generator.
pub fn render(
    camera: &Camera,
    table: &TableSpec,
    parts: &[Drawable],
    noise: Option<(f64, &mut dyn SeededRng)>,
) -> Frame {
    let top = Plane {
        height: table.height,
        x: table.x,
        y: table.y,
        extent: Extent::Inside,
        color: table.color,
    };
    let floor = Plane {
        height: table.height - FLOOR_DROP,
        extent: Extent::Outside,
        color: FLOOR_COLOR,
        ..top
    };
    trex_render::render(camera, &[top, floor], parts, &look(), noise)
}

//! The simulated RGB-D camera: ray-casts the world's parts, the table and the floor into a
//! [`Frame`] like a real camera's (8-bit RGB with Lambert shading, 16-bit depth in mm,
//! intrinsics, world_from_camera). Only pixels inside a part's projected bounding box are
//! tested against it, so a 640×480 frame of a dozen objects costs tens of milliseconds.

use crate::rng::{Rng, normal};
use crate::scene::{CameraSpec, TableSpec};
use crate::world::Drawable;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::parry::query::Ray;
use trex_frame::Frame;
use trex_plugin_api::Intrinsics;

/// 16-bit depth in millimetres, as a RealSense writes it.
pub const DEPTH_SCALE: f64 = 0.001;
/// The floor under the table, seen past its edges.
const FLOOR_DROP: f64 = 0.75;
const FLOOR_COLOR: [u8; 3] = [72, 70, 68];
const BACKGROUND_COLOR: [u8; 3] = [30, 30, 34];
/// Light mostly from above, a little from the camera's side.
const LIGHT_TOWARDS: [f64; 3] = [0.35, 0.15, 1.0];
/// A D435's range: nothing is seen beyond it.
const MAX_RANGE_M: f64 = 6.0;

/// A pinhole camera in the world (OpenCV axes: x right, y down, z forward).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    pub world_from_camera: Isometry3<f64>,
}

impl Camera {
    pub fn from_spec(spec: &CameraSpec) -> Camera {
        let eye = Vector3::from(spec.eye);
        let forward = (Vector3::from(spec.target) - eye).normalize();
        let mut right = forward.cross(&Vector3::z());
        if right.norm() < 1e-9 {
            // Looking straight down: the image's up is world +x.
            right = forward.cross(&Vector3::x());
        }
        let right = right.normalize();
        let down = forward.cross(&right);
        let rotation =
            Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
        Camera {
            width: spec.width,
            height: spec.height,
            intrinsics: Intrinsics {
                fx: spec.fx,
                fy: spec.fy,
                cx: f64::from(spec.width) / 2.0,
                cy: f64::from(spec.height) / 2.0,
            },
            world_from_camera: Isometry3::from_parts(
                Translation3::from(eye),
                UnitQuaternion::from_rotation_matrix(&rotation),
            ),
        }
    }

    /// The pixel a world point projects to, if it is in front of the camera.
    pub fn project(&self, world: &Point3<f64>) -> Option<(f64, f64)> {
        let p = self.world_from_camera.inverse_transform_point(world);
        (p.z > 1e-6).then(|| {
            let k = &self.intrinsics;
            (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy)
        })
    }

    fn row_major(&self) -> [f64; 16] {
        let m = self.world_from_camera.to_homogeneous();
        let mut out = [0.0; 16];
        for r in 0..4 {
            for c in 0..4 {
                out[4 * r + c] = m[(r, c)];
            }
        }
        out
    }
}

/// Renders `parts` on the table from `camera`; with `noise`, depth gets Gaussian noise of
/// that many metres drawn from the generator.
pub fn render(
    camera: &Camera,
    table: &TableSpec,
    parts: &[Drawable],
    noise: Option<(f64, &mut Rng)>,
) -> Frame {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let k = camera.intrinsics;
    let eye = Point3::from(camera.world_from_camera.translation.vector);
    let rot = camera.world_from_camera.rotation;
    // Per pixel: camera z of the nearest hit, its colour and normal.
    let mut z_buf = vec![f64::INFINITY; w * h];
    let mut color = vec![BACKGROUND_COLOR; w * h];
    let mut normals = vec![Vector3::z(); w * h];
    let ray_at = |u: usize, v: usize| {
        // Camera-frame z of the direction is 1, so a hit's time of impact is its depth.
        let d = rot * Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
        Ray::new(eye, d)
    };
    for v in 0..h {
        for u in 0..w {
            let ray = ray_at(u, v);
            let i = v * w + u;
            for (height, inside_table, c) in [
                (table.height, true, table.color),
                (table.height - FLOOR_DROP, false, FLOOR_COLOR),
            ] {
                if ray.dir.z.abs() < 1e-12 {
                    continue;
                }
                let t = (height - ray.origin.z) / ray.dir.z;
                let p = ray.point_at(t);
                let on_table = (table.x[0]..=table.x[1]).contains(&p.x)
                    && (table.y[0]..=table.y[1]).contains(&p.y);
                if t > 0.0 && t < z_buf[i] && on_table == inside_table {
                    z_buf[i] = t;
                    color[i] = c;
                    normals[i] = Vector3::z();
                }
            }
        }
    }
    for part in parts {
        let Some((u0, u1, v0, v1)) = screen_rect(camera, part) else {
            continue;
        };
        for v in v0..v1 {
            for u in u0..u1 {
                let i = v * w + u;
                let ray = ray_at(u, v);
                if let Some(hit) = part.shape.cast_ray_and_get_normal(
                    &part.pose,
                    &ray,
                    z_buf[i].min(MAX_RANGE_M),
                    true,
                ) && hit.time_of_impact < z_buf[i]
                {
                    z_buf[i] = hit.time_of_impact;
                    color[i] = part.color;
                    normals[i] = hit.normal;
                }
            }
        }
    }
    let light = Vector3::from(LIGHT_TOWARDS).normalize();
    let mut rgb = Vec::with_capacity(3 * w * h);
    for (c, n) in color.iter().zip(&normals) {
        // Faces seen from behind (inside a mesh) are lit like their front.
        let k = 0.45 + 0.55 * n.dot(&light).abs().max(0.0);
        rgb.extend(c.map(|x| (f64::from(x) * k).round().clamp(0.0, 255.0) as u8));
    }
    let mut noise = noise;
    let depth = z_buf
        .iter()
        .map(|&z| {
            if !z.is_finite() || z > MAX_RANGE_M {
                return 0.0;
            }
            let z = match noise.as_mut() {
                Some((sigma, rng)) if *sigma > 0.0 => z + *sigma * normal(rng),
                _ => z,
            };
            quantise_depth(z)
        })
        .collect();
    Frame {
        width: camera.width,
        height: camera.height,
        rgb,
        depth,
        intrinsics: k,
        world_from_camera: camera.row_major(),
        depth_scale: DEPTH_SCALE,
    }
}

/// Rounds a depth to what a 16-bit depth image in millimetres holds.
fn quantise_depth(z: f64) -> f32 {
    let steps = (z / DEPTH_SCALE).round();
    if !(1.0..=f64::from(u16::MAX)).contains(&steps) {
        return 0.0;
    }
    (steps * DEPTH_SCALE) as f32
}

/// The pixel rectangle `[u0, u1) × [v0, v1)` a part's bounding box covers.
fn screen_rect(camera: &Camera, part: &Drawable) -> Option<(usize, usize, usize, usize)> {
    let aabb = part.shape.compute_aabb(&part.pose);
    let (w, h) = (camera.width as f64, camera.height as f64);
    let (mut u0, mut u1, mut v0, mut v1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for corner in aabb.vertices() {
        match camera.project(&corner) {
            Some((u, v)) => {
                u0 = u0.min(u);
                u1 = u1.max(u);
                v0 = v0.min(v);
                v1 = v1.max(v);
            }
            // A corner behind the camera: the box may cover anything.
            None => return Some((0, camera.width as usize, 0, camera.height as usize)),
        }
    }
    let clamp = |x: f64, hi: f64| x.clamp(0.0, hi) as usize;
    let rect = (
        clamp(u0.floor() - 1.0, w),
        clamp(u1.ceil() + 2.0, w),
        clamp(v0.floor() - 1.0, h),
        clamp(v1.ceil() + 2.0, h),
    );
    (rect.0 < rect.1 && rect.2 < rect.3).then_some(rect)
}

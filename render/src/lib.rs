//! # trex-render: the ray-cast RGB-D camera
//!
//! One renderer for the simulator's scenes and the conformance kit's fixture scenes: a
//! pinhole [`Camera`], horizontal [`Plane`]s (a table top, the floor around it) and parry
//! shapes with colours ([`Drawable`]) in, a [`Frame`] like a real camera's out — 8-bit RGB with
//! Lambert shading, depth in metres quantised to a 16-bit image's millimetres, intrinsics and
//! `world_from_camera` — optionally with Gaussian depth noise from a seeded generator.
//!
//! Only pixels inside a part's projected bounding box are tested against it, so a 640×480
//! frame of a dozen objects costs tens of milliseconds.
//!
//! Frames: OpenCV camera axes (x right, y down, z forward); world z up, metres, radians.

use parry3d_f64::query::Ray;
use parry3d_f64::shape::SharedShape;
use trex_frame::Frame;
use trex_geometry::{
    Isometry3, Point3, Rotation3, SeededRng, Translation3, UnitQuaternion, Vector3,
    nalgebra::Matrix3,
};
use trex_plugin_api::Intrinsics;

/// parry, re-exported: the shapes a [`Drawable`] is made of.
pub use parry3d_f64;

#[cfg(feature = "arm")]
pub mod arm;

/// Depth images hold millimetres in 16 bits, as a RealSense writes them.
pub const DEPTH_SCALE: f64 = 0.001;

/// A pinhole camera in the world (OpenCV axes: x right, y down, z forward).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal lengths and principal point, pixels.
    pub intrinsics: Intrinsics,
    /// The camera's pose in the world.
    pub world_from_camera: Isometry3<f64>,
}

impl Camera {
    /// A `width`×`height` camera at `eye` looking at `target` with the image's up towards
    /// world +z and the principal point in the middle of the image. Looking straight down or
    /// up leaves "up" undefined; the image's up is then world +x.
    pub fn look_at(
        eye: impl Into<Point3<f64>>,
        target: impl Into<Point3<f64>>,
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
    ) -> Camera {
        let (eye, target) = (eye.into().coords, target.into().coords);
        let forward = (target - eye).normalize();
        let mut right = forward.cross(&Vector3::z());
        if right.norm() < 1e-9 {
            right = forward.cross(&Vector3::x());
        }
        let right = right.normalize();
        let down = forward.cross(&right);
        let rotation =
            Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
        Camera {
            width,
            height,
            intrinsics: Intrinsics {
                fx,
                fy,
                cx: f64::from(width) / 2.0,
                cy: f64::from(height) / 2.0,
            },
            world_from_camera: Isometry3::from_parts(
                Translation3::from(eye),
                UnitQuaternion::from_rotation_matrix(&rotation),
            ),
        }
    }

    /// 640×480 with fx = fy = 615, roughly a RealSense D435i's colour stream.
    pub fn d435i_like(eye: impl Into<Point3<f64>>, target: impl Into<Point3<f64>>) -> Camera {
        Camera::look_at(eye, target, 640, 480, 615.0, 615.0)
    }

    /// The camera that took `frame`: where a world point appears in its image.
    pub fn of(frame: &Frame) -> Camera {
        Camera {
            width: frame.width,
            height: frame.height,
            intrinsics: frame.intrinsics,
            world_from_camera: frame.world_from_camera,
        }
    }

    /// The pixel `(u, v)` a world point projects to, or `None` unless it is in front of the
    /// camera (at least a micrometre).
    pub fn project(&self, world: &Point3<f64>) -> Option<(f64, f64)> {
        let p = self.world_from_camera.inverse_transform_point(world);
        (p.z > 1e-6).then(|| {
            let k = &self.intrinsics;
            (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy)
        })
    }
}

/// The rays through a camera's pixels, with what they share worked out once: the loops below
/// cast hundreds of thousands, and a pixel's camera-frame x depends on its column only, its y
/// on its row only.
struct Rays {
    eye: Point3<f64>,
    rotation: UnitQuaternion<f64>,
    /// `(u - cx) / fx` of every column `u`.
    x: Vec<f64>,
    /// `(v - cy) / fy` of every row `v`.
    y: Vec<f64>,
}

impl Rays {
    fn new(camera: &Camera) -> Rays {
        let k = &camera.intrinsics;
        Rays {
            eye: Point3::from(camera.world_from_camera.translation.vector),
            rotation: camera.world_from_camera.rotation,
            x: (0..camera.width)
                .map(|u| (f64::from(u) - k.cx) / k.fx)
                .collect(),
            y: (0..camera.height)
                .map(|v| (f64::from(v) - k.cy) / k.fy)
                .collect(),
        }
    }

    /// The ray through the centre of pixel `(u, v)` (integer coordinates, as the plugin API's
    /// intrinsics assume), scaled so that its camera-frame z is 1: a hit's time of impact is
    /// then its depth.
    #[inline]
    fn at(&self, u: usize, v: usize) -> Ray {
        Ray::new(
            self.eye,
            self.rotation * Vector3::new(self.x[u], self.y[v], 1.0),
        )
    }
}

/// A shape the camera sees: a parry shape at a pose, in one colour.
#[derive(Clone)]
pub struct Drawable {
    /// The shape in its own frame.
    pub shape: SharedShape,
    /// `world_from_shape`.
    pub pose: Isometry3<f64>,
    /// RGB before shading.
    pub color: [u8; 3],
}

/// Which part of a horizontal plane exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extent {
    /// Only the rectangle (a table top).
    Inside,
    /// Everything but the rectangle (the floor around a table).
    Outside,
}

/// A horizontal plane at `height`, inside or outside an axis-aligned rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// World z, metres.
    pub height: f64,
    /// The rectangle's x range, metres (inclusive).
    pub x: [f64; 2],
    /// The rectangle's y range, metres (inclusive).
    pub y: [f64; 2],
    /// Whether the plane is the rectangle or what lies around it.
    pub extent: Extent,
    /// RGB before shading.
    pub color: [u8; 3],
}

impl Plane {
    /// The time of impact of `ray` on the plane, if it meets the part that exists.
    #[inline]
    fn hit(&self, ray: &Ray) -> Option<f64> {
        if ray.dir.z.abs() < 1e-12 {
            return None;
        }
        let t = (self.height - ray.origin.z) / ray.dir.z;
        let p = ray.point_at(t);
        let in_rectangle =
            (self.x[0]..=self.x[1]).contains(&p.x) && (self.y[0]..=self.y[1]).contains(&p.y);
        (t > 0.0 && in_rectangle == (self.extent == Extent::Inside)).then_some(t)
    }
}

/// How a scene looks apart from its geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    /// What a ray that hits nothing shows, as it is (unshaded; it has no depth reading).
    pub background: [u8; 3],
    /// Towards the one light (need not be unit length).
    pub light_towards: Vector3<f64>,
    /// Light faces seen from behind (inside a mesh) like their front; otherwise a face turned
    /// away from the light gets the ambient term only.
    pub two_sided: bool,
    /// Nothing further than this (metres along the camera axis) is seen.
    pub max_range_m: f64,
}

/// The share of a surface's colour every face gets, lit or not.
const AMBIENT: f64 = 0.45;
/// The share that Lambert's cosine term scales (1 − [`AMBIENT`]).
const DIFFUSE: f64 = 0.55;

impl Look {
    #[inline]
    fn shade(&self, color: [u8; 3], normal: &Vector3<f64>, light: &Vector3<f64>) -> [u8; 3] {
        let cosine = normal.dot(light);
        let lambert = if self.two_sided {
            cosine.abs()
        } else {
            cosine.max(0.0)
        };
        let k = AMBIENT + DIFFUSE * lambert;
        // Rounded half up by truncating the sum (`as` saturates at 0 and 255): `round` for
        // these non-negative values but within an ulp below ½, without a libm call for each
        // channel of each pixel (baseline x86-64 has no rounding instruction; it was a tenth
        // of a frame).
        color.map(|x| (f64::from(x) * k + 0.5) as u8)
    }
}

/// Renders `parts` and `planes` from `camera`. With `noise`, every depth reading gets Gaussian
/// noise of that many metres (standard deviation) drawn from the generator, pixel by pixel in
/// row-major order, before quantisation.
pub fn render(
    camera: &Camera,
    planes: &[Plane],
    parts: &[Drawable],
    look: &Look,
    noise: Option<(f64, &mut dyn SeededRng)>,
) -> Frame {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let light = look.light_towards.normalize();
    // Per pixel: camera z of the nearest hit, its colour and normal. A miss keeps the light's
    // own direction as its normal: lit head-on (the cosine is 1 within an ulp, which rounding
    // to 8 bits cannot see), it shows the background as it is, with no branch per pixel.
    let mut z_buf = vec![f64::INFINITY; w * h];
    let mut color = vec![look.background; w * h];
    let mut normals = vec![light; w * h];
    let rays = Rays::new(camera);
    for v in 0..h {
        for u in 0..w {
            let ray = rays.at(u, v);
            let i = v * w + u;
            for plane in planes {
                if let Some(t) = plane.hit(&ray)
                    && t < z_buf[i]
                {
                    z_buf[i] = t;
                    color[i] = plane.color;
                    normals[i] = Vector3::z();
                }
            }
        }
    }
    for part in parts {
        let Some((u0, u1, v0, v1)) = screen_rect(camera, part) else {
            continue;
        };
        let caster = Caster::new(part, &rays);
        for v in v0..v1 {
            for u in u0..u1 {
                let i = v * w + u;
                if let Some((toi, normal)) =
                    caster.cast(&rays, u, v, z_buf[i].min(look.max_range_m))
                    && toi < z_buf[i]
                {
                    z_buf[i] = toi;
                    color[i] = part.color;
                    normals[i] = normal;
                }
            }
        }
    }
    let mut rgb = Vec::with_capacity(3 * w * h);
    for (c, n) in color.iter().zip(&normals) {
        rgb.extend(look.shade(*c, n, &light));
    }
    let mut noise = noise;
    let depth = z_buf
        .iter()
        .map(|&z| {
            if !z.is_finite() || z > look.max_range_m {
                return 0.0;
            }
            let z = match noise.as_mut() {
                Some((sigma, rng)) if *sigma > 0.0 => z + *sigma * rng.normal(),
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
        intrinsics: camera.intrinsics,
        world_from_camera: camera.world_from_camera,
        depth_scale: DEPTH_SCALE,
    }
}

/// One part, made ready for a frame's rays: what every pixel's test needs that does not
/// depend on the pixel. Boxes and cylinders (the tables' objects, every link of an arm) are
/// intersected analytically in their own frame, the eye and the camera's axes taken there
/// once per frame, so that a pixel costs a few multiplications and one slab or quadratic
/// test. Parry casts on cylinders through its general support-map (GJK) path, an order of
/// magnitude slower per pixel (an arm's dozen cylinders made it the bottleneck), and on boxes
/// it transforms each ray and dispatches through its shape first, which made the boxes of a
/// cabinet most of a frame's time. Everything else goes to parry.
enum Caster<'a> {
    /// A box or a cylinder, with the eye and the camera's axes in its frame.
    Local {
        solid: Solid,
        eye: Point3<f64>,
        /// Camera-frame ray directions to the part's frame.
        axes: Matrix3<f64>,
        /// `world_from_part`'s rotation, for the normals.
        rotation: UnitQuaternion<f64>,
    },
    /// Any other shape, ray by ray.
    General(&'a Drawable),
}

/// The shapes [`Caster`] intersects itself.
#[derive(Clone, Copy)]
enum Solid {
    Cuboid { half_extents: Vector3<f64> },
    Cylinder { half_height: f64, radius: f64 },
}

impl Solid {
    fn of(part: &Drawable) -> Option<Solid> {
        if let Some(c) = part.shape.as_cylinder() {
            return Some(Solid::Cylinder {
                half_height: c.half_height,
                radius: c.radius,
            });
        }
        part.shape.as_cuboid().map(|c| Solid::Cuboid {
            half_extents: c.half_extents,
        })
    }

    /// The first hit of the ray `o + t d` (in the solid's frame) within `[0, max_toi]`: time of
    /// impact and normal in the solid's frame.
    #[inline]
    fn hit(&self, o: &Point3<f64>, d: &Vector3<f64>, max_toi: f64) -> Option<(f64, Vector3<f64>)> {
        match *self {
            Solid::Cuboid { half_extents } => cuboid_hit(&half_extents, o, d, max_toi),
            Solid::Cylinder {
                half_height,
                radius,
            } => cylinder_hit(half_height, radius, o, d, max_toi),
        }
    }
}

impl<'a> Caster<'a> {
    fn new(part: &'a Drawable, rays: &Rays) -> Caster<'a> {
        match Solid::of(part) {
            Some(solid) => Caster::Local {
                solid,
                eye: part.pose.inverse_transform_point(&rays.eye),
                axes: (part.pose.rotation.inverse() * rays.rotation)
                    .to_rotation_matrix()
                    .into_inner(),
                rotation: part.pose.rotation,
            },
            None => Caster::General(part),
        }
    }

    /// The first hit of pixel `(u, v)`'s ray within `max_toi`: time of impact (depth) and
    /// world normal.
    #[inline]
    fn cast(&self, rays: &Rays, u: usize, v: usize, max_toi: f64) -> Option<(f64, Vector3<f64>)> {
        match self {
            Caster::Local {
                solid,
                eye,
                axes,
                rotation,
            } => {
                let d = axes * Vector3::new(rays.x[u], rays.y[v], 1.0);
                solid.hit(eye, &d, max_toi).map(|(t, n)| (t, rotation * n))
            }
            Caster::General(part) => parry_cast(part, &rays.at(u, v), max_toi),
        }
    }
}

fn parry_cast(part: &Drawable, ray: &Ray, max_toi: f64) -> Option<(f64, Vector3<f64>)> {
    part.shape
        .cast_ray_and_get_normal(&part.pose, ray, max_toi, true)
        .map(|hit| (hit.time_of_impact, hit.normal))
}

/// The first hit of one `ray` on `part` within `max_toi`, by the analytic casts where the
/// renderer uses them: the tests' way in to them, ray by ray.
#[cfg(test)]
fn cast(part: &Drawable, ray: &Ray, max_toi: f64) -> Option<(f64, Vector3<f64>)> {
    match Solid::of(part) {
        Some(solid) => solid
            .hit(
                &part.pose.inverse_transform_point(&ray.origin),
                &part.pose.inverse_transform_vector(&ray.dir),
                max_toi,
            )
            .map(|(t, n)| (t, part.pose.rotation * n)),
        None => parry_cast(part, ray, max_toi),
    }
}

/// A ray against a solid box centred at the origin: the slab test, as parry's clip of a line
/// by an AABB does it (the same products, so the same times of impact), for the first hit in
/// `[0, max_toi]` and the outward normal of the face it enters by (where it enters exactly
/// through an edge, the first axis's face: parry answers the reversed ray there). A ray that
/// starts inside hits at 0 with a zero normal, as parry's solid cast says.
#[inline]
fn cuboid_hit(
    half_extents: &Vector3<f64>,
    o: &Point3<f64>,
    d: &Vector3<f64>,
    max_toi: f64,
) -> Option<(f64, Vector3<f64>)> {
    let (mut tmin, mut tmax) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut entry: Option<(usize, f64)> = None;
    for i in 0..3 {
        if d[i] == 0.0 {
            if o[i] < -half_extents[i] || o[i] > half_extents[i] {
                return None;
            }
            continue;
        }
        let inverse = 1.0 / d[i];
        let mut near = (-half_extents[i] - o[i]) * inverse;
        let mut far = (half_extents[i] - o[i]) * inverse;
        // Entering by the lower face, its outward normal is −axis.
        let mut outward = -1.0;
        if near > far {
            std::mem::swap(&mut near, &mut far);
            outward = 1.0;
        }
        if near > tmin {
            tmin = near;
            entry = Some((i, outward));
        }
        tmax = tmax.min(far);
        if tmax < 0.0 || tmin > tmax {
            return None;
        }
    }
    match entry {
        Some((i, outward)) if tmin >= 0.0 => {
            if tmin > max_toi {
                return None;
            }
            let mut normal = Vector3::zeros();
            normal[i] = outward;
            Some((tmin, normal))
        }
        // The ray starts inside.
        Some(_) => Some((0.0, Vector3::zeros())),
        // No axis bounded it: no direction (or NaN), inside only if its origin is.
        None => (0..3)
            .all(|i| o[i].abs() <= half_extents[i])
            .then(|| (0.0, Vector3::zeros())),
    }
}

/// A ray `o + t d` against a solid cylinder along its local y (parry's convention), centred
/// at the origin: the side, then both caps; the nearest hit in `[0, max_toi]`, normal in the
/// cylinder's frame.
fn cylinder_hit(
    half_height: f64,
    radius: f64,
    o: &Point3<f64>,
    d: &Vector3<f64>,
    max_toi: f64,
) -> Option<(f64, Vector3<f64>)> {
    let mut best: Option<(f64, Vector3<f64>)> = None;
    let mut keep = |t: f64, n: Vector3<f64>| {
        if (0.0..=max_toi).contains(&t) && best.is_none_or(|(b, _)| t < b) {
            best = Some((t, n));
        }
    };
    // Side: (o + t d) in the xz plane on the circle of `radius`; the entry is the smaller root.
    let a = d.x * d.x + d.z * d.z;
    if a > 1e-18 {
        let b = o.x * d.x + o.z * d.z;
        let c = o.x * o.x + o.z * o.z - radius * radius;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            let y = o.y + t * d.y;
            if y.abs() <= half_height {
                keep(t, Vector3::new(o.x + t * d.x, 0.0, o.z + t * d.z) / radius);
            }
        }
    }
    // Caps: the planes y = ±half_height within the radius.
    if d.y.abs() > 1e-18 {
        for sign in [-1.0, 1.0] {
            let t = (sign * half_height - o.y) / d.y;
            let (x, z) = (o.x + t * d.x, o.z + t * d.z);
            if x * x + z * z <= radius * radius {
                keep(t, Vector3::new(0.0, sign, 0.0));
            }
        }
    }
    best
}

/// Rounds a depth to what a 16-bit depth image in [`DEPTH_SCALE`] units holds (0, no reading,
/// outside its range), so that writing and reading the frame is lossless.
pub fn quantise_depth(z: f64) -> f32 {
    // Rounded half up by truncating the sum, like the shading (no libm call per pixel): `round`
    // but within an ulp below ½, and anything below one step (NaN, a negative depth) is no
    // reading either way.
    let steps = (z / DEPTH_SCALE + 0.5) as i64;
    if !(1..=i64::from(u16::MAX)).contains(&steps) {
        return 0.0;
    }
    (steps as f64 * DEPTH_SCALE) as f32
}

/// The pixel rectangle `[u0, u1) × [v0, v1)` a part's bounding box covers: its box in its
/// own frame, placed (an oriented box), not the world-axis box round that — a long link at an
/// angle, an arm's upper arm, would otherwise cover several times its pixels.
fn screen_rect(camera: &Camera, part: &Drawable) -> Option<(usize, usize, usize, usize)> {
    let local = part.shape.compute_local_aabb();
    let (w, h) = (camera.width as f64, camera.height as f64);
    let k = &camera.intrinsics;
    // The box's corners in the camera frame; corner i takes max along axis j when bit j is set.
    let camera_from_part = camera.world_from_camera.inverse() * part.pose;
    let corners: Vec<Point3<f64>> = (0..8)
        .map(|i| {
            let pick = |bit: usize, lo: f64, hi: f64| if i & bit == 0 { lo } else { hi };
            camera_from_part
                * Point3::new(
                    pick(1, local.mins.x, local.maxs.x),
                    pick(2, local.mins.y, local.maxs.y),
                    pick(4, local.mins.z, local.maxs.z),
                )
        })
        .collect();
    // The part of the box in front of the near plane: the corners there and where the edges
    // cross it. A box reaching behind the camera (an arm's link beside it) then still covers
    // only what it can show, not the whole image.
    let mut front: Vec<Point3<f64>> = corners.iter().copied().filter(|c| c.z >= NEAR_M).collect();
    for i in 0..8 {
        for bit in [1, 2, 4] {
            let j = i | bit;
            if i & bit != 0 || (corners[i].z >= NEAR_M) == (corners[j].z >= NEAR_M) {
                continue;
            }
            let (a, b) = (corners[i], corners[j]);
            front.push(a + (b - a) * ((NEAR_M - a.z) / (b.z - a.z)));
        }
    }
    if front.is_empty() {
        return None;
    }
    let (mut u0, mut u1, mut v0, mut v1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &front {
        let (u, v) = (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy);
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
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

/// Nothing nearer the camera than this is looked for (a D435's depth starts at ~0.1 m).
const NEAR_M: f64 = 0.01;

#[cfg(test)]
mod tests {
    use super::*;
    use trex_geometry::{SplitMix64, XorShift64};

    const LIGHT_FROM_ABOVE: Look = Look {
        background: [1, 2, 3],
        light_towards: Vector3::new(0.0, 0.0, 1.0),
        two_sided: false,
        max_range_m: 6.0,
    };

    /// 64×48, 1 m above the origin looking straight down (the image's up is world +x).
    fn overhead() -> Camera {
        Camera::look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], 64, 48, 60.0, 60.0)
    }

    fn cube(centre: [f64; 3], half: f64, color: [u8; 3]) -> Drawable {
        Drawable {
            shape: SharedShape::cuboid(half, half, half),
            pose: Isometry3::translation(centre[0], centre[1], centre[2]),
            color,
        }
    }

    /// A pose within a metre of the origin on the table's plane, turned every way.
    fn random_pose(rng: &mut XorShift64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), 0.0),
            UnitQuaternion::from_euler_angles(
                rng.uniform(-3.0, 3.0),
                rng.uniform(-3.0, 3.0),
                rng.uniform(-3.0, 3.0),
            ),
        )
    }

    /// The analytic cylinder cast agrees with parry's (the renderer used parry's until the
    /// arm's dozen cylinders made it the bottleneck): same hit or miss, time of impact and
    /// normal, on rays from all around at every angle, cap and side.
    #[test]
    fn the_analytic_cylinder_cast_agrees_with_parrys() {
        let mut rng = XorShift64::new(7);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..20_000 {
            let (half, radius) = (rng.uniform(0.02, 0.3), rng.uniform(0.02, 0.1));
            let pose = random_pose(&mut rng);
            let origin = Point3::new(rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0), 1.5);
            let aim = pose.translation.vector
                + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.12;
            let ray = Ray::new(origin, (Point3::from(aim) - origin) * rng.uniform(0.5, 2.0));
            let part = Drawable {
                shape: SharedShape::cylinder(half, radius),
                pose,
                color: [0, 0, 0],
            };
            let parry = parry_cast(&part, &ray, 10.0);
            let ours = cast(&part, &ray, 10.0);
            match (parry, ours) {
                (Some((t0, _)), Some((t1, n1))) => {
                    hits += 1;
                    assert!((t0 - t1).abs() < 1e-6 * t0.max(1.0), "toi {t0} vs {t1}");
                    // Our normal is the surface's own where the ray lands (parry's support-map
                    // cast only converges to ~1e-4 on it): the side's radial direction, or a
                    // cap's axis.
                    let p = pose.inverse_transform_point(&ray.point_at(t1));
                    let n = pose.inverse_transform_vector(&n1);
                    let radial = Vector3::new(p.x, 0.0, p.z) / radius;
                    let on_side = ((p.x * p.x + p.z * p.z).sqrt() - radius).abs() < 1e-9
                        && (n - radial).norm() < 1e-9;
                    let on_cap = (p.y.abs() - half).abs() < 1e-9
                        && (n - Vector3::new(0.0, p.y.signum(), 0.0)).norm() < 1e-12;
                    assert!(on_side || on_cap, "normal {n} at {p}");
                }
                (None, None) => misses += 1,
                (a, b) => {
                    // Grazing rays may fall either side of parry's tolerance.
                    let t = a.or(b).map(|(t, _)| t).unwrap_or(0.0);
                    let p = pose.inverse_transform_point(&ray.point_at(t));
                    let off_side = ((p.x * p.x + p.z * p.z).sqrt() - radius).abs();
                    let off_cap = (p.y.abs() - half).abs();
                    assert!(off_side.min(off_cap) < 1e-6, "hit {a:?} vs {b:?}");
                }
            }
        }
        assert!(
            hits > 5_000 && misses > 2_000,
            "{hits} hits, {misses} misses"
        );
    }

    /// The renderer intersects boxes itself (parry's general cast, a transform and a
    /// dispatch per ray, was most of a cabinet scene's frame): the same hit or miss, time of
    /// impact and normal as parry's solid cast, on rays from outside at every angle and from
    /// inside.
    #[test]
    fn the_analytic_box_cast_agrees_with_parrys() {
        let mut rng = XorShift64::new(11);
        let (mut hits, mut misses, mut inside) = (0, 0, 0);
        for _ in 0..20_000 {
            let half = Vector3::new(
                rng.uniform(0.005, 0.3),
                rng.uniform(0.005, 0.3),
                rng.uniform(0.005, 0.3),
            );
            let pose = random_pose(&mut rng);
            // One ray in ten starts inside the box.
            let origin = if rng.uniform(0.0, 1.0) < 0.1 {
                pose * Point3::from(half.component_mul(&Vector3::new(
                    rng.uniform(-0.9, 0.9),
                    rng.uniform(-0.9, 0.9),
                    rng.uniform(-0.9, 0.9),
                )))
            } else {
                Point3::new(rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0), 1.5)
            };
            let aim = pose.translation.vector
                + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.2;
            let ray = Ray::new(origin, (Point3::from(aim) - origin) * rng.uniform(0.5, 2.0));
            let part = Drawable {
                shape: SharedShape::cuboid(half.x, half.y, half.z),
                pose,
                color: [0, 0, 0],
            };
            let max_toi = rng.uniform(0.5, 10.0);
            let parry = parry_cast(&part, &ray, max_toi);
            match (parry, cast(&part, &ray, max_toi)) {
                (Some((t0, n0)), Some((t1, n1))) => {
                    if t0 == 0.0 {
                        inside += 1;
                    } else {
                        hits += 1;
                    }
                    assert!((t0 - t1).abs() <= 1e-12 * t0.max(1.0), "toi {t0} vs {t1}");
                    assert!((n0 - n1).norm() < 1e-12, "normal {n0} vs {n1}");
                }
                (None, None) => misses += 1,
                (a, b) => panic!("parry {a:?}, ours {b:?}"),
            }
        }
        assert!(
            hits > 5_000 && misses > 2_000 && inside > 1_000,
            "{hits} hits, {misses} misses, {inside} from inside"
        );
    }

    /// The cases random rays never meet: a ray along a face's plane, one starting on a face
    /// going in and going out, no direction, a hit exactly at `max_toi`, a NaN direction.
    #[test]
    fn the_box_cast_agrees_with_parrys_at_the_edges_of_its_cases() {
        let part = Drawable {
            shape: SharedShape::cuboid(0.5, 0.5, 0.5),
            pose: Isometry3::identity(),
            color: [0, 0, 0],
        };
        let nan = f64::NAN;
        let rays = [
            ([0.2, 2.0, 0.0], [0.0, -1.0, 0.0], 10.0),
            ([0.5, 2.0, 0.0], [0.0, -1.0, 0.0], 10.0),
            ([0.7, 2.0, 0.0], [0.0, -1.0, 0.0], 10.0),
            ([0.0, 0.5, 0.0], [0.0, -1.0, 0.0], 10.0),
            ([0.0, 0.5, 0.0], [0.0, 1.0, 0.0], 10.0),
            ([0.0, 2.0, 0.0], [0.0, 0.0, 0.0], 10.0),
            ([0.0, 2.0, 0.0], [0.0, -1.0, 0.0], 1.5),
            ([0.0, 2.0, 0.0], [0.0, -1.0, 0.0], 1.4999),
            ([0.0, 2.0, 0.0], [nan, nan, nan], 10.0),
        ];
        for (origin, dir, max_toi) in rays {
            let ray = Ray::new(Point3::from(origin), Vector3::from(dir));
            let parry = parry_cast(&part, &ray, max_toi);
            assert_eq!(
                cast(&part, &ray, max_toi),
                parry,
                "{origin:?} along {dir:?}"
            );
        }
        // No direction from inside: parry's answer is a hit at 0 too, but its feature id
        // underflows there (a debug build panics), so this one is asserted as such.
        let still = Ray::new(Point3::origin(), Vector3::zeros());
        assert_eq!(cast(&part, &still, 10.0), Some((0.0, Vector3::zeros())));
    }

    /// What the renderer computes for a pixel (the eye and axes in the part's frame, taken
    /// once) is parry's answer for that pixel's ray, boxes and cylinders alike.
    #[test]
    fn a_frame_of_boxes_and_cylinders_is_parrys_pixel_by_pixel() {
        let camera = Camera::d435i_like([0.9, -0.4, 0.6], [0.0, 0.0, 0.05]);
        let tilted = UnitQuaternion::from_euler_angles(0.4, -0.7, 1.1);
        let parts = [
            Drawable {
                shape: SharedShape::cuboid(0.12, 0.05, 0.08),
                pose: Isometry3::from_parts(Translation3::new(0.0, 0.1, 0.05), tilted),
                color: [0, 0, 0],
            },
            Drawable {
                shape: SharedShape::cylinder(0.15, 0.04),
                pose: Isometry3::from_parts(Translation3::new(0.1, -0.15, 0.1), tilted),
                color: [0, 0, 0],
            },
        ];
        let rays = Rays::new(&camera);
        let mut hits = 0;
        for part in &parts {
            let caster = Caster::new(part, &rays);
            for v in (0..camera.height as usize).step_by(2) {
                for u in (0..camera.width as usize).step_by(2) {
                    let ray = rays.at(u, v);
                    match (caster.cast(&rays, u, v, 10.0), parry_cast(part, &ray, 10.0)) {
                        (Some((t0, _)), Some((t1, _))) => {
                            hits += 1;
                            assert!((t0 - t1).abs() < 1e-6, "pixel {u}, {v}: {t0} vs {t1}");
                        }
                        (None, None) => {}
                        // Grazing rays may fall either side of parry's tolerance.
                        (a, b) => {
                            let t = a.or(b).map_or(0.0, |(t, _)| t);
                            let p = part.pose.inverse_transform_point(&ray.point_at(t));
                            let inside = part.shape.distance_to_local_point(&p, true);
                            assert!(inside < 1e-6, "pixel {u}, {v}: {a:?} vs {b:?}");
                        }
                    }
                }
            }
        }
        assert!(hits > 2_000, "{hits} hits");
    }

    fn pixel(frame: &Frame, u: u32, v: u32) -> ([u8; 3], f32) {
        let i = (v * frame.width + u) as usize;
        let rgb = [frame.rgb[3 * i], frame.rgb[3 * i + 1], frame.rgb[3 * i + 2]];
        (rgb, frame.depth[i])
    }

    #[test]
    fn a_box_is_seen_at_its_depth_in_its_lit_colour() {
        let camera = overhead();
        let frame = render(
            &camera,
            &[],
            &[cube([0.0, 0.0, 0.0], 0.1, [200, 100, 50])],
            &LIGHT_FROM_ABOVE,
            None,
        );
        // The top face (z = 0.1) faces the light: full colour, 0.9 m away.
        assert_eq!(pixel(&frame, 32, 24), ([200, 100, 50], 0.9));
        assert_eq!(frame.world_from_camera, camera.world_from_camera);
        assert_eq!(frame.depth_scale, DEPTH_SCALE);
        // The corner pixels look past the cube at nothing: the background, unshaded.
        assert_eq!(pixel(&frame, 0, 0), ([1, 2, 3], 0.0));
    }

    #[test]
    fn the_camera_looks_where_it_is_pointed() {
        let camera = Camera::d435i_like([1.0, 0.0, 0.5], [0.0, 0.0, 0.0]);
        let (u, v) = camera.project(&Point3::origin()).expect("in front");
        assert!(
            (u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9,
            "{u} {v}"
        );
        // Looking along -x: world +y is on the image's right, world +z towards its top.
        let (u_right, _) = camera
            .project(&Point3::new(0.0, 0.1, 0.0))
            .expect("in front");
        let (_, v_up) = camera
            .project(&Point3::new(0.0, 0.0, 0.1))
            .expect("in front");
        assert!(u_right > 320.0 && v_up < 240.0);
        assert_eq!(camera.project(&Point3::new(2.0, 0.0, 0.5)), None, "behind");
        // Straight down, the image's up is world +x.
        let (_, v) = overhead()
            .project(&Point3::new(0.1, 0.0, 0.0))
            .expect("below");
        assert!(v < 24.0, "{v}");
    }

    #[test]
    fn a_plane_exists_inside_or_outside_its_rectangle() {
        let table = Plane {
            height: 0.0,
            x: [-0.1, 0.1],
            y: [-0.1, 0.1],
            extent: Extent::Inside,
            color: [100, 100, 100],
        };
        let floor = Plane {
            height: -0.5,
            extent: Extent::Outside,
            color: [50, 60, 70],
            ..table
        };
        let frame = render(&overhead(), &[table, floor], &[], &LIGHT_FROM_ABOVE, None);
        assert_eq!(pixel(&frame, 32, 24), ([100, 100, 100], 1.0));
        assert_eq!(pixel(&frame, 0, 0), ([50, 60, 70], 1.5));
    }

    #[test]
    fn one_sided_light_leaves_a_face_turned_away_ambient_two_sided_lights_it() {
        // From below, the cube's bottom face points away from a light above.
        let below = Camera::look_at([0.0, 0.0, -1.0], [0.0, 0.0, 0.0], 64, 48, 60.0, 60.0);
        let part = [cube([0.0, 0.0, 0.0], 0.1, [200, 100, 50])];
        let one = render(&below, &[], &part, &LIGHT_FROM_ABOVE, None);
        assert_eq!(pixel(&one, 32, 24).0, [90, 45, 23]);
        let look = Look {
            two_sided: true,
            ..LIGHT_FROM_ABOVE
        };
        let two = render(&below, &[], &part, &look, None);
        assert_eq!(pixel(&two, 32, 24).0, [200, 100, 50]);
    }

    #[test]
    fn nothing_beyond_the_range_is_seen() {
        let far = [cube([0.0, 0.0, -7.0], 0.5, [200, 100, 50])];
        let frame = render(&overhead(), &[], &far, &LIGHT_FROM_ABOVE, None);
        assert_eq!(pixel(&frame, 32, 24), ([1, 2, 3], 0.0));
        let look = Look {
            max_range_m: f64::INFINITY,
            ..LIGHT_FROM_ABOVE
        };
        let frame = render(&overhead(), &[], &far, &look, None);
        assert_eq!(pixel(&frame, 32, 24), ([200, 100, 50], 7.5));
    }

    /// Culling by the projected bounding box is an optimisation: casting every pixel against
    /// every part gives the same frame, also for a part partly behind the camera.
    #[test]
    fn culling_changes_no_pixel() {
        let camera = Camera::d435i_like([0.6, 0.0, 0.3], [0.0, 0.0, 0.0]);
        let parts = [
            cube([0.0, 0.0, 0.0], 0.05, [200, 30, 30]),
            cube([0.05, 0.04, 0.02], 0.05, [30, 200, 30]),
            Drawable {
                shape: SharedShape::ball(0.03),
                pose: Isometry3::translation(-0.1, -0.1, 0.05),
                color: [30, 30, 200],
            },
            // Around the camera: some corners behind it.
            cube([0.6, 0.05, 0.3], 0.2, [90, 90, 90]),
        ];
        let look = Look {
            two_sided: true,
            ..LIGHT_FROM_ABOVE
        };
        let culled = render(&camera, &[], &parts, &look, None);
        let light = look.light_towards.normalize();
        let rays = Rays::new(&camera);
        for v in 0..camera.height as usize {
            for u in 0..camera.width as usize {
                let ray = rays.at(u, v);
                let nearest = parts
                    .iter()
                    .filter_map(|p| {
                        p.shape
                            .cast_ray_and_get_normal(&p.pose, &ray, look.max_range_m, true)
                            .map(|hit| (hit, p.color))
                    })
                    .min_by(|a, b| a.0.time_of_impact.total_cmp(&b.0.time_of_impact));
                let want = match nearest {
                    Some((hit, c)) => (
                        look.shade(c, &hit.normal, &light),
                        quantise_depth(hit.time_of_impact),
                    ),
                    None => (look.background, 0.0),
                };
                assert_eq!(pixel(&culled, u as u32, v as u32), want, "pixel {u}, {v}");
            }
        }
    }

    #[test]
    fn noise_is_drawn_from_the_generator_given() {
        let camera = overhead();
        let part = [cube([0.0, 0.0, 0.0], 0.5, [200, 100, 50])];
        let noisy = |rng: &mut dyn SeededRng| {
            render(&camera, &[], &part, &LIGHT_FROM_ABOVE, Some((0.01, rng)))
        };
        let a = noisy(&mut XorShift64::new(1));
        assert_eq!(a, noisy(&mut XorShift64::new(1)));
        assert_ne!(a, noisy(&mut XorShift64::new(2)));
        assert_ne!(a, noisy(&mut SplitMix64::new(1)));
        let clean = render(&camera, &[], &part, &LIGHT_FROM_ABOVE, None);
        assert_eq!(a.rgb, clean.rgb);
        let moved: Vec<f32> = a
            .depth
            .iter()
            .zip(&clean.depth)
            .map(|(x, y)| x - y)
            .collect();
        assert!(moved.iter().any(|d| d.abs() > 0.0));
        assert!(moved.iter().all(|d| d.abs() < 0.06), "within 6σ");
    }

    #[test]
    fn depth_is_quantised_to_what_a_16_bit_image_holds() {
        assert_eq!(quantise_depth(0.12345), 0.123);
        assert_eq!(quantise_depth(0.0004), 0.0);
        assert_eq!(quantise_depth(70.0), 0.0);
        assert_eq!(quantise_depth(f64::NAN), 0.0);
    }
}

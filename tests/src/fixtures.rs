//! Fixture frames: a tiny deterministic ray-caster for scenes of oriented boxes on a table.
//!
//! This is test fixture code, not the simulator: flat-shaded boxes, one light, a pinhole
//! camera, no noise unless asked for ([`Frame::with_depth_holes`]). It produces frames in the
//! exact shape a real camera gives the host (RGB8, depth in metres quantised to
//! `depth_scale`, intrinsics, `world_from_camera`) so that plugins and the host can be tested
//! against known ground truth.
//!
//! Frames: OpenCV camera axes (x right, y down, z forward); world z up, metres, radians.

use trex_plugin_api::Intrinsics;

/// The depth unit of rendered and written frames, as a RealSense D435i reports it.
pub const DEPTH_SCALE: f64 = 0.001;

/// The table's extent in the world, metres: the plane z = 0 only exists inside it.
pub const TABLE_X: [f64; 2] = [0.0, 1.2];
pub const TABLE_Y: [f64; 2] = [-0.6, 0.6];

/// What a ray that hits nothing shows (and it has no depth reading).
pub const BACKGROUND_COLOR: [u8; 3] = [18, 18, 24];

/// Where the light comes from (towards the light, unnormalised): mostly from above, a little
/// from the camera's side so that vertical faces are told apart.
const LIGHT_TOWARDS: [f64; 3] = [0.35, 0.25, 1.0];

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn add_scaled(a: V3, b: V3, s: f64) -> V3 {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(a: V3) -> V3 {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

/// A box resting wherever `center` puts it, rotated by `yaw` about the world z axis.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxObject {
    pub name: String,
    /// World frame, metres.
    pub center: [f64; 3],
    /// Full edge lengths along the box's own x, y, z, metres.
    pub size: [f64; 3],
    /// Radians about world z.
    pub yaw: f64,
    pub color: [u8; 3],
}

/// A pinhole camera placed in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Row-major 4×4; the camera axes are OpenCV's (x right, y down, z forward).
    pub world_from_camera: [f64; 16],
}

impl Camera {
    /// A camera at `eye` looking at `target`, with world up = +z and the principal point in
    /// the middle of the image.
    pub fn look_at(
        eye: [f64; 3],
        target: [f64; 3],
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
    ) -> Camera {
        let forward = normalize(sub(target, eye));
        // Looking straight up or down leaves "right" undefined; pick world -y as the image's
        // up direction then, so the call still gives a valid camera.
        let mut right = cross(forward, [0.0, 0.0, 1.0]);
        if dot(right, right) < 1e-18 {
            right = cross(forward, [0.0, 1.0, 0.0]);
        }
        let right = normalize(right);
        let down = cross(forward, right);
        let m = [
            right[0], down[0], forward[0], eye[0], //
            right[1], down[1], forward[1], eye[1], //
            right[2], down[2], forward[2], eye[2], //
            0.0, 0.0, 0.0, 1.0,
        ];
        Camera {
            width,
            height,
            fx,
            fy,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            world_from_camera: m,
        }
    }

    /// 640×480 with fx = fy = 615, roughly a RealSense D435i's colour stream.
    pub fn d435i_like(eye: [f64; 3], target: [f64; 3]) -> Camera {
        Camera::look_at(eye, target, 640, 480, 615.0, 615.0)
    }

    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
        }
    }

    fn eye(&self) -> V3 {
        let m = &self.world_from_camera;
        [m[3], m[7], m[11]]
    }

    /// A camera-frame direction in the world frame.
    fn rotate_to_world(&self, d: V3) -> V3 {
        let m = &self.world_from_camera;
        [
            m[0] * d[0] + m[1] * d[1] + m[2] * d[2],
            m[4] * d[0] + m[5] * d[1] + m[6] * d[2],
            m[8] * d[0] + m[9] * d[1] + m[10] * d[2],
        ]
    }

    /// The camera-frame coordinates of a world point.
    pub fn to_camera(&self, world: [f64; 3]) -> [f64; 3] {
        let m = &self.world_from_camera;
        let r = sub(world, self.eye());
        // The rotation is orthonormal, so its inverse is its transpose.
        [
            m[0] * r[0] + m[4] * r[1] + m[8] * r[2],
            m[1] * r[0] + m[5] * r[1] + m[9] * r[2],
            m[2] * r[0] + m[6] * r[1] + m[10] * r[2],
        ]
    }

    /// The pixel `(u, v)` a world point projects to, or `None` behind the camera.
    pub fn project(&self, world: [f64; 3]) -> Option<(f64, f64)> {
        let p = self.to_camera(world);
        (p[2] > 0.0).then(|| {
            (
                self.fx * p[0] / p[2] + self.cx,
                self.fy * p[1] / p[2] + self.cy,
            )
        })
    }
}

/// Boxes on a table, seen by one camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub objects: Vec<BoxObject>,
    pub table_color: [u8; 3],
    pub camera: Camera,
}

/// A box with its yaw's sine and cosine computed once, for the per-pixel loop.
struct PreparedBox {
    center: V3,
    half: V3,
    sin: f64,
    cos: f64,
    color: [u8; 3],
}

impl PreparedBox {
    fn new(b: &BoxObject) -> Self {
        let (sin, cos) = b.yaw.sin_cos();
        PreparedBox {
            center: b.center,
            half: [b.size[0] / 2.0, b.size[1] / 2.0, b.size[2] / 2.0],
            sin,
            cos,
            color: b.color,
        }
    }

    /// World → box frame, for directions (rotation by -yaw about z).
    fn to_local(&self, v: V3) -> V3 {
        [
            self.cos * v[0] + self.sin * v[1],
            -self.sin * v[0] + self.cos * v[1],
            v[2],
        ]
    }

    /// Box → world frame, for directions (rotation by +yaw about z).
    fn to_world(&self, v: V3) -> V3 {
        [
            self.cos * v[0] - self.sin * v[1],
            self.sin * v[0] + self.cos * v[1],
            v[2],
        ]
    }

    /// The ray parameter and world normal of the first hit from outside (slab test).
    fn hit(&self, origin: V3, dir: V3) -> Option<(f64, V3)> {
        let o = self.to_local(sub(origin, self.center));
        let d = self.to_local(dir);
        let (mut near, mut far) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut normal = [0.0; 3];
        for i in 0..3 {
            let h = self.half[i];
            if d[i].abs() < 1e-12 {
                if o[i].abs() > h {
                    return None;
                }
                continue;
            }
            let t1 = (-h - o[i]) / d[i];
            let t2 = (h - o[i]) / d[i];
            let (enter, exit) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
            if enter > near {
                near = enter;
                normal = [0.0; 3];
                // The face entered through faces against the ray.
                normal[i] = -d[i].signum();
            }
            far = far.min(exit);
        }
        // A camera inside a box sees nothing of it: treat as no hit.
        (near <= far && near > 0.0).then(|| (near, self.to_world(normal)))
    }
}

/// The ray parameter of the table hit, if the ray meets the finite table.
fn hit_table(origin: V3, dir: V3) -> Option<f64> {
    if dir[2] >= 0.0 {
        return None;
    }
    let t = -origin[2] / dir[2];
    let p = add_scaled(origin, dir, t);
    let inside =
        (TABLE_X[0]..=TABLE_X[1]).contains(&p[0]) && (TABLE_Y[0]..=TABLE_Y[1]).contains(&p[1]);
    (t > 0.0 && inside).then_some(t)
}

fn shade(color: [u8; 3], normal: V3, light: V3) -> [u8; 3] {
    let k = 0.45 + 0.55 * dot(normal, light).max(0.0);
    color.map(|c| (f64::from(c) * k).round().clamp(0.0, 255.0) as u8)
}

/// Rounds a depth to what a 16-bit depth image in `DEPTH_SCALE` units can hold.
fn quantise_depth(z: f64) -> f32 {
    let steps = (z / DEPTH_SCALE).round();
    if !(1.0..=f64::from(u16::MAX)).contains(&steps) {
        return 0.0;
    }
    (steps * DEPTH_SCALE) as f32
}

impl Scene {
    /// Ray-casts the scene. Each pixel's ray goes through its centre (integer coordinates,
    /// as the plugin API's intrinsics assume); depth is the camera-frame z of the nearest hit,
    /// already quantised to `depth_scale` so that writing and reading the frame is lossless.
    pub fn render(&self) -> Frame {
        let cam = &self.camera;
        let (w, h) = (cam.width as usize, cam.height as usize);
        let boxes: Vec<PreparedBox> = self.objects.iter().map(PreparedBox::new).collect();
        let light = normalize(LIGHT_TOWARDS);
        let eye = cam.eye();
        let mut rgb = vec![0u8; 3 * w * h];
        let mut depth = vec![0f32; w * h];
        for v in 0..h {
            for u in 0..w {
                // With the camera-frame direction's z = 1, the ray parameter is the camera z.
                let d_cam = [
                    (u as f64 - cam.cx) / cam.fx,
                    (v as f64 - cam.cy) / cam.fy,
                    1.0,
                ];
                let dir = cam.rotate_to_world(d_cam);
                let (color, z) = self.trace(&boxes, eye, dir, light);
                let i = v * w + u;
                rgb[3 * i..3 * i + 3].copy_from_slice(&color);
                depth[i] = z.map_or(0.0, quantise_depth);
            }
        }
        Frame {
            width: cam.width,
            height: cam.height,
            rgb,
            depth,
            intrinsics: cam.intrinsics(),
            world_from_camera: cam.world_from_camera,
            depth_scale: DEPTH_SCALE,
        }
    }

    /// The colour and camera z seen along one ray.
    fn trace(&self, boxes: &[PreparedBox], eye: V3, dir: V3, light: V3) -> ([u8; 3], Option<f64>) {
        let mut best: Option<(f64, [u8; 3], V3)> =
            hit_table(eye, dir).map(|t| (t, self.table_color, [0.0, 0.0, 1.0]));
        for b in boxes {
            if let Some((t, n)) = b.hit(eye, dir)
                && best.is_none_or(|(bt, _, _)| t < bt)
            {
                best = Some((t, b.color, n));
            }
        }
        match best {
            Some((t, color, n)) => (shade(color, n, light), Some(t)),
            None => (BACKGROUND_COLOR, None),
        }
    }

    /// Three 5 cm cubes (red, green, blue) at different yaws on a grey table, seen from above
    /// and in front by a D435i-like camera tilted about 45° down.
    pub fn blocks() -> Scene {
        let cube = |name: &str, x: f64, y: f64, yaw: f64, color: [u8; 3]| BoxObject {
            name: name.to_string(),
            center: [x, y, 0.025],
            size: [0.05, 0.05, 0.05],
            yaw,
            color,
        };
        Scene {
            objects: vec![
                cube("red block", 0.45, -0.10, 0.35, [200, 30, 30]),
                cube("green block", 0.52, 0.08, -0.6, [30, 170, 60]),
                cube("blue block", 0.36, 0.06, 0.9, [40, 60, 200]),
            ],
            table_color: [150, 150, 150],
            camera: Camera::d435i_like([0.95, 0.0, 0.55], [0.45, 0.0, 0.0]),
        }
    }

    pub fn object(&self, name: &str) -> Option<&BoxObject> {
        self.objects.iter().find(|o| o.name == name)
    }

    /// The world-frame centre of the named box's top face.
    pub fn truth_top_center(&self, name: &str) -> Option<[f64; 3]> {
        self.object(name)
            .map(|o| [o.center[0], o.center[1], o.center[2] + o.size[2] / 2.0])
    }
}

/// A point on an object's surface with its outward unit normal, in the object's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceSample {
    pub point: [f64; 3],
    pub normal: [f64; 3],
}

/// How [`write_ply`] encodes the vertex list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
}

/// Writes `samples` as a PLY point cloud with normals (`x y z nx ny nz`, float32 in binary).
pub fn write_ply(
    path: &std::path::Path,
    samples: &[SurfaceSample],
    encoding: PlyEncoding,
) -> std::io::Result<()> {
    let format = match encoding {
        PlyEncoding::Ascii => "ascii",
        PlyEncoding::BinaryLittleEndian => "binary_little_endian",
    };
    let mut out = format!(
        "ply\nformat {format} 1.0\ncomment trex fixture object surface, metres\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nend_header\n",
        samples.len()
    )
    .into_bytes();
    for s in samples {
        let values = [s.point, s.normal].concat();
        match encoding {
            PlyEncoding::Ascii => {
                let words: Vec<String> = values.iter().map(|v| format!("{v}")).collect();
                out.extend(words.join(" ").bytes());
                out.push(b'\n');
            }
            PlyEncoding::BinaryLittleEndian => {
                for v in values {
                    out.extend((v as f32).to_le_bytes());
                }
            }
        }
    }
    std::fs::write(path, out)
}

impl BoxObject {
    pub fn new(name: &str, center: [f64; 3], size: [f64; 3], yaw: f64, color: [u8; 3]) -> Self {
        BoxObject {
            name: name.to_string(),
            center,
            size,
            yaw,
            color,
        }
    }

    /// The box's own axis `i` (0, 1, 2 = its x, y, z) in the world frame.
    pub fn axis(&self, i: usize) -> [f64; 3] {
        let (sin, cos) = self.yaw.sin_cos();
        match i {
            0 => [cos, sin, 0.0],
            1 => [-sin, cos, 0.0],
            _ => [0.0, 0.0, 1.0],
        }
    }

    /// `world_from_box`, row-major: the box's frame has its origin at the centre and its axes
    /// along the edges.
    pub fn world_from_box(&self) -> [f64; 16] {
        let (x, y, z) = (self.axis(0), self.axis(1), self.axis(2));
        let c = self.center;
        [
            x[0], y[0], z[0], c[0], //
            x[1], y[1], z[1], c[1], //
            x[2], y[2], z[2], c[2], //
            0.0, 0.0, 0.0, 1.0,
        ]
    }

    /// World point → box frame.
    fn to_local(&self, p: [f64; 3]) -> [f64; 3] {
        let d = sub(p, self.center);
        [
            dot(d, self.axis(0)),
            dot(d, self.axis(1)),
            dot(d, self.axis(2)),
        ]
    }

    /// Whether a world point is inside the box or on its boundary.
    fn holds(&self, p: [f64; 3]) -> bool {
        let q = self.to_local(p);
        (0..3).all(|i| q[i].abs() <= self.size[i] / 2.0 + 1e-9)
    }

    /// The distance from a world point to the box's surface (inside or out).
    pub fn surface_distance(&self, p: [f64; 3]) -> f64 {
        let q = self.to_local(p);
        let h = self.size.map(|s| s / 2.0);
        let out: Vec<f64> = (0..3).map(|i| (q[i].abs() - h[i]).max(0.0)).collect();
        let outside = dot([out[0], out[1], out[2]], [out[0], out[1], out[2]]).sqrt();
        if outside > 0.0 {
            outside
        } else {
            (0..3)
                .map(|i| h[i] - q[i].abs())
                .fold(f64::INFINITY, f64::min)
        }
    }

    /// Points on the box's faces about `spacing` apart, with outward normals, in the world.
    fn surface(&self, spacing: f64) -> Vec<([f64; 3], [f64; 3])> {
        let h = self.size.map(|s| s / 2.0);
        let mut out = Vec::new();
        for axis in 0..3 {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let na = (self.size[a] / spacing).ceil().max(1.0) as usize;
            let nb = (self.size[b] / spacing).ceil().max(1.0) as usize;
            for side in [-1.0, 1.0] {
                for i in 0..=na {
                    for j in 0..=nb {
                        let mut local = [0.0; 3];
                        local[axis] = side * h[axis];
                        local[a] = -h[a] + self.size[a] * i as f64 / na as f64;
                        local[b] = -h[b] + self.size[b] * j as f64 / nb as f64;
                        let mut n = [0.0; 3];
                        n[axis] = side;
                        let world =
                            (0..3).fold(self.center, |p, k| add_scaled(p, self.axis(k), local[k]));
                        let normal =
                            (0..3).fold([0.0; 3], |v, k| add_scaled(v, self.axis(k), n[k]));
                        out.push((world, normal));
                    }
                }
            }
        }
        out
    }
}

/// Row-major 4×4 product `a · b`.
pub fn compose(a: &[f64; 16], b: &[f64; 16]) -> [f64; 16] {
    let mut out = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            out[4 * r + c] = (0..4).map(|k| a[4 * r + k] * b[4 * k + c]).sum();
        }
    }
    out
}

/// The inverse of a row-major rigid transform.
pub fn invert_rigid(m: &[f64; 16]) -> [f64; 16] {
    let t = [m[3], m[7], m[11]];
    let mut out = [0.0; 16];
    for r in 0..3 {
        for c in 0..3 {
            out[4 * r + c] = m[4 * c + r];
        }
        out[4 * r + 3] = -(0..3).map(|k| m[4 * k + r] * t[k]).sum::<f64>();
    }
    out[15] = 1.0;
    out
}

/// A row-major rigid transform applied to a point.
pub fn transform_point(m: &[f64; 16], p: [f64; 3]) -> [f64; 3] {
    [
        m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3],
        m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
        m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11],
    ]
}

/// A row-major rigid transform applied to a direction.
pub fn transform_direction(m: &[f64; 16], d: [f64; 3]) -> [f64; 3] {
    [
        m[0] * d[0] + m[1] * d[1] + m[2] * d[2],
        m[4] * d[0] + m[5] * d[1] + m[6] * d[2],
        m[8] * d[0] + m[9] * d[1] + m[10] * d[2],
    ]
}

/// The five objects of [`Scene::workbench`], in order: what the plugins' benches ask for.
pub const WORKBENCH_OBJECTS: [&str; 5] = [
    "red block",
    "green block",
    "blue block",
    "cyan bracket",
    "yellow hammer",
];

/// The committed model files of the workbench objects (`registry.d/models/`, beside the registry file that names them; written
/// from [`Scene::model_surface`]), as SE3PoseEstimator's config wants them:
/// `{"models": {object: absolute path}}`.
pub fn workbench_models() -> serde_json::Value {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../registry.d/models");
    let file = |name: &str| dir.join(name).display().to_string();
    serde_json::json!({"models": {
        "red block": file("cube_5cm.ply"),
        "green block": file("cube_5cm.ply"),
        "blue block": file("cube_5cm.ply"),
        "cyan bracket": file("bracket.ply"),
        "yellow hammer": file("hammer.ply"),
    }})
}

impl Scene {
    /// `objects` on the grey table of [`Scene::blocks`], seen by its camera.
    pub fn on_table(objects: Vec<BoxObject>) -> Scene {
        Scene {
            objects,
            ..Scene::blocks()
        }
    }

    /// Five objects on the table of [`Scene::blocks`], seen by its camera: three 5 cm cubes
    /// (red, green, blue), a cyan L-shaped bracket (two bars, non-symmetric: for 6D pose) and
    /// a yellow hammer (a long handle with a wider, taller head at one end: for principal
    /// axes and "the thicker end"). Both compound objects are several boxes with one name;
    /// an object's frame is the frame of its first box ([`Scene::truth_pose`]).
    pub fn workbench() -> Scene {
        let cube = |name: &str, x: f64, y: f64, yaw: f64, color: [u8; 3]| {
            BoxObject::new(name, [x, y, 0.025], [0.05, 0.05, 0.05], yaw, color)
        };
        let mut objects = vec![
            cube("red block", 0.45, -0.10, 0.35, [200, 30, 30]),
            cube("green block", 0.55, 0.12, -0.6, [30, 170, 60]),
            cube("blue block", 0.33, 0.17, 0.9, [40, 60, 200]),
        ];
        objects.extend(compound(
            "cyan bracket",
            [0.30, -0.13, 0.015],
            0.4,
            [20, 180, 190],
            &[
                ([0.0, 0.0, 0.0], [0.12, 0.03, 0.03]),
                ([-0.045, 0.0525, 0.0], [0.03, 0.075, 0.03]),
            ],
        ));
        objects.extend(compound(
            "yellow hammer",
            [0.64, -0.06, 0.0125],
            2.2,
            [220, 190, 30],
            &[
                ([0.0, 0.0, 0.0], [0.18, 0.025, 0.025]),
                ([0.1075, 0.0, 0.005], [0.035, 0.08, 0.035]),
            ],
        ));
        Scene::on_table(objects)
    }

    /// Every box named `name` (a compound object has several).
    pub fn parts(&self, name: &str) -> Vec<&BoxObject> {
        self.objects.iter().filter(|o| o.name == name).collect()
    }

    /// `world_from_object` of the named object, row-major: the frame of its first box.
    pub fn truth_pose(&self, name: &str) -> Option<[f64; 16]> {
        self.object(name).map(BoxObject::world_from_box)
    }

    /// `camera_from_object` of the named object, row-major: what a pose estimator should
    /// report.
    pub fn truth_pose_in_camera(&self, name: &str) -> Option<[f64; 16]> {
        let world_from_object = self.truth_pose(name)?;
        Some(compose(
            &invert_rigid(&self.camera.world_from_camera),
            &world_from_object,
        ))
    }

    /// The named object's outer surface sampled about `spacing` apart, with outward normals,
    /// in the object's frame: a model point cloud for pose estimation. Where two boxes of a
    /// compound touch, the hidden faces are left out.
    pub fn model_surface(&self, name: &str, spacing: f64) -> Option<Vec<SurfaceSample>> {
        let parts = self.parts(name);
        let object_from_world = invert_rigid(&parts.first()?.world_from_box());
        let mut samples = Vec::new();
        for (i, part) in parts.iter().enumerate() {
            for (p, n) in part.surface(spacing) {
                let hidden = parts
                    .iter()
                    .enumerate()
                    .any(|(j, other)| j != i && other.holds(p));
                if !hidden {
                    samples.push(SurfaceSample {
                        point: transform_point(&object_from_world, p),
                        normal: transform_direction(&object_from_world, n),
                    });
                }
            }
        }
        Some(samples)
    }

    /// The distance from a world point to the named object's surface (the nearest of its
    /// boxes), or `None` for an unknown name.
    pub fn surface_distance(&self, name: &str, world: [f64; 3]) -> Option<f64> {
        self.parts(name)
            .iter()
            .map(|b| b.surface_distance(world))
            .reduce(f64::min)
    }
}

/// The boxes of a compound object: `parts` are (centre, size) in the object's frame, whose
/// origin is `origin` in the world and which is turned by `yaw` about world z.
pub fn compound(
    name: &str,
    origin: [f64; 3],
    yaw: f64,
    color: [u8; 3],
    parts: &[([f64; 3], [f64; 3])],
) -> Vec<BoxObject> {
    let (sin, cos) = yaw.sin_cos();
    parts
        .iter()
        .map(|(c, size)| {
            let center = [
                origin[0] + cos * c[0] - sin * c[1],
                origin[1] + sin * c[0] + cos * c[1],
                origin[2] + c[2],
            ];
            BoxObject::new(name, center, *size, yaw, color)
        })
        .collect()
}

/// `frame` with seeded depth noise of standard deviation about `sigma_m` on every reading (a
/// sum of four uniforms: bell-shaped, bounded at ±3.5σ), requantised to the frame's depth
/// unit as a sensor would report it. The same seed gives the same noise.
pub fn with_depth_noise(mut frame: Frame, sigma_m: f64, seed: u64) -> Frame {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut uniform = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let scale = frame.depth_scale;
    for d in frame.depth.iter_mut().filter(|d| **d > 0.0) {
        // Four uniforms on [-0.5, 0.5) have variance 4/12 = 1/3.
        let n = (uniform() + uniform() + uniform() + uniform()) * 3.0f64.sqrt();
        let z = f64::from(*d) + sigma_m * n;
        *d = if z > 0.0 {
            ((z / scale).round() * scale) as f32
        } else {
            0.0
        };
    }
    frame
}

pub use trex_frame::Frame;

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;
    use trex_plugin_api::std_types::RStr;

    fn pixel(frame: &Frame, u: u32, v: u32) -> [u8; 3] {
        let i = 3 * (v * frame.width + u) as usize;
        [frame.rgb[i], frame.rgb[i + 1], frame.rgb[i + 2]]
    }

    #[test]
    fn camera_axes_follow_opencv() {
        let cam = Camera::d435i_like([0.95, 0.0, 0.55], [0.45, 0.0, 0.0]);
        // The target is straight ahead, at the principal point.
        let (u, v) = cam.project([0.45, 0.0, 0.0]).expect("target in front");
        assert!(
            (u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9,
            "{u} {v}"
        );
        // World +z (up) appears towards the top of the image; looking along -x, world +y is
        // on the camera's right.
        let (_, v_up) = cam.project([0.45, 0.0, 0.1]).expect("in front");
        let (u_right, _) = cam.project([0.45, 0.1, 0.0]).expect("in front");
        assert!(v_up < 240.0);
        assert!(u_right > 320.0, "{u_right}");
    }

    #[test]
    fn red_top_face_back_projects_onto_the_face() {
        let scene = Scene::blocks();
        let frame = scene.render();
        let top = scene
            .truth_top_center("red block")
            .expect("red block exists");
        let (u, v) = scene.camera.project(top).expect("in front of the camera");
        let (u, v) = (u.round() as u32, v.round() as u32);
        let c = pixel(&frame, u, v);
        assert!(
            c[0] > 150 && c[1] < 60 && c[2] < 60,
            "pixel {u},{v} should be lit red, is {c:?}"
        );
        let p = frame.world_point(u, v).expect("depth on the red block");
        // On the top face's plane within 1 mm, and inside the face.
        assert!((p[2] - top[2]).abs() < 1e-3, "{p:?} vs top {top:?}");
        let (dx, dy) = (p[0] - top[0], p[1] - top[1]);
        assert!(dx.hypot(dy) < 0.025 * std::f64::consts::SQRT_2, "{p:?}");
    }

    #[test]
    fn every_block_is_visible_and_the_background_has_no_depth() {
        let scene = Scene::blocks();
        let frame = scene.render();
        for o in &scene.objects {
            let (u, v) = scene
                .camera
                .project(scene.truth_top_center(&o.name).expect("exists"))
                .expect("in front");
            let p = frame
                .world_point(u.round() as u32, v.round() as u32)
                .expect("depth");
            assert!(
                (p[2] - 0.05).abs() < 1e-3,
                "{}: top face seen at {p:?}",
                o.name
            );
        }
        // The top rows look past the far edge of the table.
        assert_eq!(pixel(&frame, 320, 0), BACKGROUND_COLOR);
        assert_eq!(frame.depth[320], 0.0);
    }

    #[test]
    fn rendering_is_deterministic() {
        assert_eq!(Scene::blocks().render(), Scene::blocks().render());
    }

    #[test]
    fn write_dir_round_trips() {
        let frame = Scene::blocks().render().with_depth_holes(0.1, 7);
        let dir = tempfile::tempdir().expect("temp dir");
        frame.write_dir(dir.path()).expect("write frame");

        let rgb = image::open(dir.path().join("rgb.png"))
            .expect("rgb.png")
            .into_rgb8();
        assert_eq!((rgb.width(), rgb.height()), (640, 480));
        assert_eq!(rgb.as_raw(), &frame.rgb);

        let depth = image::open(dir.path().join("depth.png")).expect("depth.png");
        let depth = depth.as_luma16().expect("16-bit grey depth");
        for (&units, &d) in depth.as_raw().iter().zip(&frame.depth) {
            assert_eq!(units, (f64::from(d) / DEPTH_SCALE).round() as u16);
            // Rendered depth is already quantised: reading back gives the same f32.
            assert_eq!((f64::from(units) * DEPTH_SCALE) as f32, d);
        }

        let camera: serde_json::Value = serde_json::from_str(
            &fs::read_to_string(dir.path().join("camera.json")).expect("camera.json"),
        )
        .expect("JSON");
        assert_eq!(camera["width"], 640);
        assert_eq!(camera["fx"], 615.0);
        assert_eq!(camera["depth_scale"], 0.001);
        let rows = camera["world_from_camera"].as_array().expect("rows");
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[0][3], 0.95);
        assert_eq!(rows[3], serde_json::json!([0.0, 0.0, 0.0, 1.0]));
    }

    #[test]
    fn depth_holes_are_seeded_and_about_the_fraction_asked() {
        let frame = Scene::blocks().render();
        let had = frame.depth.iter().filter(|&&d| d > 0.0).count();
        let holed = frame.clone().with_depth_holes(0.25, 42);
        assert_eq!(holed, frame.clone().with_depth_holes(0.25, 42));
        assert_ne!(holed, frame.clone().with_depth_holes(0.25, 43));
        let left = holed.depth.iter().filter(|&&d| d > 0.0).count() as f64 / had as f64;
        assert!((left - 0.75).abs() < 0.01, "{left}");
        assert!(frame.empty_depth().depth.iter().all(|&d| d == 0.0));
    }

    #[test]
    fn workbench_objects_are_all_visible_and_apart() {
        let scene = Scene::workbench();
        let frame = scene.render();
        let names = [
            "red block",
            "green block",
            "blue block",
            "cyan bracket",
            "yellow hammer",
        ];
        for name in names {
            let parts = scene.parts(name);
            assert!(!parts.is_empty(), "{name}");
            for part in parts {
                let top = [
                    part.center[0],
                    part.center[1],
                    part.center[2] + part.size[2] / 2.0,
                ];
                let (u, v) = scene.camera.project(top).expect("in front");
                assert!(
                    (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
                    "{name}"
                );
                let p = frame
                    .world_point(u.round() as u32, v.round() as u32)
                    .expect("depth");
                assert!(
                    scene.surface_distance(name, p).expect("known") < 2e-3,
                    "{name}: the pixel over its top sees {p:?}"
                );
            }
        }
        // No two objects' boxes overlap (their footprints' circumscribed circles are apart).
        for (i, a) in scene.objects.iter().enumerate() {
            for b in &scene.objects[i + 1..] {
                if a.name != b.name {
                    let r = |o: &BoxObject| o.size[0].hypot(o.size[1]) / 2.0;
                    let d = (a.center[0] - b.center[0]).hypot(a.center[1] - b.center[1]);
                    assert!(d > r(a) + r(b), "{} and {} overlap", a.name, b.name);
                }
            }
        }
    }

    #[test]
    fn the_workbench_models_exist_for_every_workbench_object() {
        let models = workbench_models();
        for object in WORKBENCH_OBJECTS {
            let path = models["models"][object].as_str().expect("a path");
            assert!(std::path::Path::new(path).is_file(), "{object}: {path}");
            assert!(!Scene::workbench().parts(object).is_empty(), "{object}");
        }
    }

    #[test]
    fn model_surfaces_are_in_the_object_frame_and_skip_hidden_faces() {
        let scene = Scene::workbench();
        let pose = scene.truth_pose("cyan bracket").expect("bracket");
        let samples = scene.model_surface("cyan bracket", 0.005).expect("bracket");
        assert!(samples.len() > 500, "{}", samples.len());
        for s in &samples {
            let world = transform_point(&pose, s.point);
            let d = scene
                .surface_distance("cyan bracket", world)
                .expect("known");
            assert!(d < 1e-9, "{s:?} is {d} m off the surface");
        }
        // The arms touch on the plane y = +0.015 of the first arm, for x in [-0.06, -0.03]:
        // no sample lies strictly inside that contact patch.
        assert!(!samples.iter().any(|s| {
            let [x, y, z] = s.point;
            (y - 0.015).abs() < 1e-9 && x > -0.0599 && x < -0.0301 && z.abs() < 0.0149
        }));
        // The camera-frame truth is the world truth seen from the camera.
        let cam = scene.truth_pose_in_camera("cyan bracket").expect("bracket");
        let back = compose(&scene.camera.world_from_camera, &cam);
        for (a, b) in back.iter().zip(&pose) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn ply_files_are_written_in_both_encodings() {
        let dir = tempfile::tempdir().expect("temp dir");
        let samples = Scene::blocks()
            .model_surface("red block", 0.01)
            .expect("red");
        for (encoding, name) in [
            (PlyEncoding::Ascii, "a.ply"),
            (PlyEncoding::BinaryLittleEndian, "b.ply"),
        ] {
            let path = dir.path().join(name);
            write_ply(&path, &samples, encoding).expect("written");
            let bytes = fs::read(&path).expect("read back");
            let text = String::from_utf8_lossy(&bytes);
            assert!(text.starts_with("ply\n"));
            assert!(text.contains(&format!("element vertex {}", samples.len())));
            if encoding == PlyEncoding::BinaryLittleEndian {
                let header = text.find("end_header\n").expect("header") + "end_header\n".len();
                assert_eq!(bytes.len() - header, samples.len() * 6 * 4);
            }
        }
    }

    #[test]
    fn depth_noise_has_about_the_sigma_asked_and_is_seeded() {
        let frame = Scene::blocks().render();
        let noisy = with_depth_noise(frame.clone(), 0.002, 1);
        assert_eq!(noisy, with_depth_noise(frame.clone(), 0.002, 1));
        let diffs: Vec<f64> = frame
            .depth
            .iter()
            .zip(&noisy.depth)
            .filter(|(a, _)| **a > 0.0)
            .map(|(a, b)| f64::from(*b) - f64::from(*a))
            .collect();
        let sigma = (diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64).sqrt();
        assert!((sigma - 0.002).abs() < 0.0003, "{sigma}");
        assert!(
            noisy
                .depth
                .iter()
                .zip(&frame.depth)
                .all(|(n, d)| (*d == 0.0) == (*n == 0.0))
        );
    }

    #[test]
    fn request_borrows_the_frame() {
        let frame = Scene::blocks().render();
        let objects = [RStr::from("red block")];
        let request = frame.request(&objects, "pick it up");
        assert_eq!(request.check_frame(), Ok(()));
        assert_eq!(request.objects().collect::<Vec<_>>(), ["red block"]);
        assert_eq!(request.instruction(), Some("pick it up"));
        assert!(request.has_depth());
    }
}

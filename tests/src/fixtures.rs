//! Fixture frames: scenes of oriented boxes on a table, rendered by the shared ray caster
//! ([`trex_render`], the simulator's camera).
//!
//! This is test fixture code, not the simulator: boxes, one light, a pinhole camera, no noise
//! unless asked for ([`Frame::with_depth_holes`], [`with_depth_noise`]). It produces frames in
//! the exact shape a real camera gives the host (RGB8, depth in metres quantised to
//! `depth_scale`, intrinsics, `world_from_camera`) so that plugins and the host can be tested
//! against known ground truth.
//!
//! Frames: OpenCV camera axes (x right, y down, z forward); world z up, metres, radians.

use trex_geometry::{SeededRng, Translation3, UnitQuaternion, XorShift64};
use trex_render::parry3d_f64::shape::SharedShape;
use trex_render::{Drawable, Extent, Look, Plane};

pub use trex_frame::Frame;
/// The nalgebra types the fixtures speak, re-exported so that a plugin's tests need no
/// nalgebra dependency of their own.
pub use trex_geometry::{Isometry3, Point3, Vector3};
pub use trex_render::Camera;

/// The depth unit of rendered and written frames, as a RealSense D435i reports it.
pub const DEPTH_SCALE: f64 = trex_render::DEPTH_SCALE;

/// The table's extent in the world, metres: the plane z = 0 only exists inside it.
pub const TABLE_X: [f64; 2] = [0.0, 1.2];
/// See [`TABLE_X`].
pub const TABLE_Y: [f64; 2] = [-0.6, 0.6];

/// What a ray that hits nothing shows (and it has no depth reading).
pub const BACKGROUND_COLOR: [u8; 3] = [18, 18, 24];

/// How fixture scenes look: the light mostly from above, a little from the camera's side so
/// that vertical faces are told apart; a face turned from the light gets ambient light only.
fn look() -> Look {
    Look {
        background: BACKGROUND_COLOR,
        light_towards: Vector3::new(0.35, 0.25, 1.0),
        two_sided: false,
        max_range_m: f64::INFINITY,
    }
}

/// A box resting wherever `center` puts it, rotated by `yaw` about the world z axis.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxObject {
    /// The object's name; the parts of a compound object share it.
    pub name: String,
    /// World frame, metres.
    pub center: Point3<f64>,
    /// Full edge lengths along the box's own x, y, z, metres.
    pub size: Vector3<f64>,
    /// Radians about world z.
    pub yaw: f64,
    /// RGB before shading.
    pub color: [u8; 3],
}

/// Boxes on a table, seen by one camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The boxes; a compound object is several with one name.
    pub objects: Vec<BoxObject>,
    /// RGB of the table top before shading.
    pub table_color: [u8; 3],
    /// The camera the scene is rendered from.
    pub camera: Camera,
}

impl Scene {
    /// Ray-casts the scene. Each pixel's ray goes through its centre (integer coordinates,
    /// as the plugin API's intrinsics assume); depth is the camera-frame z of the nearest hit,
    /// already quantised to `depth_scale` so that writing and reading the frame is lossless.
    pub fn render(&self) -> Frame {
        let table = Plane {
            height: 0.0,
            x: TABLE_X,
            y: TABLE_Y,
            extent: Extent::Inside,
            color: self.table_color,
        };
        let boxes: Vec<Drawable> = self.objects.iter().map(BoxObject::drawable).collect();
        trex_render::render(&self.camera, &[table], &boxes, &look(), None)
    }

    /// Three 5 cm cubes (red, green, blue) at different yaws on a grey table, seen from above
    /// and in front by a D435i-like camera tilted about 45° down.
    pub fn blocks() -> Scene {
        let cube = |name: &str, x: f64, y: f64, yaw: f64, color: [u8; 3]| {
            BoxObject::new(name, [x, y, 0.025], [0.05, 0.05, 0.05], yaw, color)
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

    /// The (first) box named `name`.
    pub fn object(&self, name: &str) -> Option<&BoxObject> {
        self.objects.iter().find(|o| o.name == name)
    }

    /// The world-frame centre of the named box's top face.
    pub fn truth_top_center(&self, name: &str) -> Option<Point3<f64>> {
        self.object(name)
            .map(|o| o.center + Vector3::new(0.0, 0.0, o.size.z / 2.0))
    }
}

/// A point on an object's surface with its outward unit normal, in the object's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceSample {
    /// On the surface, metres.
    pub point: Point3<f64>,
    /// Outward, unit length.
    pub normal: Vector3<f64>,
}

/// How [`write_ply`] encodes the vertex list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyEncoding {
    /// Text, one vertex a line.
    Ascii,
    /// float32, little-endian.
    BinaryLittleEndian,
}

/// Writes `samples` as a PLY point cloud with normals (`x y z nx ny nz`, float32 in binary).
///
/// # Errors
/// The I/O error if the file cannot be written.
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
        let (p, n) = (s.point, s.normal);
        let values = [p.x, p.y, p.z, n.x, n.y, n.z];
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
    /// A box named `name` centred at `center` (world, metres) with edge lengths `size` along
    /// its own axes, turned by `yaw` radians about world z.
    pub fn new(
        name: &str,
        center: impl Into<Point3<f64>>,
        size: impl Into<Vector3<f64>>,
        yaw: f64,
        color: [u8; 3],
    ) -> Self {
        BoxObject {
            name: name.to_string(),
            center: center.into(),
            size: size.into(),
            yaw,
            color,
        }
    }

    /// The box's own axis `i` (0, 1, 2 = its x, y, z) in the world frame.
    pub fn axis(&self, i: usize) -> Vector3<f64> {
        let (sin, cos) = self.yaw.sin_cos();
        match i {
            0 => Vector3::new(cos, sin, 0.0),
            1 => Vector3::new(-sin, cos, 0.0),
            _ => Vector3::z(),
        }
    }

    /// `world_from_box`: the box's frame has its origin at the centre and its axes along the
    /// edges.
    pub fn world_from_box(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.center.coords),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw),
        )
    }

    /// The box as the renderer draws it.
    fn drawable(&self) -> Drawable {
        let half = self.size / 2.0;
        Drawable {
            shape: SharedShape::cuboid(half.x, half.y, half.z),
            pose: self.world_from_box(),
            color: self.color,
        }
    }

    /// World point → box frame.
    fn to_local(&self, p: &Point3<f64>) -> Vector3<f64> {
        let d = p - self.center;
        Vector3::new(
            d.dot(&self.axis(0)),
            d.dot(&self.axis(1)),
            d.dot(&self.axis(2)),
        )
    }

    /// Whether a world point is inside the box or on its boundary.
    fn holds(&self, p: &Point3<f64>) -> bool {
        let q = self.to_local(p);
        (0..3).all(|i| q[i].abs() <= self.size[i] / 2.0 + 1e-9)
    }

    /// The distance from a world point to the box's surface (inside or out).
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        let q = self.to_local(p);
        let h = self.size / 2.0;
        let out = Vector3::from_fn(|i, _| (q[i].abs() - h[i]).max(0.0));
        let outside = out.norm();
        if outside > 0.0 {
            outside
        } else {
            (0..3)
                .map(|i| h[i] - q[i].abs())
                .fold(f64::INFINITY, f64::min)
        }
    }

    /// Points on the box's faces about `spacing` apart, with outward normals, in the world.
    fn surface(&self, spacing: f64) -> Vec<(Point3<f64>, Vector3<f64>)> {
        let h = self.size / 2.0;
        let mut out = Vec::new();
        for axis in 0..3 {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let na = (self.size[a] / spacing).ceil().max(1.0) as usize;
            let nb = (self.size[b] / spacing).ceil().max(1.0) as usize;
            for side in [-1.0, 1.0] {
                for i in 0..=na {
                    for j in 0..=nb {
                        let mut local = Vector3::zeros();
                        local[axis] = side * h[axis];
                        local[a] = -h[a] + self.size[a] * i as f64 / na as f64;
                        local[b] = -h[b] + self.size[b] * j as f64 / nb as f64;
                        let world = (0..3).fold(self.center, |p, k| p + self.axis(k) * local[k]);
                        out.push((world, self.axis(axis) * side));
                    }
                }
            }
        }
        out
    }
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

    /// `world_from_object` of the named object: the frame of its first box.
    pub fn truth_pose(&self, name: &str) -> Option<Isometry3<f64>> {
        self.object(name).map(BoxObject::world_from_box)
    }

    /// `camera_from_object` of the named object: what a pose estimator should report.
    pub fn truth_pose_in_camera(&self, name: &str) -> Option<Isometry3<f64>> {
        let world_from_object = self.truth_pose(name)?;
        Some(self.camera.world_from_camera.inverse() * world_from_object)
    }

    /// The named object's outer surface sampled about `spacing` apart, with outward normals,
    /// in the object's frame: a model point cloud for pose estimation. Where two boxes of a
    /// compound touch, the hidden faces are left out.
    pub fn model_surface(&self, name: &str, spacing: f64) -> Option<Vec<SurfaceSample>> {
        let parts = self.parts(name);
        let object_from_world = parts.first()?.world_from_box().inverse();
        let mut samples = Vec::new();
        for (i, part) in parts.iter().enumerate() {
            for (p, n) in part.surface(spacing) {
                let hidden = parts
                    .iter()
                    .enumerate()
                    .any(|(j, other)| j != i && other.holds(&p));
                if !hidden {
                    samples.push(SurfaceSample {
                        point: object_from_world * p,
                        normal: object_from_world * n,
                    });
                }
            }
        }
        Some(samples)
    }

    /// The distance from a world point to the named object's surface (the nearest of its
    /// boxes), or `None` for an unknown name.
    pub fn surface_distance(&self, name: &str, world: &Point3<f64>) -> Option<f64> {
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
    origin: impl Into<Point3<f64>>,
    yaw: f64,
    color: [u8; 3],
    parts: &[([f64; 3], [f64; 3])],
) -> Vec<BoxObject> {
    let origin = origin.into();
    let (sin, cos) = yaw.sin_cos();
    parts
        .iter()
        .map(|(c, size)| {
            let center = [
                origin.x + cos * c[0] - sin * c[1],
                origin.y + sin * c[0] + cos * c[1],
                origin.z + c[2],
            ];
            BoxObject::new(name, center, *size, yaw, color)
        })
        .collect()
}

/// `frame` with seeded depth noise of standard deviation about `sigma_m` on every reading (a
/// sum of four uniforms: bell-shaped, bounded at ±3.5σ), requantised to the frame's depth
/// unit as a sensor would report it. The same seed gives the same noise. Missing readings (0)
/// stay missing; a reading the noise takes to zero or below becomes missing.
pub fn with_depth_noise(mut frame: Frame, sigma_m: f64, seed: u64) -> Frame {
    let mut rng = XorShift64::new(seed);
    let mut uniform = || rng.uniform(-0.5, 0.5);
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
        let (u, v) = cam
            .project(&Point3::new(0.45, 0.0, 0.0))
            .expect("target in front");
        assert!(
            (u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9,
            "{u} {v}"
        );
        // World +z (up) appears towards the top of the image; looking along -x, world +y is
        // on the camera's right.
        let (_, v_up) = cam.project(&Point3::new(0.45, 0.0, 0.1)).expect("in front");
        let (u_right, _) = cam.project(&Point3::new(0.45, 0.1, 0.0)).expect("in front");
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
        let (u, v) = scene.camera.project(&top).expect("in front of the camera");
        let (u, v) = (u.round() as u32, v.round() as u32);
        let c = pixel(&frame, u, v);
        assert!(
            c[0] > 150 && c[1] < 60 && c[2] < 60,
            "pixel {u},{v} should be lit red, is {c:?}"
        );
        let p = frame.world_point(u, v).expect("depth on the red block");
        // On the top face's plane within 1 mm, and inside the face.
        assert!((p.z - top.z).abs() < 1e-3, "{p:?} vs top {top:?}");
        let (dx, dy) = (p.x - top.x, p.y - top.y);
        assert!(dx.hypot(dy) < 0.025 * std::f64::consts::SQRT_2, "{p:?}");
    }

    #[test]
    fn every_block_is_visible_and_the_background_has_no_depth() {
        let scene = Scene::blocks();
        let frame = scene.render();
        for o in &scene.objects {
            let (u, v) = scene
                .camera
                .project(&scene.truth_top_center(&o.name).expect("exists"))
                .expect("in front");
            let p = frame
                .world_point(u.round() as u32, v.round() as u32)
                .expect("depth");
            assert!(
                (p.z - 0.05).abs() < 1e-3,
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
                let top = part.center + Vector3::new(0.0, 0.0, part.size.z / 2.0);
                let (u, v) = scene.camera.project(&top).expect("in front");
                assert!(
                    (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
                    "{name}"
                );
                let p = frame
                    .world_point(u.round() as u32, v.round() as u32)
                    .expect("depth");
                assert!(
                    scene.surface_distance(name, &p).expect("known") < 2e-3,
                    "{name}: the pixel over its top sees {p:?}"
                );
            }
        }
        // No two objects' boxes overlap (their footprints' circumscribed circles are apart).
        for (i, a) in scene.objects.iter().enumerate() {
            for b in &scene.objects[i + 1..] {
                if a.name != b.name {
                    let r = |o: &BoxObject| o.size.x.hypot(o.size.y) / 2.0;
                    let d = (a.center.x - b.center.x).hypot(a.center.y - b.center.y);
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
            let world = pose * s.point;
            let d = scene
                .surface_distance("cyan bracket", &world)
                .expect("known");
            assert!(d < 1e-9, "{s:?} is {d} m off the surface");
        }
        // The arms touch on the plane y = +0.015 of the first arm, for x in [-0.06, -0.03]:
        // no sample lies strictly inside that contact patch.
        assert!(!samples.iter().any(|s| {
            let (x, y, z) = (s.point.x, s.point.y, s.point.z);
            (y - 0.015).abs() < 1e-9 && x > -0.0599 && x < -0.0301 && z.abs() < 0.0149
        }));
        // The camera-frame truth is the world truth seen from the camera.
        let cam = scene.truth_pose_in_camera("cyan bracket").expect("bracket");
        let back = (scene.camera.world_from_camera * cam).to_homogeneous();
        for (a, b) in back.iter().zip(pose.to_homogeneous().iter()) {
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

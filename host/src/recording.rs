//! `--rerun FILE.rrd`: a [Rerun](https://rerun.io) recording of a run — what the robot saw,
//! what it planned and what it did — for the official viewer (`pip install rerun-sdk`, then
//! `rerun FILE.rrd`). Built with the `rerun` cargo feature (the SDK alone, no viewer).
//!
//! Entities, in the world frame (z up, metres), on the `sim_time` timeline (simulated
//! seconds):
//!
//! | entity | what |
//! |---|---|
//! | `world/camera` | the camera's pose and pinhole; `…/rgb`, `…/depth`: the frame the plan was made on |
//! | `world/cloud` | that frame's depth as points in their colours: the first collision scene the solver saw |
//! | `world/reps/<object>` | every representation when it was extracted: points, arrows; a pose's axes in `…/pose` |
//! | `world/plan/<stage>/waypoints` | each stage's waypoints (TCP positions) |
//! | `world/plan/tcp_path` | the TCP's path through them |
//! | `world/robot/<n>` | the arm's collision shapes (its URDF) along the executed joints |
//! | `world/film` | the scene camera's stills (the arm and hand drawn), as the animation |
//! | `stage`, `events` | the stage running, and every event, as text logs on the timeline |
//! | `report` | report.json |
//!
//! The recording is made as the run goes ([`Live`]): the frame when the run starts; each still
//! (the arm, the scene camera's picture, the stage) as the simulator takes it, and each
//! representation and event as the run makes it, so that a viewer connected with
//! `--rerun-connect` watches the execution while it happens; the executed plan and the report
//! when the run ends.

use crate::closed_loop::LoopWatcher;
use crate::pipeline::{Event, RecordingSink};
use parry3d_f64::shape::ShapeType;
use re_sdk::{RecordingStream, RecordingStreamBuilder, RecordingStreamResult};
use re_sdk_types::archetypes::{
    Arrows3D, Boxes3D, Capsules3D, Cylinders3D, DepthImage, Ellipsoids3D, Image, LineStrips3D,
    Pinhole, Points3D, TextDocument, TextLog, Transform3D, TransformAxes3D, ViewCoordinates,
};
use re_sdk_types::components::{Color, MediaType};
use re_sdk_types::datatypes::{ChannelDatatype, Quaternion};
use serde_json::Value;
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Duration;
use trex_frame::Frame;
use trex_geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use trex_render::Drawable;
use trex_robot::Robot;
use trex_sim::Still;
use trex_trajectory::PlanTrajectory;

/// The timeline every entity is logged on.
pub const TIMELINE: &str = "sim_time";

/// What a run leaves to record when it ends.
pub struct End<'a> {
    /// The stages as executed.
    pub trajectory: Option<&'a PlanTrajectory>,
    /// The TCP's path along them.
    pub tcp_path: &'a [Point3<f64>],
    /// report.json.
    pub report_json: &'a str,
}

/// Why a recording could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be read as a recording.
    #[error("{path}: cannot read the Rerun recording: {source}")]
    Read {
        /// The .rrd file.
        path: PathBuf,
        /// What went wrong.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The file could not be opened, the viewer not reached, or a message not logged or
    /// flushed.
    #[error("{sink}: cannot write the Rerun recording: {source}")]
    Stream {
        /// The .rrd file or the viewer.
        sink: RecordingSink,
        /// The SDK's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// How long a viewer may take to accept the whole recording: a demo's is a few MB.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);

/// Why `url` is not a Rerun viewer's gRPC proxy address, if it is not.
pub fn check_url(url: &str) -> Result<(), String> {
    use re_sdk::external::re_uri::RedapUri;
    match url.parse::<RedapUri>() {
        Ok(RedapUri::Proxy(_)) => Ok(()),
        Ok(_) => Err("it is a Rerun URL, but not a proxy (…/proxy) one".to_string()),
        Err(e) => Err(e.to_string()),
    }
}

/// A recording being made while a run goes, to every sink at once.
///
/// It is a [`LoopWatcher`]: told each extraction result and event as the run makes it, it logs
/// them at their time on [`TIMELINE`].
pub struct Live {
    sinks: Sinks,
}

/// Every sink's stream, and the first failure to log to one (a watcher cannot return it:
/// [`Live::finish`] reports it). Shared with the still watcher.
#[derive(Clone)]
struct Sinks {
    streams: Vec<(RecordingSink, RecordingStream)>,
    failure: Rc<RefCell<Option<RecordingError>>>,
}

impl Sinks {
    /// Logs with `log` to every sink, keeping the first failure.
    fn log_each(&self, log: impl Fn(&RecordingStream) -> RecordingStreamResult<()>) {
        for (sink, rec) in &self.streams {
            if let Err(e) = log(rec)
                && self.failure.borrow().is_none()
            {
                *self.failure.borrow_mut() = Some(stream_error(sink, e.into()));
            }
        }
    }
}

impl Live {
    /// Opens every sink — an .rrd file (replaced if it exists) or a viewer — and records the
    /// world's axes and `frame`, the one the plan is made on.
    /// A viewer that does not accept a connection within [`REACH_TIMEOUT`] fails it before
    /// anything is opened (the SDK would buffer a live run for a viewer that is not there).
    pub fn open(sinks: &[RecordingSink], frame: &Frame) -> Result<Live, RecordingError> {
        for sink in sinks {
            if let RecordingSink::Connect(url) = sink {
                reach(url).map_err(|e| stream_error(sink, e))?;
            }
        }
        let mut streams = Vec::with_capacity(sinks.len());
        for sink in sinks {
            let builder = RecordingStreamBuilder::new("trex");
            let rec = match sink {
                RecordingSink::File(path) => builder.save(path),
                RecordingSink::Connect(url) => builder.connect_grpc_opts(url.as_str()),
            }
            .map_err(|e| stream_error(sink, e.into()))?;
            log_start(&rec, frame).map_err(|e| stream_error(sink, e.into()))?;
            streams.push((sink.clone(), rec));
        }
        Ok(Live {
            sinks: Sinks {
                streams,
                failure: Rc::new(RefCell::new(None)),
            },
        })
    }

    /// What the simulator calls with each still as it takes it
    /// ([`trex_sim::cell::SimCell::watch_stills`]): the arm at the still's joints, the picture
    /// and the stage, logged to every sink at the still's time.
    pub fn still_watcher(&self, robot: &Robot) -> trex_sim::StillWatcher {
        let sinks = self.sinks.clone();
        let robot = robot.clone();
        let mut stage: Option<String> = None;
        Box::new(move |still: &Still| {
            let new_stage = stage.as_ref() != Some(&still.stage);
            sinks.log_each(|rec| log_still(rec, &robot, still, new_stage));
            if new_stage {
                stage = Some(still.stage.clone());
            }
        })
    }

    /// Waits until every sink has taken what was logged so far (a viewer within
    /// [`CONNECT_TIMEOUT`]).
    pub fn flush(&self) -> Result<(), RecordingError> {
        for (sink, rec) in &self.sinks.streams {
            let timeout = match sink {
                RecordingSink::File(_) => Duration::MAX,
                RecordingSink::Connect(_) => CONNECT_TIMEOUT,
            };
            if let Err(e) = rec.flush_with_timeout(timeout) {
                if let RecordingSink::Connect(_) = sink {
                    // The SDK's gRPC client, dropped, waits without end to send what a viewer
                    // that went away never took: this stream is never dropped (the process
                    // is about to report the failure and exit).
                    std::mem::forget(rec.clone());
                }
                return Err(stream_error(sink, e.into()));
            }
        }
        Ok(())
    }

    /// Records what the run leaves (`end`) and flushes every sink, then reports the first
    /// thing that could not be logged, during the run or now, if something could not.
    pub fn finish(self, end: &End<'_>) -> Result<(), RecordingError> {
        // What the run made is written before its end: the SDK's batcher writes one batch's
        // entities in any order, so a batch holding the last still and the report could put
        // the report first (seen once in CI).
        let made = self.flush();
        self.sinks.log_each(|rec| log_end(rec, end));
        let flushed = self.flush();
        match self.sinks.failure.borrow_mut().take() {
            Some(e) => Err(e),
            None => made.and(flushed),
        }
    }
}

impl LoopWatcher for Live {
    fn result(&mut self, time_s: f64, result: &Value) {
        self.sinks.log_each(|rec| {
            rec.set_duration_secs(TIMELINE, time_s);
            log_representations(rec, result)
        });
    }

    fn event(&mut self, event: &Event) {
        let text = if event.stage.is_empty() {
            event.what.clone()
        } else {
            format!("{}: {}", event.stage, event.what)
        };
        self.sinks.log_each(|rec| {
            rec.set_duration_secs(TIMELINE, event.time);
            rec.log("events", &TextLog::new(text.clone()))
        });
    }
}

/// How long a viewer may take to accept a TCP connection when the run starts.
pub const REACH_TIMEOUT: Duration = Duration::from_secs(5);

/// Whether the viewer at `url` (a proxy URL, [`check_url`]) accepts a TCP connection.
fn reach(url: &str) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    use re_sdk::external::re_uri::RedapUri;
    use std::net::ToSocketAddrs;
    let RedapUri::Proxy(proxy) = url.parse::<RedapUri>()? else {
        return Err("not a proxy URL".into());
    };
    let origin = &proxy.origin;
    let host = origin.host.to_string();
    let mut last = None;
    for addr in (host.trim_matches(['[', ']']), origin.port).to_socket_addrs()? {
        match std::net::TcpStream::connect_timeout(&addr, REACH_TIMEOUT) {
            Ok(_) => return Ok(()),
            Err(e) => last = Some(e),
        }
    }
    Err(match last {
        Some(e) => format!("cannot connect: {e}").into(),
        None => format!("{host} has no address").into(),
    })
}

fn stream_error(
    sink: &RecordingSink,
    source: Box<dyn std::error::Error + Send + Sync>,
) -> RecordingError {
    RecordingError::Stream {
        sink: sink.clone(),
        source,
    }
}

/// What the recording at `path` holds, read back with the SDK's own decoder: every entity
/// path (as logged: `world/reps/red block`) and how many rows were logged to it (a row is one
/// `log` call's data at one time). The SDK's own entities (`__properties`) are left out.
pub fn entities(path: &Path) -> Result<std::collections::BTreeMap<String, usize>, RecordingError> {
    let mut rows = std::collections::BTreeMap::new();
    for (entity, n) in chunks(path)? {
        *rows.entry(entity).or_insert(0) += n;
    }
    Ok(rows)
}

/// The recording at `path` chunk by chunk, in the order the chunks were written: each one's
/// entity path and rows (the SDK batches a stream's rows into chunks as it sends them, so a
/// live recording's chunks interleave in the order the run made them). The SDK's own
/// entities are left out.
pub fn chunks(path: &Path) -> Result<Vec<(String, usize)>, RecordingError> {
    let fail = |e: Box<dyn std::error::Error + Send + Sync>| RecordingError::Read {
        path: path.to_path_buf(),
        source: e,
    };
    let file = std::fs::File::open(path).map_err(|e| fail(e.into()))?;
    let messages = re_log_encoding::DecoderApp::decode_eager(std::io::BufReader::new(file))
        .map_err(|e| fail(e.into()))?;
    let mut chunks = Vec::new();
    for message in messages {
        if let re_log_types::LogMsg::ArrowMsg(_, arrow) = message.map_err(|e| fail(e.into()))? {
            let chunk = re_chunk::Chunk::from_arrow_msg(&arrow).map_err(|e| fail(e.into()))?;
            let entity: Vec<&str> = chunk
                .entity_path()
                .iter()
                .map(|part| part.unescaped_str())
                .collect();
            if entity.first().is_some_and(|p| p.starts_with("__")) {
                continue;
            }
            chunks.push((entity.join("/"), chunk.num_rows()));
        }
    }
    Ok(chunks)
}

/// What is known when the run starts: the world's axes and the first frame.
fn log_start(rec: &RecordingStream, frame: &Frame) -> RecordingStreamResult<()> {
    rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())?;
    rec.set_duration_secs(TIMELINE, 0.0);
    log_frame(rec, frame)
}

/// What the run leaves: the report and the plan as executed.
fn log_end(rec: &RecordingStream, end: &End<'_>) -> RecordingStreamResult<()> {
    rec.log_static(
        "report",
        &TextDocument::new(end.report_json).with_media_type(MediaType::plain_text()),
    )?;
    log_plan(rec, end.trajectory, end.tcp_path)
}

/// The camera, its colour and depth images, and the depth as a coloured point cloud.
fn log_frame(rec: &RecordingStream, frame: &Frame) -> RecordingStreamResult<()> {
    let k = frame.intrinsics;
    let size = [frame.width, frame.height];
    rec.log("world/camera", &transform(&frame.world_from_camera))?;
    rec.log(
        "world/camera",
        &Pinhole::from_focal_length_and_resolution(
            [k.fx as f32, k.fy as f32],
            [frame.width as f32, frame.height as f32],
        )
        // The frame's camera axes are Rerun's default for a pinhole: x right, y down, z forward.
        .with_principal_point([k.cx as f32, k.cy as f32]),
    )?;
    rec.log(
        "world/camera/rgb",
        &Image::from_rgb24(frame.rgb.clone(), size),
    )?;
    let depth: Vec<u8> = frame.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
    rec.log(
        "world/camera/depth",
        &DepthImage::from_data_type_and_bytes(depth, size, ChannelDatatype::F32).with_meter(1.0),
    )?;
    let (mut points, mut colors) = (Vec::new(), Vec::new());
    // Every other pixel each way: a quarter of the points shows the scene as well.
    for v in (0..frame.height).step_by(2) {
        for u in (0..frame.width).step_by(2) {
            let Some(p) = frame.world_point(u, v) else {
                continue;
            };
            let i = (v * frame.width + u) as usize;
            points.push(f32s(&p));
            colors.push(Color::from_rgb(
                frame.rgb[3 * i],
                frame.rgb[3 * i + 1],
                frame.rgb[3 * i + 2],
            ));
        }
    }
    rec.log(
        "world/cloud",
        &Points3D::new(points)
            .with_colors(colors)
            .with_radii([0.002]),
    )
}

/// Each stage's waypoints, and the TCP's path through them all.
fn log_plan(
    rec: &RecordingStream,
    trajectory: Option<&PlanTrajectory>,
    tcp_path: &[Point3<f64>],
) -> RecordingStreamResult<()> {
    for (i, stage) in trajectory.into_iter().flat_map(|t| &t.stages).enumerate() {
        let at: Vec<[f32; 3]> = stage
            .waypoints
            .iter()
            .map(|w| {
                let p = &w.pose;
                [p[0][3] as f32, p[1][3] as f32, p[2][3] as f32]
            })
            .collect();
        rec.log_static(
            entity(&[
                "world",
                "plan",
                &format!("{i:02} {}", stage.name),
                "waypoints",
            ]),
            &Points3D::new(at)
                .with_radii([0.006])
                .with_colors([Color::from_rgb(255, 200, 0)]),
        )?;
    }
    let path: Vec<[f32; 3]> = tcp_path.iter().map(f32s).collect();
    rec.log_static(
        "world/plan/tcp_path",
        &LineStrips3D::new([path]).with_colors([Color::from_rgb(0, 220, 255)]),
    )
}

/// One extraction result's representations, each under `world/reps/<object>`.
fn log_representations(rec: &RecordingStream, result: &Value) -> RecordingStreamResult<()> {
    let Some(objects) = result.get("objects").and_then(Value::as_object) else {
        return Ok(());
    };
    for (name, rep) in objects {
        let path = entity(&["world", "reps", name]);
        match rep.get("kind").and_then(Value::as_str) {
            Some("points") => {
                let points: Vec<[f32; 3]> = rep["points"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(crate::overlay::point)
                    .map(|p| f32s(&p))
                    .collect();
                rec.log(
                    path,
                    &Points3D::new(points)
                        .with_radii([0.01])
                        .with_labels([name.as_str()]),
                )?;
            }
            Some("vectors") => {
                let (mut origins, mut vectors) = (Vec::new(), Vec::new());
                for v in rep["vectors"].as_array().into_iter().flatten() {
                    if let (Some(a), Some(b)) = (
                        crate::overlay::point(&v["start"]),
                        crate::overlay::point(&v["end"]),
                    ) {
                        origins.push(f32s(&a));
                        vectors.push(f32v(&(b - a)));
                    }
                }
                rec.log(
                    path,
                    &Arrows3D::from_vectors(vectors)
                        .with_origins(origins)
                        .with_labels([name.as_str()]),
                )?;
            }
            Some("pose") => {
                if let Some(m) = crate::overlay::pose(&rep["pose"]) {
                    // A tool's pose that is not rigid is drawn by no one.
                    let Ok(pose) = trex_geometry::isometry_from_rows(&[
                        m[0],
                        m[1],
                        m[2],
                        [0.0, 0.0, 0.0, 1.0],
                    ]) else {
                        continue;
                    };
                    // Its own child, so that points or arrows logged for the same object by
                    // another tool are not drawn in the pose's frame.
                    let axes = entity(&["world", "reps", name, "pose"]);
                    rec.log(axes.clone(), &transform(&pose))?;
                    rec.log(axes, &TransformAxes3D::new(0.08))?;
                }
            }
            // States and orders have no geometry: the events say what they decided.
            _ => {}
        }
    }
    Ok(())
}

/// One still: the stage when it changed (`new_stage`), the arm at the still's joints, and the
/// scene camera's picture.
fn log_still(
    rec: &RecordingStream,
    robot: &Robot,
    still: &Still,
    new_stage: bool,
) -> RecordingStreamResult<()> {
    rec.set_duration_secs(TIMELINE, still.time_s);
    if new_stage {
        rec.log("stage", &TextLog::new(still.stage.clone()))?;
    }
    if still.q.len() == robot.dof() {
        let parts = trex_render::arm::parts(
            robot,
            &Isometry3::identity(),
            &still.q,
            trex_render::arm::Shapes::All {
                gripper_opening_m: None,
            },
            0.0,
            trex_render::arm::LINK_COLOR,
        );
        for (n, part) in parts.iter().enumerate() {
            log_shape(rec, &format!("world/robot/{n:02}"), part)?;
        }
    }
    let size = [still.camera.width, still.camera.height];
    rec.log("world/film", &Image::from_rgb24(still.rgb.clone(), size))
}

/// One drawable as the Rerun primitive of its shape (boxes, cylinders, capsules, balls).
fn log_shape(rec: &RecordingStream, entity: &str, part: &Drawable) -> RecordingStreamResult<()> {
    let [r, g, b] = part.color;
    let color = Color::from_rgb(r, g, b);
    let centre = f32s(&Point3::from(part.pose.translation.vector));
    let shape = part.shape.as_ref();
    match shape.shape_type() {
        ShapeType::Cuboid => {
            if let Some(c) = shape.as_cuboid() {
                rec.log(
                    entity,
                    &Boxes3D::from_centers_and_half_sizes([centre], [f32v(&c.half_extents)])
                        .with_quaternions([quaternion(&part.pose.rotation)])
                        .with_colors([color]),
                )?;
            }
        }
        ShapeType::Cylinder => {
            if let Some(c) = shape.as_cylinder() {
                // parry's cylinders run along their y axis, Rerun's along z.
                let axis = part.pose.rotation * Vector3::y();
                rec.log(
                    entity,
                    &Cylinders3D::from_lengths_and_radii(
                        [2.0 * c.half_height as f32],
                        [c.radius as f32],
                    )
                    .with_centers([centre])
                    .with_quaternions([quaternion(&z_to(&axis))])
                    .with_colors([color]),
                )?;
            }
        }
        ShapeType::Capsule => {
            if let Some(c) = shape.as_capsule() {
                let (a, b) = (part.pose * c.segment.a, part.pose * c.segment.b);
                rec.log(
                    entity,
                    &Capsules3D::from_lengths_and_radii([(b - a).norm() as f32], [c.radius as f32])
                        .with_translations([f32s(&a)])
                        .with_quaternions([quaternion(&z_to(&(b - a)))])
                        .with_colors([color]),
                )?;
            }
        }
        ShapeType::Ball => {
            if let Some(ball) = shape.as_ball() {
                rec.log(
                    entity,
                    &Ellipsoids3D::from_centers_and_radii([centre], [ball.radius as f32])
                        .with_colors([color]),
                )?;
            }
        }
        // The bundled URDFs use primitives only (meshes are skipped when they load).
        _ => {}
    }
    Ok(())
}

/// An entity path from its parts, each taken as written (a name with a `/` or a space is one
/// part, not a path to parse).
fn entity(parts: &[&str]) -> re_sdk::EntityPath {
    re_sdk::EntityPath::new(
        parts
            .iter()
            .map(|p| re_sdk::EntityPathPart::from(*p))
            .collect(),
    )
}

/// The rotation taking z onto `direction` (identity for a zero vector).
fn z_to(direction: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::z(), direction).unwrap_or_else(|| {
        // Opposite to z: half a turn about x.
        if direction.z < 0.0 {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        } else {
            UnitQuaternion::identity()
        }
    })
}

fn transform(pose: &Isometry3<f64>) -> Transform3D {
    Transform3D::from_translation_rotation(
        f32v(&pose.translation.vector),
        quaternion(&pose.rotation),
    )
}

fn quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32])
}

fn f32s(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

fn f32v(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

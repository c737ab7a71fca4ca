//! The run's animation (`animation.gif`): the scene camera's stills of the execution
//! ([`trex_sim::Still`], the arm and hand included), each with what the robot believed then —
//! the representations from the latest extraction of every object, the current stage's TCP
//! path and target pose — and a caption with the time and the stage.
//!
//! GIF, because every browser, image viewer and issue tracker plays it with no plug-in, and
//! because a film of a robot over a still table is mostly unchanged pixels, which GIF's
//! sub-rectangle frames with a transparent colour leave out: each frame stores only the
//! rectangle that changed, and in it only the pixels that did. One palette (NeuQuant over
//! a sample of the stills, overlays drawn) serves every frame, looked up through a 15-bit
//! table, so encoding costs milliseconds a frame.

use crate::overlay;
use image::RgbImage;
use serde_json::Value;
use std::collections::BTreeMap;
use trex_geometry::{Isometry3, Point3};
use trex_robot::Robot;
use trex_sim::Still;
use trex_trajectory::{PlanTrajectory, StageTrajectory, Waypoint};

/// Stills a second (the rate [`trex_sim::cell::SimCell::film`] is asked for).
pub const FPS: f64 = 10.0;
/// The stills' size relative to the scene camera's image.
pub const SCALE: f64 = 0.5;
/// Palette index that means "as in the previous frame".
const TRANSPARENT: u8 = 255;

/// What the robot knew during the run, to draw over the stills.
pub struct Knowledge<'a> {
    /// Extraction results (`extract --json` form), in the order made.
    pub results: &'a [Value],
    /// When each result was made, on the run's clock (same length as `results`; a result
    /// with no time counts from the start).
    pub result_times: &'a [f64],
    /// The stages as executed.
    pub trajectory: Option<&'a PlanTrajectory>,
    /// The arm, for the TCP path between waypoints.
    pub robot: &'a Robot,
}

/// Why no animation could be made.
#[derive(Debug, thiserror::Error)]
pub enum FilmError {
    /// There was nothing to film.
    #[error("no stills were recorded")]
    Empty,
    /// The stills do not all have one size (a film has one).
    #[error("still {index} is {got:?} pixels, the first is {want:?}")]
    Size {
        /// Which still.
        index: usize,
        /// Its size.
        got: (u32, u32),
        /// The first still's size.
        want: (u32, u32),
    },
    /// The GIF encoder failed.
    #[error("GIF encoding: {0}")]
    Encode(#[from] gif::EncodingError),
}

/// The animation of `stills` annotated with `knowledge`, as GIF bytes (looping).
pub fn animate(stills: &[Still], knowledge: &Knowledge<'_>) -> Result<Vec<u8>, FilmError> {
    let first = stills.first().ok_or(FilmError::Empty)?;
    let (w, h) = (first.camera.width, first.camera.height);
    let paths = stage_paths(knowledge);
    let mut pictures = Vec::with_capacity(stills.len());
    for (index, still) in stills.iter().enumerate() {
        let got = (still.camera.width, still.camera.height);
        let img = RgbImage::from_raw(got.0, got.1, still.rgb.clone())
            .filter(|_| got == (w, h))
            .ok_or(FilmError::Size {
                index,
                got,
                want: (w, h),
            })?;
        pictures.push(annotate(img, still, knowledge, &paths));
    }
    encode(&pictures, w, h)
}

/// One executed stage as the film draws it.
struct StagePath {
    /// When it starts and ends (its first and last waypoints' times).
    span: (f64, f64),
    /// Its TCP path, in the world.
    tcp: Vec<Point3<f64>>,
    /// Its target: the TCP pose at its last waypoint.
    target: Isometry3<f64>,
}

/// One still with the representations, the stage's path and target, and the caption.
fn annotate(
    mut img: RgbImage,
    still: &Still,
    knowledge: &Knowledge<'_>,
    paths: &[StagePath],
) -> RgbImage {
    let camera = &still.camera;
    if let Some(stage) = paths
        .iter()
        .find(|p| (p.span.0..=p.span.1).contains(&still.time_s))
    {
        overlay::draw_path(&mut img, camera, &stage.tcp, overlay::PATH);
        overlay::draw_pose(&mut img, camera, &stage.target, "target");
    }
    let believed = believed_at(knowledge, still.time_s);
    overlay::draw_results(&mut img, camera, &believed);
    let stage = if still.stage.is_empty() {
        "start"
    } else {
        &still.stage
    };
    overlay::caption(&mut img, &format!("{:5.1} s  {stage}", still.time_s));
    img
}

/// Every object's latest representation made by `time`, as one extract result per object.
fn believed_at(knowledge: &Knowledge<'_>, time: f64) -> Vec<Value> {
    let mut latest: BTreeMap<&str, &Value> = BTreeMap::new();
    for (k, result) in knowledge.results.iter().enumerate() {
        let made = knowledge.result_times.get(k).copied().unwrap_or(0.0);
        if made > time {
            continue;
        }
        for (name, rep) in result
            .get("objects")
            .and_then(Value::as_object)
            .into_iter()
            .flatten()
        {
            latest.insert(name, rep);
        }
    }
    latest
        .into_iter()
        .map(|(name, rep)| serde_json::json!({ "objects": { name: rep } }))
        .collect()
}

/// Per executed stage: its time span, its TCP path and its target (the last waypoint's pose).
fn stage_paths(knowledge: &Knowledge<'_>) -> Vec<StagePath> {
    let Some(trajectory) = knowledge.trajectory else {
        return Vec::new();
    };
    let base = rows_to_isometry(&trajectory.world_from_base);
    trajectory
        .stages
        .iter()
        .filter_map(|stage| {
            let (first, last) = (stage.waypoints.first()?, stage.waypoints.last()?);
            // A trajectory file for another arm has nothing this one can draw.
            if last.joints.len() != knowledge.robot.dof() {
                return None;
            }
            Some(StagePath {
                span: (first.time, last.time),
                tcp: stage_tcp_path(knowledge.robot, &base, stage),
                target: base * knowledge.robot.fk(&last.joints),
            })
        })
        .collect()
}

/// The TCP's path through every stage of `trajectory`, in the world: FK along each segment's
/// quintics (what the arm will really do between waypoints, not straight lines).
pub fn tcp_path(robot: &Robot, trajectory: &PlanTrajectory) -> Vec<Point3<f64>> {
    let base = rows_to_isometry(&trajectory.world_from_base);
    trajectory
        .stages
        .iter()
        .flat_map(|stage| stage_tcp_path(robot, &base, stage))
        .collect()
}

/// Samples per segment between two waypoints.
const SAMPLES_PER_SEGMENT: usize = 8;

fn stage_tcp_path(
    robot: &Robot,
    base: &Isometry3<f64>,
    stage: &StageTrajectory,
) -> Vec<Point3<f64>> {
    let fits = |w: &Waypoint| w.joints.len() == robot.dof();
    let mut out = Vec::new();
    for pair in stage.waypoints.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        if !fits(a) || !fits(b) {
            continue;
        }
        let segment = trex_trajectory::motion::segment(a, b);
        let span = b.time - a.time;
        for k in 0..=SAMPLES_PER_SEGMENT {
            let tau = span * k as f64 / SAMPLES_PER_SEGMENT as f64;
            let q: Vec<f64> = segment.iter().map(|s| s.at(tau).q).collect();
            out.push(Point3::from((base * robot.fk(&q)).translation.vector));
        }
    }
    out
}

fn rows_to_isometry(rows: &[[f64; 4]; 4]) -> Isometry3<f64> {
    trex_geometry::isometry_from_rows(rows).unwrap_or_else(|_| Isometry3::identity())
}

/// The pictures as a looping GIF at [`FPS`], each after the first stored as the rectangle
/// that changed, unchanged pixels in it transparent.
fn encode(pictures: &[RgbImage], w: u32, h: u32) -> Result<Vec<u8>, FilmError> {
    let palette = Palette::of(pictures);
    let (gw, gh) = (
        w.min(u32::from(u16::MAX)) as u16,
        h.min(u32::from(u16::MAX)) as u16,
    );
    let mut out = Vec::new();
    {
        let mut encoder = gif::Encoder::new(&mut out, gw, gh, &palette.rgb)?;
        encoder.set_repeat(gif::Repeat::Infinite)?;
        let delay = (100.0 / FPS).round() as u16;
        let mut previous: Option<Vec<u8>> = None;
        for picture in pictures {
            let indices = palette.indices(picture);
            let frame = match &previous {
                None => whole_frame(&indices, gw, gh),
                Some(before) => changed_frame(before, &indices, gw, gh),
            };
            let mut frame = frame;
            frame.delay = delay;
            frame.dispose = gif::DisposalMethod::Keep;
            encoder.write_frame(&frame)?;
            previous = Some(indices);
        }
    }
    Ok(out)
}

fn whole_frame(indices: &[u8], w: u16, h: u16) -> gif::Frame<'static> {
    gif::Frame {
        width: w,
        height: h,
        buffer: indices.to_vec().into(),
        ..gif::Frame::default()
    }
}

/// The rectangle of `now` that differs from `before`, pixels unchanged in it transparent; a
/// 1×1 transparent frame when nothing changed (the frame still takes its time).
fn changed_frame(before: &[u8], now: &[u8], w: u16, h: u16) -> gif::Frame<'static> {
    let (wu, hu) = (usize::from(w), usize::from(h));
    let (mut x0, mut x1, mut y0, mut y1) = (wu, 0, hu, 0);
    for y in 0..hu {
        for x in 0..wu {
            if before[y * wu + x] != now[y * wu + x] {
                x0 = x0.min(x);
                x1 = x1.max(x + 1);
                y0 = y0.min(y);
                y1 = y1.max(y + 1);
            }
        }
    }
    if x0 >= x1 {
        return gif::Frame {
            width: 1,
            height: 1,
            buffer: vec![TRANSPARENT].into(),
            transparent: Some(TRANSPARENT),
            ..gif::Frame::default()
        };
    }
    let mut buffer = Vec::with_capacity((x1 - x0) * (y1 - y0));
    for y in y0..y1 {
        for x in x0..x1 {
            let i = y * wu + x;
            buffer.push(if before[i] == now[i] {
                TRANSPARENT
            } else {
                now[i]
            });
        }
    }
    // The rectangle is inside a w×h image with w, h ≤ u16::MAX, so these fit.
    gif::Frame {
        left: x0 as u16,
        top: y0 as u16,
        width: (x1 - x0) as u16,
        height: (y1 - y0) as u16,
        buffer: buffer.into(),
        transparent: Some(TRANSPARENT),
        ..gif::Frame::default()
    }
}

/// 255 colours for the whole film (index 255 is transparent) and a 15-bit lookup into them.
struct Palette {
    rgb: Vec<u8>,
    lookup: Vec<u8>,
}

impl Palette {
    /// NeuQuant over the first, middle and last pictures (the table, the objects, the arm
    /// in its poses, the overlays' colours).
    fn of(pictures: &[RgbImage]) -> Palette {
        let mut sample = Vec::new();
        let n = pictures.len();
        for k in [0, n / 2, n.saturating_sub(1)] {
            if let Some(p) = pictures.get(k) {
                for px in p.pixels() {
                    sample.extend_from_slice(&[px[0], px[1], px[2], 255]);
                }
            }
        }
        let quant = color_quant::NeuQuant::new(10, 255, &sample);
        let mut rgb = quant.color_map_rgb();
        rgb.resize(256 * 3, 0);
        let lookup = (0..1u32 << 15)
            .map(|c| {
                let [r, g, b] =
                    [(c >> 10) & 31, (c >> 5) & 31, c & 31].map(|x| (x << 3 | x >> 2) as u8);
                quant.index_of(&[r, g, b, 255]) as u8
            })
            .collect();
        Palette { rgb, lookup }
    }

    fn indices(&self, picture: &RgbImage) -> Vec<u8> {
        picture
            .pixels()
            .map(|p| {
                let c = (usize::from(p[0] >> 3) << 10)
                    | (usize::from(p[1] >> 3) << 5)
                    | usize::from(p[2] >> 3);
                self.lookup[c]
            })
            .collect()
    }
}

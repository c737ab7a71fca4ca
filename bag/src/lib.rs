//! RGB-D frames from ROS 2 bags in MCAP format (`ros2 bag record`'s default), as
//! ARCHITECTURE.md, "Frame sources", fixes.
//!
//! A [`Bag`] is opened once: every message is read in order (the `mcap` crate), the colour,
//! depth and CameraInfo topics are chosen (by [`BagOptions`] or by message type), the tf tree
//! on `/tf` and `/tf_static` and the arm's JointStates are collected, and colour images are paired with the depth image
//! nearest in header stamp within a tolerance. Frames are decoded one at a time
//! ([`Bag::frame`]) into [`trex_frame::Frame`]s: RGB8, depth in metres aligned to colour (same
//! size, or an error), the CameraInfo's `K`, and the camera's pose in the base frame composed
//! along the tf chain to the colour image's `header.frame_id`.
//!
//! [`load_frame`] is the one entry point for "a frame" wherever the host takes one: a frame
//! directory, or `FILE.mcap`, `FILE.mcap#N` (the N-th paired frame, from 0) or `FILE.mcap@T`
//! (the paired frame nearest T seconds after the first). [`BagCamera`] replays a bag as a
//! [`trex_cell::Camera`].
//!
//! Memory: image messages in uncompressed chunks (ros2 bag's default) are read in place from
//! the memory-mapped file; those in compressed chunks (the Python writer's default, zstd) are
//! held decompressed, one copy per message of the two chosen image topics.

pub mod msg;
pub mod pixels;
pub mod tf;
pub mod write;

use mcap::MessageStream;
use nalgebra::Isometry3;
use pixels::Content;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt;
use std::io;
use std::ops::Range;
use std::path::{Path, PathBuf};
use tf::TfTree;
use trex_frame::{Frame, FrameError, FrameLimits, MAX_FOCAL_PX};
use trex_plugin_api::Intrinsics;

/// `sensor_msgs/msg/Image`'s schema name.
pub const IMAGE: &str = "sensor_msgs/msg/Image";
/// `sensor_msgs/msg/CompressedImage`'s schema name.
pub const COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";
/// `sensor_msgs/msg/CameraInfo`'s schema name.
pub const CAMERA_INFO: &str = "sensor_msgs/msg/CameraInfo";
/// `tf2_msgs/msg/TFMessage`'s schema name.
pub const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
/// `sensor_msgs/msg/JointState`'s schema name.
pub const JOINT_STATE: &str = "sensor_msgs/msg/JointState";
/// The topic a ROS 2 robot driver (`ur_robot_driver`'s joint state broadcaster among them)
/// publishes its measured joints on.
pub const JOINT_STATES_TOPIC: &str = "/joint_states";

/// Which topics and frames make a bag's frames. The defaults choose by message type.
#[derive(Debug, Clone, PartialEq)]
pub struct BagOptions {
    /// The colour topic (Image or CompressedImage); by default the one with a colour encoding.
    pub color_topic: Option<String>,
    /// The depth topic, aligned to colour; by default the one with a depth encoding.
    pub depth_topic: Option<String>,
    /// The CameraInfo topic; by default the only one, else `<colour namespace>/camera_info`.
    pub info_topic: Option<String>,
    /// The tf frame that is the world (the robot base).
    pub base_frame: String,
    /// How far apart a colour and a depth stamp may be to pair, seconds.
    pub pair_tolerance_s: f64,
    /// The JointState topic whose positions at a frame's stamp are the arm's measured joints
    /// (for the self filter); by default `/joint_states` if the bag has it, else the only
    /// JointState topic, else none.
    pub joint_topic: Option<String>,
}

impl Default for BagOptions {
    fn default() -> Self {
        BagOptions {
            color_topic: None,
            depth_topic: None,
            info_topic: None,
            base_frame: "base_link".to_string(),
            pair_tolerance_s: 0.020,
            joint_topic: None,
        }
    }
}

/// One topic of a bag, as the errors list them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// The topic's name.
    pub name: String,
    /// Its message type (schema name), empty without a schema.
    pub type_name: String,
    /// How many messages it has.
    pub count: u64,
    /// An image topic's encoding (Image) or format (CompressedImage), from its first message.
    pub encoding: Option<String>,
    content: Option<Content>,
}

impl fmt::Display for TopicInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let encoding = self
            .encoding
            .as_ref()
            .map(|e| format!(" '{e}'"))
            .unwrap_or_default();
        write!(
            f,
            "{} ({}{encoding}, {} message{})",
            self.name,
            if self.type_name.is_empty() {
                "no schema"
            } else {
                &self.type_name
            },
            self.count,
            if self.count == 1 { "" } else { "s" }
        )
    }
}

fn list(topics: &[TopicInfo]) -> String {
    if topics.is_empty() {
        return "no messages".to_string();
    }
    let items: Vec<String> = topics.iter().map(ToString::to_string).collect();
    items.join(", ")
}

fn seconds(ns: i64) -> String {
    format!(
        "{}.{:09}",
        ns.div_euclid(1_000_000_000),
        ns.rem_euclid(1_000_000_000)
    )
}

/// An image message, as an error describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageDesc {
    /// Its topic.
    pub topic: String,
    /// Its encoding (Image) or format (CompressedImage).
    pub encoding: String,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

/// Why a bag (or a frame path) gave no frame. Every variant names the file; those about a
/// message name its topic.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// A frame directory could not be loaded (through [`load_frame`]).
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// No such bag file.
    #[error("{0}: no such file")]
    NotFound(PathBuf),
    /// The bag exists but could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The bag.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// The file is not a readable MCAP file (corrupt or truncated).
    #[error("{path}: not a readable MCAP file (corrupt or truncated?): {source}")]
    Mcap {
        /// The bag.
        path: PathBuf,
        /// The reader's error.
        #[source]
        source: mcap::McapError,
    },
    /// A topic is missing, ambiguous or of the wrong type; lists the topics the bag has.
    #[error("{path}: {problem}; the bag has {}", list(.topics))]
    Topics {
        /// The bag.
        path: PathBuf,
        /// What is missing or ambiguous, and the option that settles it.
        problem: String,
        /// Every topic of the bag.
        topics: Vec<TopicInfo>,
    },
    /// A message could not be used: not CDR, a bad encoding, a bad size, bad intrinsics.
    #[error("{path}: {topic}{}: {reason}", .stamp_ns.map(|s| format!(" at {} s", seconds(s))).unwrap_or_default())]
    Message {
        /// The bag.
        path: PathBuf,
        /// The message's topic.
        topic: String,
        /// The message's stamp, when known.
        stamp_ns: Option<i64>,
        /// What is wrong.
        reason: String,
    },
    /// Depth is not the colour image's size (not aligned to colour).
    #[error(
        "{path}: depth {} ('{}') is {}x{} but colour {} ('{}') is {}x{}: depth must be aligned \
         to colour (realsense-ros: align_depth.enable:=true, \
         /camera/aligned_depth_to_color/image_raw)",
        .depth.topic, .depth.encoding, .depth.width, .depth.height,
        .color.topic, .color.encoding, .color.width, .color.height
    )]
    SizeMismatch {
        /// The bag.
        path: PathBuf,
        /// The colour image.
        color: Box<ImageDesc>,
        /// The depth image.
        depth: Box<ImageDesc>,
    },
    /// No tf chain from the base frame to the colour image's frame.
    #[error(
        "{path}: no transform from '{base}' to the colour image's frame '{frame}' on /tf or \
         /tf_static ({}); give --base-frame (the camera's own frame '{frame}' makes the camera \
         the world)",
        if .frames.is_empty() { "the bag has no transforms".to_string() }
        else { format!("frames there: {}", .frames.join(", ")) }
    )]
    NoTransform {
        /// The bag.
        path: PathBuf,
        /// The base frame asked for.
        base: String,
        /// The colour image's `header.frame_id`.
        frame: String,
        /// Every frame the bag's tf names.
        frames: Vec<String>,
    },
    /// No colour image has a depth image within the tolerance.
    #[error(
        "{path}: no colour image on {color_topic} ({colors} messages) has a depth image on \
         {depth_topic} ({depths} messages) within {tolerance_ms} ms{}",
        .closest_ms.map(|c| format!(" (the closest are {c:.1} ms apart)")).unwrap_or_default()
    )]
    NoPairs {
        /// The bag.
        path: PathBuf,
        /// The colour topic.
        color_topic: String,
        /// Its message count.
        colors: usize,
        /// The depth topic.
        depth_topic: String,
        /// Its message count.
        depths: usize,
        /// The tolerance, ms.
        tolerance_ms: f64,
        /// The smallest colour–depth gap, ms, if both have messages.
        closest_ms: Option<f64>,
    },
    /// A frame index or time beyond the bag's paired frames, or a bad selector.
    #[error("{path}: {reason}")]
    Select {
        /// The bag.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Writing an exported frame directory failed.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The directory.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
}

impl BagError {
    /// True when the bag, the path or the options are at fault; false when reading or
    /// writing failed (a runtime failure).
    pub fn is_bad_input(&self) -> bool {
        match self {
            BagError::Frame(e) => e.is_bad_input(),
            BagError::Read { .. } | BagError::Write { .. } => false,
            _ => true,
        }
    }
}

/// The bytes of the bag: the mapped file.
enum Bytes {
    Mapped(memmap2::Mmap),
    Empty,
}

impl Bytes {
    fn get(&self) -> &[u8] {
        match self {
            Bytes::Mapped(map) => map,
            Bytes::Empty => &[],
        }
    }
}

/// Where a message's bytes are: in the mapped file, or decompressed from its chunk.
#[derive(Debug)]
enum Payload {
    Mapped(Range<usize>),
    Owned(Vec<u8>),
}

impl Payload {
    fn new(base: &[u8], data: Cow<'_, [u8]>) -> Payload {
        match data {
            Cow::Borrowed(slice) => {
                let start = (slice.as_ptr() as usize).wrapping_sub(base.as_ptr() as usize);
                if start <= base.len() && slice.len() <= base.len() - start {
                    Payload::Mapped(start..start + slice.len())
                } else {
                    Payload::Owned(slice.to_vec())
                }
            }
            Cow::Owned(bytes) => Payload::Owned(bytes),
        }
    }
}

/// One image message of a chosen topic.
#[derive(Debug)]
struct Stamped {
    stamp_ns: i64,
    payload: Payload,
}

/// A chosen image topic and its messages, by stamp.
#[derive(Debug)]
struct ImageTopic {
    name: String,
    compressed: bool,
    messages: Vec<Stamped>,
}

/// The stamps of one paired frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PairStamps {
    /// The colour image's header stamp, ns (the frame's stamp).
    pub color_ns: i64,
    /// The depth image's header stamp, ns.
    pub depth_ns: i64,
}

/// A frame directory [`Bag::export`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Exported {
    /// The directory.
    pub dir: PathBuf,
    /// Its stamps.
    pub stamps: PairStamps,
}

/// A ROS 2 bag opened for its RGB-D frames.
pub struct Bag {
    path: PathBuf,
    bytes: Bytes,
    limits: FrameLimits,
    base_frame: String,
    topics: Vec<TopicInfo>,
    color: ImageTopic,
    depth: ImageTopic,
    info_topic: String,
    /// The chosen CameraInfo messages: stamp, width, height, intrinsics.
    infos: Vec<(i64, u32, u32, Intrinsics)>,
    tf: TfTree,
    /// (colour message, depth message) per paired frame, by colour stamp.
    pairs: Vec<(usize, usize)>,
    /// The chosen JointState topic, if any, and its messages in stamp order.
    joints: Option<(String, Vec<JointSample>)>,
}

/// Whether `name` is `base` after a ROS driver's `tf_prefix` (`ur_base_link`,
/// `left/shoulder_pan_joint`): the prefix ends in `_` or `/`.
pub fn is_prefixed(name: &str, base: &str) -> bool {
    name.strip_suffix(base)
        .is_some_and(|p| p.ends_with(['_', '/']))
}

/// The arm's measured joints from one JointState message.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSample {
    /// The message's stamp.
    pub stamp_ns: i64,
    /// The joints' names.
    pub names: Vec<String>,
    /// Their positions, in `names`' order.
    pub positions: Vec<f64>,
}

impl JointSample {
    /// The positions of `wanted` joints in that order, each found by its name, or by the one
    /// name that ends in it after a prefix (`ur5e_shoulder_pan_joint`: a driver's
    /// `tf_prefix`); or the names it lacks (or has more than one of, `left_` and `right_`).
    pub fn positions_of(&self, wanted: &[String]) -> Result<Vec<f64>, Vec<String>> {
        let mut found = Vec::with_capacity(wanted.len());
        let mut missing = Vec::new();
        for w in wanted {
            let at = self.names.iter().position(|n| n == w).or_else(|| {
                let mut prefixed = self
                    .names
                    .iter()
                    .enumerate()
                    .filter(|(_, n)| is_prefixed(n, w));
                match (prefixed.next(), prefixed.next()) {
                    (Some((i, _)), None) => Some(i),
                    _ => None,
                }
            });
            match at.and_then(|i| self.positions.get(i)) {
                Some(&q) if q.is_finite() => found.push(q),
                _ => missing.push(w.clone()),
            }
        }
        if missing.is_empty() {
            Ok(found)
        } else {
            Err(missing)
        }
    }
}

impl fmt::Debug for Bag {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Bag")
            .field("path", &self.path)
            .field("color", &self.color.name)
            .field("depth", &self.depth.name)
            .field("info", &self.info_topic)
            .field("frames", &self.pairs.len())
            .finish_non_exhaustive()
    }
}

/// One CameraInfo: stamp, width, height, `K`.
type InfoSample = (i64, u32, u32, [f64; 9]);

/// What the first pass over a bag collects.
struct Scan {
    /// Per channel id.
    topics: BTreeMap<u16, TopicInfo>,
    infos: BTreeMap<String, Vec<InfoSample>>,
    tf: TfTree,
    joints: BTreeMap<String, Vec<JointSample>>,
}

fn stamp_or(header: &msg::Header, log_time: u64) -> i64 {
    match header.stamp.ns() {
        0 => i64::try_from(log_time).unwrap_or(i64::MAX),
        ns => ns,
    }
}

impl Bag {
    /// Opens `path` and pairs its frames (nothing is decoded yet but stamps, CameraInfo, tf
    /// and JointState). Errors name the file, and a missing or ambiguous topic lists the topics it has.
    pub fn open(path: &Path, options: &BagOptions, limits: &FrameLimits) -> Result<Bag, BagError> {
        if !(options.pair_tolerance_s.is_finite() && options.pair_tolerance_s >= 0.0) {
            return Err(BagError::Select {
                path: path.to_path_buf(),
                reason: format!(
                    "a pairing tolerance of {} s is not a duration",
                    options.pair_tolerance_s
                ),
            });
        }
        let bytes = map(path)?;
        let scan = scan(path, bytes.get())?;
        let topics: Vec<TopicInfo> = scan.topics.values().cloned().collect();
        let color = choose(
            path,
            &topics,
            "colour",
            options.color_topic.as_deref(),
            Content::Color,
        )?;
        let depth = choose(
            path,
            &topics,
            "depth",
            options.depth_topic.as_deref(),
            Content::Depth,
        )?;
        let info_topic = choose_info(path, &topics, options.info_topic.as_deref(), &color.name)?;
        let (color, depth) = collect(path, bytes.get(), color, depth)?;
        let infos = scan
            .infos
            .get(&info_topic)
            .map(|v| {
                v.iter()
                    .map(|&(s, w, h, k)| {
                        (
                            s,
                            w,
                            h,
                            Intrinsics {
                                fx: k[0],
                                fy: k[4],
                                cx: k[2],
                                cy: k[5],
                            },
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        let joints = choose_joints(path, &topics, options.joint_topic.as_deref(), scan.joints)?;
        let pairs = pair(&color, &depth, options.pair_tolerance_s);
        if pairs.is_empty() {
            let closest_ms = color
                .messages
                .iter()
                .filter_map(|c| nearest(&depth.messages, c.stamp_ns).map(|(_, gap)| gap))
                .min()
                .map(|gap| gap as f64 / 1e6);
            return Err(BagError::NoPairs {
                path: path.to_path_buf(),
                color_topic: color.name,
                colors: color.messages.len(),
                depth_topic: depth.name,
                depths: depth.messages.len(),
                tolerance_ms: options.pair_tolerance_s * 1e3,
                closest_ms,
            });
        }
        Ok(Bag {
            path: path.to_path_buf(),
            bytes,
            limits: *limits,
            base_frame: options.base_frame.clone(),
            topics,
            color,
            depth,
            info_topic,
            infos,
            tf: scan.tf,
            pairs,
            joints,
        })
    }

    /// The chosen JointState topic, if the bag has one.
    pub fn joint_topic(&self) -> Option<&str> {
        self.joints.as_ref().map(|(t, _)| t.as_str())
    }

    /// The JointState nearest in stamp to paired frame `index`'s depth image (what the self
    /// filter edits), and how far from it, seconds; `None` without a JointState topic or such
    /// a frame.
    pub fn joints(&self, index: usize) -> Option<(&JointSample, f64)> {
        let (_, samples) = self.joints.as_ref()?;
        let &(_, di) = self.pairs.get(index)?;
        let stamp = self.depth.messages[di].stamp_ns;
        // Sorted by stamp: the nearest is the first at or after it, or the one before.
        let after = samples.partition_point(|s| s.stamp_ns < stamp);
        let nearest = [after.checked_sub(1), Some(after)]
            .into_iter()
            .flatten()
            .filter_map(|i| samples.get(i))
            .min_by_key(|s| s.stamp_ns.abs_diff(stamp))?;
        Some((nearest, nearest.stamp_ns.abs_diff(stamp) as f64 / 1e9))
    }

    /// The bag's file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every topic of the bag, with type and message count.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The chosen colour, depth and CameraInfo topics.
    pub fn chosen_topics(&self) -> [&str; 3] {
        [&self.color.name, &self.depth.name, &self.info_topic]
    }

    /// How many paired frames the bag has (at least one: [`Bag::open`] refuses a bag with
    /// none).
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Never true for an opened bag; for the convention.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The stamps of every paired frame, in stamp order.
    pub fn stamps(&self) -> Vec<PairStamps> {
        self.pairs
            .iter()
            .map(|&(c, d)| PairStamps {
                color_ns: self.color.messages[c].stamp_ns,
                depth_ns: self.depth.messages[d].stamp_ns,
            })
            .collect()
    }

    /// Seconds from the first paired frame's colour stamp to frame `index`'s.
    pub fn time_s(&self, index: usize) -> Option<f64> {
        let stamp = |i: usize| {
            self.pairs
                .get(i)
                .map(|&(c, _)| self.color.messages[c].stamp_ns)
        };
        Some((i128::from(stamp(index)?) - i128::from(stamp(0)?)) as f64 / 1e9)
    }

    /// The paired frame nearest `t` seconds after the first.
    pub fn index_at(&self, t: f64) -> Result<usize, BagError> {
        if !(t.is_finite() && t >= 0.0) {
            return Err(self.select(format!("time {t} s is not a time after the first frame")));
        }
        let gap = |i| (self.time_s(i).unwrap_or(f64::INFINITY) - t).abs();
        let index = (0..self.len())
            .min_by(|&a, &b| gap(a).total_cmp(&gap(b)))
            .unwrap_or(0);
        Ok(index)
    }

    fn select(&self, reason: String) -> BagError {
        BagError::Select {
            path: self.path.clone(),
            reason,
        }
    }

    fn bytes<'a>(&'a self, payload: &'a Payload) -> &'a [u8] {
        match payload {
            Payload::Mapped(range) => self.bytes.get().get(range.clone()).unwrap_or(&[]),
            Payload::Owned(bytes) => bytes,
        }
    }

    fn message_error(&self, topic: &str, stamp_ns: i64, reason: String) -> BagError {
        BagError::Message {
            path: self.path.clone(),
            topic: topic.to_string(),
            stamp_ns: Some(stamp_ns),
            reason,
        }
    }

    /// Decodes paired frame `index` (0 = the earliest): pixels within the frame limits,
    /// depth the colour's size, intrinsics from the CameraInfo nearest in stamp, the
    /// camera's pose from the tf chain at the colour stamp.
    pub fn frame(&self, index: usize) -> Result<Frame, BagError> {
        let &(ci, di) = self.pairs.get(index).ok_or_else(|| {
            self.select(format!(
                "frame {index} asked for; the bag has {} paired frames (0 to {})",
                self.len(),
                self.len().saturating_sub(1)
            ))
        })?;
        let limits = &self.limits;
        let c = &self.color.messages[ci];
        let color_error = |reason| self.message_error(&self.color.name, c.stamp_ns, reason);
        let bytes = self.bytes(&c.payload);
        let (width, height, rgb, frame_id, color_encoding) = if self.color.compressed {
            let m: msg::CompressedImage = msg::decode(bytes).map_err(color_error)?;
            let (w, h, rgb) = pixels::color_compressed(&m, limits).map_err(color_error)?;
            (w, h, rgb, m.header.frame_id, m.format)
        } else {
            let m: msg::Image = msg::decode(bytes).map_err(color_error)?;
            let rgb = pixels::color_raw(&m, limits).map_err(color_error)?;
            (m.width, m.height, rgb, m.header.frame_id, m.encoding)
        };
        let d = &self.depth.messages[di];
        let depth_error = |reason| self.message_error(&self.depth.name, d.stamp_ns, reason);
        let bytes = self.bytes(&d.payload);
        let (dw, dh, depth, depth_encoding) = if self.depth.compressed {
            let m: msg::CompressedImage = msg::decode(bytes).map_err(depth_error)?;
            let (w, h, depth) = pixels::depth_compressed(&m, limits).map_err(depth_error)?;
            (w, h, depth, m.format)
        } else {
            let m: msg::Image = msg::decode(bytes).map_err(depth_error)?;
            let depth = pixels::depth_raw(&m, limits).map_err(depth_error)?;
            (m.width, m.height, depth, m.encoding)
        };
        if (dw, dh) != (width, height) {
            return Err(BagError::SizeMismatch {
                path: self.path.clone(),
                color: Box::new(ImageDesc {
                    topic: self.color.name.clone(),
                    encoding: color_encoding,
                    width,
                    height,
                }),
                depth: Box::new(ImageDesc {
                    topic: self.depth.name.clone(),
                    encoding: depth_encoding,
                    width: dw,
                    height: dh,
                }),
            });
        }
        let intrinsics = self.intrinsics(c.stamp_ns, width, height)?;
        let world_from_camera = self.pose(&frame_id, c.stamp_ns)?;
        Ok(Frame {
            width,
            height,
            rgb,
            depth,
            intrinsics,
            world_from_camera,
            depth_scale: pixels::MM,
        })
    }

    fn intrinsics(&self, stamp_ns: i64, width: u32, height: u32) -> Result<Intrinsics, BagError> {
        let topic = &self.info_topic;
        let Some(&(info_ns, w, h, k)) =
            self.infos.iter().min_by_key(|(s, ..)| s.abs_diff(stamp_ns))
        else {
            return Err(BagError::Topics {
                path: self.path.clone(),
                problem: format!("no CameraInfo message on {topic}"),
                topics: self.topics.clone(),
            });
        };
        let bad = |reason: String| self.message_error(topic, info_ns, reason);
        if (w, h) != (width, height) {
            return Err(bad(format!(
                "CameraInfo is for {w}x{h} images but colour {} is {width}x{height}",
                self.color.name
            )));
        }
        for (name, value) in [("K[0] (fx)", k.fx), ("K[4] (fy)", k.fy)] {
            if !(value.is_finite() && (1.0..=MAX_FOCAL_PX).contains(&value)) {
                return Err(bad(format!(
                    "{name} = {value} is not a focal length (1 to {MAX_FOCAL_PX} pixels)"
                )));
            }
        }
        for (name, value, size) in [("K[2] (cx)", k.cx, width), ("K[5] (cy)", k.cy, height)] {
            let size = f64::from(size);
            if !(value.is_finite() && (-size..=2.0 * size).contains(&value)) {
                return Err(bad(format!(
                    "{name} = {value} is not a principal point for a {size}-pixel axis"
                )));
            }
        }
        Ok(k)
    }

    fn pose(&self, frame_id: &str, stamp_ns: i64) -> Result<Isometry3<f64>, BagError> {
        self.tf
            .lookup(&self.base_frame, frame_id, stamp_ns)
            .ok_or_else(|| BagError::NoTransform {
                path: self.path.clone(),
                base: self.base_frame.clone(),
                frame: frame_id.to_string(),
                frames: self.tf.frames(),
            })
    }

    /// Writes every paired frame as a frame directory `out/000000/`, `out/000001/`, … (in
    /// stamp order, through [`Frame::write_dir`]).
    pub fn export(&self, out: &Path) -> Result<Vec<Exported>, BagError> {
        let stamps = self.stamps();
        let mut written = Vec::with_capacity(self.len());
        for (i, stamps) in stamps.into_iter().enumerate() {
            let frame = self.frame(i)?;
            let dir = out.join(format!("{i:06}"));
            frame.write_dir(&dir).map_err(|source| BagError::Write {
                path: dir.clone(),
                source,
            })?;
            written.push(Exported { dir, stamps });
        }
        Ok(written)
    }
}

fn map(path: &Path) -> Result<Bytes, BagError> {
    let file = std::fs::File::open(path).map_err(|source| match source.kind() {
        io::ErrorKind::NotFound => BagError::NotFound(path.to_path_buf()),
        _ => BagError::Read {
            path: path.to_path_buf(),
            source,
        },
    })?;
    let read = |source| BagError::Read {
        path: path.to_path_buf(),
        source,
    };
    if file.metadata().map_err(read)?.len() == 0 {
        return Ok(Bytes::Empty);
    }
    // SAFETY: the map is read only and lives as long as the `Bag`. A bag is not written to
    // once recorded; a file truncated by another process while it is open could fault, a
    // risk every mmap-based MCAP reader (the `mcap` crate's own examples) accepts for
    // reading multi-gigabyte recordings in place.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(read)?;
    Ok(Bytes::Mapped(map))
}

fn mcap_error(path: &Path) -> impl Fn(mcap::McapError) -> BagError + '_ {
    move |source| BagError::Mcap {
        path: path.to_path_buf(),
        source,
    }
}

fn cdr_check(path: &Path, channel: &mcap::Channel<'_>) -> Result<(), BagError> {
    if channel.message_encoding == "cdr" {
        Ok(())
    } else {
        Err(BagError::Message {
            path: path.to_path_buf(),
            topic: channel.topic.clone(),
            stamp_ns: None,
            reason: format!(
                "message encoding '{}' is not ROS 2's 'cdr'",
                channel.message_encoding
            ),
        })
    }
}

/// The first pass: topics and counts, each image topic's content (from its first message),
/// every CameraInfo, the tf tree.
fn scan(path: &Path, bytes: &[u8]) -> Result<Scan, BagError> {
    let mut out = Scan {
        topics: BTreeMap::new(),
        infos: BTreeMap::new(),
        tf: TfTree::default(),
        joints: BTreeMap::new(),
    };
    for message in MessageStream::new(bytes).map_err(mcap_error(path))? {
        let message = message.map_err(mcap_error(path))?;
        let channel = &message.channel;
        let type_name = channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        let topic = out.topics.entry(channel.id).or_insert_with(|| TopicInfo {
            name: channel.topic.clone(),
            type_name: type_name.clone(),
            count: 0,
            encoding: None,
            content: None,
        });
        topic.count += 1;
        let bad = |reason: String| BagError::Message {
            path: path.to_path_buf(),
            topic: channel.topic.clone(),
            stamp_ns: None,
            reason,
        };
        match type_name.as_str() {
            IMAGE | COMPRESSED_IMAGE if topic.content.is_none() => {
                cdr_check(path, channel)?;
                let (encoding, content) = if type_name == IMAGE {
                    let m: msg::Image = msg::decode(&message.data).map_err(bad)?;
                    let content = pixels::raw_content(&m.encoding);
                    (m.encoding, content)
                } else {
                    let m: msg::CompressedImage = msg::decode(&message.data).map_err(bad)?;
                    let content = pixels::compressed_content(&m.format);
                    (m.format, content)
                };
                topic.encoding = Some(encoding);
                topic.content = Some(content);
            }
            CAMERA_INFO => {
                cdr_check(path, channel)?;
                let m: msg::CameraInfo = msg::decode(&message.data).map_err(bad)?;
                let stamp = stamp_or(&m.header, message.log_time);
                out.infos
                    .entry(channel.topic.clone())
                    .or_default()
                    .push((stamp, m.width, m.height, m.k));
            }
            // Joint states are a side channel: one that cannot say where the arm was (not
            // CDR, or a gripper's effort-only state with no positions) is skipped, never a
            // reason the bag's frames cannot be read.
            JOINT_STATE if channel.message_encoding == "cdr" => {
                if let Ok(m) = msg::decode::<msg::JointState>(&message.data)
                    && m.position.len() == m.name.len()
                {
                    out.joints
                        .entry(channel.topic.clone())
                        .or_default()
                        .push(JointSample {
                            stamp_ns: stamp_or(&m.header, message.log_time),
                            names: m.name,
                            positions: m.position,
                        });
                }
            }
            TF_MESSAGE if channel.topic == "/tf" || channel.topic == "/tf_static" => {
                cdr_check(path, channel)?;
                let m: msg::TfMessage = msg::decode(&message.data).map_err(bad)?;
                for t in &m.transforms {
                    out.tf.add(t, channel.topic == "/tf_static").map_err(bad)?;
                }
            }
            _ => {}
        }
    }
    Ok(out)
}

/// The JointState topic: the one asked for (an error listing the topics if the bag has no
/// JointState there), else `/joint_states`, else the only one; its messages by stamp.
fn choose_joints(
    path: &Path,
    topics: &[TopicInfo],
    wanted: Option<&str>,
    mut joints: BTreeMap<String, Vec<JointSample>>,
) -> Result<Option<(String, Vec<JointSample>)>, BagError> {
    let name = match wanted {
        Some(w) if joints.contains_key(w) => w.to_string(),
        Some(w) => {
            return Err(BagError::Topics {
                path: path.to_path_buf(),
                problem: format!("no {JOINT_STATE} messages on --joint-topic {w}"),
                topics: topics.to_vec(),
            });
        }
        None if joints.contains_key(JOINT_STATES_TOPIC) => JOINT_STATES_TOPIC.to_string(),
        None if joints.len() == 1 => joints.keys().next().cloned().unwrap_or_default(),
        None => return Ok(None),
    };
    let mut samples = joints.remove(&name).unwrap_or_default();
    samples.sort_by_key(|s| s.stamp_ns);
    Ok(Some((name, samples)))
}

/// A chosen image topic, before its messages are collected.
struct Chosen {
    name: String,
    compressed: bool,
}

fn choose(
    path: &Path,
    topics: &[TopicInfo],
    role: &str,
    wanted: Option<&str>,
    content: Content,
) -> Result<Chosen, BagError> {
    let flag = if content == Content::Color {
        "--color-topic"
    } else {
        "--depth-topic"
    };
    let problem = |problem: String| BagError::Topics {
        path: path.to_path_buf(),
        problem,
        topics: topics.to_vec(),
    };
    let is_image = |t: &&TopicInfo| t.type_name == IMAGE || t.type_name == COMPRESSED_IMAGE;
    let topic = match wanted {
        Some(name) => {
            let topic = topics
                .iter()
                .find(|t| t.name == name)
                .ok_or_else(|| problem(format!("no {role} topic '{name}' ({flag})")))?;
            if !is_image(&topic) {
                return Err(problem(format!(
                    "{role} topic '{name}' ({flag}) is a {}, not an Image or CompressedImage",
                    topic.type_name
                )));
            }
            if topic.content != Some(content) {
                return Err(BagError::Message {
                    path: path.to_path_buf(),
                    topic: name.to_string(),
                    stamp_ns: None,
                    reason: format!(
                        "{} '{}' is not a {role} {} this reader decodes ({})",
                        if topic.type_name == IMAGE {
                            "encoding"
                        } else {
                            "format"
                        },
                        topic.encoding.as_deref().unwrap_or(""),
                        if topic.type_name == IMAGE {
                            "encoding"
                        } else {
                            "format"
                        },
                        if content == Content::Color {
                            "rgb8, bgr8, rgba8, bgra8; png, jpeg"
                        } else {
                            "16UC1, mono16, 32FC1; 16-bit png"
                        }
                    ),
                });
            }
            topic
        }
        None => {
            let candidates: Vec<&TopicInfo> = topics
                .iter()
                .filter(is_image)
                .filter(|t| t.content == Some(content))
                .collect();
            match candidates.as_slice() {
                [one] => *one,
                [] => {
                    return Err(problem(format!(
                        "no {role} topic (an Image or CompressedImage with a {role} encoding); \
                         name one with {flag}"
                    )));
                }
                many => {
                    let names: Vec<&str> = many.iter().map(|t| t.name.as_str()).collect();
                    return Err(problem(format!(
                        "{} {role} topics ({}); choose one with {flag}",
                        many.len(),
                        names.join(", ")
                    )));
                }
            }
        }
    };
    Ok(Chosen {
        name: topic.name.clone(),
        compressed: topic.type_name == COMPRESSED_IMAGE,
    })
}

/// The CameraInfo topic: the one named, the only one, or the colour topic's sibling
/// `camera_info` (image_transport's convention: `/camera/color/image_raw[/compressed]` →
/// `/camera/color/camera_info`).
fn choose_info(
    path: &Path,
    topics: &[TopicInfo],
    wanted: Option<&str>,
    color: &str,
) -> Result<String, BagError> {
    let problem = |problem: String| BagError::Topics {
        path: path.to_path_buf(),
        problem,
        topics: topics.to_vec(),
    };
    let infos: Vec<&TopicInfo> = topics
        .iter()
        .filter(|t| t.type_name == CAMERA_INFO)
        .collect();
    if let Some(name) = wanted {
        return match topics.iter().find(|t| t.name == name) {
            Some(t) if t.type_name == CAMERA_INFO => Ok(name.to_string()),
            Some(t) => Err(problem(format!(
                "CameraInfo topic '{name}' (--info-topic) is a {}",
                t.type_name
            ))),
            None => Err(problem(format!(
                "no CameraInfo topic '{name}' (--info-topic)"
            ))),
        };
    }
    let base = color.strip_suffix("/compressed").unwrap_or(color);
    let sibling = base
        .rsplit_once('/')
        .map(|(ns, _)| format!("{ns}/camera_info"));
    match infos.as_slice() {
        [one] => Ok(one.name.clone()),
        [] => Err(problem(
            "no CameraInfo topic (sensor_msgs/msg/CameraInfo); name one with --info-topic"
                .to_string(),
        )),
        many => match many.iter().find(|t| Some(&t.name) == sibling.as_ref()) {
            Some(t) => Ok(t.name.clone()),
            None => Err(problem(format!(
                "{} CameraInfo topics and none is {}'s sibling camera_info; choose one with \
                 --info-topic",
                many.len(),
                color
            ))),
        },
    }
}

/// The second pass: the stamps and bytes of the two chosen image topics' messages.
fn collect(
    path: &Path,
    bytes: &[u8],
    color: Chosen,
    depth: Chosen,
) -> Result<(ImageTopic, ImageTopic), BagError> {
    let mut topics = [color, depth].map(|c| ImageTopic {
        name: c.name,
        compressed: c.compressed,
        messages: Vec::new(),
    });
    for message in MessageStream::new(bytes).map_err(mcap_error(path))? {
        let message = message.map_err(mcap_error(path))?;
        for topic in topics.iter_mut() {
            if message.channel.topic != topic.name {
                continue;
            }
            let head: msg::Headed =
                msg::decode(&message.data).map_err(|reason| BagError::Message {
                    path: path.to_path_buf(),
                    topic: topic.name.clone(),
                    stamp_ns: None,
                    reason,
                })?;
            let stamp_ns = stamp_or(&head.header, message.log_time);
            topic.messages.push(Stamped {
                stamp_ns,
                payload: Payload::new(bytes, message.data.clone()),
            });
        }
    }
    for topic in topics.iter_mut() {
        topic.messages.sort_by_key(|m| m.stamp_ns);
    }
    let [color, depth] = topics;
    Ok((color, depth))
}

/// The message of `messages` (sorted) nearest `stamp_ns`, and the gap.
fn nearest(messages: &[Stamped], stamp_ns: i64) -> Option<(usize, u64)> {
    let at = messages.partition_point(|m| m.stamp_ns < stamp_ns);
    [at.checked_sub(1), Some(at)]
        .into_iter()
        .flatten()
        .filter_map(|i| messages.get(i).map(|m| (i, m.stamp_ns.abs_diff(stamp_ns))))
        .min_by_key(|&(_, gap)| gap)
}

/// Every colour image with a depth image within `tolerance_s`, the nearest one.
fn pair(color: &ImageTopic, depth: &ImageTopic, tolerance_s: f64) -> Vec<(usize, usize)> {
    let tolerance_ns = (tolerance_s * 1e9).round() as u64;
    color
        .messages
        .iter()
        .enumerate()
        .filter_map(|(ci, c)| {
            nearest(&depth.messages, c.stamp_ns)
                .filter(|&(_, gap)| gap <= tolerance_ns)
                .map(|(di, _)| (ci, di))
        })
        .collect()
}

/// Which frame of a bag a path asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pick {
    /// The first paired frame (`FILE.mcap`).
    First,
    /// The paired frame of this index, from 0 (`FILE.mcap#N`).
    Index(usize),
    /// The paired frame nearest this many seconds after the first (`FILE.mcap@T`, `@Ts`).
    Time(f64),
}

/// Splits `FILE.mcap#N` / `FILE.mcap@T` into the file and the pick. A path that exists as
/// given is taken whole (a file may have `#` or `@` in its name).
pub fn split_pick(path: &Path) -> (PathBuf, Pick) {
    if path.exists() {
        return (path.to_path_buf(), Pick::First);
    }
    let Some(text) = path.to_str() else {
        return (path.to_path_buf(), Pick::First);
    };
    if let Some((file, n)) = text.rsplit_once('#')
        && let Ok(n) = n.parse::<usize>()
    {
        return (PathBuf::from(file), Pick::Index(n));
    }
    if let Some((file, t)) = text.rsplit_once('@')
        && let Ok(t) = t.strip_suffix('s').unwrap_or(t).parse::<f64>()
    {
        return (PathBuf::from(file), Pick::Time(t));
    }
    (path.to_path_buf(), Pick::First)
}

/// True when `path` names a bag rather than a frame directory: a `.mcap` name (with an
/// optional `#N`/`@T`), or a file that starts with MCAP's magic.
pub fn is_bag(path: &Path) -> bool {
    let (file, _) = split_pick(path);
    if file
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
    {
        return true;
    }
    file.is_file()
        && std::fs::File::open(&file)
            .and_then(|mut f| {
                let mut magic = [0u8; 8];
                io::Read::read_exact(&mut f, &mut magic).map(|()| magic)
            })
            .is_ok_and(|magic| magic[..] == *mcap::MAGIC)
}

/// One frame, wherever the host takes one: a frame directory (read by
/// [`Frame::load_limited`]), or a bag `FILE.mcap` (its first paired frame), `FILE.mcap#N`
/// (frame N, from 0) or `FILE.mcap@T` (the frame nearest T seconds after the first), read
/// with `options`. Images over `limits` are refused before they are decoded.
pub fn load_frame(
    path: &Path,
    options: &BagOptions,
    limits: &FrameLimits,
) -> Result<Frame, BagError> {
    load_frame_and_joints(path, options, limits).map(|(frame, _)| frame)
}

/// The arm's measured joints when a frame was taken: a bag's JointState nearest the frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameJoints {
    /// The JointState topic.
    pub topic: String,
    /// The message.
    pub sample: JointSample,
    /// How far its stamp is from the frame's depth image (what the self filter edits), seconds.
    pub gap_s: f64,
}

/// [`load_frame`], with the arm's joints when the frame was taken if the source records them
/// (a bag with a JointState topic; a frame directory does not).
pub fn load_frame_and_joints(
    path: &Path,
    options: &BagOptions,
    limits: &FrameLimits,
) -> Result<(Frame, Option<FrameJoints>), BagError> {
    if !is_bag(path) {
        return Ok((Frame::load_limited(path, limits)?, None));
    }
    let (file, pick) = split_pick(path);
    let bag = Bag::open(&file, options, limits)?;
    let index = match pick {
        Pick::First => 0,
        Pick::Index(n) => n,
        Pick::Time(t) => bag.index_at(t)?,
    };
    let joints = bag
        .joint_topic()
        .zip(bag.joints(index))
        .map(|(topic, (sample, gap_s))| FrameJoints {
            topic: topic.to_string(),
            sample: sample.clone(),
            gap_s,
        });
    Ok((bag.frame(index)?, joints))
}

/// A bag replayed as a camera: its paired frames in stamp order, each once, at its stamp
/// relative to the first; then [`trex_cell::CameraError::Exhausted`].
#[derive(Debug)]
pub struct BagCamera {
    bag: Bag,
    next: usize,
}

impl BagCamera {
    /// Replays `bag` from its first frame.
    pub fn new(bag: Bag) -> BagCamera {
        BagCamera { bag, next: 0 }
    }

    /// The bag being replayed.
    pub fn bag(&self) -> &Bag {
        &self.bag
    }
}

impl trex_cell::Camera for BagCamera {
    fn observe(&mut self) -> Result<(Frame, f64), trex_cell::CameraError> {
        let index = self.next;
        let Some(time) = self.bag.time_s(index) else {
            return Err(trex_cell::CameraError::Exhausted);
        };
        self.next += 1;
        let frame = self
            .bag
            .frame(index)
            .map_err(|e| trex_cell::CameraError::Source(e.to_string()))?;
        Ok((frame, time))
    }
}

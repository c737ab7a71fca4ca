//! Writes trex frames as a ROS 2 bag, the way realsense-ros records one: colour and aligned
//! depth on `/camera/color/image_raw` and `/camera/aligned_depth_to_color/image_raw` (raw
//! `rgb8` + `16UC1`, or `/compressed` PNG), `/camera/color/camera_info`, and the camera's pose
//! on `/tf_static` as one transform `base_link` → `camera_color_optical_frame`. For tests,
//! benches and turning frame directories into bags; the reader is tested against the official
//! Python writer's bags, not only these.

use crate::msg::{Header, Quaternion, Time, Transform, TransformStamped, Vector3};
use byteorder::LittleEndian;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{self, BufWriter};
use std::path::Path;
use trex_frame::Frame;

/// How the images are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageCoding {
    /// `sensor_msgs/Image`: `rgb8` colour, `16UC1` millimetre depth.
    Raw,
    /// `sensor_msgs/CompressedImage`: PNG colour, 16-bit PNG millimetre depth.
    Png,
}

/// The optical frame the written images are in.
pub const OPTICAL_FRAME: &str = "camera_color_optical_frame";

const SEP: &str =
    "\n================================================================================\n";
const HEADER_DEF: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id";
const TIME_DEF: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec";

fn def(body: &str, deps: &[&str]) -> String {
    let mut text = body.to_string();
    for dep in deps {
        text.push_str(SEP);
        text.push_str(dep);
    }
    text
}

struct Bytes<'a>(&'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

#[derive(Serialize)]
struct ImageOut<'a> {
    header: Header,
    height: u32,
    width: u32,
    encoding: &'a str,
    is_bigendian: u8,
    step: u32,
    data: Bytes<'a>,
}

#[derive(Serialize)]
struct CompressedOut<'a> {
    header: Header,
    format: &'a str,
    data: Bytes<'a>,
}

#[derive(Serialize)]
struct Roi {
    x_offset: u32,
    y_offset: u32,
    height: u32,
    width: u32,
    do_rectify: bool,
}

#[derive(Serialize)]
struct CameraInfoOut {
    header: Header,
    height: u32,
    width: u32,
    distortion_model: String,
    d: Vec<f64>,
    k: [f64; 9],
    r: [f64; 9],
    p: [f64; 12],
    binning_x: u32,
    binning_y: u32,
    roi: Roi,
}

#[derive(Serialize)]
struct TfOut {
    transforms: Vec<TransformStamped>,
}

fn cdr<T: Serialize>(value: &T) -> io::Result<Vec<u8>> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(value).map_err(io::Error::other)?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&[0, 1, 0, 0]);
    out.extend_from_slice(&body);
    Ok(out)
}

fn header(stamp_ns: i64) -> Header {
    Header {
        stamp: Time {
            sec: stamp_ns.div_euclid(1_000_000_000) as i32,
            nanosec: stamp_ns.rem_euclid(1_000_000_000) as u32,
        },
        frame_id: OPTICAL_FRAME.to_string(),
    }
}

fn png(image: impl FnOnce(&mut Vec<u8>) -> image::ImageResult<()>) -> io::Result<Vec<u8>> {
    let mut out = Vec::new();
    image(&mut out).map_err(io::Error::other)?;
    Ok(out)
}

/// The messages of one frame: colour, depth, CameraInfo payloads (CDR).
pub fn frame_messages(
    frame: &Frame,
    stamp_ns: i64,
    coding: ImageCoding,
) -> io::Result<[Vec<u8>; 3]> {
    let (w, h) = (frame.width, frame.height);
    let mm: Vec<u16> = frame
        .depth
        .iter()
        .map(|&d| {
            let v = (f64::from(d) * 1000.0).round();
            if v.is_finite() && v > 0.0 {
                v.min(f64::from(u16::MAX)) as u16
            } else {
                0
            }
        })
        .collect();
    let (color, depth) = match coding {
        ImageCoding::Raw => {
            let depth_bytes: Vec<u8> = mm.iter().flat_map(|v| v.to_le_bytes()).collect();
            (
                cdr(&ImageOut {
                    header: header(stamp_ns),
                    height: h,
                    width: w,
                    encoding: "rgb8",
                    is_bigendian: 0,
                    step: w * 3,
                    data: Bytes(&frame.rgb),
                })?,
                cdr(&ImageOut {
                    header: header(stamp_ns),
                    height: h,
                    width: w,
                    encoding: "16UC1",
                    is_bigendian: 0,
                    step: w * 2,
                    data: Bytes(&depth_bytes),
                })?,
            )
        }
        ImageCoding::Png => {
            use image::ImageEncoder;
            let color_png = png(|out| {
                image::codecs::png::PngEncoder::new(out).write_image(
                    &frame.rgb,
                    w,
                    h,
                    image::ExtendedColorType::Rgb8,
                )
            })?;
            let depth_ne: Vec<u8> = mm.iter().flat_map(|v| v.to_ne_bytes()).collect();
            let depth_png = png(|out| {
                image::codecs::png::PngEncoder::new(out).write_image(
                    &depth_ne,
                    w,
                    h,
                    image::ExtendedColorType::L16,
                )
            })?;
            (
                cdr(&CompressedOut {
                    header: header(stamp_ns),
                    format: "rgb8; png compressed rgb8",
                    data: Bytes(&color_png),
                })?,
                cdr(&CompressedOut {
                    header: header(stamp_ns),
                    format: "16UC1; png compressed",
                    data: Bytes(&depth_png),
                })?,
            )
        }
    };
    let k = frame.intrinsics;
    let info = cdr(&CameraInfoOut {
        header: header(stamp_ns),
        height: h,
        width: w,
        distortion_model: "plumb_bob".to_string(),
        d: vec![0.0; 5],
        k: [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: Roi {
            x_offset: 0,
            y_offset: 0,
            height: 0,
            width: 0,
            do_rectify: false,
        },
    })?;
    Ok([color, depth, info])
}

/// Writes `frames` (each with its stamp, ns) to `path` as a bag of uncompressed chunks
/// (`ros2 bag record`'s default); the first frame's
/// `world_from_camera` goes on `/tf_static` from `base_link`.
pub fn write_bag(path: &Path, frames: &[(Frame, i64)], coding: ImageCoding) -> io::Result<()> {
    write_bag_with_joints(path, frames, coding, &[])
}

/// [`write_bag`], and `joints` on `/joint_states` (sensor_msgs/JointState, as a robot
/// driver publishes them; velocities zero, no efforts).
pub fn write_bag_with_joints(
    path: &Path,
    frames: &[(Frame, i64)],
    coding: ImageCoding,
    joints: &[crate::JointSample],
) -> io::Result<()> {
    let file = BufWriter::new(std::fs::File::create(path)?);
    // Uncompressed chunks, as `ros2 bag record` writes by default.
    let mut writer = mcap::WriteOptions::new()
        .compression(None)
        .create(file)
        .map_err(io::Error::other)?;
    let err = io::Error::other;
    let (image_type, image_def, suffix) = match coding {
        ImageCoding::Raw => (
            crate::IMAGE,
            def(
                "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data",
                &[HEADER_DEF, TIME_DEF],
            ),
            "",
        ),
        ImageCoding::Png => (
            crate::COMPRESSED_IMAGE,
            def(
                "std_msgs/Header header\nstring format\nuint8[] data",
                &[HEADER_DEF, TIME_DEF],
            ),
            "/compressed",
        ),
    };
    let info_def = def(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi",
        &[
            "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify",
            HEADER_DEF,
            TIME_DEF,
        ],
    );
    let tf_def = def(
        "geometry_msgs/TransformStamped[] transforms",
        &[
            "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform",
            "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation",
            "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z",
            "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
            HEADER_DEF,
            TIME_DEF,
        ],
    );
    let none = BTreeMap::new();
    let mut channel = |type_name: &str, text: &str, topic: &str| -> io::Result<u16> {
        let schema = writer
            .add_schema(type_name, "ros2msg", text.as_bytes())
            .map_err(err)?;
        writer.add_channel(schema, topic, "cdr", &none).map_err(err)
    };
    let tf = channel(crate::TF_MESSAGE, &tf_def, "/tf_static")?;
    let color = channel(
        image_type,
        &image_def,
        &format!("/camera/color/image_raw{suffix}"),
    )?;
    let depth = channel(
        image_type,
        &image_def,
        &format!("/camera/aligned_depth_to_color/image_raw{suffix}"),
    )?;
    let info = channel(crate::CAMERA_INFO, &info_def, "/camera/color/camera_info")?;
    let joint_def = def(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort",
        &[HEADER_DEF, TIME_DEF],
    );
    let joint_channel = if joints.is_empty() {
        None
    } else {
        Some(channel(
            crate::JOINT_STATE,
            &joint_def,
            crate::JOINT_STATES_TOPIC,
        )?)
    };
    let mut sequence = 0;
    let mut put = |writer: &mut mcap::Writer<_>, channel_id, stamp_ns: i64, data: &[u8]| {
        sequence += 1;
        let time = u64::try_from(stamp_ns).unwrap_or(0);
        writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence,
                    log_time: time,
                    publish_time: time,
                },
                data,
            )
            .map_err(err)
    };
    if let Some((first, stamp)) = frames.first() {
        let pose = first.world_from_camera;
        let (t, q) = (pose.translation.vector, pose.rotation.coords);
        let mut parent = header(*stamp);
        parent.frame_id = "base_link".to_string();
        let message = cdr(&TfOut {
            transforms: vec![TransformStamped {
                header: parent,
                child_frame_id: OPTICAL_FRAME.to_string(),
                transform: Transform {
                    translation: Vector3 {
                        x: t.x,
                        y: t.y,
                        z: t.z,
                    },
                    rotation: Quaternion {
                        x: q.x,
                        y: q.y,
                        z: q.z,
                        w: q.w,
                    },
                },
            }],
        })?;
        put(&mut writer, tf, *stamp, &message)?;
    }
    if let Some(channel) = joint_channel {
        for j in joints {
            let mut head = header(j.stamp_ns);
            head.frame_id = "base_link".to_string();
            let message = cdr(&crate::msg::JointState {
                header: head,
                name: j.names.clone(),
                velocity: vec![0.0; j.positions.len()],
                position: j.positions.clone(),
                effort: Vec::new(),
            })?;
            put(&mut writer, channel, j.stamp_ns, &message)?;
        }
    }
    for (frame, stamp) in frames {
        let [c, d, i] = frame_messages(frame, *stamp, coding)?;
        put(&mut writer, info, *stamp, &i)?;
        put(&mut writer, color, *stamp, &c)?;
        put(&mut writer, depth, *stamp, &d)?;
    }
    writer.finish().map_err(err)?;
    Ok(())
}

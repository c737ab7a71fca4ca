//! The ROS 2 messages a camera bag holds, as CDR decodes them.
//!
//! CDR is decoded by the `cdr-encoding` crate (serde, RustDDS's codec, maintained with it):
//! the message types below are plain serde structs in the field order of their `.msg`
//! definitions, and an image's pixel buffer is borrowed from the message (`&[u8]`), not
//! copied. The alternative, the `cdr` crate, has had no release since 2021; a hand-written
//! reader would be one more thing to get right (alignment is relative to the end of the
//! 4-byte encapsulation header, strings count their NUL). A field list shorter than the
//! message (CameraInfo stops at `k`) reads a prefix, which CDR allows: fields are in order.

use byteorder::{BigEndian, LittleEndian};
use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the clock's epoch.
    pub fn ns(self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct Header {
    /// When the data was taken.
    pub stamp: Time,
    /// The coordinate frame the data is in.
    pub frame_id: String,
}

/// Any message that starts with a header (all the image messages): for the stamp alone.
#[derive(Debug, Deserialize)]
pub struct Headed {
    /// The header.
    pub header: Header,
}

/// `sensor_msgs/msg/Image`.
#[derive(Debug, Deserialize)]
pub struct Image<'a> {
    /// Stamp and frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `16UC1`, …).
    pub encoding: String,
    /// Byte order of multi-byte pixels.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// The pixels, borrowed from the message.
    #[serde(borrow)]
    pub data: &'a [u8],
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Deserialize)]
pub struct CompressedImage<'a> {
    /// Stamp and frame.
    pub header: Header,
    /// `jpeg`, `png`, or image_transport's `"rgb8; jpeg compressed bgr8"`, `"16UC1;
    /// compressedDepth png"`.
    pub format: String,
    /// The compressed image, borrowed from the message.
    #[serde(borrow)]
    pub data: &'a [u8],
}

/// `sensor_msgs/msg/CameraInfo`, up to `k` (the rest is not needed).
#[derive(Debug, Deserialize)]
pub struct CameraInfo {
    /// Stamp and frame.
    pub header: Header,
    /// Rows of the calibrated images.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// The distortion model's name.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// The 3×3 intrinsic matrix, row-major.
    pub k: [f64; 9],
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
pub struct Transform {
    /// Translation, metres.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: `header.frame_id` (parent) from `child_frame_id`.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// parent_from_child.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `sensor_msgs/msg/JointState`: a robot driver's measured joints (`/joint_states`).
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct JointState {
    /// Stamp.
    pub header: Header,
    /// The joints' names, as the robot description names them.
    pub name: Vec<String>,
    /// Positions, radians (revolute) or metres (prismatic), in `name`'s order.
    pub position: Vec<f64>,
    /// Velocities (may be empty).
    pub velocity: Vec<f64>,
    /// Efforts (may be empty).
    pub effort: Vec<f64>,
}

/// Decodes one CDR message (its 4-byte encapsulation header first: plain CDR, little- or
/// big-endian; ROS 2 writes little-endian).
pub fn decode<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<T, String> {
    let (head, body) = match bytes {
        [a, b, _, _, body @ ..] => ([*a, *b], body),
        _ => {
            return Err(format!(
                "{} bytes is too short for a CDR message",
                bytes.len()
            ));
        }
    };
    let decoded = match head {
        [0, 1] => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        [0, 0] => cdr_encoding::from_bytes::<T, BigEndian>(body),
        [a, b] => {
            return Err(format!(
                "CDR representation {a:#04x}{b:02x} is not plain CDR (0x0000 or 0x0001)"
            ));
        }
    };
    decoded
        .map(|(value, _)| value)
        .map_err(|e| format!("not a valid CDR message: {e}"))
}

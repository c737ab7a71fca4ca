#!/usr/bin/env python3
"""Writes the ROS 2 test bags trex-bag reads, with the official MCAP writer for ROS 2
(`mcap` + `mcap-ros2-support`, PyPI), so that the reader is tested against bags it did not
write itself. Also Pillow, for the PNG and JPEG of the CompressedImage bag.

    python3 -m venv venv && venv/bin/pip install mcap==1.6.0 mcap-ros2-support==0.6.0 pillow==13.0.0
    venv/bin/python bag/tests/write_bag.py OUT_DIR

writes into OUT_DIR (the committed copies are bag/tests/fixtures/):

- raw.mcap         rgb8 + 16UC1 (mm) + CameraInfo + a /tf_static chain base_link → camera_link →
                   camera_color_optical_frame; three frames, depth 2 ms after its colour; a
                   fourth colour image with no depth within 20 ms (not paired). /joint_states
                   (sensor_msgs/JointState, a UR driver's six joints, the names with a
                   `ur_` prefix, in its own order) every 10 ms from 50 to 450 ms: joint k at
                   t ms is 0.001 t + k radians.
- compressed.mcap  CompressedImage: PNG colour, PNG 16-bit depth; one frame. The same chain on
                   /tf (dynamic), not /tf_static.
- jpeg.mcap        CompressedImage: JPEG colour, PNG 16-bit depth; one frame.
- bgr_float.mcap   bgr8 + 32FC1 (metres), uncompressed chunks; two frames.
- two_depths.mcap  two 16UC1 topics (ambiguous depth) and no camera pose for base_link's tree
                   reaching the image frame.
- bad_sizes.mcap   64×48 colour with 32×24 depth.
- bad_encoding.mcap depth in 8UC3, which is no depth encoding.

Every image is W×H = 64×48; pixel (u, v) of colour is (4u, 5v, 100) (R, G, B); depth at (u, v)
is 500 + u + 10 v millimetres, 0 (no reading) at (0, 0). The tests check those values.
"""

import io
import struct
import sys
from pathlib import Path

from mcap.writer import CompressionType
from mcap_ros2.writer import Writer
from PIL import Image

W, H = 64, 48
FX, FY, CX, CY = 60.0, 61.0, 31.5, 23.5

HEADER = """builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""

SEP = "\n================================================================================\n"

IMAGE_DEF = (
    """std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data"""
    + SEP
    + "MSG: std_msgs/Header\n"
    + HEADER
)

COMPRESSED_DEF = (
    """std_msgs/Header header
string format
uint8[] data"""
    + SEP
    + "MSG: std_msgs/Header\n"
    + HEADER
)

INFO_DEF = (
    """std_msgs/Header header
uint32 height
uint32 width
string distortion_model
float64[] d
float64[9] k
float64[9] r
float64[12] p
uint32 binning_x
uint32 binning_y
sensor_msgs/RegionOfInterest roi"""
    + SEP
    + "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify"
    + SEP
    + "MSG: std_msgs/Header\n"
    + HEADER
)

TF_DEF = (
    "geometry_msgs/TransformStamped[] transforms"
    + SEP
    + "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform"
    + SEP
    + "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation"
    + SEP
    + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z"
    + SEP
    + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1"
    + SEP
    + "MSG: std_msgs/Header\n"
    + HEADER
)

T0 = 1_700_000_000  # seconds: the recording's start, as a ROS clock would stamp it
OPTICAL = "camera_color_optical_frame"


def stamp(ns):
    return {"sec": T0 + ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def header(ns, frame=OPTICAL):
    return {"stamp": stamp(ns), "frame_id": frame}


def rgb_pixels(bgr=False):
    out = bytearray()
    for v in range(H):
        for u in range(W):
            r, g, b = 4 * u, 5 * v, 100
            out += bytes((b, g, r) if bgr else (r, g, b))
    return bytes(out)


def depth_mm():
    return [0 if (u, v) == (0, 0) else 500 + u + 10 * v for v in range(H) for u in range(W)]


def png_rgb():
    buf = io.BytesIO()
    Image.frombytes("RGB", (W, H), rgb_pixels()).save(buf, format="PNG")
    return buf.getvalue()


def jpeg_rgb():
    buf = io.BytesIO()
    Image.frombytes("RGB", (W, H), rgb_pixels()).save(buf, format="JPEG", quality=95)
    return buf.getvalue()


def png_depth():
    buf = io.BytesIO()
    raw = struct.pack(f"<{W * H}H", *depth_mm())
    Image.frombytes("I;16", (W, H), raw).save(buf, format="PNG")
    return buf.getvalue()


# base_link → camera_link: 0.5 m forward, 1 m up, looking down 90° about y; camera_link →
# optical: the usual ROS body → optical rotation (z forward, x right, y down).
CHAIN = [
    ("base_link", "camera_link", (0.5, 0.0, 1.0), (0.0, 0.7071067811865476, 0.0, 0.7071067811865476)),
    (
        "camera_link",
        OPTICAL,
        (0.0, 0.015, 0.0),
        (-0.5, 0.5, -0.5, 0.5),
    ),
]


def tf_message(ns, chain=CHAIN):
    return {
        "transforms": [
            {
                "header": header(ns, parent),
                "child_frame_id": child,
                "transform": {
                    "translation": {"x": t[0], "y": t[1], "z": t[2]},
                    "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
                },
            }
            for parent, child, t, q in chain
        ]
    }


def info(ns, width=W, height=H):
    return {
        "header": header(ns),
        "height": height,
        "width": width,
        "distortion_model": "plumb_bob",
        "d": [0.0] * 5,
        "k": [FX, 0.0, CX, 0.0, FY, CY, 0.0, 0.0, 1.0],
        "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "p": [FX, 0.0, CX, 0.0, 0.0, FY, CY, 0.0, 0.0, 0.0, 1.0, 0.0],
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def image(ns, encoding, data, width=W, height=H, bpp=3):
    return {
        "header": header(ns),
        "height": height,
        "width": width,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": width * bpp,
        "data": data,
    }


class Bag:
    def __init__(self, path, compression=CompressionType.ZSTD):
        self.file = open(path, "wb")
        self.writer = Writer(self.file, compression=compression)
        self.schemas = {}
        self.seq = 0

    def write(self, topic, datatype, msgdef, message, ns):
        if datatype not in self.schemas:
            self.schemas[datatype] = self.writer.register_msgdef(datatype, msgdef)
        t = T0 * 1_000_000_000 + ns
        self.writer.write_message(
            topic=topic,
            schema=self.schemas[datatype],
            message=message,
            log_time=t,
            publish_time=t,
            sequence=self.seq,
        )
        self.seq += 1

    def image(self, topic, message, ns):
        self.write(topic, "sensor_msgs/msg/Image", IMAGE_DEF, message, ns)

    def compressed(self, topic, message, ns):
        self.write(topic, "sensor_msgs/msg/CompressedImage", COMPRESSED_DEF, message, ns)

    def info(self, ns, **size):
        self.write("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", INFO_DEF, info(ns, **size), ns)

    def tf(self, topic, ns, chain=CHAIN):
        self.write(topic, "tf2_msgs/msg/TFMessage", TF_DEF, tf_message(ns, chain), ns)

    def close(self):
        self.writer.finish()
        self.file.close()


COLOR = "/camera/color/image_raw"
DEPTH = "/camera/aligned_depth_to_color/image_raw"
MS = 1_000_000


def depth_bytes():
    return struct.pack(f"<{W * H}H", *depth_mm())


JOINT_STATE_DEF = (
    """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort"""
    + SEP
    + "MSG: std_msgs/Header\n"
    + HEADER
)

# The order ur_robot_driver's joint state broadcaster publishes in (not the URDF's).
UR_JOINTS = [
    "elbow_joint",
    "shoulder_lift_joint",
    "shoulder_pan_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]
URDF_ORDER = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]


def joint_state(ns):
    t_ms = ns / MS
    return {
        "header": header(ns, frame="base_link"),
        "name": ["ur_" + n for n in UR_JOINTS],
        "position": [0.001 * t_ms + URDF_ORDER.index(n) for n in UR_JOINTS],
        "velocity": [0.0] * 6,
        "effort": [],
    }


def write_raw(out):
    bag = Bag(out / "raw.mcap")
    bag.tf("/tf_static", 0)
    for t in range(50, 451, 10):
        bag.write("/joint_states", "sensor_msgs/msg/JointState", JOINT_STATE_DEF, joint_state(t * MS), t * MS)
    for i in range(3):
        ns = 100 * MS * (i + 1)
        bag.info(ns)
        bag.image(COLOR, image(ns, "rgb8", rgb_pixels()), ns)
        bag.image(DEPTH, image(ns + 2 * MS, "16UC1", depth_bytes(), bpp=2), ns + 2 * MS)
    bag.image(COLOR, image(400 * MS, "rgb8", rgb_pixels()), 400 * MS)
    bag.close()


def write_compressed(out):
    bag = Bag(out / "compressed.mcap", compression=CompressionType.LZ4)
    bag.tf("/tf", 0)
    bag.info(100 * MS)
    bag.compressed(COLOR + "/compressed", {"header": header(100 * MS), "format": "rgb8; png compressed rgb8", "data": png_rgb()}, 100 * MS)
    bag.compressed(DEPTH + "/compressed", {"header": header(101 * MS), "format": "16UC1; png compressed", "data": png_depth()}, 101 * MS)
    bag.close()


def write_jpeg(out):
    bag = Bag(out / "jpeg.mcap")
    bag.tf("/tf_static", 0)
    bag.info(100 * MS)
    bag.compressed(COLOR + "/compressed", {"header": header(100 * MS), "format": "rgb8; jpeg compressed bgr8", "data": jpeg_rgb()}, 100 * MS)
    bag.compressed(DEPTH + "/compressed", {"header": header(100 * MS), "format": "16UC1; png compressed", "data": png_depth()}, 100 * MS)
    bag.close()


def write_bgr_float(out):
    bag = Bag(out / "bgr_float.mcap", compression=CompressionType.NONE)
    bag.tf("/tf_static", 0)
    metres = [d / 1000.0 for d in depth_mm()]
    for i in range(2):
        ns = 50 * MS * (i + 1)
        bag.info(ns)
        bag.image(COLOR, image(ns, "bgr8", rgb_pixels(bgr=True)), ns)
        bag.image(DEPTH, image(ns, "32FC1", struct.pack(f"<{W * H}f", *metres), bpp=4), ns)
    bag.close()


def write_two_depths(out):
    bag = Bag(out / "two_depths.mcap")
    # A tree that does not reach the image's frame from base_link.
    bag.tf("/tf_static", 0, chain=CHAIN[:1])
    bag.info(100 * MS)
    bag.image(COLOR, image(100 * MS, "rgb8", rgb_pixels()), 100 * MS)
    bag.image(DEPTH, image(100 * MS, "16UC1", depth_bytes(), bpp=2), 100 * MS)
    bag.image("/camera/depth/image_rect_raw", image(100 * MS, "16UC1", depth_bytes(), bpp=2), 100 * MS)
    bag.close()


def write_bad_sizes(out):
    bag = Bag(out / "bad_sizes.mcap")
    bag.tf("/tf_static", 0)
    bag.info(100 * MS)
    bag.image(COLOR, image(100 * MS, "rgb8", rgb_pixels()), 100 * MS)
    small = struct.pack(f"<{32 * 24}H", *([700] * (32 * 24)))
    bag.image(DEPTH, image(100 * MS, "16UC1", small, width=32, height=24, bpp=2), 100 * MS)
    bag.close()


def write_bad_encoding(out):
    bag = Bag(out / "bad_encoding.mcap")
    bag.tf("/tf_static", 0)
    bag.info(100 * MS)
    bag.image(COLOR, image(100 * MS, "rgb8", rgb_pixels()), 100 * MS)
    bag.image(DEPTH, image(100 * MS, "8UC3", rgb_pixels()), 100 * MS)
    bag.close()


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: write_bag.py OUT_DIR")
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    for write in (write_raw, write_compressed, write_jpeg, write_bgr_float, write_two_depths, write_bad_sizes, write_bad_encoding):
        write(out)


if __name__ == "__main__":
    main()

//! The overlay picture: every extracted representation drawn on the frame's RGB — points as
//! dots, vectors as arrows, poses as their x/y/z axes (red/green/blue), each labelled with
//! its object — and the planned TCP path as a line, so a person sees at once whether the
//! tools found the right things and where the hand will go. The run's animation
//! ([`crate::film`]) draws with the same pen.

use image::{Rgb, RgbImage};
use serde_json::Value;
use trex_frame::Frame;
use trex_geometry::{Isometry3, Point3, Vector3};
use trex_render::Camera;

const LABEL: Rgb<u8> = Rgb([255, 255, 255]);
const SHADOW: Rgb<u8> = Rgb([0, 0, 0]);
const POINT: Rgb<u8> = Rgb([255, 230, 0]);
const VECTOR: Rgb<u8> = Rgb([255, 0, 255]);
/// The planned TCP path: cyan, a colour no representation is drawn in.
pub(crate) const PATH: Rgb<u8> = Rgb([0, 220, 255]);
const AXES: [Rgb<u8>; 3] = [Rgb([255, 40, 40]), Rgb([40, 230, 40]), Rgb([60, 120, 255])];
/// Length of a pose's drawn axes, metres.
const AXIS_M: f64 = 0.05;

/// Draws `results` (`extract --json` objects, world frame) and the planned TCP path
/// (`tcp_path`, world points in order; empty for none) on `frame`'s RGB.
pub fn draw(frame: &Frame, results: &[Value], tcp_path: &[Point3<f64>]) -> RgbImage {
    let mut img = RgbImage::from_raw(frame.width, frame.height, frame.rgb.clone())
        .unwrap_or_else(|| RgbImage::new(frame.width, frame.height));
    let camera = Camera::of(frame);
    draw_path(&mut img, &camera, tcp_path, PATH);
    draw_results(&mut img, &camera, results);
    img
}

/// Draws the representations of `results` on `img` as seen by `camera`.
pub(crate) fn draw_results(img: &mut RgbImage, camera: &Camera, results: &[Value]) {
    for result in results {
        let Some(objects) = result.get("objects").and_then(Value::as_object) else {
            continue;
        };
        for (name, rep) in objects {
            let mut anchor = None;
            match rep.get("kind").and_then(Value::as_str) {
                Some("points") => {
                    for p in rep["points"].as_array().into_iter().flatten() {
                        if let Some(px) = point(p).and_then(|p| camera.project(&p)) {
                            disc(img, px, 4, SHADOW);
                            disc(img, px, 3, POINT);
                            anchor.get_or_insert(px);
                        }
                    }
                }
                Some("vectors") => {
                    for v in rep["vectors"].as_array().into_iter().flatten() {
                        let (Some(a), Some(b)) = (
                            point(&v["start"]).and_then(|p| camera.project(&p)),
                            point(&v["end"]).and_then(|p| camera.project(&p)),
                        ) else {
                            continue;
                        };
                        arrow(img, a, b, VECTOR);
                        anchor.get_or_insert(a);
                    }
                }
                Some("pose") => {
                    if let Some(m) = pose(&rep["pose"]) {
                        anchor = draw_axes(img, camera, &m);
                    }
                }
                _ => {}
            }
            if let Some((x, y)) = anchor {
                text(img, x + 7.0, y - 10.0, name);
            }
        }
    }
}

/// A pose's x/y/z axes (red/green/blue) from its origin; where the origin appears, if it does.
fn draw_axes(img: &mut RgbImage, camera: &Camera, m: &[[f64; 4]; 3]) -> Option<(f64, f64)> {
    let origin = Point3::new(m[0][3], m[1][3], m[2][3]);
    let o = camera.project(&origin)?;
    for (axis, color) in AXES.iter().enumerate() {
        let direction = Vector3::new(m[0][axis], m[1][axis], m[2][axis]);
        if let Some(t) = camera.project(&(origin + direction * AXIS_M)) {
            thick_line(img, o, t, *color);
        }
    }
    Some(o)
}

/// A pose's axes with a label beside them (the stage's target in the animation).
pub(crate) fn draw_pose(img: &mut RgbImage, camera: &Camera, pose: &Isometry3<f64>, label: &str) {
    let h = pose.to_homogeneous();
    let m = [0, 1, 2].map(|i| [0, 1, 2, 3].map(|j| h[(i, j)]));
    if let Some((x, y)) = draw_axes(img, camera, &m) {
        text(img, x + 7.0, y + 4.0, label);
    }
}

/// World points joined in order by a line in `color` (segments behind the camera skipped).
pub(crate) fn draw_path(
    img: &mut RgbImage,
    camera: &Camera,
    points: &[Point3<f64>],
    color: Rgb<u8>,
) {
    for pair in points.windows(2) {
        if let (Some(a), Some(b)) = (camera.project(&pair[0]), camera.project(&pair[1])) {
            thick_line(img, a, b, color);
        }
    }
}

/// A caption in the image's top-left corner.
pub(crate) fn caption(img: &mut RgbImage, s: &str) {
    text(img, 4.0, 4.0, s);
}

pub(crate) fn point(v: &Value) -> Option<Point3<f64>> {
    let a = v.as_array()?;
    Some(Point3::new(
        a.first()?.as_f64()?,
        a.get(1)?.as_f64()?,
        a.get(2)?.as_f64()?,
    ))
}

pub(crate) fn pose(v: &Value) -> Option<[[f64; 4]; 3]> {
    let rows = v.as_array()?;
    let mut m = [[0.0; 4]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        let r = rows.get(i)?.as_array()?;
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = r.get(j)?.as_f64()?;
        }
    }
    Some(m)
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn disc(img: &mut RgbImage, (x, y): (f64, f64), r: i64, c: Rgb<u8>) {
    let (x, y) = (x.round() as i64, y.round() as i64);
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy <= r * r {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    let n = (b.0 - a.0)
        .abs()
        .max((b.1 - a.1).abs())
        .ceil()
        .clamp(1.0, 4000.0) as usize;
    for k in 0..=n {
        let s = k as f64 / n as f64;
        put(
            img,
            (a.0 + (b.0 - a.0) * s).round() as i64,
            (a.1 + (b.1 - a.1) * s).round() as i64,
            c,
        );
    }
}

fn thick_line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)] {
        line(img, (a.0 + dx, a.1 + dy), (b.0 + dx, b.1 + dy), c);
    }
}

fn arrow(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>) {
    thick_line(img, a, b, c);
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = (dx * dx + dy * dy).sqrt();
    if len < 1.0 {
        return;
    }
    let (ux, uy) = (dx / len, dy / len);
    let head = 10.0_f64.min(len / 2.0);
    for side in [-1.0, 1.0] {
        let tip = (
            b.0 - head * (ux - side * 0.5 * uy),
            b.1 - head * (uy + side * 0.5 * ux),
        );
        thick_line(img, b, tip, c);
    }
}

/// Text in a 5×7 bitmap font, upper case, with a dark outline for contrast.
fn text(img: &mut RgbImage, x: f64, y: f64, s: &str) {
    let (x0, y0) = (x.round() as i64, y.round() as i64);
    for (pass, color) in [(0, SHADOW), (1, LABEL)] {
        for (i, ch) in s.chars().enumerate() {
            let rows = glyph(ch.to_ascii_uppercase());
            for (r, bits) in rows.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) == 0 {
                        continue;
                    }
                    let px = x0 + 6 * i as i64 + col;
                    let py = y0 + r as i64;
                    if pass == 0 {
                        for (dx, dy) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                            put(img, px + dx, py + dy, color);
                        }
                    } else {
                        put(img, px, py, color);
                    }
                }
            }
        }
    }
}

fn glyph(c: char) -> [u8; 7] {
    match c {
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1E],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x0A, 0x04, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '/' => [0x01, 0x01, 0x02, 0x04, 0x08, 0x10, 0x10],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        ' ' => [0; 7],
        _ => [0x1F, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1F],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// A black 64×48 frame at the origin looking along +z, f = 50 px.
    fn black_frame() -> Frame {
        Frame {
            width: 64,
            height: 48,
            rgb: vec![0; 64 * 48 * 3],
            depth: vec![1.0; 64 * 48],
            intrinsics: trex_plugin_api::Intrinsics {
                fx: 50.0,
                fy: 50.0,
                cx: 32.0,
                cy: 24.0,
            },
            world_from_camera: trex_geometry::Isometry3::identity(),
            depth_scale: 0.001,
        }
    }

    #[test]
    fn a_point_is_drawn_where_it_projects() {
        let frame = black_frame();
        // 0.1 m right of the axis at 1 m: 5 px right of the centre.
        let results = [
            json!({"tool": "T", "objects": {"a": {"kind": "points", "points": [[0.1, 0.0, 1.0]]}}}),
        ];
        let img = draw(&frame, &results, &[]);
        assert_eq!(img.get_pixel(37, 24), &POINT);
        assert_eq!(img.get_pixel(10, 40), &Rgb([0, 0, 0]));
    }

    #[test]
    fn the_tcp_path_is_a_line_through_where_its_points_appear() {
        let frame = black_frame();
        // From 10 px left of the centre to 10 px right, at 1 m; a point behind the camera
        // ends nothing.
        let path = [
            Point3::new(-0.2, 0.0, 1.0),
            Point3::new(0.2, 0.0, 1.0),
            Point3::new(0.2, 0.0, -1.0),
        ];
        let img = draw(&frame, &[], &path);
        for u in 22..=42 {
            assert_eq!(img.get_pixel(u, 24), &PATH, "pixel {u}");
        }
        assert_eq!(img.get_pixel(32, 40), &Rgb([0, 0, 0]));
        let drawn = img.pixels().filter(|p| **p == PATH).count();
        assert!(
            drawn < 21 * 3 + 10,
            "{drawn} pixels: only the line in front of the camera"
        );
    }
}

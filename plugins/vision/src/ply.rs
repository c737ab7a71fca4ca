//! Reading PLY files: the vertices (with normals when present) and faces of a point cloud or
//! mesh, in ASCII or binary (little- or big-endian) encoding, and turning a mesh into surface
//! samples for registration.
//!
//! Elements other than `vertex` and `face` are read and skipped, so files written by
//! meshing tools (with `edge`, `material` or custom elements, and extra vertex properties
//! such as colours) load as well.

use crate::cloud::{self, Vec3};
use std::path::{Path, PathBuf};

/// A PLY file that could not be read. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The header is not a PLY header this reader understands.
    #[error("{path}: header line {line}: {reason}")]
    Header {
        /// The file.
        path: PathBuf,
        /// The header line at fault, from 1.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// The body does not match the header.
    #[error("{path}: {reason}")]
    Data {
        /// The file.
        path: PathBuf,
        /// What does not match.
        reason: String,
    },
}

/// A mesh that would need too many surface samples at the spacing asked for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "sampling the mesh every {:.1} mm would take {samples} points (more than {MAX_MESH_SAMPLES}): \
     is its unit right (see `scale`)?",
    1e3 * .spacing
)]
pub struct TooManySamples {
    /// Metres.
    pub spacing: f64,
    /// The samples it would take.
    pub samples: usize,
}

/// What a PLY file holds that registration can use.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlyCloud {
    /// The vertices, in the file's units and frame.
    pub points: Vec<Vec3>,
    /// Per-vertex normals, when the file has `nx ny nz`.
    pub normals: Option<Vec<Vec3>>,
    /// Triangles (polygons fanned into triangles), as vertex indices.
    pub triangles: Vec<[usize; 3]>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Property {
    Scalar {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// Reads `path`.
pub fn read(path: &Path) -> Result<PlyCloud, PlyError> {
    let bytes = std::fs::read(path).map_err(|source| PlyError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&bytes).map_err(|e| match e {
        Failure::Header { line, reason } => PlyError::Header {
            path: path.to_path_buf(),
            line,
            reason,
        },
        Failure::Data(reason) => PlyError::Data {
            path: path.to_path_buf(),
            reason,
        },
    })
}

/// A parse failure, before the path is attached.
#[derive(Debug, PartialEq)]
pub enum Failure {
    /// A header line this reader does not understand ([`PlyError::Header`]).
    Header {
        /// The line, from 1.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// The body does not match the header; why ([`PlyError::Data`]).
    Data(String),
}

/// Parses the bytes of a PLY file.
pub fn parse(bytes: &[u8]) -> Result<PlyCloud, Failure> {
    let (encoding, elements, body) = header(bytes)?;
    let mut values = Reader::new(encoding, body);
    let mut cloud = PlyCloud::default();
    for element in &elements {
        match element.name.as_str() {
            "vertex" => read_vertices(element, &mut values, &mut cloud)?,
            "face" => read_faces(element, &mut values, &mut cloud)?,
            _ => skip(element, &mut values)?,
        }
    }
    if let Some(&[a, b, c]) = cloud
        .triangles
        .iter()
        .find(|t| t.iter().any(|&i| i >= cloud.points.len()))
    {
        return Err(Failure::Data(format!(
            "a face refers to vertex {} but there are {} vertices",
            a.max(b).max(c),
            cloud.points.len()
        )));
    }
    Ok(cloud)
}

fn header(bytes: &[u8]) -> Result<(Encoding, Vec<Element>, &[u8]), Failure> {
    let fail = |line: usize, reason: String| Failure::Header { line, reason };
    let mut pos = 0;
    let mut lines = Vec::new();
    loop {
        let Some(end) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(fail(lines.len() + 1, "no end_header line".into()));
        };
        let line = String::from_utf8_lossy(&bytes[pos..pos + end])
            .trim_end_matches('\r')
            .to_string();
        pos += end + 1;
        let done = line.trim() == "end_header";
        lines.push(line);
        if done {
            break;
        }
    }
    if lines[0].trim() != "ply" {
        return Err(fail(
            1,
            "not a PLY file (the first line is not 'ply')".into(),
        ));
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in lines.iter().enumerate().skip(1) {
        let n = i + 1;
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] | ["end_header"] => {}
            ["format", kind, _version] => {
                encoding = Some(match *kind {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::Little,
                    "binary_big_endian" => Encoding::Big,
                    other => return Err(fail(n, format!("unknown format '{other}'"))),
                });
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count
                    .parse()
                    .map_err(|_| fail(n, format!("element count '{count}' is not a number")))?,
                properties: Vec::new(),
            }),
            ["property", "list", count, item, name] => {
                let ty = |t: &str| {
                    Scalar::parse(t).ok_or_else(|| fail(n, format!("unknown type '{t}'")))
                };
                let property = Property::List {
                    name: name.to_string(),
                    count: ty(count)?,
                    item: ty(item)?,
                };
                elements
                    .last_mut()
                    .ok_or_else(|| fail(n, "a property before any element".into()))?
                    .properties
                    .push(property);
            }
            ["property", ty, name] => {
                let ty =
                    Scalar::parse(ty).ok_or_else(|| fail(n, format!("unknown type '{ty}'")))?;
                elements
                    .last_mut()
                    .ok_or_else(|| fail(n, "a property before any element".into()))?
                    .properties
                    .push(Property::Scalar {
                        name: name.to_string(),
                        ty,
                    });
            }
            _ => return Err(fail(n, format!("cannot read '{line}'"))),
        }
    }
    let encoding = encoding.ok_or_else(|| fail(2, "no format line".into()))?;
    Ok((encoding, elements, &bytes[pos..]))
}

/// Reads the values of the body one at a time, in either encoding.
struct Reader<'a> {
    encoding: Encoding,
    body: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(encoding: Encoding, body: &'a [u8]) -> Self {
        Reader {
            encoding,
            body,
            pos: 0,
        }
    }

    fn next(&mut self, ty: Scalar) -> Result<f64, Failure> {
        match self.encoding {
            Encoding::Ascii => self.next_word(),
            Encoding::Little | Encoding::Big => self.next_binary(ty),
        }
    }

    fn next_word(&mut self) -> Result<f64, Failure> {
        let rest = &self.body[self.pos..];
        let start = rest
            .iter()
            .position(|b| !b.is_ascii_whitespace())
            .ok_or_else(|| Failure::Data("the data ends early".into()))?;
        let len = rest[start..]
            .iter()
            .position(|b| b.is_ascii_whitespace())
            .unwrap_or(rest.len() - start);
        self.pos += start + len;
        let word = String::from_utf8_lossy(&rest[start..start + len]);
        word.parse()
            .map_err(|_| Failure::Data(format!("'{word}' is not a number")))
    }

    fn next_binary(&mut self, ty: Scalar) -> Result<f64, Failure> {
        let n = ty.size();
        let bytes = self
            .body
            .get(self.pos..self.pos + n)
            .ok_or_else(|| Failure::Data("the data ends early".into()))?;
        self.pos += n;
        let mut buf = [0u8; 8];
        buf[..n].copy_from_slice(bytes);
        if self.encoding == Encoding::Big {
            buf[..n].reverse();
        }
        let b2 = [buf[0], buf[1]];
        let b4 = [buf[0], buf[1], buf[2], buf[3]];
        Ok(match ty {
            Scalar::I8 => f64::from(buf[0] as i8),
            Scalar::U8 => f64::from(buf[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes(b2)),
            Scalar::U16 => f64::from(u16::from_le_bytes(b2)),
            Scalar::I32 => f64::from(i32::from_le_bytes(b4)),
            Scalar::U32 => f64::from(u32::from_le_bytes(b4)),
            Scalar::F32 => f64::from(f32::from_le_bytes(b4)),
            Scalar::F64 => f64::from_le_bytes(buf),
        })
    }

    /// A list's length: a non-negative integer below `limit`.
    fn count(&mut self, ty: Scalar, limit: usize) -> Result<usize, Failure> {
        let n = self.next(ty)?;
        if n.fract() != 0.0 || n < 0.0 || n > limit as f64 {
            return Err(Failure::Data(format!("a list length of {n}")));
        }
        Ok(n as usize)
    }
}

/// Surface points and, where known, their normals.
pub type Samples = (Vec<Vec3>, Option<Vec<Vec3>>);

/// The most grid points a mesh may be sampled into (about 240 MB of points and normals).
pub const MAX_MESH_SAMPLES: usize = 5_000_000;

/// Lists longer than this are garbage, not polygons.
const MAX_LIST: usize = 1 << 16;

fn read_vertices(
    element: &Element,
    r: &mut Reader<'_>,
    cloud: &mut PlyCloud,
) -> Result<(), Failure> {
    let index = |name: &str| element.properties.iter().position(|p| p.name() == name);
    let (Some(x), Some(y), Some(z)) = (index("x"), index("y"), index("z")) else {
        return Err(Failure::Data("the vertex element has no x, y, z".into()));
    };
    let normal = match (index("nx"), index("ny"), index("nz")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let mut row = vec![0.0; element.properties.len()];
    let mut normals = Vec::new();
    for _ in 0..element.count {
        for (slot, property) in row.iter_mut().zip(&element.properties) {
            *slot = match property {
                Property::Scalar { ty, .. } => r.next(*ty)?,
                Property::List { count, item, .. } => {
                    let n = r.count(*count, MAX_LIST)?;
                    for _ in 0..n {
                        r.next(*item)?;
                    }
                    0.0
                }
            };
        }
        cloud.points.push(Vec3::new(row[x], row[y], row[z]));
        if let Some([a, b, c]) = normal {
            normals.push(Vec3::new(row[a], row[b], row[c]));
        }
    }
    if normal.is_some() {
        cloud.normals = Some(normals);
    }
    Ok(())
}

fn read_faces(element: &Element, r: &mut Reader<'_>, cloud: &mut PlyCloud) -> Result<(), Failure> {
    let mut polygon = Vec::new();
    for _ in 0..element.count {
        for property in &element.properties {
            match property {
                Property::List { name, count, item }
                    if name == "vertex_indices" || name == "vertex_index" =>
                {
                    let n = r.count(*count, MAX_LIST)?;
                    polygon.clear();
                    for _ in 0..n {
                        let v = r.next(*item)?;
                        if v < 0.0 || v.fract() != 0.0 {
                            return Err(Failure::Data(format!("a face refers to vertex {v}")));
                        }
                        polygon.push(v as usize);
                    }
                    // A convex polygon as a fan of triangles.
                    for k in 1..polygon.len().saturating_sub(1) {
                        cloud
                            .triangles
                            .push([polygon[0], polygon[k], polygon[k + 1]]);
                    }
                }
                Property::List { count, item, .. } => {
                    let n = r.count(*count, MAX_LIST)?;
                    for _ in 0..n {
                        r.next(*item)?;
                    }
                }
                Property::Scalar { ty, .. } => {
                    r.next(*ty)?;
                }
            }
        }
    }
    Ok(())
}

fn skip(element: &Element, r: &mut Reader<'_>) -> Result<(), Failure> {
    for _ in 0..element.count {
        for property in &element.properties {
            match property {
                Property::Scalar { ty, .. } => {
                    r.next(*ty)?;
                }
                Property::List { count, item, .. } => {
                    let n = r.count(*count, MAX_LIST)?;
                    for _ in 0..n {
                        r.next(*item)?;
                    }
                }
            }
        }
    }
    Ok(())
}

impl PlyCloud {
    /// Every coordinate multiplied by `scale` (e.g. 0.001 for a model in millimetres).
    pub fn scaled(mut self, scale: f64) -> PlyCloud {
        for p in &mut self.points {
            *p *= scale;
        }
        self
    }

    /// Surface samples no closer than `spacing`, with normals where known: a mesh's
    /// triangles are sampled on a barycentric grid (its vertices alone are too sparse: a box
    /// has eight); a point cloud is thinned to the spacing. `Err` when a mesh would need
    /// more than [`MAX_MESH_SAMPLES`] grid points at this spacing (a model in millimetres
    /// read as metres, say).
    pub fn surface_samples(&self, spacing: f64) -> Result<Samples, TooManySamples> {
        if self.triangles.is_empty() {
            let keep = cloud::spaced_subset(&self.points, spacing);
            let points = keep.iter().map(|&i| self.points[i]).collect();
            let normals = self
                .normals
                .as_ref()
                .map(|n| keep.iter().map(|&i| n[i]).collect());
            return Ok((points, normals));
        }
        // Sample at a finer step than the spacing, then thin: adjacent triangles' samples
        // along a shared edge then merge instead of doubling up.
        let step = 0.5 * spacing;
        let divisions = |[a, b, c]: [usize; 3]| {
            let (pa, pb, pc) = (self.points[a], self.points[b], self.points[c]);
            let longest = (pb - pa).norm().max((pc - pa).norm()).max((pc - pb).norm());
            // NaN (a non-finite vertex) becomes 0 here; the model check refuses it later.
            ((longest / step).ceil().min(1e9) as usize).max(1)
        };
        let total: usize = self
            .triangles
            .iter()
            .map(|&t| {
                let n = divisions(t);
                (n + 1).saturating_mul(n + 2) / 2
            })
            .fold(0usize, usize::saturating_add);
        if total > MAX_MESH_SAMPLES {
            return Err(TooManySamples {
                spacing,
                samples: total,
            });
        }
        let (mut points, mut normals) = (Vec::with_capacity(total), Vec::with_capacity(total));
        for &[a, b, c] in &self.triangles {
            let (pa, pb, pc) = (self.points[a], self.points[b], self.points[c]);
            let Some(normal) = (pb - pa).cross(&(pc - pa)).try_normalize(1e-15) else {
                continue; // degenerate triangle
            };
            let n = divisions([a, b, c]);
            for i in 0..=n {
                for j in 0..=n - i {
                    let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                    points.push(pa + (pb - pa) * u + (pc - pa) * v);
                    normals.push(normal);
                }
            }
        }
        let keep = cloud::spaced_subset(&points, spacing);
        Ok((
            keep.iter().map(|&i| points[i]).collect(),
            Some(keep.iter().map(|&i| normals[i]).collect()),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_with_normals_and_extra_elements() {
        let text = "ply\nformat ascii 1.0\ncomment made by hand\nelement material 1\nproperty uchar r\n\
                    element vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                    property float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n\
                    end_header\n7\n0 0 0 0 0 1 255\n1 0 0 0 0 1 0\n0 2.5 0 0 0 1 3\n";
        let cloud = parse(text.as_bytes()).expect("parses");
        assert_eq!(cloud.points[2], Vec3::new(0.0, 2.5, 0.0));
        assert_eq!(cloud.normals.expect("normals")[1], Vec3::z());
        assert!(cloud.triangles.is_empty());
    }

    #[test]
    fn binary_little_and_big_endian_meshes() {
        for (format, le) in [("binary_little_endian", true), ("binary_big_endian", false)] {
            let mut bytes = format!(
                "ply\nformat {format} 1.0\nelement vertex 4\nproperty double x\nproperty double y\n\
                 property double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
            )
            .into_bytes();
            for p in [
                [0.0, 0.0, 0.0],
                [0.1, 0.0, 0.0],
                [0.1, 0.1, 0.0],
                [0.0, 0.1, 0.0],
            ] {
                for v in p {
                    let b = if le {
                        f64::to_le_bytes(v)
                    } else {
                        f64::to_be_bytes(v)
                    };
                    bytes.extend(b);
                }
            }
            bytes.push(4);
            for i in [0i32, 1, 2, 3] {
                bytes.extend(if le { i.to_le_bytes() } else { i.to_be_bytes() });
            }
            let cloud = parse(&bytes).expect(format);
            assert_eq!(cloud.points.len(), 4);
            assert_eq!(cloud.triangles, vec![[0, 1, 2], [0, 2, 3]]);
            let (samples, normals) = cloud.surface_samples(0.01).expect("small enough");
            let too_many = cloud
                .surface_samples(1e-6)
                .expect_err("100 mm at 1 µm is too many");
            assert!(too_many.samples > MAX_MESH_SAMPLES, "{too_many:?}");
            assert!(
                too_many
                    .to_string()
                    .starts_with("sampling the mesh every 0.0 mm would take "),
                "{too_many}"
            );
            // A 10 cm square at 1 cm spacing: about 11 × 11 samples, all on the square.
            assert!((100..=140).contains(&samples.len()), "{}", samples.len());
            assert!(samples.iter().all(|p| p.z == 0.0 && p.x <= 0.1 + 1e-12));
            assert!(normals.expect("normals").iter().all(|n| n.z.abs() == 1.0));
        }
    }

    #[test]
    fn malformed_files_say_why() {
        let cases: [(&[u8], &str); 5] = [
            (b"plx\nend_header\n", "not a PLY"),
            (b"ply\nformat ascii 1.0\n", "end_header"),
            (b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n", "ends early"),
            (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n", "no x, y, z"),
            (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n", "unknown type"),
        ];
        for (bytes, why) in cases {
            let e = parse(bytes).expect_err(why);
            let text = format!("{e:?}");
            assert!(text.contains(why), "{text} should say {why}");
        }
        let e = read(Path::new("/nonexistent/model.ply")).expect_err("no file");
        assert!(e.to_string().contains("/nonexistent/model.ply"), "{e}");
    }
}

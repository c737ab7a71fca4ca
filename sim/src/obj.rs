//! Wavefront OBJ meshes for `shape = "mesh"`: vertices and faces (polygons fanned into
//! triangles); normals, texture coordinates and materials are ignored.

use std::num::{ParseFloatError, ParseIntError};
use std::path::{Path, PathBuf};

/// Vertices (scaled) and triangles (indices into the vertices).
pub type Mesh = (Vec<[f64; 3]>, Vec<[u32; 3]>);

/// An OBJ file that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ObjError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", .path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file was read but is not a mesh.
    #[error("{}: {source}", .path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong with its text.
        #[source]
        source: ObjParseError,
    },
}

impl ObjError {
    /// True when the file's content is at fault; false when it could not be read.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, ObjError::Parse { .. })
    }
}

/// What is wrong with an OBJ text; lines count from 1.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ObjParseError {
    /// A `v` line with a word that is not a number.
    #[error("line {line}: bad vertex: {source}")]
    BadVertex {
        /// The line.
        line: usize,
        /// Why the word is not a number.
        #[source]
        source: ParseFloatError,
    },
    /// A `v` line with fewer than three numbers, or a non-finite one.
    #[error("line {line}: a vertex needs three numbers")]
    ShortVertex {
        /// The line.
        line: usize,
    },
    /// An `f` line with a corner that is not an index.
    #[error("line {line}: bad face index '{word}': {source}")]
    BadIndex {
        /// The line.
        line: usize,
        /// The corner as written (`3/1/2`: its first number is the index).
        word: String,
        /// Why it is not an index.
        #[source]
        source: ParseIntError,
    },
    /// An `f` line naming a vertex not read (yet).
    #[error("line {line}: face index {index} out of range")]
    IndexOutOfRange {
        /// The line.
        line: usize,
        /// The index as written (1-based; negative counts back from the last vertex).
        index: i64,
    },
    /// An `f` line with fewer than three corners.
    #[error("line {line}: a face needs three corners")]
    ShortFace {
        /// The line.
        line: usize,
    },
    /// Nothing to draw or collide with.
    #[error("no faces")]
    NoFaces,
}

/// Reads and parses the OBJ file `file`, scaling every vertex by `scale`.
pub fn read(file: &Path, scale: f64) -> Result<Mesh, ObjError> {
    let text = std::fs::read_to_string(file).map_err(|source| ObjError::Read {
        path: file.to_path_buf(),
        source,
    })?;
    parse(&text, scale).map_err(|source| ObjError::Parse {
        path: file.to_path_buf(),
        source,
    })
}

/// Parses OBJ text, scaling every vertex by `scale`.
pub fn parse(text: &str, scale: f64) -> Result<Mesh, ObjParseError> {
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line_number = n + 1;
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let xyz: Vec<f64> = words
                    .take(3)
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .map_err(|source| ObjParseError::BadVertex {
                        line: line_number,
                        source,
                    })?;
                if xyz.len() != 3 || xyz.iter().any(|x| !x.is_finite()) {
                    return Err(ObjParseError::ShortVertex { line: line_number });
                }
                vertices.push([xyz[0] * scale, xyz[1] * scale, xyz[2] * scale]);
            }
            Some("f") => {
                let mut corners = Vec::new();
                for word in words {
                    let index: i64 =
                        word.split('/')
                            .next()
                            .unwrap_or("")
                            .parse()
                            .map_err(|source| ObjParseError::BadIndex {
                                line: line_number,
                                word: word.to_string(),
                                source,
                            })?;
                    // 1-based; negative counts back from the last vertex read.
                    let i = if index < 0 {
                        vertices.len() as i64 + index
                    } else {
                        index - 1
                    };
                    if i < 0 || i >= vertices.len() as i64 {
                        return Err(ObjParseError::IndexOutOfRange {
                            line: line_number,
                            index,
                        });
                    }
                    corners.push(i as u32);
                }
                if corners.len() < 3 {
                    return Err(ObjParseError::ShortFace { line: line_number });
                }
                for k in 1..corners.len() - 1 {
                    triangles.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            _ => {}
        }
    }
    if triangles.is_empty() {
        return Err(ObjParseError::NoFaces);
    }
    Ok((vertices, triangles))
}

#[cfg(test)]
mod tests {
    #[test]
    fn quads_are_fanned_and_bad_indices_named() {
        let (v, t) = super::parse("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n", 2.0).unwrap();
        assert_eq!(v[2], [2.0, 2.0, 0.0]);
        assert_eq!(t, vec![[0, 1, 2], [0, 2, 3]]);
        let err = super::parse("v 0 0 0\nf 1 2 3\n", 1.0).unwrap_err();
        assert_eq!(err.to_string(), "line 2: face index 2 out of range");
        let err = super::parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", 1.0).unwrap_err();
        assert_eq!(
            err.to_string(),
            "line 4: bad face index 'x': invalid digit found in string"
        );
        assert!(matches!(
            err,
            super::ObjParseError::BadIndex { line: 4, .. }
        ));
        assert!(std::error::Error::source(&err).is_some());
    }

    #[test]
    fn file_errors_name_the_file_and_keep_the_cause() {
        let missing = std::path::Path::new("/nonexistent/mesh.obj");
        let err = super::read(missing, 1.0).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("cannot read /nonexistent/mesh.obj: "),
            "{err}"
        );
        assert!(!err.is_bad_input());
        assert!(std::error::Error::source(&err).is_some_and(|e| e.is::<std::io::Error>()));
    }
}

//! Wavefront OBJ meshes for `shape = "mesh"`: vertices and faces (polygons fanned into
//! triangles); normals, texture coordinates and materials are ignored.

use std::path::Path;

pub type Mesh = (Vec<[f64; 3]>, Vec<[u32; 3]>);

pub fn read(file: &Path, scale: f64) -> Result<Mesh, String> {
    let text = std::fs::read_to_string(file)
        .map_err(|e| format!("cannot read {}: {e}", file.display()))?;
    parse(&text, scale).map_err(|e| format!("{}: {e}", file.display()))
}

pub fn parse(text: &str, scale: f64) -> Result<Mesh, String> {
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let xyz: Vec<f64> = words
                    .take(3)
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .map_err(|e| format!("line {}: bad vertex: {e}", n + 1))?;
                if xyz.len() != 3 || xyz.iter().any(|x| !x.is_finite()) {
                    return Err(format!("line {}: a vertex needs three numbers", n + 1));
                }
                vertices.push([xyz[0] * scale, xyz[1] * scale, xyz[2] * scale]);
            }
            Some("f") => {
                let mut corners = Vec::new();
                for word in words {
                    let index: i64 = word
                        .split('/')
                        .next()
                        .unwrap_or("")
                        .parse()
                        .map_err(|e| format!("line {}: bad face index '{word}': {e}", n + 1))?;
                    // 1-based; negative counts back from the last vertex read.
                    let i = if index < 0 {
                        vertices.len() as i64 + index
                    } else {
                        index - 1
                    };
                    if i < 0 || i >= vertices.len() as i64 {
                        return Err(format!("line {}: face index {index} out of range", n + 1));
                    }
                    corners.push(i as u32);
                }
                if corners.len() < 3 {
                    return Err(format!("line {}: a face needs three corners", n + 1));
                }
                for k in 1..corners.len() - 1 {
                    triangles.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            _ => {}
        }
    }
    if triangles.is_empty() {
        return Err("no faces".into());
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
        assert!(
            err.contains("line 2") && err.contains("out of range"),
            "{err}"
        );
    }
}

//! Representations in the world frame, and their JSON (DESIGN.md, "Representations").
//!
//! Plugins answer in the camera frame; everything downstream of extraction is world.

use serde_json::{Map, Value, json};
use trex_plugin_api::{Extraction, Point3, Representation};

/// A row-major 4×4 rigid transform.
pub type Matrix4 = [f64; 16];

pub fn transform_point(m: &Matrix4, p: Point3) -> [f64; 3] {
    [
        m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3],
        m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7],
        m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11],
    ]
}

pub fn multiply(a: &Matrix4, b: &Matrix4) -> Matrix4 {
    let mut out = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            out[4 * r + c] = (0..4).map(|k| a[4 * r + k] * b[4 * k + c]).sum();
        }
    }
    out
}

pub fn rows(m: &Matrix4) -> [[f64; 4]; 4] {
    [
        [m[0], m[1], m[2], m[3]],
        [m[4], m[5], m[6], m[7]],
        [m[8], m[9], m[10], m[11]],
        [m[12], m[13], m[14], m[15]],
    ]
}

/// One tool's result in the world frame, as `object → representation JSON`, in the order the
/// tool answered.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldExtraction {
    pub objects: Vec<(String, Value)>,
}

impl WorldExtraction {
    pub fn from_camera(extraction: &Extraction, world_from_camera: &Matrix4) -> Self {
        let objects = extraction
            .objects
            .iter()
            .map(|o| {
                let mut value = to_world_json(&o.representation, world_from_camera);
                if let (Some(score), Value::Object(map)) = (o.score.into_option(), &mut value) {
                    map.insert("score".into(), json!(score));
                }
                (o.object.to_string(), value)
            })
            .collect();
        WorldExtraction { objects }
    }

    /// `{"tool": …, "elapsed_s": …, "objects": {…}}`, what `extract --json` prints.
    pub fn to_json(&self, tool: &str, elapsed_s: f64) -> Value {
        let objects: Map<String, Value> = self.objects.iter().cloned().collect();
        json!({"tool": tool, "elapsed_s": elapsed_s, "objects": objects})
    }
}

fn to_world_json(representation: &Representation, w: &Matrix4) -> Value {
    match representation {
        Representation::Points(points) => {
            let points: Vec<[f64; 3]> = points.iter().map(|p| transform_point(w, *p)).collect();
            json!({"kind": "points", "points": points})
        }
        Representation::Vectors(vectors) => {
            let vectors: Vec<Value> = vectors
                .iter()
                .map(|v| json!({"start": transform_point(w, v.start), "end": transform_point(w, v.end)}))
                .collect();
            json!({"kind": "vectors", "vectors": vectors})
        }
        Representation::Pose(pose) => {
            json!({"kind": "pose", "pose": rows(&multiply(w, &pose.matrix))})
        }
        Representation::SubImage(s) => json!({
            "kind": "sub_image",
            "offset": s.offset,
            "size": [s.width, s.height],
            "intrinsics": {"fx": s.intrinsics.fx, "fy": s.intrinsics.fy, "cx": s.intrinsics.cx, "cy": s.intrinsics.cy},
        }),
        Representation::StateMachine(m) => json!({
            "kind": "state_machine",
            "states": m.states.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            "current": m.current.as_str(),
            "transitions": m.transitions.iter()
                .map(|t| json!({"from": t.from.as_str(), "to": t.to.as_str(), "trigger": t.trigger.as_str()}))
                .collect::<Vec<_>>(),
        }),
        Representation::Order(order) => {
            json!({"kind": "order", "order": order.iter().map(|s| s.as_str()).collect::<Vec<_>>()})
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_plugin_api::{Pose, Vector3};

    const SHIFT_AND_TURN: Matrix4 = [
        0.0, -1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0, 3.0, 0.0, 0.0, 0.0, 1.0,
    ];

    #[test]
    fn points_vectors_and_poses_move_to_the_world() {
        let p = Point3::new(1.0, 0.0, 0.0);
        assert_eq!(transform_point(&SHIFT_AND_TURN, p), [1.0, 3.0, 3.0]);
        let extraction = Extraction::new()
            .with("a", Representation::Points(vec![p].into()))
            .with(
                "b",
                Representation::Vectors(
                    vec![Vector3 {
                        start: Point3::new(0.0, 0.0, 0.0),
                        end: p,
                    }]
                    .into(),
                ),
            )
            .with(
                "c",
                Representation::Pose(Pose {
                    matrix: trex_plugin_api::IDENTITY,
                }),
            );
        let world = WorldExtraction::from_camera(&extraction, &SHIFT_AND_TURN).to_json("T", 0.5);
        assert_eq!(world["objects"]["a"]["points"], json!([[1.0, 3.0, 3.0]]));
        assert_eq!(
            world["objects"]["b"]["vectors"][0]["start"],
            json!([1.0, 2.0, 3.0])
        );
        assert_eq!(world["objects"]["c"]["pose"], json!(rows(&SHIFT_AND_TURN)));
        assert_eq!(world["elapsed_s"], json!(0.5));
    }
}

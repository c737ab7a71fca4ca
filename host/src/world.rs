//! Representations in the world frame, and their JSON (ARCHITECTURE.md, "Representations JSON").
//!
//! Plugins answer in the camera frame; everything downstream of extraction is world.

use serde_json::{Map, Value, json};
use trex_geometry::{Isometry3, Matrix4, Point3};
use trex_plugin_api::{Extraction, Representation};

/// `world_from_camera` applied to a camera-frame point of a plugin's answer.
fn world_point(world_from_camera: &Matrix4<f64>, p: &trex_plugin_api::Point3) -> [f64; 3] {
    let w = world_from_camera.transform_point(&Point3::new(p.x, p.y, p.z));
    [w.x, w.y, w.z]
}

/// The rows of a 4×4 matrix, as the JSON formats write poses.
fn rows(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// One tool's result in the world frame, as `object → representation JSON`, in the order the
/// tool answered.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldExtraction {
    /// Each object's name and its representation as world-frame JSON (`{"kind": …, …}`, with
    /// the tool's `score` when it gave one).
    pub objects: Vec<(String, Value)>,
}

impl WorldExtraction {
    /// Moves `extraction` (camera frame) into the world frame with the camera pose
    /// `world_from_camera`.
    pub fn from_camera(extraction: &Extraction, world_from_camera: &Isometry3<f64>) -> Self {
        // As a matrix: a plugin's pose is rigid only within the ABI's tolerance, and is moved
        // to the world as the plugin gave it (reading the representations projects it).
        let world_from_camera = world_from_camera.to_homogeneous();
        let objects = extraction
            .objects
            .iter()
            .map(|o| {
                let mut value = to_world_json(&o.representation, &world_from_camera);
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

fn to_world_json(representation: &Representation, w: &Matrix4<f64>) -> Value {
    match representation {
        Representation::Points(points) => {
            let points: Vec<[f64; 3]> = points.iter().map(|p| world_point(w, p)).collect();
            json!({"kind": "points", "points": points})
        }
        Representation::Vectors(vectors) => {
            let vectors: Vec<Value> = vectors
                .iter()
                .map(|v| json!({"start": world_point(w, &v.start), "end": world_point(w, &v.end)}))
                .collect();
            json!({"kind": "vectors", "vectors": vectors})
        }
        Representation::Pose(pose) => {
            json!({"kind": "pose", "pose": rows(&(w * Matrix4::from_row_slice(&pose.matrix)))})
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
    use trex_geometry::nalgebra::Quaternion;
    use trex_geometry::{Translation3, UnitQuaternion};
    use trex_plugin_api::{Point3, Pose, Vector3};

    /// A shift by (1, 2, 3) and the turn that takes x to y, y to z and z to x: a quaternion
    /// of halves, whose matrix is exact.
    fn shift_and_turn() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 3.0),
            UnitQuaternion::new_unchecked(Quaternion::new(0.5, 0.5, 0.5, 0.5)),
        )
    }

    #[test]
    fn points_vectors_and_poses_move_to_the_world() {
        let p = Point3::new(1.0, 0.0, 0.0);
        let m = shift_and_turn().to_homogeneous();
        assert_eq!(world_point(&m, &p), [1.0, 3.0, 3.0]);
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
        let world = WorldExtraction::from_camera(&extraction, &shift_and_turn()).to_json("T", 0.5);
        assert_eq!(world["objects"]["a"]["points"], json!([[1.0, 3.0, 3.0]]));
        assert_eq!(
            world["objects"]["b"]["vectors"][0]["start"],
            json!([1.0, 2.0, 3.0])
        );
        assert_eq!(
            world["objects"]["c"]["pose"],
            json!([
                [0.0, 0.0, 1.0, 1.0],
                [1.0, 0.0, 0.0, 2.0],
                [0.0, 1.0, 0.0, 3.0],
                [0.0, 0.0, 0.0, 1.0]
            ])
        );
        assert_eq!(world["elapsed_s"], json!(0.5));
    }
}

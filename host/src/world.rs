//! Representations in the world frame, and their JSON (ARCHITECTURE.md, "Representations JSON").
//!
//! Plugins answer in the camera frame; everything downstream of extraction is world.

use serde_json::{Map, Value, json};
use trex_geometry::{Isometry3, Matrix4, Point3};
use trex_plugin_api::{Extraction, Representation, std_types::RString};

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
/// tool answered, and the objects it did not find.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldExtraction {
    /// Each object's name and its representation as world-frame JSON (`{"kind": …, …}`, with
    /// the tool's `score` when it gave one, and a points tool's point `names`).
    pub objects: Vec<(String, Value)>,
    /// Each object asked for and not found, and why.
    pub missing: Vec<(String, String)>,
}

impl WorldExtraction {
    /// Moves `extraction` (camera frame) into the world frame with the camera pose
    /// `world_from_camera`; `point_names` are the tool's ([`trex_plugin_api::Manifest::point_names`]).
    pub fn from_camera(
        extraction: &Extraction,
        point_names: &[RString],
        world_from_camera: &Isometry3<f64>,
    ) -> Self {
        // As a matrix: a plugin's pose is rigid only within the ABI's tolerance, and is moved
        // to the world as the plugin gave it (reading the representations projects it).
        let world_from_camera = world_from_camera.to_homogeneous();
        let objects = extraction
            .objects
            .iter()
            .map(|o| {
                let mut value = to_world_json(&o.representation, &world_from_camera);
                if let Value::Object(map) = &mut value {
                    if let Some(score) = o.score.into_option() {
                        map.insert("score".into(), json!(score));
                    }
                    if matches!(o.representation, Representation::Points(_))
                        && !point_names.is_empty()
                    {
                        let names: Vec<&str> = point_names.iter().map(RString::as_str).collect();
                        map.insert("names".into(), json!(names));
                    }
                }
                (o.object.to_string(), value)
            })
            .collect();
        let missing = extraction
            .missing
            .iter()
            .map(|m| (m.object.to_string(), m.reason.to_string()))
            .collect();
        WorldExtraction { objects, missing }
    }

    /// `{"tool": …, "elapsed_s": …, "objects": {…}}`, what `extract --json` prints, with
    /// `"missing": {object: reason}` when the tool did not find some of the objects.
    pub fn to_json(&self, tool: &str, elapsed_s: f64) -> Value {
        let objects: Map<String, Value> = self.objects.iter().cloned().collect();
        let mut result = json!({"tool": tool, "elapsed_s": elapsed_s, "objects": objects});
        if !self.missing.is_empty() {
            let missing: Map<String, Value> = self
                .missing
                .iter()
                .map(|(object, reason)| (object.clone(), json!(reason)))
                .collect();
            result["missing"] = Value::Object(missing);
        }
        result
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
        let world =
            WorldExtraction::from_camera(&extraction, &[], &shift_and_turn()).to_json("T", 0.5);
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
        assert!(world["objects"]["a"].get("names").is_none());
        assert!(world.get("missing").is_none());
    }

    #[test]
    fn named_points_keep_their_names_and_missing_objects_their_reasons() {
        let mut extraction = Extraction::new().with(
            "mug",
            Representation::Points(
                vec![Point3::new(0.0, 0.0, 1.0), Point3::new(0.1, 0.0, 1.0)].into(),
            ),
        );
        extraction.push_missing("plate", "no white pixels");
        let names = [RString::from("handle"), RString::from("rim")];
        let world = WorldExtraction::from_camera(&extraction, &names, &shift_and_turn());
        assert_eq!(
            world.missing,
            [("plate".to_string(), "no white pixels".to_string())]
        );
        let json = world.to_json("T", 0.5);
        assert_eq!(json["objects"]["mug"]["names"], json!(["handle", "rim"]));
        assert_eq!(json["missing"], json!({"plate": "no white pixels"}));
    }
}

const INPUTS: &[InputKind] = &[
    InputKind::RgbImage,
    InputKind::DepthImage,
    InputKind::ObjectList,
];
const OUTPUT: &str = "6d_poses of object : camera_from_object, a 4x4 rigid transform at the centroid of the object's visible surface with the camera's axes (no orientation is estimated yet)";
const SUMMARY: &str = "Dominant-channel colour mask from the object's colour word; the pose's origin is the mean of its back-projected points, its rotation the identity (replace with a model fit).";

fn output_format() -> serde_json::Value {
    serde_json::json!({"type": "float", "shape": [4, 4]})
}

fn represent(
    _request: &Request<'_>,
    segments: &[(&str, Segment)],
) -> Result<Extraction, PluginError> {
    let mut result = Extraction::new();
    for (object, segment) in segments {
        let c = centroid(object, segment)?;
        #[rustfmt::skip]
        let matrix = [
            1.0, 0.0, 0.0, c.x,
            0.0, 1.0, 0.0, c.y,
            0.0, 0.0, 1.0, c.z,
            0.0, 0.0, 0.0, 1.0,
        ];
        result = result.with(
            object,
            Representation::Pose(trex_plugin_api::Pose { matrix }),
        );
    }
    Ok(result)
}

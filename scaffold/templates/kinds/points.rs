const INPUTS: &[InputKind] = &[
    InputKind::RgbImage,
    InputKind::DepthImage,
    InputKind::ObjectList,
];
const OUTPUT: &str = "center_points : the centroid of each object's visible surface, camera frame";
const SUMMARY: &str = "Dominant-channel colour mask from the object's colour word, then the mean of its pixels' back-projected points.";

fn output_format() -> serde_json::Value {
    serde_json::json!([{"x": "float", "y": "float", "z": "float"}, "..."])
}

fn represent(
    _request: &Request<'_>,
    segments: &[(&str, Segment)],
) -> Result<Extraction, PluginError> {
    let mut result = Extraction::new();
    for (object, segment) in segments {
        let centre = centroid(object, segment)?;
        result = result.with(object, Representation::Points(vec![centre].into()));
    }
    Ok(result)
}

const INPUTS: &[InputKind] = &[
    InputKind::RgbImage,
    InputKind::DepthImage,
    InputKind::ObjectList,
];
const OUTPUT: &str = "extent_vectors : each object's longer image extent as one start→end vector between its two extreme surface points (left to right, or top to bottom), camera frame";
const SUMMARY: &str = "Dominant-channel colour mask from the object's colour word; the surface points at the two ends of its longer image extent.";

fn output_format() -> serde_json::Value {
    serde_json::json!([{
        "start_point": {"x": "float", "y": "float", "z": "float"},
        "end_point": {"x": "float", "y": "float", "z": "float"}
    }, "..."])
}

fn represent(
    _request: &Request<'_>,
    segments: &[(&str, Segment)],
) -> Result<Extraction, PluginError> {
    let mut result = Extraction::new();
    for (object, segment) in segments {
        let along_u = extent(segment, |(u, _)| u) >= extent(segment, |(_, v)| v);
        // Ties broken by the other image axis, so the same image gives the same vector.
        let key = |&((u, v), _): &((u32, u32), Point3)| if along_u { (u, v) } else { (v, u) };
        let ends = segment
            .surface
            .iter()
            .min_by_key(|s| key(s))
            .zip(segment.surface.iter().max_by_key(|s| key(s)));
        let Some(((_, start), (_, end))) = ends.filter(|(a, b)| a.1 != b.1) else {
            return Err(PluginError::not_found(
                object,
                "fewer than two surface points with depth",
            ));
        };
        let vector = trex_plugin_api::Vector3 {
            start: *start,
            end: *end,
        };
        result = result.with(object, Representation::Vectors(vec![vector].into()));
    }
    Ok(result)
}

/// How many pixels the object spans along one image axis.
fn extent(segment: &Segment, axis: impl Fn((u32, u32)) -> u32) -> u32 {
    let values = segment.pixels.iter().map(|p| axis(*p));
    values.clone().max().unwrap_or(0) - values.min().unwrap_or(0)
}

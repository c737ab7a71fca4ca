const INPUTS: &[InputKind] = &[
    InputKind::RgbImage,
    InputKind::DepthImage,
    InputKind::ObjectList,
];
const OUTPUT: &str = "task_relevant_topo_order : the object ids from nearest the camera to farthest (by their surface centroids), the same list for each object in object_list";
const SUMMARY: &str = "Dominant-channel colour mask from each object's colour word; the objects sorted by the distance of their surface centroids to the camera.";

fn output_format() -> serde_json::Value {
    serde_json::json!({"type": "array", "shape": ["object_id_1", "object_id_2", "..."]})
}

fn represent(
    _request: &Request<'_>,
    segments: &[(&str, Segment)],
) -> Result<Extraction, PluginError> {
    let mut by_distance = Vec::new();
    for (object, segment) in segments {
        let c = centroid(object, segment)?;
        by_distance.push(((c.x * c.x + c.y * c.y + c.z * c.z).sqrt(), *object));
    }
    // Ties by name, so the same frame always gives the same order.
    by_distance.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(b.1)));
    let order: Vec<trex_plugin_api::std_types::RString> =
        by_distance.iter().map(|(_, o)| (*o).into()).collect();
    let mut result = Extraction::new();
    for (object, _) in segments {
        result = result.with(object, Representation::Order(order.clone().into()));
    }
    Ok(result)
}

const INPUTS: &[InputKind] = &[
    InputKind::RgbImage,
    InputKind::DepthImage,
    InputKind::ObjectList,
];
const OUTPUT: &str = "task_relevant_state_machine : each object's states (near, far: its distance from the camera against a fixed threshold) and transitions, with the state it is in now";
const SUMMARY: &str = "Dominant-channel colour mask from the object's colour word; the state from the distance of its surface centroid to the camera.";

/// Closer to the camera than this and the object is `near`.
const NEAR_M: f64 = 0.8;

fn output_format() -> serde_json::Value {
    serde_json::json!({
        "type": "dict",
        "shape": {
            "object_id": ["state1", "state2", "..."],
            "transitions": [{"from": "state", "to": "state", "trigger": "string"}, "..."]
        }
    })
}

fn represent(
    _request: &Request<'_>,
    segments: &[(&str, Segment)],
) -> Result<Extraction, PluginError> {
    use trex_plugin_api::{StateMachine, Transition};
    let mut result = Extraction::new();
    for (object, segment) in segments {
        let c = centroid(object, segment)?;
        let distance = (c.x * c.x + c.y * c.y + c.z * c.z).sqrt();
        let current = if distance < NEAR_M { "near" } else { "far" };
        let transition = |from: &str, to: &str, trigger: &str| Transition {
            from: from.into(),
            to: to.into(),
            trigger: trigger.into(),
        };
        let machine = StateMachine {
            states: vec!["near".into(), "far".into()].into(),
            current: current.into(),
            transitions: vec![
                transition("near", "far", "move it away from the camera"),
                transition("far", "near", "bring it towards the camera"),
            ]
            .into(),
        };
        result = result.with(object, Representation::StateMachine(machine));
    }
    Ok(result)
}

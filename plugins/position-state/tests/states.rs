//! States of rendered scenes: a drawer shut and pulled out, measured from a fixed point and
//! from the cabinet itself; blocks on the table and stacked, with the shipped registry config.

use serde_json::{Value, json};
use trex_conformance::fixtures::{BoxObject, Frame, Scene, with_depth_noise};
use trex_conformance::registry_file_config;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{ErrorKind, Host, OfflineServices, Plugin, PluginError, Representation};
use trex_position_state::PositionState;

const GREEN: [u8; 3] = [40, 140, 60];
const ORANGE: [u8; 3] = [240, 140, 20];

/// A cabinet whose front faces the fixture camera (+x), with its drawer's orange handle
/// `out` metres in front of the front face; everything shifted by `dx` along x.
fn cabinet(out: f64, dx: f64) -> Scene {
    Scene::on_table(vec![
        BoxObject::new(
            "green cabinet",
            [0.40 + dx, 0.0, 0.10],
            [0.20, 0.26, 0.20],
            0.0,
            GREEN,
        ),
        BoxObject::new(
            "orange drawer",
            [0.51 + out + dx, 0.0, 0.15],
            [0.015, 0.12, 0.015],
            0.0,
            ORANGE,
        ),
    ])
}

fn drawer_config(reference: Value) -> Value {
    json!({"objects": {"orange drawer": {
        "states": ["closed", "open"],
        "transitions": [{"from": "closed", "to": "open", "trigger": "pull the handle"},
                        {"from": "open", "to": "closed", "trigger": "push it in"}],
        "reference": reference,
        "axis": [1.0, 0.0, 0.0],
        "thresholds": [0.08]
    }}})
}

/// The state machine the tool answers for each of `objects`.
fn machines(
    config: &Value,
    frame: &Frame,
    objects: &[&str],
) -> Result<Vec<trex_plugin_api::StateMachine>, PluginError> {
    let tool = PositionState::open(config).expect("the config opens");
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let services = OfflineServices;
    let handle = services.handle();
    let result =
        trex_conformance::all_found(tool.extract(&frame.request(&names, ""), &Host::new(&handle)))?;
    Ok(objects
        .iter()
        .map(|object| match result.get(object) {
            Some(Representation::StateMachine(m)) => m.clone(),
            other => panic!("{object}: expected a state machine, got {other:?}"),
        })
        .collect())
}

fn state(config: &Value, frame: &Frame, object: &str) -> String {
    match machines(config, frame, &[object]) {
        Ok(m) => m[0].current.to_string(),
        Err(e) => panic!("{object}: {e}"),
    }
}

#[test]
fn a_drawer_is_closed_or_open_by_how_far_its_handle_stands_out() {
    // The cabinet's front face is at x = 0.50: the handle is 1.75 cm out when shut, 16.75 cm
    // when pulled out 15 cm.
    let config = drawer_config(json!([0.50, 0.0, 0.0]));
    let closed = machines(&config, &cabinet(0.0, 0.0).render(), &["orange drawer"]).unwrap();
    assert_eq!(closed[0].current.as_str(), "closed");
    let states: Vec<&str> = closed[0].states.iter().map(|s| s.as_str()).collect();
    assert_eq!(states, ["closed", "open"]);
    assert_eq!(closed[0].transitions.len(), 2);
    assert_eq!(closed[0].transitions[0].trigger.as_str(), "pull the handle");
    assert_eq!(
        state(&config, &cabinet(0.15, 0.0).render(), "orange drawer"),
        "open"
    );
    // Half way is past the 8 cm threshold.
    assert_eq!(
        state(&config, &cabinet(0.09, 0.0).render(), "orange drawer"),
        "open"
    );
    assert_eq!(
        state(&config, &cabinet(0.04, 0.0).render(), "orange drawer"),
        "closed"
    );
}

#[test]
fn measured_from_the_cabinet_the_state_follows_the_cabinet_wherever_it_stands() {
    // The cabinet's visible surface (top and front) has its centroid a few cm behind its
    // front: thresholds from it, calibrated on the cabinet where it stands first.
    let from_cabinet = drawer_config(json!("green cabinet"));
    let fixed_point = drawer_config(json!([0.50, 0.0, 0.0]));
    let thresholds = |config: &mut Value, t: f64| {
        config["objects"]["orange drawer"]["thresholds"] = json!([t]);
    };
    let mut from_cabinet = from_cabinet;
    // The handle is ~0.11 m in front of the cabinet's surface centroid when shut: split
    // shut from pulled out (0.26 m) at 0.18 m.
    thresholds(&mut from_cabinet, 0.18);
    for dx in [0.0, 0.12] {
        assert_eq!(
            state(&from_cabinet, &cabinet(0.0, dx).render(), "orange drawer"),
            "closed",
            "shifted {dx}"
        );
        assert_eq!(
            state(&from_cabinet, &cabinet(0.15, dx).render(), "orange drawer"),
            "open",
            "shifted {dx}"
        );
    }
    // A fixed point does not move with the cabinet: shut but 12 cm nearer, it reads open.
    assert_eq!(
        state(&fixed_point, &cabinet(0.0, 0.12).render(), "orange drawer"),
        "open"
    );
    // And with sensor noise the reading holds.
    for seed in 1..=3 {
        let noisy = with_depth_noise(cabinet(0.0, 0.0).render(), 0.002, seed);
        assert_eq!(state(&from_cabinet, &noisy, "orange drawer"), "closed");
        let noisy = with_depth_noise(cabinet(0.15, 0.0).render(), 0.002, seed);
        assert_eq!(state(&from_cabinet, &noisy, "orange drawer"), "open");
    }
}

#[test]
fn with_the_shipped_config_a_stacked_block_is_above_the_table() {
    let config = registry_file_config(include_str!("../../../registry.d/position-state.toml"))
        .expect("the shipped registry file");
    let cube = |name: &str, center: [f64; 3], color: [u8; 3]| {
        BoxObject::new(name, center, [0.05, 0.05, 0.05], 0.3, color)
    };
    let apart = Scene::on_table(vec![
        cube("red block", [0.45, -0.1, 0.025], [200, 30, 30]),
        cube("green block", [0.52, 0.08, 0.025], [30, 170, 60]),
    ]);
    let stacked = Scene::on_table(vec![
        cube("red block", [0.52, 0.08, 0.075], [200, 30, 30]),
        cube("green block", [0.52, 0.08, 0.025], [30, 170, 60]),
    ]);
    let current = |scene: &Scene| -> Vec<String> {
        machines(&config, &scene.render(), &["red block", "green block"])
            .unwrap()
            .iter()
            .map(|m| m.current.to_string())
            .collect()
    };
    assert_eq!(current(&apart), ["on the table", "on the table"]);
    assert_eq!(current(&stacked), ["above the table", "on the table"]);
}

#[test]
fn unconfigured_unseen_and_unseen_reference_objects_are_refused() {
    let config = drawer_config(json!("green cabinet"));
    let frame = cabinet(0.0, 0.0).render();
    let err = machines(&config, &frame, &["orange drawer", "blue mug"]).unwrap_err();
    assert_eq!(err.kind, ErrorKind::BadInput, "{err}");
    assert_eq!(err.object(), Some("blue mug"));
    assert!(
        err.message.contains("no configured states") && err.message.contains("orange drawer"),
        "{err}"
    );
    // Configured but not in the frame.
    let empty = Scene::on_table(vec![]).render();
    let err = machines(&config, &empty, &["orange drawer"]).unwrap_err();
    assert_eq!(err.kind, ErrorKind::NotFound, "{err}");
    assert_eq!(err.object(), Some("orange drawer"));
    // Seen, but its reference is not.
    let handle_only = Scene::on_table(vec![BoxObject::new(
        "orange drawer",
        [0.51, 0.0, 0.15],
        [0.015, 0.12, 0.015],
        0.0,
        ORANGE,
    )])
    .render();
    let err = machines(&config, &handle_only, &["orange drawer"]).unwrap_err();
    assert_eq!(err.kind, ErrorKind::NotFound, "{err}");
    assert!(
        err.message.contains("reference object 'green cabinet'"),
        "{err}"
    );
}

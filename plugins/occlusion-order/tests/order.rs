//! Orders of rendered piles: a stack is taken from the top, an object partly hidden behind a
//! nearer one comes after it even when it is taller, and free objects go highest first.

use trex_conformance::fixtures::{BoxObject, Frame, Scene, with_depth_noise};
use trex_occlusion_order::OcclusionOrder;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{ErrorKind, OfflineServices, Plugin, PluginError, Representation};

const RED: [u8; 3] = [200, 30, 30];
const GREEN: [u8; 3] = [30, 170, 60];
const BLUE: [u8; 3] = [40, 60, 200];
const YELLOW: [u8; 3] = [220, 190, 30];

fn cube(name: &str, center: [f64; 3], yaw: f64, color: [u8; 3]) -> BoxObject {
    BoxObject::new(name, center, [0.05, 0.05, 0.05], yaw, color)
}

/// The order the tool answers for `objects` on `scene`, after checking that every object
/// carries the same one.
fn order(scene: &Scene, objects: &[&str]) -> Result<Vec<String>, PluginError> {
    order_on(&scene.render(), objects)
}

fn order_on(frame: &Frame, objects: &[&str]) -> Result<Vec<String>, PluginError> {
    order_with(serde_json::json!({}), frame, objects)
}

fn order_with(
    config: serde_json::Value,
    frame: &Frame,
    objects: &[&str],
) -> Result<Vec<String>, PluginError> {
    let tool = OcclusionOrder::open(&config).expect("the config opens");
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let services = OfflineServices;
    let handle = services.handle();
    let result = trex_conformance::all_found(tool.extract(
        &frame.request(&names, ""),
        &trex_plugin_api::Host::new(&handle),
    ))?;
    let mut orders = Vec::new();
    for object in objects {
        match result.get(object) {
            Some(Representation::Order(order)) => {
                orders.push(order.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            }
            other => panic!("{object}: expected an order, got {other:?}"),
        }
    }
    assert!(orders.windows(2).all(|w| w[0] == w[1]), "{orders:?}");
    Ok(orders.remove(0))
}

#[test]
fn a_stack_is_taken_from_the_top() {
    let scene = Scene::on_table(vec![
        cube("green block", [0.50, 0.0, 0.025], 0.0, GREEN),
        cube("red block", [0.505, 0.005, 0.075], 0.3, RED),
    ]);
    let expected = ["red block", "green block"];
    assert_eq!(
        order(&scene, &["green block", "red block"]).unwrap(),
        expected
    );
    assert_eq!(
        order(&scene, &["red block", "green block"]).unwrap(),
        expected
    );
}

#[test]
fn a_three_block_tower_and_a_block_beside_it() {
    let scene = Scene::on_table(vec![
        cube("blue block", [0.50, 0.0, 0.025], 0.2, BLUE),
        cube("green block", [0.50, 0.0, 0.075], -0.3, GREEN),
        cube("red block", [0.50, 0.0, 0.125], 0.5, RED),
        // On the table, further from the camera than the tower's base: after it on the tie.
        cube("yellow block", [0.40, 0.20, 0.025], 0.0, YELLOW),
    ]);
    assert_eq!(
        order(
            &scene,
            &["yellow block", "blue block", "red block", "green block"]
        )
        .unwrap(),
        ["red block", "green block", "blue block", "yellow block"]
    );
}

#[test]
fn an_object_partly_hidden_behind_a_nearer_one_comes_after_it_though_taller() {
    // The camera looks along -x from x = 0.95: the blue block, 2 cm in front of the tall
    // yellow box, hides the bottom of its front face.
    let tall = BoxObject::new(
        "yellow box",
        [0.52, 0.0, 0.07],
        [0.05, 0.05, 0.14],
        0.0,
        YELLOW,
    );
    let front = cube("blue block", [0.59, 0.0, 0.025], 0.0, BLUE);
    let hidden = Scene::on_table(vec![tall.clone(), front.clone()]);
    assert_eq!(
        order(&hidden, &["yellow box", "blue block"]).unwrap(),
        ["blue block", "yellow box"]
    );
    // It is the hiding that puts the blue block first: demand more boundary than there is,
    // and the height decides.
    assert_eq!(
        order_with(
            serde_json::json!({"min_boundary_px": 10000}),
            &hidden.render(),
            &["yellow box", "blue block"]
        )
        .unwrap(),
        ["yellow box", "blue block"]
    );
    // Moved aside, nothing hides anything: the taller goes first.
    let apart = Scene::on_table(vec![
        tall,
        BoxObject {
            center: trex_conformance::fixtures::Point3::new(0.59, 0.25, 0.025),
            ..front
        },
    ]);
    assert_eq!(
        order(&apart, &["blue block", "yellow box"]).unwrap(),
        ["yellow box", "blue block"]
    );
}

#[test]
fn an_object_that_is_not_seen_is_not_found_and_a_name_without_colour_is_bad_input() {
    let scene = Scene::on_table(vec![cube("red block", [0.5, 0.0, 0.025], 0.0, RED)]);
    let err = order(&scene, &["red block", "blue block"]).unwrap_err();
    assert_eq!(err.kind, ErrorKind::NotFound, "{err}");
    assert_eq!(err.object(), Some("blue block"));
    let err = order(&scene, &["red block", "mug"]).unwrap_err();
    assert_eq!(err.kind, ErrorKind::BadInput, "{err}");
    assert!(
        err.message.contains("cannot tell what 'mug' looks like"),
        "{err}"
    );
}

#[test]
fn the_orders_hold_with_sensor_depth_noise() {
    // About a D435i's noise at arm's length (2 mm), on the hiding and the stacking scenes.
    let hidden = Scene::on_table(vec![
        BoxObject::new(
            "yellow box",
            [0.52, 0.0, 0.07],
            [0.05, 0.05, 0.14],
            0.0,
            YELLOW,
        ),
        cube("blue block", [0.59, 0.0, 0.025], 0.0, BLUE),
    ]);
    let tower = Scene::on_table(vec![
        cube("blue block", [0.50, 0.0, 0.025], 0.2, BLUE),
        cube("green block", [0.50, 0.0, 0.075], -0.3, GREEN),
        cube("red block", [0.50, 0.0, 0.125], 0.5, RED),
    ]);
    for seed in 1..=3 {
        let frame = with_depth_noise(hidden.render(), 0.002, seed);
        assert_eq!(
            order_on(&frame, &["yellow box", "blue block"]).unwrap(),
            ["blue block", "yellow box"],
            "seed {seed}"
        );
        let frame = with_depth_noise(tower.render(), 0.002, seed);
        assert_eq!(
            order_on(&frame, &["blue block", "green block", "red block"]).unwrap(),
            ["red block", "green block", "blue block"],
            "seed {seed}"
        );
    }
}

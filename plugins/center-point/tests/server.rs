//! The server backend against a fake detector server on 127.0.0.1.

use base64::Engine as _;
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::thread::JoinHandle;
use trex_center_point::CenterPoint;
use trex_conformance::fixtures::{Frame, Scene};
use trex_conformance::not_found_reason;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, OfflineServices, Plugin, PluginError, Representation,
};

/// Answers one HTTP request with `status` and `body`; the handle yields the request body.
fn serve_once(status: u16, body: String) -> (String, JoinHandle<Value>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind a local port");
    let url = format!(
        "http://{}/grounding_dino/infer",
        listener.local_addr().expect("address")
    );
    let server = std::thread::spawn(move || {
        let (stream, _) = listener.accept().expect("a client");
        let mut reader = BufReader::new(stream);
        let mut length = 0usize;
        loop {
            let mut line = String::new();
            reader.read_line(&mut line).expect("a header line");
            if line.trim().is_empty() {
                break;
            }
            if let Some(v) = line.to_ascii_lowercase().strip_prefix("content-length:") {
                length = v.trim().parse().expect("a length");
            }
        }
        let mut sent = vec![0; length];
        reader.read_exact(&mut sent).expect("the request body");
        let reply = format!(
            "HTTP/1.1 {status} Canned\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
            body.len()
        );
        reader.get_mut().write_all(reply.as_bytes()).expect("reply");
        serde_json::from_slice(&sent).expect("the request body is JSON")
    });
    (url, server)
}

fn server_tool(url: &str) -> CenterPoint {
    CenterPoint::open(
        &json!({"backend": "server", "url": url, "box_threshold": 0.3, "timeout_s": 5}),
    )
    .expect("the server config opens")
}

fn run(tool: &CenterPoint, frame: &Frame, objects: &[&str]) -> Result<Extraction, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, "");
    let services = OfflineServices;
    let handle = services.handle();
    tool.extract(&request, &Host::new(&handle))
}

/// A prediction boxing the named block's top face, as a detector would report it.
fn prediction(scene: &Scene, name: &str, class: &str, confidence: f64) -> Value {
    let (x, y) = scene
        .camera
        .project(&scene.truth_top_center(name).expect("a block"))
        .expect("in view");
    json!({"x": x, "y": y, "width": 40, "height": 36, "class": class, "confidence": confidence})
}

#[test]
fn boxes_are_back_projected_and_the_request_carries_image_and_prompts() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let canned = json!({"predictions": [
        prediction(&scene, "red block", "red block", 0.9),
        prediction(&scene, "red block", "red block", 0.4),
        prediction(&scene, "green block", "green block", 0.7),
    ]});
    let (url, server) = serve_once(200, canned.to_string());
    let result =
        run(&server_tool(&url), &frame, &["red block", "green block"]).expect("both boxed");

    let sent = server.join().expect("the fake server");
    assert_eq!(sent["text"], json!(["red block", "green block"]));
    assert_eq!(sent["box_threshold"], json!(0.3));
    assert_eq!(sent["image"]["type"], "base64");
    let png = base64::engine::general_purpose::STANDARD
        .decode(sent["image"]["value"].as_str().expect("a base64 string"))
        .expect("valid base64");
    assert!(png.starts_with(b"\x89PNG"), "the image is a PNG");
    let image =
        image::load_from_memory_with_format(&png, image::ImageFormat::Png).expect("decodes");
    assert_eq!(
        image.to_rgb8().as_raw(),
        &frame.rgb,
        "the frame's RGB, losslessly"
    );

    for block in ["red block", "green block"] {
        let Some(Representation::Points(points)) = result.get(block) else {
            panic!("{block}: no points");
        };
        let p = points[0];
        let world = frame.world_from_camera * trex_geometry::Point3::new(p.x, p.y, p.z);
        let truth = scene.truth_top_center(block).expect("a block");
        let err = (0..3)
            .map(|i| (world[i] - truth[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        println!("server: {block} error {:.1} mm", 1e3 * err);
        assert!(
            err < 0.01,
            "{block}: {err} m from the top-face centre its box was centred on"
        );
    }
    let score = result
        .objects
        .iter()
        .find(|o| o.object == "red block")
        .map(|o| o.score);
    assert_eq!(score, Some(Some(0.9).into()), "the best box's confidence");
}

#[test]
fn an_object_without_a_box_above_threshold_is_missing_and_the_others_answered() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let canned = json!({"predictions": [
        prediction(&scene, "red block", "red block", 0.9),
        prediction(&scene, "blue block", "mug", 0.1),
    ]});
    let (url, server) = serve_once(200, canned.to_string());
    let answer = run(&server_tool(&url), &frame, &["red block", "mug"]);
    server.join().expect("the fake server");
    let why = not_found_reason(&answer, "mug");
    assert!(
        why.contains("returned no box for it at box_threshold 0.3"),
        "{why}"
    );
    assert!(answer.expect("partial").get("red block").is_some());
}

#[test]
fn a_server_error_is_internal_and_names_the_url() {
    let frame = Scene::blocks().render();
    let (url, server) = serve_once(500, r#"{"message": "model not loaded"}"#.to_string());
    let e = run(&server_tool(&url), &frame, &["red block"]).expect_err("HTTP 500");
    server.join().expect("the fake server");
    assert_eq!(e.kind, ErrorKind::Internal, "{e}");
    assert!(e.message.contains(&url) && e.message.contains("500"), "{e}");
    assert!(e.message.contains("model not loaded"), "{e}");
}

#[test]
fn a_refused_connection_is_internal_and_names_the_url() {
    // Bind, note the port, drop: nothing listens there afterwards.
    let port = TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("address")
        .port();
    let url = format!("http://127.0.0.1:{port}/grounding_dino/infer");
    let frame = Scene::blocks().render();
    let e = run(&server_tool(&url), &frame, &["red block"]).expect_err("nothing listens");
    assert_eq!(e.kind, ErrorKind::Internal, "{e}");
    assert!(
        e.message.contains(&url) && e.message.contains("refused"),
        "{e}"
    );
}

#[test]
fn bad_json_is_internal_and_names_the_url() {
    let frame = Scene::blocks().render();
    let (url, server) = serve_once(200, "<html>not json</html>".to_string());
    let e = run(&server_tool(&url), &frame, &["red block"]).expect_err("not JSON");
    server.join().expect("the fake server");
    assert_eq!(e.kind, ErrorKind::Internal, "{e}");
    assert!(
        e.message.contains(&url) && e.message.contains("not the expected JSON"),
        "{e}"
    );
}

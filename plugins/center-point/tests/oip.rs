//! The server backend speaking the Open Inference Protocol (`protocol = "oip"`): against a fake
//! OIP server on 127.0.0.1, over plain http and over https with a lab CA, and — when
//! `TREX_MLSERVER` names an `mlserver` executable (`.ci/run` installs Seldon MLServer from PyPI
//! into a venv) — against a real MLServer serving the colour-detector runtime in
//! `plugins/vision/tests/oip/`.

use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::sync::Arc;
use std::thread::JoinHandle;

mod support;
use support::mlserver;
use trex_center_point::CenterPoint;
use trex_conformance::fixtures::{Frame, Scene};
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, OfflineServices, Plugin, PluginError, Representation,
};

/// One request the fake server read.
#[derive(Debug)]
struct Seen {
    method: String,
    path: String,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Seen {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).expect("the request body is JSON")
    }
}

/// Answers one connection per reply, in order (the client is told to close each), over TLS
/// when `tls` is given; the handle yields what was asked. A connection that fails its TLS
/// handshake counts as a reply given.
fn serve(
    replies: Vec<(u16, String)>,
    tls: Option<Arc<rustls::ServerConfig>>,
) -> (String, JoinHandle<Vec<Seen>>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind a local port");
    let port = listener.local_addr().expect("address").port();
    let url = match tls {
        Some(_) => format!("https://localhost:{port}"),
        None => format!("http://127.0.0.1:{port}"),
    };
    let server = std::thread::spawn(move || {
        let mut seen = Vec::new();
        for (status, body) in replies {
            let (stream, _) = listener.accept().expect("a client");
            let answered = match &tls {
                None => answer(stream, status, &body),
                Some(config) => {
                    let connection =
                        rustls::ServerConnection::new(config.clone()).expect("a TLS session");
                    answer(rustls::StreamOwned::new(connection, stream), status, &body)
                }
            };
            seen.extend(answered);
        }
        seen
    });
    (url, server)
}

fn answer(stream: impl Read + Write, status: u16, body: &str) -> Option<Seen> {
    let mut reader = BufReader::new(stream);
    let mut request_line = String::new();
    reader.read_line(&mut request_line).ok()?;
    let mut parts = request_line.split_whitespace();
    let (method, path) = (parts.next()?.to_string(), parts.next()?.to_string());
    let mut headers = Vec::new();
    loop {
        let mut line = String::new();
        reader.read_line(&mut line).ok()?;
        let Some((name, value)) = line.trim_end().split_once(':') else {
            break;
        };
        headers.push((name.trim().to_string(), value.trim().to_string()));
    }
    let length = headers
        .iter()
        .find(|(n, _)| n.eq_ignore_ascii_case("content-length"))
        .map_or(0, |(_, v)| v.parse().expect("a length"));
    let mut sent = vec![0; length];
    reader.read_exact(&mut sent).ok()?;
    let reply = format!(
        "HTTP/1.1 {status} Canned\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
        body.len()
    );
    let stream = reader.get_mut();
    stream.write_all(reply.as_bytes()).ok()?;
    stream.flush().ok()?;
    Some(Seen {
        method,
        path,
        headers,
        body: sent,
    })
}

const METADATA: &str = r#"{"name": "detector", "versions": ["3"], "platform": "",
    "inputs": [{"name": "image", "datatype": "UINT8", "shape": [-1, -1, 3]},
               {"name": "prompts", "datatype": "BYTES", "shape": [-1]}],
    "outputs": [{"name": "boxes", "datatype": "FP32", "shape": [-1, 4]}]}"#;

/// An OIP answer boxing each named block's top face (40×36 px around its centre), as a
/// detector would, with integer labels indexing the prompts.
fn boxes(scene: &Scene, found: &[(&str, usize, f64)]) -> String {
    let mut corners = Vec::new();
    for (name, _, _) in found {
        let (x, y) = scene
            .camera
            .project(&scene.truth_top_center(name).expect("a block"))
            .expect("in view");
        corners.extend([x - 20.0, y - 18.0, x + 20.0, y + 18.0]);
    }
    json!({"model_name": "detector", "outputs": [
        {"name": "boxes", "datatype": "FP32", "shape": [found.len(), 4], "data": corners},
        {"name": "scores", "datatype": "FP32", "shape": [found.len()],
         "data": found.iter().map(|f| f.2).collect::<Vec<_>>()},
        {"name": "labels", "datatype": "INT64", "shape": [found.len()],
         "data": found.iter().map(|f| f.1).collect::<Vec<_>>()},
    ]})
    .to_string()
}

fn oip_tool(url: &str, extra: Value) -> Result<CenterPoint, PluginError> {
    let mut config = json!({"backend": "server", "protocol": "oip", "url": url,
                            "model": "detector", "box_threshold": 0.3, "timeout_s": 5});
    for (key, value) in extra.as_object().expect("a table") {
        config[key] = value.clone();
    }
    CenterPoint::open(&config)
}

fn run(tool: &CenterPoint, frame: &Frame, objects: &[&str]) -> Result<Extraction, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, "");
    let services = OfflineServices;
    let handle = services.handle();
    tool.extract(&request, &Host::new(&handle))
}

/// How far each block's answer is from its top face's centre, metres.
fn errors(scene: &Scene, frame: &Frame, result: &Extraction, blocks: &[&str]) -> Vec<f64> {
    blocks
        .iter()
        .map(|block| {
            let Some(Representation::Points(points)) = result.get(block) else {
                panic!("{block}: no points");
            };
            let p = points[0];
            let world = frame.world_from_camera * trex_geometry::Point3::new(p.x, p.y, p.z);
            let truth = scene.truth_top_center(block).expect("a block");
            (world - truth).norm()
        })
        .collect()
}

#[test]
fn typed_tensors_go_out_and_boxes_come_back_as_points() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let infer = boxes(&scene, &[("red block", 0, 0.9), ("green block", 1, 0.7)]);
    let (url, server) = serve(vec![(200, METADATA.into()), (200, infer)], None);
    // cargo sets CARGO_PKG_NAME for a test run: a token from the environment, as in a lab.
    let tool = oip_tool(
        &url,
        json!({"model_version": "3", "headers": {"X-Lab-Cell": "cell-2"},
               "token_env": "CARGO_PKG_NAME"}),
    )
    .expect("opens");
    let result = run(&tool, &frame, &["red block", "green block"]).expect("both boxed");

    let seen = server.join().expect("the fake server");
    let paths: Vec<(&str, &str)> = seen
        .iter()
        .map(|s| (s.method.as_str(), s.path.as_str()))
        .collect();
    assert_eq!(
        paths,
        [
            ("GET", "/v2/models/detector/versions/3"),
            ("POST", "/v2/models/detector/versions/3/infer"),
        ]
    );
    for request in &seen {
        assert_eq!(request.header("x-lab-cell"), Some("cell-2"));
        assert_eq!(
            request.header("authorization"),
            Some("Bearer trex-center-point")
        );
    }
    let sent = seen[1].json();
    let image = &sent["inputs"][0];
    assert_eq!(
        (&image["name"], &image["datatype"]),
        (&json!("image"), &json!("UINT8"))
    );
    assert_eq!(image["shape"], json!([frame.height, frame.width, 3]));
    let pixels: Vec<u8> = image["data"]
        .as_array()
        .expect("data")
        .iter()
        .map(|v| v.as_u64().expect("a byte") as u8)
        .collect();
    assert_eq!(pixels, frame.rgb, "the frame's RGB, row-major");
    assert_eq!(
        sent["inputs"][1],
        json!({"name": "prompts", "datatype": "BYTES", "shape": [2],
               "data": ["red block", "green block"]})
    );
    assert_eq!(sent["parameters"]["box_threshold"], json!(0.3));

    for (block, err) in ["red block", "green block"].iter().zip(errors(
        &scene,
        &frame,
        &result,
        &["red block", "green block"],
    )) {
        assert!(
            err < 0.01,
            "{block}: {err} m from the centre its box was on"
        );
    }
}

#[test]
fn a_busy_server_is_retried_and_a_refusal_is_not() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let infer = boxes(&scene, &[("red block", 0, 0.9)]);
    let busy = r#"{"error": "model is loading"}"#.to_string();
    let (url, server) = serve(
        vec![(503, busy), (200, METADATA.into()), (200, infer)],
        None,
    );
    let tool = oip_tool(&url, json!({"retries": 2})).expect("opens");
    run(&tool, &frame, &["red block"]).expect("answered on the second attempt");
    assert_eq!(server.join().expect("the fake server").len(), 3);

    let denied = r#"{"error": "invalid token"}"#.to_string();
    let (url, server) = serve(vec![(401, denied)], None);
    let tool = oip_tool(&url, json!({"retries": 2})).expect("opens");
    let e = run(&tool, &frame, &["red block"]).expect_err("unauthorised");
    assert_eq!(
        server.join().expect("the fake server").len(),
        1,
        "not retried"
    );
    assert_eq!(e.kind, ErrorKind::Internal, "{e}");
    assert!(
        e.message.contains("answered HTTP 401") && e.message.contains("invalid token"),
        "{e}"
    );
}

#[test]
fn a_redirect_is_reported_not_followed() {
    let frame = Scene::blocks().render();
    let (url, server) = serve(vec![(302, "{}".into())], None);
    let tool = oip_tool(&url, json!({"headers": {"X-Api-Key": "secret"}})).expect("opens");
    let e = run(&tool, &frame, &["red block"]).expect_err("a redirect");
    assert_eq!(server.join().expect("the fake server").len(), 1);
    assert!(e.message.contains("answered HTTP 302"), "{e}");
    assert!(!e.message.contains("secret"), "{e}");
}

#[test]
fn a_model_that_does_not_take_the_contracts_tensors_is_named_once() {
    let frame = Scene::blocks().render();
    let metadata = r#"{"name": "resnet", "inputs": [{"name": "input_1", "datatype": "FP32"}]}"#;
    let (url, server) = serve(vec![(200, metadata.into())], None);
    let tool = oip_tool(&url, json!({})).expect("opens");
    let e = run(&tool, &frame, &["red block"]).expect_err("wrong model");
    // The verdict is kept: the second call fails the same way without asking the server (which
    // answers one connection only, so a second request would fail as unreachable).
    let again = run(&tool, &frame, &["red block"]).expect_err("still the wrong model");
    assert_eq!(again.message, e.message);
    assert_eq!(server.join().expect("the fake server").len(), 1);
    assert_eq!(e.kind, ErrorKind::Internal, "{e}");
    assert!(
        e.message.contains("does not take trex's detector inputs")
            && e.message.contains("input_1 (FP32)"),
        "{e}"
    );
}

/// A self-signed certificate for `localhost`, and the server config presenting it.
fn lab_ca() -> (String, Arc<rustls::ServerConfig>) {
    let issued =
        rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).expect("a certificate");
    let key = rustls::pki_types::PrivateKeyDer::Pkcs8(issued.signing_key.serialize_der().into());
    #[allow(deprecated)] // ring, as the client: see trex_vision::http
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .expect("TLS versions")
        .with_no_client_auth()
        .with_single_cert(vec![issued.cert.der().clone()], key)
        .expect("a server config");
    (issued.cert.pem(), Arc::new(config))
}

#[test]
fn https_with_the_labs_ca_file_and_not_without_it() {
    let scene = Scene::blocks();
    let frame = scene.render();
    let (pem, tls) = lab_ca();
    let dir = tempfile::tempdir().expect("a temp dir");
    let ca = dir.path().join("lab-ca.pem");
    std::fs::write(&ca, pem).expect("write the CA");

    let infer = boxes(&scene, &[("red block", 0, 0.9)]);
    let (url, server) = serve(
        vec![(200, METADATA.into()), (200, infer)],
        Some(tls.clone()),
    );
    let tool = oip_tool(&url, json!({"ca_file": ca})).expect("opens");
    let result = run(&tool, &frame, &["red block"]).expect("over https");
    assert_eq!(server.join().expect("the fake server").len(), 2);
    assert!(errors(&scene, &frame, &result, &["red block"])[0] < 0.01);

    // The platform's store does not know the lab's CA: the handshake fails, once.
    let (url, server) = serve(vec![(200, METADATA.into())], Some(tls));
    let tool = oip_tool(&url, json!({"retries": 2})).expect("opens");
    let e = run(&tool, &frame, &["red block"]).expect_err("untrusted");
    assert!(server.join().expect("the fake server").is_empty());
    assert_eq!(e.kind, ErrorKind::Internal, "{e}");
    assert!(
        e.message.contains(&url) && e.message.contains("cannot reach"),
        "{e}"
    );
    assert!(!e.message.contains("attempts"), "not retried: {e}");
}

#[test]
fn a_real_mlserver_detects_the_blocks() {
    let Some(executable) = std::env::var_os("TREX_MLSERVER") else {
        eprintln!(
            "TREX_MLSERVER is not set: not testing against Seldon MLServer (.ci/run installs it \
             into a venv and sets it)"
        );
        return;
    };
    let server = mlserver::MlServer::start(&executable);

    let scene = Scene::blocks();
    let frame = scene.render();
    let tool = oip_tool(&server.url, json!({"model": mlserver::MODEL})).expect("opens");
    let blocks = ["red block", "green block"];
    let result = run(&tool, &frame, &blocks).expect("MLServer boxed both");
    for block in blocks {
        let Some(Representation::Points(points)) = result.get(block) else {
            panic!("{block}: no points");
        };
        let p = points[0];
        let world = frame.world_from_camera * trex_geometry::Point3::new(p.x, p.y, p.z);
        let off = scene.surface_distance(block, &world).expect("a block");
        println!("mlserver: {block} {:.1} mm off its surface", 1e3 * off);
        // The box is the colour mask's, side faces included, so its centre is not the top
        // face's: what holds is that the point is on the block.
        assert!(off < 0.005, "{block}: {off} m off its surface");
    }
    // A block it boxes beside one it does not: a partial result.
    let partial = run(&tool, &frame, &["red block", "purple block"]);
    let why = trex_conformance::not_found_reason(&partial, "purple block");
    assert!(why.contains("returned no box for it"), "{why}");
    assert!(partial.expect("partial").get("red block").is_some());
}

//! Crops on rendered fixture frames with known ground truth.

use serde_json::json;
use trex_conformance::fixtures::{Frame, Point3, Scene};
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{
    ErrorKind, Extraction, Host, OfflineServices, Plugin, PluginError, Representation, SubImage,
};
use trex_sub_image::SubImageTool;

fn run(tool: &SubImageTool, frame: &Frame, objects: &[&str]) -> Result<Extraction, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from(*o)).collect();
    let request = frame.request(&names, "");
    request.check_frame()?;
    let services = OfflineServices;
    let handle = services.handle();
    // Every object or a not found, as the tests expect; partial results: the kit.
    trex_conformance::all_found(tool.extract(&request, &Host::new(&handle)))
}

fn sub_image<'a>(result: &'a Extraction, object: &str) -> &'a SubImage {
    match result.get(object) {
        Some(Representation::SubImage(s)) => s,
        other => panic!("{object}: expected a sub-image, got {other:?}"),
    }
}

/// The 8 corners of every box of the object, in the world.
fn corners(scene: &Scene, object: &str) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    for part in scene.parts(object) {
        for k in 0..8 {
            let s = |bit: usize, axis: usize| {
                let sign = if k & bit == 0 { -0.5 } else { 0.5 };
                sign * part.size[axis]
            };
            let (x, y, z) = (part.axis(0), part.axis(1), part.axis(2));
            let (a, b, c) = (s(1, 0), s(2, 1), s(4, 2));
            out.push(part.center + x * a + y * b + z * c);
        }
    }
    out
}

const OBJECTS: [&str; 5] = [
    "red block",
    "green block",
    "blue block",
    "cyan bracket",
    "yellow hammer",
];

#[test]
fn each_crop_holds_the_whole_object_with_padding_and_matching_intrinsics() {
    let scene = Scene::workbench();
    let frame = scene.render();
    let tool =
        SubImageTool::open(&json!({"padding_px": 12, "padding_fraction": 0.0, "min_size_px": 1}))
            .expect("opens");
    let result = run(&tool, &frame, &OBJECTS).expect("all found");
    for object in OBJECTS {
        let s = sub_image(&result, object);
        let [x0, y0] = s.offset;
        // Every corner of the object, projected with the *crop's* intrinsics, lands inside
        // the crop at least the padding from its border, less two pixels: the mask holds
        // pixel centres, and the 3×3 opening trims the sharpest tips of the silhouette.
        let mut margin = f64::INFINITY;
        for c in corners(&scene, object) {
            let p = scene.camera.world_from_camera.inverse_transform_point(&c);
            let p = trex_plugin_api::Point3::new(p.x, p.y, p.z);
            let (u, v) = s.intrinsics.project(p).expect("in front");
            let (fu, fv) = frame.intrinsics.project(p).expect("in front");
            assert!((u + f64::from(x0) - fu).abs() < 1e-9 && (v + f64::from(y0) - fv).abs() < 1e-9);
            margin = margin
                .min(u)
                .min(v)
                .min(f64::from(s.width) - u)
                .min(f64::from(s.height) - v);
        }
        println!(
            "{object:14} crop {}x{} at ({x0}, {y0}); nearest corner {margin:.1} px from the border",
            s.width, s.height
        );
        assert!(margin >= 12.0 - 2.0, "{object}: {margin}");
        // The crop's pixels are the frame's.
        for v in 0..s.height {
            for u in 0..s.width {
                let i = 3 * (v * s.width + u) as usize;
                let j = 3 * ((y0 + v) * frame.width + x0 + u) as usize;
                assert_eq!(s.rgb[i..i + 3], frame.rgb[j..j + 3]);
            }
        }
    }
}

#[test]
fn a_crop_at_the_image_border_is_clipped() {
    // Put the red block on the table point seen at pixel (632, 300), at the right edge.
    let target = Scene::on_table(vec![])
        .render()
        .world_point(632, 300)
        .expect("the table is seen there");
    let mut scene = Scene::blocks();
    scene.objects[0].center = Point3::new(target.x, target.y, 0.025);
    let frame = scene.render();
    let tool = SubImageTool::open(&json!({})).expect("opens");
    let result = run(&tool, &frame, &["red block"]).expect("found");
    let s = sub_image(&result, "red block");
    assert_eq!(
        s.offset[0] + s.width,
        640,
        "clipped at the right edge: {:?} {}",
        s.offset,
        s.width
    );
    let kind = trex_plugin_api::RepresentationKind::SubImage;
    assert_eq!(result.problems(kind, &["red block"]), Vec::<String>::new());
}

#[test]
fn absent_and_unreadable_objects_are_refused() {
    let frame = Scene::blocks().render();
    let tool = SubImageTool::open(&json!({})).expect("opens");
    let e = run(&tool, &frame, &["yellow block"]).expect_err("no yellow block");
    assert_eq!(e.kind, ErrorKind::NotFound, "{e}");
    let e = run(&tool, &frame, &["mug"]).expect_err("no colour word");
    assert_eq!(e.kind, ErrorKind::BadInput, "{e}");
    let tool =
        SubImageTool::open(&json!({"colors": {"mug": {"h_min": 195, "h_max": 255, "s_min": 0.3}}}))
            .expect("opens");
    let mug = run(&tool, &frame, &["mug"]).expect("the blue block, configured as 'mug'");
    let blue = run(&tool, &frame, &["blue block"]).expect("blue");
    assert_eq!(sub_image(&mug, "mug"), sub_image(&blue, "blue block"));
}

#[test]
fn an_upsampled_crop_is_the_same_view_with_more_pixels() {
    let scene = Scene::workbench();
    let frame = scene.render();
    let plain = SubImageTool::open(&json!({})).expect("opens");
    // 3×: output pixel 3x + 1 sits exactly on source pixel x's centre, and its 3 × 3 block
    // repeats that pixel (not interpolated).
    let tool =
        SubImageTool::open(&json!({"upsample": 3, "max_upsampled_px": 4096})).expect("opens");
    for object in OBJECTS {
        let base = run(&plain, &frame, &[object]).expect("found");
        let base = sub_image(&base, object);
        let big = run(&tool, &frame, &[object]).expect("found");
        let s = sub_image(&big, object);
        assert_eq!(s.offset, base.offset, "{object}");
        assert_eq!(
            (s.width, s.height),
            (3 * base.width, 3 * base.height),
            "{object}"
        );
        // The object's corners land where the crop's pixels say.
        for c in corners(&scene, object) {
            let p = scene.camera.world_from_camera.inverse_transform_point(&c);
            let p = trex_plugin_api::Point3::new(p.x, p.y, p.z);
            let (u, v) = s.intrinsics.project(p).expect("in front");
            let (bu, bv) = base.intrinsics.project(p).expect("in front");
            assert!(
                (u - (3.0 * (bu + 0.5) - 0.5)).abs() < 1e-9,
                "{object}: {u} vs {bu}"
            );
            assert!(
                (v - (3.0 * (bv + 0.5) - 0.5)).abs() < 1e-9,
                "{object}: {v} vs {bv}"
            );
        }
        for y in 0..s.height {
            for x in 0..s.width {
                let i = 3 * (y * s.width + x) as usize;
                let j = 3 * ((y / 3) * base.width + x / 3) as usize;
                assert_eq!(s.rgb[i..i + 3], base.rgb[j..j + 3], "{object} at {x},{y}");
            }
        }
    }
    // The factor shrinks so a large crop stays within max_upsampled_px.
    let capped =
        SubImageTool::open(&json!({"upsample": 4, "max_upsampled_px": 200})).expect("opens");
    let result = run(&capped, &frame, &["yellow hammer"]).expect("found");
    let s = sub_image(&result, "yellow hammer");
    let base = run(&plain, &frame, &["yellow hammer"]).expect("found");
    let base = sub_image(&base, "yellow hammer");
    let factor = s.width / base.width;
    assert!((1..4).contains(&factor), "{factor}");
    assert!(
        s.width.max(s.height) <= 200 || factor == 1,
        "{}x{}",
        s.width,
        s.height
    );
    let kind = trex_plugin_api::RepresentationKind::SubImage;
    assert_eq!(
        result.problems(kind, &["yellow hammer"]),
        Vec::<String>::new()
    );
}

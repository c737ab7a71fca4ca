//! Coarse and fine granularity through the real registry (`registry.d`, the real plugins) on
//! rendered frames with ground truth.
//!
//! Fine granularity crops around the object (LocalSubImageExtractor, which enlarges small
//! crops 4× in `registry.d`) and runs the tool on the crop. On a rendered frame the crop holds
//! no information the full frame lacks; what changes is how many pixels the object covers,
//! and so every threshold a tool counts in pixels: a colour mask's minimum area and its
//! opening. A small, far object that coarse drops or cuts apart is whole at fine.

mod common;

use common::*;
use serde_json::Value;
use trex_conformance::fixtures::{BoxObject, Camera, Scene, compound};
use trex_host::{Granularity, Registry, RegistryError, ToolResult};
use trex_plugin_api::Representation;

/// The workspace's registry (a throwaway history), with the tools these tests need loaded.
fn registry(tmp: &tempfile::TempDir) -> Registry {
    let registry = Registry::load(
        &[workspace().join("registry.d")],
        &tmp.path().join("h.json"),
    )
    .expect("registry.d loads");
    for tool in [
        "CenterPointExtractor",
        "LocalSubImageExtractor",
        "PrincipalAxisExtractor",
        "SE3PoseEstimator",
    ] {
        assert!(
            registry.get(tool).is_ok(),
            "{tool} is not loaded (run `cargo build --workspace` first): {:?}",
            registry.problems
        );
    }
    registry
}

/// A camera about 1.8 m from the objects, looking down at ~30°: a 2 cm cube covers ~70 px.
fn far_camera() -> Camera {
    Camera::d435i_like([1.9, 0.0, 1.0], [0.45, 0.0, 0.0])
}

/// Far from the camera: a red dumbbell (two 2.5 cm cubes on a 6 mm bar, ~2 px wide at that
/// distance), a 2 cm blue cube, and a 5 cm green block.
fn far_scene() -> Scene {
    let mut objects = compound(
        "red dumbbell",
        [0.35, -0.05, 0.0125],
        0.5,
        [200, 30, 30],
        &[
            ([-0.04, 0.0, 0.0], [0.025, 0.025, 0.025]),
            ([0.04, 0.0, 0.0], [0.025, 0.025, 0.025]),
            ([0.0, 0.0, 0.0], [0.06, 0.006, 0.006]),
        ],
    );
    objects.push(BoxObject::new(
        "blue cube",
        [0.30, 0.20, 0.01],
        [0.02, 0.02, 0.02],
        0.3,
        [40, 60, 200],
    ));
    objects.push(BoxObject::new(
        "green block",
        [0.60, 0.15, 0.025],
        [0.05, 0.05, 0.05],
        0.0,
        [30, 170, 60],
    ));
    let mut scene = Scene::on_table(objects);
    scene.camera = far_camera();
    scene
}

fn extract(
    registry: &Registry,
    tool: &str,
    frame: &trex_host::Frame,
    object: &str,
    granularity: Granularity,
) -> Result<ToolResult, RegistryError> {
    registry.extract_at(tool, frame, &[object], "", granularity)
}

/// The first world point of `object`.
fn world_point(result: &ToolResult, object: &str) -> [f64; 3] {
    let (_, value) = result
        .world
        .objects
        .iter()
        .find(|(name, _)| name == object)
        .expect("the object is in the result");
    let p = &value["points"][0];
    [0, 1, 2].map(|i| p[i].as_f64().expect("a coordinate"))
}

/// The camera-frame representation of `object`.
fn camera_rep<'a>(result: &'a ToolResult, object: &str) -> &'a Representation {
    result
        .camera
        .get(object)
        .expect("the object is in the result")
}

/// The unit direction of `object`'s first vector, camera frame.
fn direction(result: &ToolResult, object: &str) -> [f64; 3] {
    let Representation::Vectors(v) = camera_rep(result, object) else {
        panic!("{object}: not vectors");
    };
    let d = [
        v[0].end.x - v[0].start.x,
        v[0].end.y - v[0].start.y,
        v[0].end.z - v[0].start.z,
    ];
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    d.map(|c| c / n)
}

/// Degrees between two unit directions taken as lines (either sign).
fn line_angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let c: f64 = (0..3).map(|i| a[i] * b[i]).sum();
    c.abs().clamp(0.0, 1.0).acos().to_degrees()
}

#[test]
fn fine_keeps_the_thin_bar_of_a_far_dumbbell_that_coarse_cuts() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry(&tmp);
    let scene = far_scene();
    let frame = scene.render();
    let object = "red dumbbell";
    // The centre of the dumbbell's top surface: midway between the two cubes' tops.
    let truth = [0.35, -0.05, 0.025];

    let coarse = extract(
        &registry,
        "CenterPointExtractor",
        &frame,
        object,
        Granularity::Coarse,
    )
    .expect("coarse finds the larger half");
    let fine = extract(
        &registry,
        "CenterPointExtractor",
        &frame,
        object,
        Granularity::Fine,
    )
    .expect("fine finds it");
    let coarse_error = distance(world_point(&coarse, object), truth);
    let fine_error = distance(world_point(&fine, object), truth);
    println!(
        "CenterPointExtractor, {object} at {:.2} m: coarse error {:.1} mm, fine error {:.1} mm \
         (crop {:?}, {:.2} ms + tool {:.2} ms)",
        distance(truth, [1.9, 0.0, 1.0]),
        coarse_error * 1e3,
        fine_error * 1e3,
        fine.crops[0].sub_image.offset,
        fine.crops[0].elapsed_s * 1e3,
        fine.elapsed_s * 1e3,
    );
    // Coarse: the 3×3 opening erases the 2 px bar, and the larger cube alone is the object.
    assert!(coarse_error > 0.03, "coarse error {coarse_error}");
    assert!(fine_error < 0.006, "fine error {fine_error}");
    assert!(fine_error * 4.0 < coarse_error);

    // The principal axis: the dumbbell's long axis at fine, a cube's arbitrary one at coarse.
    let axis_truth: [f64; 3] = scene
        .camera
        .world_from_camera
        .inverse_transform_vector(&scene.parts(object)[0].axis(0))
        .into();
    let coarse = extract(
        &registry,
        "PrincipalAxisExtractor",
        &frame,
        object,
        Granularity::Coarse,
    )
    .expect("coarse answers");
    let fine = extract(
        &registry,
        "PrincipalAxisExtractor",
        &frame,
        object,
        Granularity::Fine,
    )
    .expect("fine answers");
    let coarse_deg = line_angle_deg(direction(&coarse, object), axis_truth);
    let fine_deg = line_angle_deg(direction(&fine, object), axis_truth);
    println!(
        "PrincipalAxisExtractor, {object}: coarse axis error {coarse_deg:.1}°, fine {fine_deg:.1}°"
    );
    assert!(fine_deg < 5.0, "fine axis error {fine_deg}°");
    assert!(fine_deg + 10.0 < coarse_deg, "{fine_deg}° vs {coarse_deg}°");
}

#[test]
fn fine_finds_a_far_cube_below_coarses_minimum_area() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry(&tmp);
    let scene = far_scene();
    let frame = scene.render();
    let object = "blue cube";
    let truth: [f64; 3] = scene.truth_top_center(object).expect("in the scene").into();

    let coarse = extract(
        &registry,
        "CenterPointExtractor",
        &frame,
        object,
        Granularity::Coarse,
    );
    let coarse_text = match &coarse {
        Ok(r) => format!("{:.1} mm", distance(world_point(r, object), truth) * 1e3),
        Err(e) => format!("not found ({e})"),
    };
    let fine = extract(
        &registry,
        "CenterPointExtractor",
        &frame,
        object,
        Granularity::Fine,
    )
    .expect("fine finds it");
    let fine_error = distance(world_point(&fine, object), truth);
    println!(
        "CenterPointExtractor, 2 cm {object} at {:.2} m: coarse {coarse_text}, fine error {:.1} mm",
        distance(truth, [1.9, 0.0, 1.0]),
        fine_error * 1e3
    );
    let Err(e) = coarse else {
        panic!("coarse was expected to miss the cube: {coarse_text}");
    };
    assert!(e.to_string().contains("min_area_px"), "{e}");
    assert!(fine_error < 0.006, "fine error {fine_error}");
}

#[test]
fn fine_and_coarse_agree_on_large_near_objects() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry(&tmp);
    let scene = Scene::workbench();
    let frame = scene.render();

    for object in ["red block", "green block", "yellow hammer"] {
        let coarse = extract(
            &registry,
            "CenterPointExtractor",
            &frame,
            object,
            Granularity::Coarse,
        )
        .expect("coarse");
        let fine = extract(
            &registry,
            "CenterPointExtractor",
            &frame,
            object,
            Granularity::Fine,
        )
        .expect("fine");
        let apart = distance(world_point(&coarse, object), world_point(&fine, object));
        println!(
            "CenterPointExtractor, {object}: fine is {:.2} mm from coarse",
            apart * 1e3
        );
        assert!(apart < 0.003, "{object}: {apart} m apart");
    }

    let object = "yellow hammer";
    let coarse = extract(
        &registry,
        "PrincipalAxisExtractor",
        &frame,
        object,
        Granularity::Coarse,
    )
    .expect("coarse");
    let fine = extract(
        &registry,
        "PrincipalAxisExtractor",
        &frame,
        object,
        Granularity::Fine,
    )
    .expect("fine");
    let (a, b) = (direction(&coarse, object), direction(&fine, object));
    let signed = (0..3).map(|i| a[i] * b[i]).sum::<f64>();
    let deg = line_angle_deg(a, b);
    println!("PrincipalAxisExtractor, {object}: fine is {deg:.2}° from coarse");
    assert!(
        deg < 2.0 && signed > 0.0,
        "{deg}°, same sign: {}",
        signed > 0.0
    );

    let object = "cyan bracket";
    let pose = |r: &ToolResult| match camera_rep(r, object) {
        Representation::Pose(p) => p.matrix,
        other => panic!("{other:?}"),
    };
    let coarse = extract(
        &registry,
        "SE3PoseEstimator",
        &frame,
        object,
        Granularity::Coarse,
    )
    .expect("coarse");
    let fine = extract(
        &registry,
        "SE3PoseEstimator",
        &frame,
        object,
        Granularity::Fine,
    )
    .expect("fine");
    let (a, b) = (pose(&coarse), pose(&fine));
    let shift = distance([a[3], a[7], a[11]], [b[3], b[7], b[11]]);
    // The angle of a⁻¹b from its trace.
    let trace: f64 = (0..3)
        .map(|i| (0..3).map(|k| a[4 * k + i] * b[4 * k + i]).sum::<f64>())
        .sum();
    let turn = ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees();
    println!(
        "SE3PoseEstimator, {object}: fine is {:.2} mm and {turn:.2}° from coarse",
        shift * 1e3
    );
    assert!(shift < 0.005 && turn < 3.0, "{shift} m, {turn}°");
}

/// A fine crop (enlarged 4× by `registry.d`'s LocalSubImageExtractor) is made of the full
/// frame's own pixels: each crop pixel's colour and depth are those of the one full pixel its
/// ray meets. Interpolated colour with nearest depth gave an object's edge pixels its colour
/// and the table's depth, and a tool that takes extremes (a box's corners) a box 5 cm too
/// long.
#[test]
fn every_fine_crop_pixel_is_one_full_pixel_colour_and_depth_together() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry(&tmp);
    let frame = Scene::workbench().render();
    // Small enough to be enlarged (the hammer's crop is already 256 px long).
    for object in ["red block", "green block"] {
        let result = extract(
            &registry,
            "LocalSubImageExtractor",
            &frame,
            object,
            Granularity::Coarse,
        )
        .expect("the crop");
        let Representation::SubImage(sub) = camera_rep(&result, object) else {
            panic!("{object}: not a sub-image");
        };
        let crop = trex_host::crop::crop_frame(&frame, sub).expect("a crop frame");
        let factor = crop.intrinsics.fx / frame.intrinsics.fx;
        assert!(factor >= 2.0, "{object}: enlarged {factor}×");
        let mut edge = 0;
        for y in 0..crop.height {
            for x in 0..crop.width {
                let [u, v] = trex_host::crop::full_pixel(&crop, &frame, [x, y]);
                let (i, j) = (
                    (y * crop.width + x) as usize,
                    (v * frame.width + u) as usize,
                );
                assert_eq!(
                    (crop.rgb[3 * i..3 * i + 3].to_vec(), crop.depth[i]),
                    (frame.rgb[3 * j..3 * j + 3].to_vec(), frame.depth[j]),
                    "{object}: crop pixel {x},{y} is not full pixel {u},{v}"
                );
                // Count the crop pixels on a depth edge of the full frame: the test is about them.
                let right = (u + 1).min(frame.width - 1);
                if (frame.depth[j] - frame.depth[(v * frame.width + right) as usize]).abs() > 0.02 {
                    edge += 1;
                }
            }
        }
        assert!(
            edge > 50,
            "{object}: only {edge} crop pixels on a depth edge"
        );
    }
}

#[test]
fn a_sub_image_cut_from_a_crop_is_placed_in_the_full_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry(&tmp);
    let scene = Scene::workbench();
    let frame = scene.render();
    let object = "blue block";
    let fine = extract(
        &registry,
        "LocalSubImageExtractor",
        &frame,
        object,
        Granularity::Fine,
    )
    .expect("fine");
    let Representation::SubImage(inner) = camera_rep(&fine, object) else {
        panic!("not a sub-image");
    };
    // Its offset is the full-frame pixel its first pixel sees, by its own intrinsics.
    let k = inner.intrinsics;
    let full = frame.intrinsics;
    let u0 = (full.fx * (0.0 - k.cx) / k.fx + full.cx).round();
    let v0 = (full.fy * (0.0 - k.cy) / k.fy + full.cy).round();
    assert_eq!([u0, v0], inner.offset.map(f64::from), "{:?}", inner.offset);
    // The block's top centre lands inside it, by its own intrinsics.
    let top = scene.truth_top_center(object).expect("in the scene");
    let p = scene.camera.world_from_camera.inverse_transform_point(&top);
    let (u, v) = k
        .project(trex_plugin_api::Point3::new(p.x, p.y, p.z))
        .expect("in front");
    assert!(
        (0.0..f64::from(inner.width)).contains(&u) && (0.0..f64::from(inner.height)).contains(&v),
        "({u}, {v}) outside {}x{}",
        inner.width,
        inner.height
    );
    // And it lies within the crop it was cut from.
    let outer = &fine.crops[0].sub_image;
    assert!(inner.offset[0] >= outer.offset[0] && inner.offset[1] >= outer.offset[1]);
}

#[test]
fn fine_without_objects_or_a_crop_tool_says_why() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry(&tmp);
    let frame = Scene::blocks().render();
    let e = registry
        .extract_at("CenterPointExtractor", &frame, &[], "", Granularity::Fine)
        .err()
        .expect("no objects to crop around");
    assert!(
        e.is_bad_input() && e.to_string().contains("at least one object"),
        "{e}"
    );

    let only = tmp.path().join("only-center-point");
    register(
        &only,
        "center-point.toml",
        &plugin("trex_center_point"),
        "backend = \"color\"",
    );
    let registry = Registry::load(&[&only], &tmp.path().join("h2.json")).expect("loads");
    let e = registry
        .extract_at(
            "CenterPointExtractor",
            &frame,
            &["red block"],
            "",
            Granularity::Fine,
        )
        .err()
        .expect("no sub_image tool");
    let text = e.to_string();
    assert!(
        e.is_bad_input() && text.contains("'red block'") && text.contains("sub_image"),
        "{text}"
    );

    // A crop tool that cannot find the object: the error names the object and the tool.
    let registry = self::registry(&tmp);
    let e = registry
        .extract_at(
            "CenterPointExtractor",
            &frame,
            &["purple unicorn"],
            "",
            Granularity::Fine,
        )
        .err()
        .expect("absent");
    let text = e.to_string();
    assert!(
        text.contains("(purple unicorn)") && text.contains("LocalSubImageExtractor found no crop"),
        "{text}"
    );
    // Beside an object it can crop, that one is missing and the other answered on its crop.
    let partial = registry
        .extract_at(
            "CenterPointExtractor",
            &frame,
            &["purple unicorn", "red block"],
            "",
            Granularity::Fine,
        )
        .expect("a partial result");
    assert_eq!(partial.crops.len(), 1);
    assert_eq!(partial.crops[0].object, "red block");
    assert!(partial.camera.get("red block").is_some());
    let (object, why) = &partial.world.missing[0];
    assert_eq!(object, "purple unicorn");
    assert!(
        why.starts_with("LocalSubImageExtractor found no crop: no purple pixels"),
        "{why}"
    );
}

#[test]
fn extract_writes_sub_images_and_fine_crops_with_their_paths() {
    let tmp = tempfile::tempdir().unwrap();
    let frame_dir = tmp.path().join("frame");
    blocks_frame(&frame_dir);
    let registry = workspace().join("registry.d");
    let history = tmp.path().join("h.json");
    let out_dir = tmp.path().join("out");
    let run = |args: &[&str]| {
        let out = trex_host(&registry, &history, args);
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_str::<Value>(&stdout(&out)).expect("JSON")
    };
    let frame = frame_dir.to_str().unwrap();
    let out = out_dir.to_str().unwrap();

    let json = run(&[
        "extract",
        "--tool",
        "LocalSubImageExtractor",
        "--frame",
        frame,
        "--objects",
        "red block,green block",
        "--out",
        out,
        "--json",
    ]);
    assert_eq!(json["granularity"], "coarse");
    for object in ["red block", "green block"] {
        let entry = &json["objects"][object];
        assert_eq!(entry["kind"], "sub_image");
        let path = entry["path"].as_str().expect("a path");
        let png = image::open(path).expect("a PNG").into_rgb8();
        assert_eq!(
            [png.width(), png.height()],
            [0, 1].map(|i| entry["size"][i].as_u64().unwrap() as u32)
        );
        // The crop is also a frame directory the host reads.
        let crop = trex_host::Frame::load(std::path::Path::new(entry["frame"].as_str().unwrap()))
            .expect("a frame");
        assert_eq!(crop.rgb, png.into_raw());
        assert!(crop.depth.iter().any(|&d| d > 0.0));
    }

    let json = run(&[
        "extract",
        "--tool",
        "CenterPointExtractor",
        "--frame",
        frame,
        "--objects",
        "red block",
        "--granularity",
        "fine",
        "--out",
        out,
        "--json",
    ]);
    assert_eq!(json["granularity"], "fine");
    assert_eq!(json["objects"]["red block"]["kind"], "points");
    let crop = &json["crops"][0];
    assert_eq!(crop["object"], "red block");
    assert_eq!(crop["tool"], "LocalSubImageExtractor");
    assert!(std::path::Path::new(crop["path"].as_str().expect("path")).is_file());
    assert!(json["crop_elapsed_s"].as_f64().expect("timed") > 0.0);

    let bad = trex_host(
        &registry,
        &history,
        &[
            "extract",
            "--tool",
            "CenterPointExtractor",
            "--frame",
            frame,
            "--granularity",
            "medium",
        ],
    );
    assert_eq!(bad.status.code(), Some(2), "{}", stderr(&bad));
}

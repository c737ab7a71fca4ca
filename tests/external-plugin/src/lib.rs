//! DepthExtremesExtractor: for each object named by a colour ("red block"), the points of its
//! visible surface nearest to and farthest from the camera — where a suction cup would touch
//! first, and how deep the object reaches — as two named points.
//!
//! Written as a third party might: it fails a whole request as `not found` naming the first
//! object it cannot find (the host then asks again for the others).

use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Point3, Representation, RepresentationKind, Request,
    export_plugin,
};

pub struct DepthExtremes {
    min_pixels: usize,
}

/// Dominant-channel colour test: good enough for saturated primaries.
fn matches_colour(colour: &str, [r, g, b]: [u8; 3]) -> bool {
    let (r, g, b) = (i32::from(r), i32::from(g), i32::from(b));
    match colour {
        "red" => r > 120 && r > 2 * g && r > 2 * b,
        "green" => g > 90 && g > r + 40 && g > b + 40,
        "blue" => b > 120 && b > r + 50 && b > g + 50,
        _ => false,
    }
}

impl Plugin for DepthExtremes {
    fn manifest() -> Manifest {
        let xyz = serde_json::json!({"x": "float", "y": "float", "z": "float"});
        Manifest::new("DepthExtremesExtractor", env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::DepthImage, InputKind::ObjectList])
            .output(
                RepresentationKind::Points,
                "depth_extremes : the points of each object's visible surface nearest to and farthest from the camera, camera frame",
            )
            .format(serde_json::json!([xyz, xyz]))
            .point_names(&["nearest", "farthest"])
            .summary("Dominant-channel colour mask from the object's colour word, then its minimum- and maximum-depth pixels.")
            .prior_s(0.005)
    }

    fn open(config: &serde_json::Value) -> Result<Self, PluginError> {
        let min_pixels = match config.get("min_pixels") {
            None => 50,
            Some(v) => v.as_u64().ok_or_else(|| PluginError::bad_input("min_pixels must be a whole number"))? as usize,
        };
        Ok(DepthExtremes { min_pixels })
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let mut result = Extraction::new();
        for object in request.objects() {
            let colour = ["red", "green", "blue"]
                .into_iter()
                .find(|c| object.split_whitespace().any(|w| w == *c))
                .ok_or_else(|| PluginError::bad_input(format!("'{object}' names no colour this tool knows")))?;
            let region = request.search_region();
            let mut count = 0;
            let mut extremes: Option<(Point3, Point3)> = None;
            for v in region.y..region.y + region.height {
                for u in region.x..region.x + region.width {
                    if !matches_colour(colour, request.rgb_at(u, v)) {
                        continue;
                    }
                    count += 1;
                    if let Some(p) = request.point_at(u, v) {
                        extremes = Some(match extremes {
                            None => (p, p),
                            Some((near, far)) => {
                                (if p.z < near.z { p } else { near }, if p.z > far.z { p } else { far })
                            }
                        });
                    }
                }
            }
            let (near, far) = extremes
                .filter(|_| count >= self.min_pixels)
                .ok_or_else(|| PluginError::not_found(object, format!("{count} {colour} pixels with depth")))?;
            result = result.with(object, Representation::Points(vec![near, far].into()));
        }
        Ok(result)
    }
}

export_plugin!(DepthExtremes);

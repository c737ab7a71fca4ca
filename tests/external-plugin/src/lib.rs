//! NearestPointExtractor: for each object named by a colour ("red block"), the point of its
//! visible surface nearest the camera — e.g. where a suction cup would touch first.

use trex_plugin_api::{
    Extraction, Host, InputKind, Manifest, Plugin, PluginError, Point3, Representation, RepresentationKind, Request,
    export_plugin,
};

pub struct NearestPoint {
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

impl Plugin for NearestPoint {
    fn manifest() -> Manifest {
        Manifest::new("NearestPointExtractor", env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::DepthImage, InputKind::ObjectList])
            .output(
                RepresentationKind::Points,
                "nearest_point : the point of each object's visible surface nearest the camera (named nearest), camera frame",
            )
            .format(serde_json::json!([{"x": "float", "y": "float", "z": "float"}]))
            .point_names(&["nearest"])
            .summary("Dominant-channel colour mask from the object's colour word, then the minimum-depth pixel.")
            .prior_s(0.005)
    }

    fn open(config: &serde_json::Value) -> Result<Self, PluginError> {
        let min_pixels = match config.get("min_pixels") {
            None => 50,
            Some(v) => v.as_u64().ok_or_else(|| PluginError::bad_input("min_pixels must be a whole number"))? as usize,
        };
        Ok(NearestPoint { min_pixels })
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
            let mut nearest: Option<Point3> = None;
            for v in region.y..region.y + region.height {
                for u in region.x..region.x + region.width {
                    if !matches_colour(colour, request.rgb_at(u, v)) {
                        continue;
                    }
                    count += 1;
                    if let Some(p) = request.point_at(u, v) {
                        if nearest.is_none_or(|n| p.z < n.z) {
                            nearest = Some(p);
                        }
                    }
                }
            }
            let point = nearest
                .filter(|_| count >= self.min_pixels)
                .ok_or_else(|| PluginError::not_found(object, format!("{count} {colour} pixels with depth")))?;
            result = result.with(object, Representation::Points(vec![point].into()));
        }
        Ok(result)
    }
}

export_plugin!(NearestPoint);

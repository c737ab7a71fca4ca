// Colour only: a tool must not depend on an input it does not declare (the kit checks that a
// frame without depth gets the same answer).
const INPUTS: &[InputKind] = &[InputKind::RgbImage, InputKind::ObjectList];
const OUTPUT: &str = "sub_image : the RGB crop around each object (its pixels' box plus a margin), with the crop's offset in the full image and the crop's camera intrinsics";
const SUMMARY: &str = "Dominant-channel colour mask from the object's colour word; the crop of its pixels' bounding box grown by a fixed margin.";

/// Pixels added on every side of the object's box, within the image.
const MARGIN_PX: u32 = 8;

fn output_format() -> serde_json::Value {
    serde_json::json!({"type": "RGB_image", "shape": ["H", "W", 3]})
}

fn represent(
    request: &Request<'_>,
    segments: &[(&str, Segment)],
) -> Result<Extraction, PluginError> {
    let mut result = Extraction::new();
    for (object, segment) in segments {
        let us = segment.pixels.iter().map(|p| p.0);
        let vs = segment.pixels.iter().map(|p| p.1);
        // `segment` found at least min_area_px (> 0) pixels, so the box exists.
        let (Some(u0), Some(u1), Some(v0), Some(v1)) =
            (us.clone().min(), us.max(), vs.clone().min(), vs.max())
        else {
            return Err(PluginError::not_found(object, "no pixels"));
        };
        let (x, y) = (u0.saturating_sub(MARGIN_PX), v0.saturating_sub(MARGIN_PX));
        let x_end = (u1 + MARGIN_PX + 1).min(request.width);
        let y_end = (v1 + MARGIN_PX + 1).min(request.height);
        let mut rgb = Vec::with_capacity(3 * ((x_end - x) * (y_end - y)) as usize);
        for v in y..y_end {
            for u in x..x_end {
                rgb.extend_from_slice(&request.rgb_at(u, v));
            }
        }
        let crop = trex_plugin_api::SubImage {
            offset: [x, y],
            width: x_end - x,
            height: y_end - y,
            rgb: rgb.into(),
            intrinsics: request.intrinsics.cropped(x, y),
        };
        result = result.with(object, Representation::SubImage(crop));
    }
    Ok(result)
}

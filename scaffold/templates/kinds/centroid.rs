
/// The mean of the object's surface points; not found when none has a depth reading.
fn centroid(object: &str, segment: &Segment) -> Result<Point3, PluginError> {
    let n = segment.surface.len();
    if n == 0 {
        return Err(PluginError::not_found(
            object,
            "no depth reading on its pixels",
        ));
    }
    let sum = segment
        .surface
        .iter()
        .fold([0.0; 3], |s, (_, p)| [s[0] + p.x, s[1] + p.y, s[2] + p.z]);
    Ok(Point3::new(
        sum[0] / n as f64,
        sum[1] / n as f64,
        sum[2] / n as f64,
    ))
}

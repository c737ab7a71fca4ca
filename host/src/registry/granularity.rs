//! Multi-granularity extraction (the paper's coarse and fine): a tool runs on the whole
//! frame, or, per object, on the crop a sub-image tool cuts around it.
//!
//! Fine, for each object: the fastest registered `sub_image` tool (by its mean execution
//! time) crops the full frame around the object; the crop becomes a [`Frame`]
//! ([`crop::crop_frame`]: the crop's pixels, depth sampled along the same rays, the crop's
//! intrinsics, the same camera pose); the chosen tool runs on that frame for that one object;
//! its answer is mapped back to the full frame ([`crop::map_back`]). The per-object answers
//! are merged into one [`ToolResult`] whose time is the tool's own (the crops are timed
//! apart, and each call's time goes to its own tool's history).

use super::{Registry, RegistryError, ToolResult};
use crate::crop::{self, CropError};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use trex_frame::Frame;
pub use trex_plan::Granularity;
use trex_plugin_api::{ErrorKind, Extraction, Representation, RepresentationKind, SubImage};

/// The sub-image tool's reason, when a crop failed because it did not find the object.
fn not_found_reason(error: &GranularityError) -> Option<&str> {
    match error {
        GranularityError::CropFailed { error, .. } => match error.as_ref() {
            RegistryError::Plugin { error, .. } if error.kind == ErrorKind::NotFound => {
                Some(error.message.as_str())
            }
            _ => None,
        },
        _ => None,
    }
}

/// One object's crop, as fine granularity used it.
#[derive(Debug, Clone)]
pub struct Crop {
    /// The object it was cut around.
    pub object: String,
    /// The sub-image tool that cut it.
    pub tool: String,
    /// That tool's call, seconds.
    pub elapsed_s: f64,
    /// What the sub-image tool returned (offset in the full frame).
    pub sub_image: SubImage,
    /// The frame the chosen tool ran on.
    pub frame: Frame,
}

/// Why fine granularity could not be served (the chosen tool's own errors pass through).
#[derive(Debug, thiserror::Error)]
pub enum GranularityError {
    /// The tool takes no object names, so there is nothing to crop around.
    #[error(
        "fine granularity crops around each object, but {tool} is not asked for objects \
         (its inputs name none); use coarse"
    )]
    NoObjectInput {
        /// The tool asked for at fine granularity.
        tool: String,
    },
    /// No objects were asked for.
    #[error("fine granularity for {tool} needs at least one object to crop around")]
    NoObjects {
        /// The tool asked for.
        tool: String,
    },
    /// No `sub_image` tool is registered to crop with.
    #[error(
        "fine granularity for '{object}' needs a sub_image tool (such as LocalSubImageExtractor) \
         in the registry to crop with; none is registered"
    )]
    NoCropTool {
        /// The object to crop around.
        object: String,
    },
    /// The sub-image tool failed on the object.
    #[error("fine granularity for '{object}': cropping with {crop_tool} failed: {error}")]
    CropFailed {
        /// The object to crop around.
        object: String,
        /// The sub-image tool.
        crop_tool: String,
        /// Its failure.
        error: Box<RegistryError>,
    },
    /// The sub-image tool's answer cannot be cut from the frame.
    #[error("fine granularity for '{object}': {crop_tool}'s sub-image is unusable: {error}")]
    BadCrop {
        /// The object to crop around.
        object: String,
        /// The sub-image tool.
        crop_tool: String,
        /// What is wrong with its sub-image.
        error: CropError,
    },
    /// The chosen tool failed on the crop.
    #[error("fine granularity for '{object}', on {crop_tool}'s crop: {error}")]
    OnCrop {
        /// The object cropped around.
        object: String,
        /// The sub-image tool that cut the crop.
        crop_tool: String,
        /// The chosen tool's failure.
        error: Box<RegistryError>,
    },
}

impl GranularityError {
    /// True when the caller (its objects, its choice of tool) is at fault.
    pub fn is_bad_input(&self) -> bool {
        match self {
            GranularityError::NoObjectInput { .. }
            | GranularityError::NoObjects { .. }
            | GranularityError::NoCropTool { .. } => true,
            GranularityError::CropFailed { error, .. } | GranularityError::OnCrop { error, .. } => {
                error.is_bad_input()
            }
            GranularityError::BadCrop { .. } => false,
        }
    }
}

impl Registry {
    /// [`Registry::extract`] at `granularity`: coarse is that call; fine runs `name` per
    /// object on a crop around it (see the module docs).
    pub fn extract_at(
        &self,
        name: &str,
        frame: &Frame,
        objects: &[&str],
        instruction: &str,
        granularity: Granularity,
    ) -> Result<ToolResult, RegistryError> {
        match granularity {
            Granularity::Coarse => self.extract(name, frame, objects, instruction),
            Granularity::Fine => self.extract_fine(name, frame, objects, instruction),
        }
    }

    /// The sub-image tool fine granularity crops with: the fastest registered one (mean
    /// execution time, else its prior; unmeasured ones last, then by name).
    pub fn crop_tool(&self) -> Option<&str> {
        self.tools
            .iter()
            .filter(|t| t.manifest.kind() == Some(RepresentationKind::SubImage))
            .min_by(|a, b| {
                let time = |t| self.avg_exec_time_s(t).unwrap_or(f64::INFINITY);
                time(a)
                    .total_cmp(&time(b))
                    .then_with(|| a.name().cmp(b.name()))
            })
            .map(|t| t.name())
    }

    fn extract_fine(
        &self,
        name: &str,
        frame: &Frame,
        objects: &[&str],
        instruction: &str,
    ) -> Result<ToolResult, RegistryError> {
        let registered = self.get(name)?;
        if !registered
            .manifest
            .input_kinds()
            .into_iter()
            .any(|k| k.names_objects())
        {
            return Err(GranularityError::NoObjectInput {
                tool: name.to_string(),
            }
            .into());
        }
        let mut distinct: Vec<&str> = Vec::new();
        for o in objects {
            if !distinct.contains(o) {
                distinct.push(o);
            }
        }
        if distinct.is_empty() {
            return Err(GranularityError::NoObjects {
                tool: name.to_string(),
            }
            .into());
        }
        let crop_tool = self
            .crop_tool()
            .ok_or_else(|| GranularityError::NoCropTool {
                object: distinct[0].to_string(),
            })?
            .to_string();
        let mut camera = Extraction::new();
        let mut crops = Vec::with_capacity(distinct.len());
        let mut elapsed_s = 0.0;
        // Object by object, as a partial result: one object that is not found (no crop of
        // it, or not found on its crop) is missing, and the others are still answered.
        for object in distinct {
            let crop = match self.crop_around(&crop_tool, frame, object, instruction) {
                Err(e) => match not_found_reason(&e) {
                    Some(reason) => {
                        camera.push_missing(object, format!("{crop_tool} found no crop: {reason}"));
                        continue;
                    }
                    None => return Err(e.into()),
                },
                Ok(crop) => crop,
            };
            let called = std::time::Instant::now();
            let on_crop = match self.extract(name, &crop.frame, &[object], instruction) {
                Err(RegistryError::Plugin { error, .. }) if error.kind == ErrorKind::NotFound => {
                    // The call did the tool's work: its time counts (as the host saw it).
                    elapsed_s += called.elapsed().as_secs_f64();
                    camera
                        .push_missing(object, format!("not found on its crop: {}", error.message));
                    crops.push(crop);
                    continue;
                }
                Err(error) => {
                    return Err(GranularityError::OnCrop {
                        object: object.to_string(),
                        crop_tool: crop_tool.clone(),
                        error: Box::new(error),
                    }
                    .into());
                }
                Ok(on_crop) => on_crop,
            };
            elapsed_s += on_crop.elapsed_s;
            let mapped = crop::map_back_all(on_crop.camera, &crop.frame, frame);
            camera.objects.extend(mapped.objects);
            crops.push(crop);
        }
        self.tool_result(name, frame, camera, elapsed_s, (Granularity::Fine, crops))
    }

    /// `crop_tool`'s sub-image of `object` on `frame`, as a frame.
    fn crop_around(
        &self,
        crop_tool: &str,
        frame: &Frame,
        object: &str,
        instruction: &str,
    ) -> Result<Crop, GranularityError> {
        let cut = self
            .extract(crop_tool, frame, &[object], instruction)
            .map_err(|error| GranularityError::CropFailed {
                object: object.to_string(),
                crop_tool: crop_tool.to_string(),
                error: Box::new(error),
            })?;
        // The result was checked against the tool's declared kind and the object asked for.
        let sub_image = match cut.camera.get(object) {
            Some(Representation::SubImage(s)) => s.clone(),
            _ => {
                return Err(GranularityError::CropFailed {
                    object: object.to_string(),
                    crop_tool: crop_tool.to_string(),
                    error: Box::new(RegistryError::Garbage {
                        tool: crop_tool.to_string(),
                        problems: vec![format!("no sub-image for '{object}'")],
                    }),
                });
            }
        };
        let crop_frame =
            crop::crop_frame(frame, &sub_image).map_err(|error| GranularityError::BadCrop {
                object: object.to_string(),
                crop_tool: crop_tool.to_string(),
                error,
            })?;
        Ok(Crop {
            object: object.to_string(),
            tool: crop_tool.to_string(),
            elapsed_s: cut.elapsed_s,
            sub_image,
            frame: crop_frame,
        })
    }
}

impl ToolResult {
    /// What `extract --json` prints: `{"tool", "granularity", "elapsed_s", "objects"}`,
    /// `"missing"` when some objects were not found, and, for fine, the crops
    /// (`"crop_elapsed_s"` is the sub-image tool's time, not in `elapsed_s`).
    pub fn to_json(&self) -> Value {
        let mut value = self.world.to_json(&self.tool, self.elapsed_s);
        if let Value::Object(map) = &mut value {
            map.insert(
                "granularity".into(),
                json!(match self.granularity {
                    Granularity::Coarse => "coarse",
                    Granularity::Fine => "fine",
                }),
            );
            if self.granularity == Granularity::Fine {
                let crops: Vec<Value> = self.crops.iter().map(crop_json).collect();
                map.insert(
                    "crop_elapsed_s".into(),
                    json!(self.crops.iter().map(|c| c.elapsed_s).sum::<f64>()),
                );
                map.insert("crops".into(), Value::Array(crops));
            }
        }
        value
    }

    /// [`ToolResult::to_json`], with every sub-image written under `dir` as a frame
    /// directory (`rgb.png`, `depth.png`, `camera.json`: the crop as a frame of its own) and
    /// its `path` (the `rgb.png`) and `frame` (the directory) in the JSON: sub_image results
    /// in `<dir>/<object>/`, fine granularity's crops in `<dir>/crops/<object>/`.
    pub fn write_files(&self, full: &Frame, dir: &Path) -> Result<Value, CropError> {
        let mut value = self.to_json();
        // `crops/` holds fine granularity's crops; an object of that name goes beside it.
        let mut used = vec!["crops".to_string()];
        for o in self.camera.objects.iter() {
            let Representation::SubImage(sub) = &o.representation else {
                continue;
            };
            let out = unique_dir(dir, &o.object, &mut used);
            let frame = crop::crop_frame(full, sub)?;
            crop::write_frame(&frame, &out)?;
            if let Some(entry) = value["objects"].get_mut(o.object.as_str()) {
                add_paths(entry, &out);
            }
        }
        let mut used = Vec::new();
        for (i, c) in self.crops.iter().enumerate() {
            let out = unique_dir(&dir.join("crops"), &c.object, &mut used);
            crop::write_frame(&c.frame, &out)?;
            if let Some(entry) = value["crops"].get_mut(i) {
                add_paths(entry, &out);
            }
        }
        Ok(value)
    }
}

fn crop_json(c: &Crop) -> Value {
    let k = &c.sub_image.intrinsics;
    json!({
        "object": c.object,
        "tool": c.tool,
        "elapsed_s": c.elapsed_s,
        "offset": c.sub_image.offset,
        "size": [c.sub_image.width, c.sub_image.height],
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy},
    })
}

fn add_paths(entry: &mut Value, dir: &Path) {
    if let Value::Object(map) = entry {
        map.insert(
            "path".into(),
            json!(dir.join("rgb.png").display().to_string()),
        );
        map.insert("frame".into(), json!(dir.display().to_string()));
    }
}

/// `<parent>/<slug of object>`, with `-2`, `-3`… when two objects give the same slug.
fn unique_dir(parent: &Path, object: &str, used: &mut Vec<String>) -> PathBuf {
    let base = crop::slug(object);
    let mut name = base.clone();
    let mut n = 1;
    while used.contains(&name) {
        n += 1;
        name = format!("{base}-{n}");
    }
    used.push(name.clone());
    parent.join(name)
}

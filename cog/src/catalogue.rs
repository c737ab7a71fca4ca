//! The live registry as CoG sees it: what each tool needs and outputs (for validation), and the
//! registry JSON in the paper's format with measured times (for the prompt). The host builds
//! it from its `Registry`; this crate does not load plugins.

use serde_json::Value;

/// One registered tool.
#[derive(Clone, Debug, PartialEq)]
pub struct CatalogueTool {
    /// The tool's registered name, as a plan's `tool` names it.
    pub name: String,
    /// From the manifest's vocabulary: `rgb_image`, `depth_image`, `object_list`,
    /// `instruction`, `predefined_object_id`, `object`.
    pub inputs: Vec<String>,
    /// `points`, `vectors`, `pose`, `sub_image`, `state_machine` or `order`.
    pub output_kind: String,
    /// A points tool's names for its points, in order (empty: unnamed).
    pub point_names: Vec<String>,
}

impl CatalogueTool {
    /// A tool from its name, inputs and output kind (vocabularies as for the fields).
    pub fn new(name: &str, inputs: &[&str], output_kind: &str) -> CatalogueTool {
        CatalogueTool {
            name: name.to_string(),
            inputs: inputs.iter().map(|s| s.to_string()).collect(),
            output_kind: output_kind.to_string(),
            point_names: Vec::new(),
        }
    }

    /// Names the points the tool answers (builder style).
    pub fn with_point_names(mut self, names: &[&str]) -> CatalogueTool {
        self.point_names = names.iter().map(|s| s.to_string()).collect();
        self
    }
}

/// The registered tools: what plan validation checks a plan's tools against, and the registry
/// JSON the prompt shows.
#[derive(Clone, Debug, PartialEq)]
pub struct Catalogue {
    /// Every registered tool, in registry order; names are unique.
    pub tools: Vec<CatalogueTool>,
    /// `{"tool_registry": [...]}`, exactly as shown to the VLM.
    pub registry_json: Value,
}

impl Catalogue {
    /// A catalogue of `tools`, shown to the VLM as `registry_json`; the caller builds both
    /// from the same registry.
    pub fn new(tools: Vec<CatalogueTool>, registry_json: Value) -> Catalogue {
        Catalogue {
            tools,
            registry_json,
        }
    }

    /// The tool registered as `name`, if any.
    pub fn get(&self, name: &str) -> Option<&CatalogueTool> {
        self.tools.iter().find(|t| t.name == name)
    }

    /// The tools' names, in registry order.
    pub fn names(&self) -> Vec<&str> {
        self.tools.iter().map(|t| t.name.as_str()).collect()
    }
}

/// What the scene can give a tool. The plan itself supplies the object names (`object_list`,
/// `object`); a registered tool that takes `predefined_object_id` has its models in its own
/// config, so that input counts as supplied too.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Capabilities {
    /// The frame has an RGB image.
    pub rgb_image: bool,
    /// The frame has a depth image.
    pub depth_image: bool,
    /// A non-empty instruction.
    pub instruction: bool,
    /// The image's width and height in pixels, to check regions against; `None` skips those
    /// checks.
    pub image_size: Option<(u32, u32)>,
}

impl Capabilities {
    /// A frame directory (RGB and depth) and an instruction.
    pub fn frame(width: u32, height: u32, instruction: &str) -> Capabilities {
        Capabilities {
            rgb_image: true,
            depth_image: true,
            instruction: !instruction.trim().is_empty(),
            image_size: Some((width, height)),
        }
    }

    /// Whether `input` can be supplied, and if not, why not.
    ///
    /// # Errors
    /// [`Unsupplied::Missing`] for a known input this frame or task lacks,
    /// [`Unsupplied::Unknown`] for an input outside the vocabulary.
    pub fn supplies(&self, input: &str) -> Result<(), Unsupplied> {
        let missing = |why: &'static str| {
            Err(Unsupplied::Missing {
                input: input.to_string(),
                why,
            })
        };
        match input {
            "rgb_image" if !self.rgb_image => missing("the frame has no RGB image"),
            "depth_image" if !self.depth_image => missing("the frame has no depth image"),
            "instruction" if !self.instruction => missing("the instruction is empty"),
            "rgb_image"
            | "depth_image"
            | "instruction"
            | "object_list"
            | "object"
            | "predefined_object_id" => Ok(()),
            other => Err(Unsupplied::Unknown {
                input: other.to_string(),
            }),
        }
    }
}

/// A tool input the host cannot give (the text follows the tool's name in a plan problem).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Unsupplied {
    /// An input the host knows, which this frame or task lacks.
    #[error("needs {input}, but {why}")]
    Missing {
        /// The input's name (`depth_image`, …).
        input: String,
        /// Why it is missing ("the frame has no depth image").
        why: &'static str,
    },
    /// An input no host supplies.
    #[error("needs '{input}', an input this host does not know how to supply")]
    Unknown {
        /// The input's name, as the tool's manifest gives it.
        input: String,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_input_is_missing_from_this_frame_or_unknown_to_any_host() {
        let blind = Capabilities {
            rgb_image: true,
            depth_image: false,
            instruction: true,
            image_size: None,
        };
        assert_eq!(blind.supplies("rgb_image"), Ok(()));
        let missing = blind.supplies("depth_image").unwrap_err();
        assert!(matches!(missing, Unsupplied::Missing { .. }));
        assert_eq!(
            missing.to_string(),
            "needs depth_image, but the frame has no depth image"
        );
        let unknown = blind.supplies("lidar").unwrap_err();
        assert_eq!(
            unknown,
            Unsupplied::Unknown {
                input: "lidar".into()
            }
        );
        assert_eq!(
            unknown.to_string(),
            "needs 'lidar', an input this host does not know how to supply"
        );
    }
}

//! What a tool is: the registry entry the host shows the VLM, minus the measured time.

use crate::{Extraction, Representation, RepresentationKind, format};
use abi_stable::{
    StableAbi,
    std_types::{ROption, RString, RVec},
};
use serde_json::Value;
use std::fmt;

/// The inputs a tool may ask for. The names are the paper's registry vocabulary.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum InputKind {
    /// The RGB image of the frame ([`crate::Request::rgb`]).
    RgbImage,
    /// The depth image of the frame ([`crate::Request::depth`]).
    DepthImage,
    /// The names of the objects to look for, e.g. `["red block", "green block"]`.
    ObjectList,
    /// The free-text task instruction.
    Instruction,
    /// An id naming a known object model (e.g. a PLY in the tool's config).
    PredefinedObjectId,
    /// One object name.
    Object,
}

impl InputKind {
    /// Every input kind, in declaration order.
    pub const ALL: [InputKind; 6] = [
        InputKind::RgbImage,
        InputKind::DepthImage,
        InputKind::ObjectList,
        InputKind::Instruction,
        InputKind::PredefinedObjectId,
        InputKind::Object,
    ];

    /// The kind's registry name, e.g. `rgb_image`.
    pub fn as_str(self) -> &'static str {
        match self {
            InputKind::RgbImage => "rgb_image",
            InputKind::DepthImage => "depth_image",
            InputKind::ObjectList => "object_list",
            InputKind::Instruction => "instruction",
            InputKind::PredefinedObjectId => "predefined_object_id",
            InputKind::Object => "object",
        }
    }

    /// The kind named `name` (exact, as [`InputKind::as_str`] spells it), or `None` if unknown.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.as_str() == name)
    }

    /// Inputs through which the caller names the objects to extract.
    pub fn names_objects(self) -> bool {
        matches!(
            self,
            InputKind::ObjectList | InputKind::PredefinedObjectId | InputKind::Object
        )
    }
}

impl fmt::Display for InputKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A tool's self-description.
///
/// Inputs and the output kind cross the ABI as strings, not enums, so that a plugin built
/// against a newer vocabulary gets a clear "unknown input kind" from the host instead of an
/// opaque layout mismatch. Build one with [`Manifest::new`] and the typed setters.
#[repr(C)]
#[derive(StableAbi, Clone, Debug, PartialEq)]
pub struct Manifest {
    /// Unique in a registry, e.g. `CenterPointExtractor`.
    pub name: RString,
    /// The tool's version, free text (must not be blank).
    pub version: RString,
    /// Names from [`InputKind`].
    pub inputs: RVec<RString>,
    /// A name from [`RepresentationKind`].
    pub output_kind: RString,
    /// The paper's `output` field: `"name : what it is, in which frame"`.
    pub output_description: RString,
    /// The paper's `output_format` field, as JSON text.
    pub output_format: RString,
    /// The paper's `implementation_summary`: one line on how the tool works.
    pub summary: RString,
    /// Expected seconds per call, shown until the host has measured one.
    pub exec_time_prior_s: ROption<f64>,
    /// For a points tool whose points mean the same thing every call (a box's corners, a
    /// mug's handle and rim): one name per point, in the order the tool answers them. Empty
    /// when the points are not named. Constraint code reads them as
    /// `reps["box"].named["front_left"]`; every answer then has exactly this many points.
    pub point_names: RVec<RString>,
}

impl Manifest {
    /// A manifest with a name and version; fill the rest with the setters.
    pub fn new(name: &str, version: &str) -> Self {
        Manifest {
            name: name.into(),
            version: version.into(),
            inputs: RVec::new(),
            output_kind: RString::new(),
            output_description: RString::new(),
            output_format: RString::new(),
            summary: RString::new(),
            exec_time_prior_s: ROption::RNone,
            point_names: RVec::new(),
        }
    }

    /// Names each point a points tool answers, in order (see [`Manifest::point_names`]).
    pub fn point_names(mut self, names: &[&str]) -> Self {
        self.point_names = names.iter().map(|n| RString::from(*n)).collect();
        self
    }

    /// Declares the inputs the tool uses (replaces any declared before).
    pub fn inputs(mut self, inputs: &[InputKind]) -> Self {
        self.inputs = inputs.iter().map(|i| RString::from(i.as_str())).collect();
        self
    }

    /// Declares the output kind and its description (the paper's `output` field).
    pub fn output(mut self, kind: RepresentationKind, description: &str) -> Self {
        self.output_kind = kind.as_str().into();
        self.output_description = description.into();
        self
    }

    /// Declares the output format template (the paper's `output_format`), e.g.
    /// `[{"x": "float", "y": "float", "z": "float"}]`.
    pub fn format(mut self, format: Value) -> Self {
        self.output_format = format.to_string().into();
        self
    }

    /// Sets the one-line implementation summary.
    pub fn summary(mut self, summary: &str) -> Self {
        self.summary = summary.into();
        self
    }

    /// Sets the expected seconds per call, shown until the host has measured one.
    pub fn prior_s(mut self, seconds: f64) -> Self {
        self.exec_time_prior_s = ROption::RSome(seconds);
        self
    }

    /// The declared inputs that are in the vocabulary.
    pub fn input_kinds(&self) -> Vec<InputKind> {
        self.inputs
            .iter()
            .filter_map(|i| InputKind::parse(i))
            .collect()
    }

    /// True if the manifest declares `input`.
    pub fn needs(&self, input: InputKind) -> bool {
        self.inputs.iter().any(|i| i == input.as_str())
    }

    /// The declared output kind, or `None` if it is not in the vocabulary.
    pub fn kind(&self) -> Option<RepresentationKind> {
        RepresentationKind::parse(&self.output_kind)
    }

    /// The output format parsed, if it parses.
    pub fn format_json(&self) -> Option<Value> {
        serde_json::from_str(&self.output_format).ok()
    }

    /// Everything wrong with this manifest, one sentence each; empty when it is valid.
    pub fn problems(&self) -> Vec<String> {
        let mut problems = Vec::new();
        let name = self.name.trim();
        if name.is_empty() {
            problems.push("name is empty".to_string());
        } else if !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            problems.push(format!(
                "name '{name}' must be letters, digits, '_' or '-' only"
            ));
        }
        if self.version.trim().is_empty() {
            problems.push("version is empty".to_string());
        }
        if self.inputs.is_empty() {
            problems.push("declares no inputs".to_string());
        }
        let known: Vec<&str> = InputKind::ALL.iter().map(|k| k.as_str()).collect();
        for (i, input) in self.inputs.iter().enumerate() {
            if InputKind::parse(input).is_none() {
                problems.push(format!(
                    "unknown input kind '{input}' (known: {})",
                    known.join(", ")
                ));
            }
            if self.inputs.iter().take(i).any(|j| j == input) {
                problems.push(format!("input '{input}' is declared twice"));
            }
        }
        let kind = self.kind();
        if kind.is_none() {
            let kinds: Vec<&str> = RepresentationKind::ALL.iter().map(|k| k.as_str()).collect();
            problems.push(format!(
                "unknown output kind '{}' (known: {})",
                self.output_kind,
                kinds.join(", ")
            ));
        }
        if self.output_description.trim().is_empty() {
            problems.push("output description is empty".to_string());
        }
        match serde_json::from_str::<Value>(&self.output_format) {
            Err(e) => problems.push(format!("output format is not JSON: {e}")),
            Ok(template) => {
                if let Some(kind) = kind
                    && let Err(why) = format::describes(&template, kind)
                {
                    problems.push(format!("output format does not describe {kind}: {why}"));
                }
            }
        }
        problems.extend(self.point_name_problems(kind));
        if self.summary.trim().is_empty() {
            problems.push("implementation summary is empty".to_string());
        }
        if let ROption::RSome(prior) = self.exec_time_prior_s
            && !(prior.is_finite() && prior >= 0.0)
        {
            problems.push(format!(
                "execution-time prior {prior} is not a non-negative number"
            ));
        }
        problems
    }

    fn point_name_problems(&self, kind: Option<RepresentationKind>) -> Vec<String> {
        let mut problems = Vec::new();
        if self.point_names.is_empty() {
            return problems;
        }
        if kind.is_some_and(|k| k != RepresentationKind::Points) {
            problems.push(format!(
                "point names are declared but the output kind is {}, not points",
                self.output_kind
            ));
        }
        for (i, name) in self.point_names.iter().enumerate() {
            if name.trim().is_empty() {
                problems.push(format!("point name {} is blank", i + 1));
            } else if self.point_names.iter().take(i).any(|n| n == name) {
                problems.push(format!("point name '{name}' is declared twice"));
            }
        }
        if let Some(length) = self.format_json().as_ref().and_then(format::fixed_length)
            && length != self.point_names.len()
        {
            problems.push(format!(
                "{} point names for an output format of {length} points",
                self.point_names.len()
            ));
        }
        problems
    }

    /// Everything wrong with `extraction` as this tool's answer to a request for `asked`
    /// (empty: the tool names its own objects): [`Extraction::problems`] for the declared
    /// kind, and a points count that differs from the declared [`Manifest::point_names`].
    /// The host runs this on every result.
    pub fn answer_problems(&self, extraction: &Extraction, asked: &[&str]) -> Vec<String> {
        let Some(kind) = self.kind() else {
            return vec![format!("unknown output kind '{}'", self.output_kind)];
        };
        let mut problems = extraction.problems(kind, asked);
        if !self.point_names.is_empty() {
            for o in extraction.objects.iter() {
                if let Representation::Points(points) = &o.representation
                    && points.len() != self.point_names.len()
                {
                    problems.push(format!(
                        "'{}' has {} points but the tool names {} ({})",
                        o.object,
                        points.len(),
                        self.point_names.len(),
                        self.point_names
                            .iter()
                            .map(RString::as_str)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ));
                }
            }
        }
        problems
    }
}

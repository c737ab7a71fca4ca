//! The serialised forms of what crosses the worker-process boundary: the plugin's manifest,
//! its answer and its errors, converted to and from the ABI's types.
//!
//! Every `f64` travels as its bit pattern ([`Bits`]): exact, and a NaN or infinity a plugin
//! returned reaches the host unchanged, so the host's checks of an answer
//! ([`Extraction::problems`]) report it as garbage exactly as they do in process (JSON itself
//! has no NaN, and decimal text may not round-trip the last bit).

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as BASE64;
use serde::{Deserialize, Serialize};
use trex_plugin_api::{
    ErrorKind, Extraction, Intrinsics, Manifest, MissingObject, ObjectRepresentation, PluginError,
    Point3, Pose, Representation, StateMachine, SubImage, Transition, Vector3,
    std_types::{ROption, RString, RVec},
};

/// An `f64` as its IEEE-754 bits.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(transparent)]
pub struct Bits(u64);

impl From<f64> for Bits {
    fn from(value: f64) -> Self {
        Bits(value.to_bits())
    }
}

impl From<Bits> for f64 {
    fn from(bits: Bits) -> Self {
        f64::from_bits(bits.0)
    }
}

/// Each element of an array as [`Bits`].
pub fn bits_of<const N: usize>(values: [f64; N]) -> [Bits; N] {
    values.map(Bits::from)
}

/// The `f64`s an array of [`Bits`] stands for.
pub fn f64s_of<const N: usize>(bits: [Bits; N]) -> [f64; N] {
    bits.map(f64::from)
}

/// A [`PluginError`].
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct WireError {
    kind: WireKind,
    message: String,
    object: Option<String>,
}

#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
enum WireKind {
    BadInput,
    NotFound,
    Internal,
}

impl From<&PluginError> for WireError {
    fn from(error: &PluginError) -> Self {
        WireError {
            kind: match error.kind {
                ErrorKind::BadInput => WireKind::BadInput,
                ErrorKind::NotFound => WireKind::NotFound,
                ErrorKind::Internal => WireKind::Internal,
            },
            message: error.message.to_string(),
            object: error.object().map(str::to_string),
        }
    }
}

impl From<WireError> for PluginError {
    fn from(error: WireError) -> Self {
        let kind = match error.kind {
            WireKind::BadInput => ErrorKind::BadInput,
            WireKind::NotFound => ErrorKind::NotFound,
            WireKind::Internal => ErrorKind::Internal,
        };
        let plugin = PluginError::new(kind, error.message);
        match error.object {
            Some(object) => plugin.for_object(&object),
            None => plugin,
        }
    }
}

/// A [`Manifest`], field for field.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct WireManifest {
    name: String,
    version: String,
    inputs: Vec<String>,
    output_kind: String,
    output_description: String,
    output_format: String,
    summary: String,
    exec_time_prior_s: Option<Bits>,
    point_names: Vec<String>,
}

impl From<&Manifest> for WireManifest {
    fn from(m: &Manifest) -> Self {
        WireManifest {
            name: m.name.to_string(),
            version: m.version.to_string(),
            inputs: m.inputs.iter().map(RString::to_string).collect(),
            output_kind: m.output_kind.to_string(),
            output_description: m.output_description.to_string(),
            output_format: m.output_format.to_string(),
            summary: m.summary.to_string(),
            exec_time_prior_s: m.exec_time_prior_s.into_option().map(Bits::from),
            point_names: m.point_names.iter().map(RString::to_string).collect(),
        }
    }
}

impl From<WireManifest> for Manifest {
    fn from(m: WireManifest) -> Self {
        Manifest {
            name: m.name.into(),
            version: m.version.into(),
            inputs: m.inputs.into_iter().map(RString::from).collect(),
            output_kind: m.output_kind.into(),
            output_description: m.output_description.into(),
            output_format: m.output_format.into(),
            summary: m.summary.into(),
            exec_time_prior_s: m.exec_time_prior_s.map(f64::from).into(),
            point_names: m.point_names.into_iter().map(RString::from).collect(),
        }
    }
}

/// An [`Extraction`].
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct WireExtraction {
    objects: Vec<WireObject>,
    /// `(object, reason)` of each object not found.
    missing: Vec<(String, String)>,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
struct WireObject {
    object: String,
    representation: WireRepresentation,
    score: Option<Bits>,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
enum WireRepresentation {
    Points(Vec<[Bits; 3]>),
    /// Start and end of each vector.
    Vectors(Vec<[[Bits; 3]; 2]>),
    Pose([Bits; 16]),
    SubImage {
        offset: [u32; 2],
        width: u32,
        height: u32,
        /// The RGB8 bytes, base64: a third of the size of a JSON array of numbers.
        rgb_base64: String,
        /// `fx, fy, cx, cy`.
        intrinsics: [Bits; 4],
    },
    StateMachine {
        states: Vec<String>,
        current: String,
        /// `(from, to, trigger)` of each transition.
        transitions: Vec<(String, String, String)>,
    },
    Order(Vec<String>),
}

fn point_bits(p: &Point3) -> [Bits; 3] {
    bits_of(p.to_array())
}

fn point_of(bits: [Bits; 3]) -> Point3 {
    let [x, y, z] = f64s_of(bits);
    Point3 { x, y, z }
}

impl From<&Extraction> for WireExtraction {
    fn from(extraction: &Extraction) -> Self {
        WireExtraction {
            objects: extraction
                .objects
                .iter()
                .map(|o| WireObject {
                    object: o.object.to_string(),
                    representation: WireRepresentation::from(&o.representation),
                    score: o.score.into_option().map(Bits::from),
                })
                .collect(),
            missing: extraction
                .missing
                .iter()
                .map(|m| (m.object.to_string(), m.reason.to_string()))
                .collect(),
        }
    }
}

impl From<&Representation> for WireRepresentation {
    fn from(representation: &Representation) -> Self {
        match representation {
            Representation::Points(points) => {
                WireRepresentation::Points(points.iter().map(point_bits).collect())
            }
            Representation::Vectors(vectors) => WireRepresentation::Vectors(
                vectors
                    .iter()
                    .map(|v| [point_bits(&v.start), point_bits(&v.end)])
                    .collect(),
            ),
            Representation::Pose(pose) => WireRepresentation::Pose(bits_of(pose.matrix)),
            Representation::SubImage(s) => {
                let k = s.intrinsics;
                WireRepresentation::SubImage {
                    offset: s.offset,
                    width: s.width,
                    height: s.height,
                    rgb_base64: BASE64.encode(s.rgb.as_slice()),
                    intrinsics: bits_of([k.fx, k.fy, k.cx, k.cy]),
                }
            }
            Representation::StateMachine(m) => WireRepresentation::StateMachine {
                states: m.states.iter().map(RString::to_string).collect(),
                current: m.current.to_string(),
                transitions: m
                    .transitions
                    .iter()
                    .map(|t| (t.from.to_string(), t.to.to_string(), t.trigger.to_string()))
                    .collect(),
            },
            Representation::Order(order) => {
                WireRepresentation::Order(order.iter().map(RString::to_string).collect())
            }
        }
    }
}

impl TryFrom<WireExtraction> for Extraction {
    /// Why the worker's message is unusable (a sub-image whose bytes are not base64).
    type Error = String;

    fn try_from(wire: WireExtraction) -> Result<Self, String> {
        let objects = wire
            .objects
            .into_iter()
            .map(|o| {
                Ok(ObjectRepresentation {
                    object: o.object.into(),
                    representation: o.representation.try_into()?,
                    score: ROption::from(o.score.map(f64::from)),
                })
            })
            .collect::<Result<RVec<_>, String>>()?;
        let missing = wire
            .missing
            .into_iter()
            .map(|(object, reason)| MissingObject {
                object: object.into(),
                reason: reason.into(),
            })
            .collect();
        Ok(Extraction { objects, missing })
    }
}

impl TryFrom<WireRepresentation> for Representation {
    type Error = String;

    fn try_from(wire: WireRepresentation) -> Result<Self, String> {
        Ok(match wire {
            WireRepresentation::Points(points) => {
                Representation::Points(points.into_iter().map(point_of).collect())
            }
            WireRepresentation::Vectors(vectors) => Representation::Vectors(
                vectors
                    .into_iter()
                    .map(|[start, end]| Vector3 {
                        start: point_of(start),
                        end: point_of(end),
                    })
                    .collect(),
            ),
            WireRepresentation::Pose(matrix) => Representation::Pose(Pose {
                matrix: f64s_of(matrix),
            }),
            WireRepresentation::SubImage {
                offset,
                width,
                height,
                rgb_base64,
                intrinsics,
            } => {
                let rgb = BASE64
                    .decode(rgb_base64)
                    .map_err(|e| format!("a sub-image's bytes are not base64: {e}"))?;
                let [fx, fy, cx, cy] = f64s_of(intrinsics);
                Representation::SubImage(SubImage {
                    offset,
                    width,
                    height,
                    rgb: rgb.into(),
                    intrinsics: Intrinsics { fx, fy, cx, cy },
                })
            }
            WireRepresentation::StateMachine {
                states,
                current,
                transitions,
            } => Representation::StateMachine(StateMachine {
                states: states.into_iter().map(RString::from).collect(),
                current: current.into(),
                transitions: transitions
                    .into_iter()
                    .map(|(from, to, trigger)| Transition {
                        from: from.into(),
                        to: to.into(),
                        trigger: trigger.into(),
                    })
                    .collect(),
            }),
            WireRepresentation::Order(order) => {
                Representation::Order(order.into_iter().map(RString::from).collect())
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(extraction: &Extraction) -> Extraction {
        let json = serde_json::to_string(&WireExtraction::from(extraction)).unwrap();
        let wire: WireExtraction = serde_json::from_str(&json).unwrap();
        Extraction::try_from(wire).unwrap()
    }

    #[test]
    fn every_representation_round_trips_exactly() {
        let mut pose = trex_plugin_api::IDENTITY;
        pose[3] = 0.1 + 0.2; // not representable in short decimal text
        let extraction = Extraction::new()
            .with(
                "a",
                Representation::Points(vec![Point3::new(1.0 / 3.0, -0.0, 5e-324)].into()),
            )
            .with(
                "b",
                Representation::Vectors(
                    vec![Vector3 {
                        start: Point3::new(0.0, 0.0, 0.0),
                        end: Point3::new(f64::MAX, 1e-300, 2.0),
                    }]
                    .into(),
                ),
            )
            .with("c", Representation::Pose(Pose { matrix: pose }))
            .with(
                "d",
                Representation::SubImage(SubImage {
                    offset: [3, 4],
                    width: 1,
                    height: 2,
                    rgb: vec![0, 1, 2, 253, 254, 255].into(),
                    intrinsics: Intrinsics {
                        fx: 600.5,
                        fy: 600.25,
                        cx: 0.1,
                        cy: 0.7,
                    },
                }),
            )
            .with(
                "e",
                Representation::StateMachine(StateMachine {
                    states: vec!["open".into(), "closed".into()].into(),
                    current: "open".into(),
                    transitions: vec![Transition {
                        from: "open".into(),
                        to: "closed".into(),
                        trigger: "push".into(),
                    }]
                    .into(),
                }),
            )
            .with(
                "f",
                Representation::Order(vec!["x".into(), "y".into()].into()),
            );
        let mut scored = extraction.clone();
        scored.objects[0].score = ROption::RSome(0.1 + 0.7);
        scored.push_missing("g", "no green pixels");
        assert_eq!(round_trip(&scored), scored);
    }

    #[test]
    fn non_finite_numbers_survive_for_the_hosts_checks() {
        let extraction = Extraction::new().with(
            "a",
            Representation::Points(vec![Point3::new(f64::NAN, f64::INFINITY, 1.0)].into()),
        );
        let back = round_trip(&extraction);
        let problems = back.problems(trex_plugin_api::RepresentationKind::Points, &["a"]);
        assert!(
            problems.iter().any(|p| p.contains("non-finite")),
            "{problems:?}"
        );
    }

    #[test]
    fn errors_and_manifests_round_trip() {
        let error = PluginError::not_found("red block", "no red pixels");
        assert_eq!(PluginError::from(WireError::from(&error)), error);
        let manifest = Manifest::new("T", "1.0")
            .prior_s(0.1 + 0.2)
            .point_names(&["handle", "rim"]);
        assert_eq!(Manifest::from(WireManifest::from(&manifest)), manifest);
    }
}

//! # PositionStateEstimator
//!
//! A state machine per object without a VLM: the states and transitions are configured per
//! object in the registry file, and the current state is read off the object's measured
//! position. The object is found by colour (the colour word in its name, or a configured
//! `colors."<object>"` range: the shared [`Segmenter`]); its position is the area-weighted
//! centroid of its visible surface, depth outliers removed, in the world frame (the request's
//! `world_from_camera`). Its distance from a reference — a fixed world point, or another
//! object measured in the same frame — along a configured world axis (or straight-line, with
//! no axis) is compared with increasing thresholds: below the first it is in the first state,
//! between the first and the second in the second, and so on.
//!
//! ```toml
//! [config.objects."orange drawer"]
//! states = ["closed", "open"]
//! transitions = [{from = "closed", to = "open", trigger = "pull the handle"}]
//! reference = [0.75, 0.04, 0.0]   # or the name of another object: "green cabinet"
//! axis = [-1.0, 0.0, 0.0]         # optional; without it the straight-line distance
//! thresholds = [0.205]            # metres, increasing, one fewer than the states
//! ```
//!
//! An object with no configuration is bad input (the message says which are configured); an
//! object or reference object that is not seen is `not found`.

use nalgebra::{Matrix4, Vector3, Vector4};
use serde_json::{Map, Value, json};
use trex_plugin_api::std_types::{RString, RVec};
use trex_plugin_api::{
    Extraction, Host, InputKind, LogLevel, Manifest, Plugin, PluginError, Representation,
    RepresentationKind, Request, StateMachine, Transition, export_plugin,
};
use trex_vision::config::{Config, ConfigError, object_key};
use trex_vision::geometry::{area_weight, weighted_mean};
use trex_vision::segment::{SEGMENT_KEYS, Segmenter, distinct_objects};

/// The registry name.
pub const NAME: &str = "PositionStateEstimator";

/// The config key of the per-object table.
const OBJECTS_KEY: &str = "objects";
/// The keys of one object's entry.
const OBJECT_KEYS: &[&str] = &["states", "transitions", "reference", "axis", "thresholds"];

/// The tool, opened with its config.
#[derive(Debug)]
pub struct PositionState {
    segmenter: Segmenter,
    /// By object key (lower-cased, trimmed name), in the config's order.
    objects: Vec<(String, Configured)>,
}

/// One object's configured machine and how its position decides the state.
#[derive(Clone, Debug, PartialEq)]
pub struct Configured {
    /// The states, in the order of the distance ranges they hold for.
    pub states: Vec<String>,
    /// The transitions between them.
    pub transitions: Vec<(String, String, String)>,
    /// Where the distance is measured from.
    pub reference: Reference,
    /// The unit world direction the distance is measured along; `None`: straight-line.
    pub axis: Option<Vector3<f64>>,
    /// Increasing; `states[i]` holds while `thresholds[i-1] <= distance < thresholds[i]`.
    pub thresholds: Vec<f64>,
}

/// Where an object's distance is measured from.
#[derive(Clone, Debug, PartialEq)]
pub enum Reference {
    /// A fixed point in the world frame.
    Point(Vector3<f64>),
    /// Another object, found and measured in the same frame.
    Object(String),
}

impl Configured {
    /// The state that holds at `distance`.
    pub fn state_at(&self, distance: f64) -> &str {
        let index = self.thresholds.iter().filter(|t| distance >= **t).count();
        &self.states[index]
    }

    /// The distance of `position` from `reference`, along the axis if there is one.
    pub fn distance(&self, position: Vector3<f64>, reference: Vector3<f64>) -> f64 {
        let offset = position - reference;
        match self.axis {
            Some(axis) => offset.dot(&axis),
            None => offset.norm(),
        }
    }
}

impl Plugin for PositionState {
    fn manifest() -> Manifest {
        Manifest::new(NAME, env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::DepthImage, InputKind::ObjectList])
            .output(
                RepresentationKind::StateMachine,
                "task_relevant_state_machine : each object's configured states (e.g., {\"drawer\": [\"closed\",\"open\"]}) and transitions, with the state it is in now as its measured position says",
            )
            .format(json!({
                "type": "dict",
                "shape": {
                    "object_id": ["state1", "state2", "..."],
                    "transitions": [{"from": "state", "to": "state", "trigger": "string"}, "..."]
                }
            }))
            .summary(
                "Per object, states and transitions configured in the registry; the current state \
                 from the object's measured position (colour segmentation, the centroid of its \
                 back-projected surface in the world frame): its distance from a configured \
                 reference point or object, along a configured axis, against configured \
                 thresholds. No VLM.",
            )
            // Measured: under 1 ms per object on 640×480 in release
            // (`cargo bench -p trex-position-state`).
            .prior_s(0.002)
    }

    fn open(config: &Value) -> Result<Self, PluginError> {
        let mut keys: Vec<&str> = SEGMENT_KEYS.to_vec();
        keys.push(OBJECTS_KEY);
        let config = Config::new(config, &keys)?;
        let table = config
            .table(OBJECTS_KEY)?
            .ok_or_else(|| ConfigError::Missing {
                key: OBJECTS_KEY.to_string(),
                why: "configure each object's states as [config.objects.\"<object>\"]".to_string(),
            })?;
        let mut objects: Vec<(String, Configured)> = Vec::with_capacity(table.len());
        for (name, entry) in table {
            let key = object_key(name);
            if objects.iter().any(|(k, _)| *k == key) {
                return Err(invalid(
                    &format!("{OBJECTS_KEY}.\"{name}\""),
                    "another entry names the same object (names are case-insensitive)",
                )
                .into());
            }
            objects.push((key, parse_object(name, entry)?));
        }
        Ok(PositionState {
            segmenter: Segmenter::from_config(&config)?,
            objects,
        })
    }

    fn extract(&self, request: &Request<'_>, host: &Host<'_>) -> Result<Extraction, PluginError> {
        let objects = distinct_objects(request);
        // Every name must be configured and readable before any work.
        for object in &objects {
            self.configured(object)?;
        }
        // Object by object: one not seen is missing, the others are answered.
        Extraction::per_object(objects.iter().copied(), |object| {
            let machine = self.configured(object)?;
            let position = self.position(request, object)?;
            let reference = match &machine.reference {
                Reference::Point(point) => *point,
                Reference::Object(other) => self.position(request, other).map_err(|e| {
                    PluginError::not_found(
                        object,
                        format!("its reference object '{other}' is not seen: {}", e.message),
                    )
                })?,
            };
            let distance = machine.distance(position, reference);
            let state = machine.state_at(distance);
            host.log(
                LogLevel::Debug,
                &format!("{NAME}: '{object}' is {distance:.3} m from its reference: {state}"),
            );
            Ok((
                Representation::StateMachine(machine_of(machine, state)),
                None,
            ))
        })
    }
}

export_plugin!(PositionState);

impl PositionState {
    /// The configuration of `object`, or bad input naming the configured objects.
    fn configured(&self, object: &str) -> Result<&Configured, PluginError> {
        let key = object_key(object);
        self.objects
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, c)| c)
            .ok_or_else(|| {
                let known: Vec<&str> = self.objects.iter().map(|(k, _)| k.as_str()).collect();
                PluginError::bad_input(format!(
                    "'{object}' has no configured states: add [config.{OBJECTS_KEY}.\"{object}\"] \
                     to the registry file (configured: {})",
                    known.join(", ")
                ))
                .for_object(object)
            })
    }

    /// The world-frame centroid of `object`'s visible surface.
    fn position(&self, request: &Request<'_>, object: &str) -> Result<Vector3<f64>, PluginError> {
        let (_, surface) = self.segmenter.object_surface(request, object)?;
        let centre = weighted_mean(&surface.points, area_weight).ok_or_else(|| {
            PluginError::not_found(object, "no depth readings left on its surface")
        })?;
        let world_from_camera = Matrix4::from_row_slice(&request.world_from_camera);
        let world = world_from_camera * Vector4::new(centre.x, centre.y, centre.z, 1.0);
        Ok(world.xyz())
    }
}

/// The answer for one object: its configured machine in `state`.
fn machine_of(machine: &Configured, state: &str) -> StateMachine {
    StateMachine {
        states: machine
            .states
            .iter()
            .map(|s| RString::from(s.as_str()))
            .collect::<RVec<_>>(),
        current: RString::from(state),
        transitions: machine
            .transitions
            .iter()
            .map(|(from, to, trigger)| Transition {
                from: RString::from(from.as_str()),
                to: RString::from(to.as_str()),
                trigger: RString::from(trigger.as_str()),
            })
            .collect(),
    }
}

fn invalid(key: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        reason: reason.into(),
    }
}

/// One `[config.objects."<name>"]` entry, every error naming its key.
fn parse_object(name: &str, entry: &Value) -> Result<Configured, ConfigError> {
    let at = |field: &str| format!("{OBJECTS_KEY}.\"{name}\".{field}");
    let Value::Object(entry) = entry else {
        return Err(invalid(
            &format!("{OBJECTS_KEY}.\"{name}\""),
            format!("must be a table of {}, got {entry}", OBJECT_KEYS.join(", ")),
        ));
    };
    if let Some(key) = entry.keys().find(|k| !OBJECT_KEYS.contains(&k.as_str())) {
        return Err(invalid(
            &at(key),
            format!("unknown key (known: {})", OBJECT_KEYS.join(", ")),
        ));
    }
    let states = parse_states(entry, &at("states"))?;
    let transitions = parse_transitions(entry, &states, &at("transitions"))?;
    let reference = match entry.get("reference") {
        None => {
            return Err(invalid(
                &at("reference"),
                "is required: a world point [x, y, z] or an object's name",
            ));
        }
        Some(Value::String(other)) if !other.trim().is_empty() => {
            if object_key(other) == object_key(name) {
                return Err(invalid(
                    &at("reference"),
                    "an object cannot be its own reference",
                ));
            }
            Reference::Object(other.clone())
        }
        Some(value) => Reference::Point(vector(value, &at("reference"))?),
    };
    let axis = match entry.get("axis") {
        None => None,
        Some(value) => {
            let axis = vector(value, &at("axis"))?;
            let length = axis.norm();
            if length < 1e-9 {
                return Err(invalid(&at("axis"), "has no direction (zero length)"));
            }
            Some(axis / length)
        }
    };
    let thresholds = parse_thresholds(entry, states.len(), &at("thresholds"))?;
    Ok(Configured {
        states,
        transitions,
        reference,
        axis,
        thresholds,
    })
}

fn parse_states(entry: &Map<String, Value>, key: &str) -> Result<Vec<String>, ConfigError> {
    let items = entry
        .get("states")
        .and_then(Value::as_array)
        .ok_or_else(|| invalid(key, "is required: two or more state names"))?;
    let mut states: Vec<String> = Vec::with_capacity(items.len());
    for item in items {
        match item.as_str().map(str::trim) {
            Some(state) if !state.is_empty() => {
                if states.iter().any(|s| s == state) {
                    return Err(invalid(key, format!("'{state}' is listed twice")));
                }
                states.push(state.to_string());
            }
            _ => {
                return Err(invalid(
                    key,
                    format!("must hold non-empty strings, got {item}"),
                ));
            }
        }
    }
    if states.len() < 2 {
        return Err(invalid(key, "needs two or more states"));
    }
    Ok(states)
}

fn parse_transitions(
    entry: &Map<String, Value>,
    states: &[String],
    key: &str,
) -> Result<Vec<(String, String, String)>, ConfigError> {
    let Some(value) = entry.get("transitions") else {
        return Ok(Vec::new());
    };
    let items = value
        .as_array()
        .ok_or_else(|| invalid(key, "must be a list of {from, to, trigger} tables"))?;
    let mut transitions = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        let at = format!("{key}[{i}]");
        let field = |name: &str| {
            item.get(name)
                .and_then(Value::as_str)
                .map(str::to_string)
                .ok_or_else(|| invalid(&format!("{at}.{name}"), "is required: a string"))
        };
        let (from, to, trigger) = (field("from")?, field("to")?, field("trigger")?);
        for (name, state) in [("from", &from), ("to", &to)] {
            if !states.contains(state) {
                return Err(invalid(
                    &format!("{at}.{name}"),
                    format!("'{state}' is not one of the states {states:?}"),
                ));
            }
        }
        transitions.push((from, to, trigger));
    }
    Ok(transitions)
}

fn parse_thresholds(
    entry: &Map<String, Value>,
    states: usize,
    key: &str,
) -> Result<Vec<f64>, ConfigError> {
    let need = format!(
        "{} increasing distances in metres, one fewer than the states",
        states - 1
    );
    let items = entry
        .get("thresholds")
        .and_then(Value::as_array)
        .ok_or_else(|| invalid(key, format!("is required: {need}")))?;
    let thresholds: Vec<f64> = items
        .iter()
        .map(|v| v.as_f64().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| invalid(key, format!("must be {need}")))?;
    if thresholds.len() != states - 1 || thresholds.windows(2).any(|w| w[0] >= w[1]) {
        return Err(invalid(key, format!("must be {need}, got {thresholds:?}")));
    }
    Ok(thresholds)
}

/// `[x, y, z]` as a vector.
fn vector(value: &Value, key: &str) -> Result<Vector3<f64>, ConfigError> {
    let xyz: Option<Vec<f64>> =
        value
            .as_array()
            .filter(|items| items.len() == 3)
            .and_then(|items| {
                items
                    .iter()
                    .map(|v| v.as_f64().filter(|x| x.is_finite()))
                    .collect()
            });
    xyz.map(|v| Vector3::new(v[0], v[1], v[2]))
        .ok_or_else(|| invalid(key, format!("must be [x, y, z] in metres, got {value}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use trex_plugin_api::ErrorKind;

    fn drawer(entry: Value) -> Value {
        json!({"objects": {"orange drawer": entry}})
    }

    fn good() -> Value {
        json!({
            "states": ["closed", "half open", "open"],
            "transitions": [{"from": "closed", "to": "open", "trigger": "pull the handle"}],
            "reference": [0.75, 0.04, 0.0],
            "axis": [-2.0, 0.0, 0.0],
            "thresholds": [0.17, 0.24]
        })
    }

    #[test]
    fn the_manifest_is_valid() {
        let m = PositionState::manifest();
        assert_eq!(m.problems(), Vec::<String>::new());
        assert_eq!(m.name, NAME);
    }

    #[test]
    fn a_configured_object_reads_its_state_off_the_distance() {
        let tool = PositionState::open(&drawer(good())).expect("opens");
        let machine = tool
            .configured("Orange Drawer")
            .expect("configured, any case");
        assert_eq!(machine.axis, Some(Vector3::new(-1.0, 0.0, 0.0)));
        let reference = Vector3::new(0.75, 0.04, 0.0);
        let at = |x: f64| machine.state_at(machine.distance(Vector3::new(x, 0.1, 0.2), reference));
        assert_eq!(at(0.62), "closed"); // 0.13 m out
        assert_eq!(at(0.55), "half open"); // 0.20 m
        assert_eq!(at(0.45), "open"); // 0.30 m
        // Without an axis, the straight-line distance.
        let mut entry = good();
        entry.as_object_mut().unwrap().remove("axis");
        let tool = PositionState::open(&drawer(entry)).expect("opens");
        let machine = tool.configured("orange drawer").expect("configured");
        assert_eq!(
            machine.distance(Vector3::new(0.0, 3.0, 4.0), Vector3::zeros()),
            5.0
        );
    }

    #[test]
    fn config_errors_name_the_key() {
        let with = |field: &str, value: Value| {
            let mut entry = good();
            entry[field] = value;
            drawer(entry)
        };
        let without = |field: &str| {
            let mut entry = good();
            entry.as_object_mut().unwrap().remove(field);
            drawer(entry)
        };
        let cases = [
            (json!({}), "'objects'"),
            (json!({"objects": [], "colors": {}}), "'objects'"),
            (json!({"object": {}}), "'object'"),
            (drawer(json!(3)), "objects.\"orange drawer\""),
            (with("state", json!(1)), "objects.\"orange drawer\".state'"),
            (without("states"), ".states'"),
            (with("states", json!(["closed"])), ".states'"),
            (
                with("states", json!(["closed", "closed", "open"])),
                "listed twice",
            ),
            (with("states", json!(["closed", 2, "open"])), ".states'"),
            (
                with(
                    "transitions",
                    json!([{"from": "shut", "to": "open", "trigger": "t"}]),
                ),
                ".transitions[0].from'",
            ),
            (
                with("transitions", json!([{"from": "closed", "to": "open"}])),
                ".transitions[0].trigger'",
            ),
            (without("reference"), ".reference'"),
            (with("reference", json!([1, 2])), ".reference'"),
            (
                with("reference", json!("Orange drawer")),
                "its own reference",
            ),
            (with("axis", json!([0, 0, 0])), ".axis'"),
            (without("thresholds"), ".thresholds'"),
            (with("thresholds", json!([0.2])), ".thresholds'"),
            (with("thresholds", json!([0.3, 0.2])), ".thresholds'"),
            (with("thresholds", json!([0.1, "0.2"])), ".thresholds'"),
            (
                json!({"objects": {"drawer": good(), "Drawer": good()}}),
                "names the same object",
            ),
        ];
        for (config, named) in cases {
            let e = PositionState::open(&config).expect_err("refused");
            assert_eq!(e.kind, ErrorKind::BadInput, "{config}: {e}");
            assert!(
                e.message.contains(named),
                "{config}: '{e}' should name {named}"
            );
        }
        // A reference object by name is accepted.
        PositionState::open(&with("reference", json!("green cabinet"))).expect("opens");
    }
}

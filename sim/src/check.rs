//! Success checks: predicates on the simulated objects, written in the scene file as
//! `[[check]]` tables. A check looks at the final state, at every recorded moment of the
//! execution (`ever`-style checks), or at the final state against the first (`unmoved`).
//! Tolerances are a few millimetres or degrees: rapier's
//! contacts interpenetrate by 1–2 mm and a settled object rocks a little.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// How an object's joint moves. The scene declares it, the world simulates it and a check
/// reads the travel along it. It lives here, with the states checks judge, so that `scene`
/// (which holds the checks) depends on this module and not the other way round.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Slides along its axis; travel in metres.
    Prismatic,
    /// Turns about its axis; travel in radians.
    Revolute,
}

/// One object at one moment.
#[derive(Debug, Clone)]
pub struct ObjectState {
    /// The object's pose in the world.
    pub pose: Isometry3<f64>,
    /// The world-axis-aligned box around all its parts: its lower corner.
    pub aabb_min: Point3<f64>,
    /// The box's upper corner.
    pub aabb_max: Point3<f64>,
    /// Travel along its joint from the scene pose, metres or radians.
    pub joint: Option<(JointKind, f64)>,
}

impl ObjectState {
    /// The centre of its bounding box.
    pub fn centre(&self) -> Point3<f64> {
        nalgebra::center(&self.aabb_min, &self.aabb_max)
    }
}

/// Every object at one moment of the run.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Simulated seconds since the start of the run.
    pub time: f64,
    /// Every object by name, in the scene's order.
    pub objects: Vec<(String, ObjectState)>,
}

impl Snapshot {
    /// The state of the object named `name`, if there is one.
    pub fn get(&self, name: &str) -> Option<&ObjectState> {
        self.objects.iter().find(|(n, _)| n == name).map(|(_, s)| s)
    }
}

fn default_xy_tolerance() -> f64 {
    0.025
}
fn default_up() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}
fn default_upright_tolerance() -> f64 {
    15.0
}
fn default_heading_tolerance() -> f64 {
    25.0
}
fn default_unmoved_tolerance() -> f64 {
    0.02
}
fn default_tilt() -> f64 {
    60.0
}

/// One `[[check]]` of a scene: a predicate on the objects that decides whether the task
/// succeeded. Lengths in metres, angles in degrees; objects by their scene names.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Check {
    /// `object` rests on top of `support`, its centre within `xy_tolerance` of the support's.
    OnTop {
        /// The object on top.
        object: String,
        /// The object under it.
        support: String,
        /// Metres, horizontally (default 0.025).
        #[serde(default = "default_xy_tolerance")]
        xy_tolerance: f64,
    },
    /// `object`'s centre is inside `container`'s footprint (shrunk by `margin`) and below
    /// its rim.
    Inside {
        /// The object contained.
        object: String,
        /// The container.
        container: String,
        /// Metres (default 0).
        #[serde(default)]
        margin: f64,
    },
    /// `object`'s joint travel (metres, or degrees for a hinge) is at least / at most the
    /// bounds at the end, or at some moment with `ever = true`.
    Joint {
        /// The object with the joint.
        object: String,
        /// The smallest travel that passes, if bounded below.
        #[serde(default)]
        at_least: Option<f64>,
        /// The largest travel that passes, if bounded above.
        #[serde(default)]
        at_most: Option<f64>,
        /// Pass if the bounds hold at any recorded moment, not only at the end.
        #[serde(default)]
        ever: bool,
    },
    /// The object's local `axis` points up within `tolerance_deg`.
    Upright {
        /// The object.
        object: String,
        /// In the object's frame (default +z).
        #[serde(default = "default_up")]
        axis: [f64; 3],
        /// Degrees (default 15).
        #[serde(default = "default_upright_tolerance")]
        tolerance_deg: f64,
    },
    /// The objects' local `axis`, projected on the table, point the same way.
    SameHeading {
        /// The objects compared.
        objects: Vec<String>,
        /// In each object's frame.
        axis: [f64; 3],
        /// Degrees (default 25).
        #[serde(default = "default_heading_tolerance")]
        tolerance_deg: f64,
    },
    /// `object`'s centre ends within `tolerance` of where it started: a distractor left
    /// alone, a bottle that did not tip. A guard: it holds on the untouched scene.
    Unmoved {
        /// The object.
        object: String,
        /// Metres (default 0.02).
        #[serde(default = "default_unmoved_tolerance")]
        tolerance: f64,
    },
    /// At some moment `object` is tilted past `min_tilt_deg` from upright with its `mouth`
    /// (a point in its frame) above `into`'s footprint: cup A poured into cup B.
    Poured {
        /// What is poured from.
        object: String,
        /// What is poured into.
        into: String,
        /// The pouring lip, a point in `object`'s frame (metres).
        mouth: [f64; 3],
        /// Degrees from upright (default 60).
        #[serde(default = "default_tilt")]
        min_tilt_deg: f64,
        /// The axis that is up when `object` is upright, in its frame (default +z).
        #[serde(default = "default_up")]
        axis: [f64; 3],
    },
}

/// A check's verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// The check, in words ([`Check::describe`]).
    pub check: String,
    /// Whether it passed.
    pub passed: bool,
    /// What was measured (at which moment, for an `ever`-style check).
    pub detail: String,
}

impl Check {
    /// The objects the check names (validated against the scene).
    pub fn objects(&self) -> Vec<&str> {
        match self {
            Check::OnTop {
                object, support, ..
            } => vec![object, support],
            Check::Inside {
                object, container, ..
            } => vec![object, container],
            Check::Joint { object, .. }
            | Check::Upright { object, .. }
            | Check::Unmoved { object, .. } => vec![object],
            Check::SameHeading { objects, .. } => objects.iter().map(String::as_str).collect(),
            Check::Poured { object, into, .. } => vec![object, into],
        }
    }

    /// Whether the check holds before the robot does anything: a guard on what the task must
    /// leave alone, not a sign that the task is done.
    pub fn holds_untouched(&self) -> bool {
        self.guards().is_some()
    }

    /// The object this check says must be left where it is, if it says so: nothing may move
    /// it, not even a disturbance, or the task fails whatever the robot does.
    pub fn guards(&self) -> Option<&str> {
        match self {
            Check::Unmoved { object, .. } => Some(object),
            _ => None,
        }
    }

    /// The check in words ("red block on top of green block").
    pub fn describe(&self) -> String {
        match self {
            Check::OnTop {
                object, support, ..
            } => format!("{object} on top of {support}"),
            Check::Inside {
                object, container, ..
            } => format!("{object} inside {container}"),
            Check::Joint {
                object,
                at_least,
                at_most,
                ever,
            } => {
                let mut s = format!("{object} joint");
                if let Some(x) = at_least {
                    s += &format!(" ≥ {x}");
                }
                if let Some(x) = at_most {
                    s += &format!(" ≤ {x}");
                }
                if *ever {
                    s += " at some moment";
                }
                s
            }
            Check::Upright { object, .. } => format!("{object} upright"),
            Check::Unmoved { object, .. } => format!("{object} left where it was"),
            Check::SameHeading { objects, .. } => {
                format!("{} facing the same way", objects.join(", "))
            }
            Check::Poured { object, into, .. } => format!("{object} poured into {into}"),
        }
    }

    /// Judges the run: `trace` holds the recorded moments, the last one the final state.
    pub fn judge(&self, trace: &[Snapshot]) -> Verdict {
        let (passed, detail) = match trace.last() {
            None => (false, "nothing was recorded".to_string()),
            Some(last) => match self {
                Check::Joint { ever: true, .. } | Check::Poured { .. } => {
                    // The moment that came closest decides the detail.
                    let mut best: Option<(bool, f64, String)> = None;
                    for s in trace {
                        let (ok, score, detail) = self.at(s);
                        if best
                            .as_ref()
                            .is_none_or(|(bok, bs, _)| (ok && !bok) || (ok == *bok && score > *bs))
                        {
                            best = Some((ok, score, format!("t = {:.2} s: {detail}", s.time)));
                        }
                    }
                    best.map_or((false, String::new()), |(ok, _, d)| (ok, d))
                }
                Check::Unmoved { object, tolerance } => {
                    match (trace[0].get(object), last.get(object)) {
                        (Some(first), Some(now)) => {
                            let moved = (now.centre() - first.centre()).norm();
                            (
                                moved <= *tolerance,
                                format!(
                                    "moved {:.1} mm (≤ {:.1} mm)",
                                    moved * 1e3,
                                    tolerance * 1e3
                                ),
                            )
                        }
                        _ => (false, format!("{object} is not in the scene")),
                    }
                }
                _ => {
                    let (ok, _, detail) = self.at(last);
                    (ok, detail)
                }
            },
        };
        Verdict {
            check: self.describe(),
            passed,
            detail,
        }
    }

    /// Whether the check holds in `s`, a score (higher is closer to passing) and why.
    fn at(&self, s: &Snapshot) -> (bool, f64, String) {
        let missing = |name: &str| {
            (
                false,
                f64::NEG_INFINITY,
                format!("{name} is not in the scene"),
            )
        };
        match self {
            Check::OnTop {
                object,
                support,
                xy_tolerance,
            } => {
                let (Some(o), Some(b)) = (s.get(object), s.get(support)) else {
                    return missing(object);
                };
                let gap = o.aabb_min.z - b.aabb_max.z;
                let xy = (o.centre() - b.centre()).xy().norm();
                // Resting: its bottom within 1.5 cm of the support's top (contacts sink a
                // little, a tilted block's box bottom dips), centred, and clear of the table.
                let ok = gap.abs() <= 0.015 && xy <= *xy_tolerance;
                (
                    ok,
                    -(gap.abs() + xy),
                    format!(
                        "bottom {:+.1} mm from the top of {support}, centres {:.1} mm apart (≤ {:.0} mm)",
                        gap * 1e3,
                        xy * 1e3,
                        xy_tolerance * 1e3
                    ),
                )
            }
            Check::Inside {
                object,
                container,
                margin,
            } => {
                let (Some(o), Some(c)) = (s.get(object), s.get(container)) else {
                    return missing(object);
                };
                let p = o.centre();
                let dx = (c.aabb_min.x + margin - p.x).max(p.x - (c.aabb_max.x - margin));
                let dy = (c.aabb_min.y + margin - p.y).max(p.y - (c.aabb_max.y - margin));
                let above_rim = p.z - c.aabb_max.z;
                let ok = dx <= 0.0 && dy <= 0.0 && above_rim <= 0.0;
                (
                    ok,
                    -(dx.max(0.0) + dy.max(0.0) + above_rim.max(0.0)),
                    format!(
                        "centre {:.1} mm {} the footprint, {:.1} mm {} the rim",
                        dx.max(dy).abs() * 1e3,
                        if dx.max(dy) <= 0.0 {
                            "inside"
                        } else {
                            "outside"
                        },
                        above_rim.abs() * 1e3,
                        if above_rim <= 0.0 { "below" } else { "above" }
                    ),
                )
            }
            Check::Joint {
                object,
                at_least,
                at_most,
                ..
            } => {
                let Some(o) = s.get(object) else {
                    return missing(object);
                };
                let Some((kind, travel)) = o.joint else {
                    return (false, f64::NEG_INFINITY, format!("{object} has no joint"));
                };
                let (value, unit) = match kind {
                    JointKind::Prismatic => (travel, "m"),
                    JointKind::Revolute => (travel.to_degrees(), "°"),
                };
                let low = at_least.map_or(0.0, |l| l - value);
                let high = at_most.map_or(0.0, |h| value - h);
                (
                    low <= 0.0 && high <= 0.0,
                    -(low.max(0.0) + high.max(0.0)),
                    format!("joint at {value:.3} {unit}"),
                )
            }
            Check::Upright {
                object,
                axis,
                tolerance_deg,
            } => {
                let Some(o) = s.get(object) else {
                    return missing(object);
                };
                let tilt = tilt_deg(&o.pose, axis);
                (
                    tilt <= *tolerance_deg,
                    -tilt,
                    format!("{tilt:.1}° from upright (≤ {tolerance_deg}°)"),
                )
            }
            Check::SameHeading {
                objects,
                axis,
                tolerance_deg,
            } => {
                let mut headings = Vec::new();
                for name in objects {
                    let Some(o) = s.get(name) else {
                        return missing(name);
                    };
                    let d = o.pose.rotation * Vector3::from(*axis);
                    headings.push(d.y.atan2(d.x));
                }
                let mut worst: f64 = 0.0;
                for i in 0..headings.len() {
                    for j in i + 1..headings.len() {
                        let mut d = (headings[i] - headings[j]).abs() % std::f64::consts::TAU;
                        if d > std::f64::consts::PI {
                            d = std::f64::consts::TAU - d;
                        }
                        worst = worst.max(d.to_degrees());
                    }
                }
                (
                    worst <= *tolerance_deg,
                    -worst,
                    format!("headings differ by up to {worst:.1}° (≤ {tolerance_deg}°)"),
                )
            }
            // Judged against the first moment, in `judge`: one moment alone cannot say.
            Check::Unmoved { object, .. } => (
                false,
                f64::NEG_INFINITY,
                format!("{object}: an unmoved check needs the first moment too"),
            ),
            Check::Poured {
                object,
                into,
                mouth,
                min_tilt_deg,
                axis,
            } => {
                let (Some(o), Some(c)) = (s.get(object), s.get(into)) else {
                    return missing(object);
                };
                let tilt = tilt_deg(&o.pose, axis);
                let m = o.pose * Point3::from(Vector3::from(*mouth));
                let dx = (c.aabb_min.x - m.x).max(m.x - c.aabb_max.x);
                let dy = (c.aabb_min.y - m.y).max(m.y - c.aabb_max.y);
                let above = m.z - c.aabb_max.z;
                let over = dx <= 0.0 && dy <= 0.0 && above >= -0.01;
                (
                    over && tilt >= *min_tilt_deg,
                    tilt.min(*min_tilt_deg) - 1e3 * (dx.max(0.0) + dy.max(0.0)),
                    format!(
                        "tilted {tilt:.0}° (≥ {min_tilt_deg}°), mouth {} {into}",
                        if over { "over" } else { "not over" }
                    ),
                )
            }
        }
    }
}

fn tilt_deg(pose: &Isometry3<f64>, axis: &[f64; 3]) -> f64 {
    let d = pose.rotation * Vector3::from(*axis).normalize();
    d.z.clamp(-1.0, 1.0).acos().to_degrees()
}

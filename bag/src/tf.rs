//! The tf tree a bag recorded on `/tf` and `/tf_static`, and the chain from a base frame to a
//! camera's frame through it.

use crate::msg::TransformStamped;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// Every transform the bag holds, per (parent, child) edge.
#[derive(Debug, Default, Clone)]
pub struct TfTree {
    /// parent_from_child samples, sorted by stamp; a static edge has its latest sample only.
    edges: BTreeMap<(String, String), Edge>,
}

#[derive(Debug, Default, Clone)]
struct Edge {
    is_static: bool,
    samples: Vec<(i64, Isometry3<f64>)>,
}

/// tf frame names are compared without a leading `/` (ROS 1 style names still appear).
fn name(frame: &str) -> &str {
    frame.trim_start_matches('/')
}

impl TfTree {
    /// Adds one transform; `Err` names what is wrong with it (a frame without a name, a
    /// rotation that is not a rotation).
    pub fn add(&mut self, t: &TransformStamped, is_static: bool) -> Result<(), String> {
        let (parent, child) = (name(&t.header.frame_id), name(&t.child_frame_id));
        if parent.is_empty() || child.is_empty() {
            return Err(format!(
                "a transform from '{parent}' to '{child}' lacks a frame name"
            ));
        }
        let (v, q) = (t.transform.translation, t.transform.rotation);
        let values = [v.x, v.y, v.z, q.x, q.y, q.z, q.w];
        let q = Quaternion::new(q.w, q.x, q.y, q.z);
        if values.iter().any(|x| !x.is_finite()) || q.norm() <= 1e-6 {
            return Err(format!(
                "the transform '{parent}' → '{child}' is not a rigid transform: {values:?}"
            ));
        }
        let iso = Isometry3::from_parts(
            Translation3::new(v.x, v.y, v.z),
            UnitQuaternion::from_quaternion(q),
        );
        let edge = self
            .edges
            .entry((parent.to_string(), child.to_string()))
            .or_default();
        let stamp = t.header.stamp.ns();
        if is_static {
            // /tf_static is latched: the newest word on an edge stands for all time.
            edge.is_static = true;
            if edge.samples.last().is_none_or(|(s, _)| *s <= stamp) {
                edge.samples = vec![(stamp, iso)];
            }
        } else if !edge.is_static {
            let at = edge.samples.partition_point(|(s, _)| *s <= stamp);
            edge.samples.insert(at, (stamp, iso));
        }
        Ok(())
    }

    /// True when no transform was recorded.
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    /// Every frame the tree names, sorted.
    pub fn frames(&self) -> Vec<String> {
        let set: BTreeSet<&String> = self.edges.keys().flat_map(|(p, c)| [p, c]).collect();
        set.into_iter().cloned().collect()
    }

    /// `base_from_frame` at `stamp_ns`: the chain of edges from `base` to `frame` (either way
    /// along each edge), each dynamic edge at its sample nearest in time (no interpolation;
    /// a camera fixed to the cell has static edges only). `None` without a path.
    pub fn lookup(&self, base: &str, frame: &str, stamp_ns: i64) -> Option<Isometry3<f64>> {
        let (base, frame) = (name(base), name(frame));
        let mut known: BTreeMap<&str, Isometry3<f64>> = BTreeMap::new();
        known.insert(base, Isometry3::identity());
        let mut queue = VecDeque::from([base]);
        while let Some(at) = queue.pop_front() {
            let base_from_at = known[at];
            if at == frame {
                return Some(base_from_at);
            }
            for ((parent, child), edge) in &self.edges {
                let Some(parent_from_child) = edge.at(stamp_ns) else {
                    continue;
                };
                let (next, at_from_next) = if parent == at {
                    (child.as_str(), parent_from_child)
                } else if child == at {
                    (parent.as_str(), parent_from_child.inverse())
                } else {
                    continue;
                };
                if !known.contains_key(next) {
                    known.insert(next, base_from_at * at_from_next);
                    queue.push_back(next);
                }
            }
        }
        None
    }
}

impl Edge {
    fn at(&self, stamp_ns: i64) -> Option<Isometry3<f64>> {
        let at = self.samples.partition_point(|(s, _)| *s < stamp_ns);
        let before = at.checked_sub(1).and_then(|i| self.samples.get(i));
        let after = self.samples.get(at);
        match (before, after) {
            (Some(b), Some(a)) => Some(if stamp_ns.abs_diff(b.0) <= a.0.abs_diff(stamp_ns) {
                b.1
            } else {
                a.1
            }),
            (Some(one), None) | (None, Some(one)) => Some(one.1),
            (None, None) => None,
        }
    }
}

//! The physical world: the scene's objects as rapier rigid bodies (free, fixed or on joints),
//! the table, and the robot's gripper as a kinematic body that follows the TCP. The arm's
//! links are not in the physics: the solver keeps them clear of the scene, and a kinematic
//! arm would only add contacts the real robot's controller would stop on.

use crate::check::{JointKind, ObjectState, Snapshot};
use crate::scene::{Object, Scene, Shape};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rapier3d_f64::parry::query;
use rapier3d_f64::parry::shape::{Cuboid, SharedShape};
use rapier3d_f64::prelude::*;

/// Physics step: 240 Hz keeps a 5 cm block steady in a moving grip and contacts tight.
pub const DT: f64 = 1.0 / 240.0;
const GRAVITY: f64 = -9.81;
/// Natural frequency of the grip (see `close_gripper`): a held 0.1 kg block sags < 1 mm.
const GRIP_STIFFNESS_HZ: f64 = 20.0;
/// A held object further than this from where the fingers hold it has slipped out.
const SLIP_DISTANCE_M: f64 = 0.015;
const SLIP_ANGLE_RAD: f64 = 0.35;

/// The gripper's geometry in the TCP frame (robot/assets/ur5e.urdf): z is the approach
/// direction, y the closing direction; the 30 mm pads sit between z = −0.035 and 0.015.
pub mod gripper {
    /// The widest opening between the fingers, metres.
    pub const MAX_OPENING: f64 = 0.085;
    /// Half the extents of one finger's box (x, y, z), metres.
    pub const FINGER_HALF: [f64; 3] = [0.01, 0.006, 0.025];
    /// The fingers' centre along the approach axis, metres.
    pub const FINGER_Z: f64 = -0.01;
    /// Half the extents of the palm's box (x, y, z), metres.
    pub const PALM_HALF: [f64; 3] = [0.035, 0.0625, 0.0425];
    /// The palm's centre along the approach axis, metres.
    pub const PALM_Z: f64 = -0.0775;
    /// The region the pads sweep when they close: what is in it can be held. Its half width
    /// along x, metres.
    pub const PAD_HALF_X: f64 = 0.01;
    /// The pad region's extent along z, `[low, high]` metres.
    pub const PAD_Z: [f64; 2] = [-0.035, 0.015];
}

/// What [`World::gripper_penetrations`] calls the table.
pub const TABLE: &str = "table";

/// The gripper inside an object: how deep (metres) and with which part.
#[derive(Debug, Clone, PartialEq)]
pub struct Penetration {
    /// The object gone into (a scene object's name, or [`TABLE`]).
    pub object: String,
    /// `palm`, `finger +y` or `finger -y` (the TCP frame's y, the closing direction).
    pub part: String,
    /// How deep, metres.
    pub depth: f64,
}

/// One part as the renderer needs it.
pub use trex_render::Drawable;

struct Part {
    body: RigidBodyHandle,
    local: Isometry3<f64>,
    shape: SharedShape,
    color: [u8; 3],
}

struct SimObject {
    name: String,
    body: RigidBodyHandle,
    movable: bool,
    joint: Option<ObjectJoint>,
}

struct ObjectJoint {
    kind: JointKind,
    /// The parent body, `None` for the world.
    parent: Option<RigidBodyHandle>,
    /// Parent-from-object at the scene pose.
    rest: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
}

struct Gripper {
    body: RigidBodyHandle,
    fingers: [ColliderHandle; 2],
    opening: f64,
    /// The held object, its joint, and where it sits in the TCP frame.
    held: Option<(usize, ImpulseJointHandle, Isometry3<f64>)>,
}

/// Why a close did or did not grasp.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspOutcome {
    /// The object between the pads is held, the fingers stopped at its width.
    Grasped {
        /// The object's name.
        object: String,
        /// The width it presents between the pads, metres.
        width: f64,
    },
    /// Nothing movable between the pads (or the hand already held something).
    Nothing,
    /// An object fills the whole opening: wider than the hand can close on.
    TooWide {
        /// The object's name.
        object: String,
        /// The width it presents between the pads, metres.
        width: f64,
    },
}

/// The scene in rapier: its objects, the table and the gripper, stepped [`DT`] at a time.
pub struct World {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    ccd: CCDSolver,
    params: IntegrationParameters,
    objects: Vec<SimObject>,
    parts: Vec<Part>,
    gripper: Gripper,
    gripper_parts: Vec<Drawable>,
    time: f64,
}

impl World {
    /// The scene's objects at their scene poses, the gripper open at `tcp`.
    pub fn new(scene: &Scene, tcp: &Isometry3<f64>) -> World {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut joints = ImpulseJointSet::new();
        let table_top = scene.table.height;
        let t = &scene.table;
        let table = bodies.insert(RigidBodyBuilder::fixed().translation(Vector3::new(
            (t.x[0] + t.x[1]) / 2.0,
            (t.y[0] + t.y[1]) / 2.0,
            table_top - 0.025,
        )));
        colliders.insert_with_parent(
            ColliderBuilder::cuboid((t.x[1] - t.x[0]) / 2.0, (t.y[1] - t.y[0]) / 2.0, 0.025)
                .friction(0.8),
            table,
            &mut bodies,
        );
        let mut objects: Vec<SimObject> = Vec::new();
        let mut parts = Vec::new();
        for o in &scene.objects {
            let body = bodies.insert(body_for(o));
            let builders: Vec<ColliderBuilder> =
                o.parts.iter().map(|p| collider_for(&p.shape)).collect();
            let volume: f64 = builders
                .iter()
                .map(|b| b.shape.mass_properties(1.0).mass())
                .sum();
            let density = if volume > 0.0 {
                o.mass / volume
            } else {
                1000.0
            };
            for (p, builder) in o.parts.iter().zip(builders) {
                let frame = p.local * shape_frame(&p.shape);
                colliders.insert_with_parent(
                    builder
                        .position(frame)
                        .friction(o.friction)
                        .density(density),
                    body,
                    &mut bodies,
                );
                parts.push(Part {
                    body,
                    local: frame,
                    shape: render_shape(&p.shape),
                    color: p.color,
                });
            }
            objects.push(SimObject {
                name: o.name.clone(),
                body,
                movable: !o.fixed,
                joint: None,
            });
        }
        for (i, o) in scene.objects.iter().enumerate() {
            let Some(j) = &o.joint else { continue };
            let parent_index = j
                .parent
                .as_ref()
                .and_then(|p| objects.iter().position(|x| &x.name == p));
            let (parent_body, parent_pose) = match parent_index {
                Some(k) => (objects[k].body, scene.objects[k].pose),
                None => {
                    let anchor = bodies.insert(RigidBodyBuilder::fixed());
                    (anchor, Isometry3::identity())
                }
            };
            let rest = parent_pose.inverse() * o.pose;
            let axis = Unit::new_normalize(j.axis);
            // The joint frame: x along the axis, at the anchor, identical in both bodies at
            // the scene pose so that nothing snaps at the first step.
            let along =
                UnitQuaternion::rotation_between(&Vector3::x(), &axis).unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
                });
            let frame2 = Isometry3::from_parts(Translation3::from(j.anchor), along);
            let (locked, free) = match j.kind {
                JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
                JointKind::Revolute => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
            };
            let mut builder = GenericJointBuilder::new(locked)
                .local_frame1(rest * frame2)
                .local_frame2(frame2)
                .limits(free, j.limits)
                .contacts_enabled(false);
            builder = if j.stiffness > 0.0 {
                builder.motor_position(free, 0.0, j.stiffness, j.damping)
            } else {
                // A velocity motor towards rest, with bounded force: friction in the hinge.
                builder
                    .motor_velocity(free, 0.0, j.damping)
                    .motor_max_force(free, j.damping)
            };
            joints.insert(parent_body, objects[i].body, builder.build(), true);
            if j.start != 0.0 {
                // Placed along its travel; the joint's frames stay at the scene pose, so that
                // the travel reads `start` from the first step.
                let moved = match j.kind {
                    JointKind::Prismatic => Isometry3::from(Translation3::from(*axis * j.start)),
                    JointKind::Revolute => {
                        Translation3::from(j.anchor)
                            * UnitQuaternion::from_axis_angle(&axis, j.start)
                            * Translation3::from(-j.anchor)
                    }
                };
                if let Some(body) = bodies.get_mut(objects[i].body) {
                    body.set_position(o.pose * moved, true);
                }
            }
            objects[i].joint = Some(ObjectJoint {
                kind: j.kind,
                parent: parent_index.map(|k| objects[k].body),
                rest,
                axis,
            });
        }
        let (gripper, gripper_parts) = Gripper::build(&mut bodies, &mut colliders, tcp);
        let params = IntegrationParameters {
            dt: DT,
            ..IntegrationParameters::default()
        };
        World {
            bodies,
            colliders,
            joints,
            multibody_joints: MultibodyJointSet::new(),
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            ccd: CCDSolver::new(),
            params,
            objects,
            parts,
            gripper,
            gripper_parts,
            time: 0.0,
        }
    }

    /// Simulated seconds since the world was made.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// One physics step, with the gripper moving to `tcp` during it. Returns the object that
    /// slipped out of the grip, if one did: pulled further from the fingers than a grip holds
    /// (a prop at the end of its rail, an object stuck on another).
    pub fn step(&mut self, tcp: &Isometry3<f64>) -> Option<String> {
        if let Some(body) = self.bodies.get_mut(self.gripper.body) {
            body.set_next_kinematic_position(*tcp);
        }
        self.pipeline.step(
            &Vector3::new(0.0, 0.0, GRAVITY),
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.joints,
            &mut self.multibody_joints,
            &mut self.ccd,
            &(),
            &(),
        );
        self.time += DT;
        self.check_grip()
    }

    fn check_grip(&mut self) -> Option<String> {
        let (index, _, local) = self.gripper.held?;
        let body = self.bodies.get(self.objects[index].body)?;
        let expected = self.gripper_pose() * local;
        let off = expected.inverse() * body.position();
        let slipped = off.translation.vector.norm() > SLIP_DISTANCE_M
            || off.rotation.angle() > SLIP_ANGLE_RAD;
        if slipped { self.open_gripper() } else { None }
    }

    /// Puts `name` at `pose` at rest (the checks' tests place goal states this way).
    pub fn teleport(&mut self, name: &str, pose: &Isometry3<f64>) -> bool {
        let Some(o) = self.objects.iter().find(|o| o.name == name) else {
            return false;
        };
        let Some(body) = self.bodies.get_mut(o.body) else {
            return false;
        };
        body.set_position(*pose, true);
        body.set_linvel(Vector3::zeros(), true);
        body.set_angvel(Vector3::zeros(), true);
        self.bodies
            .propagate_modified_body_positions_to_colliders(&mut self.colliders);
        true
    }

    /// Where object `name` is now.
    pub fn pose_of(&self, name: &str) -> Option<Isometry3<f64>> {
        let o = self.objects.iter().find(|o| o.name == name)?;
        self.bodies.get(o.body).map(|b| *b.position())
    }

    /// Whether every free object has come to rest.
    pub fn settled(&self) -> bool {
        self.objects.iter().filter(|o| o.movable).all(|o| {
            self.bodies.get(o.body).is_none_or(|b| {
                b.is_sleeping() || (b.linvel().norm() < 2e-3 && b.angvel().norm() < 2e-2)
            })
        })
    }

    /// Closes the gripper: grasps the object really between the pads, if one is.
    pub fn close_gripper(&mut self) -> GraspOutcome {
        if self.gripper.held.is_some() {
            return GraspOutcome::Nothing;
        }
        let tcp = *self.gripper_pose();
        let half_open = self.gripper.opening / 2.0;
        let pad_region = Cuboid::new(Vector3::new(
            gripper::PAD_HALF_X,
            half_open,
            (gripper::PAD_Z[1] - gripper::PAD_Z[0]) / 2.0,
        ));
        let region_pose =
            tcp * Translation3::new(0.0, 0.0, (gripper::PAD_Z[0] + gripper::PAD_Z[1]) / 2.0);
        // The object with the most of itself between the pads: the y extent it presents.
        let mut best: Option<(usize, f64, f64)> = None;
        for (i, o) in self.objects.iter().enumerate() {
            if !o.movable {
                continue;
            }
            let Some(body) = self.bodies.get(o.body) else {
                continue;
            };
            let mut span: Option<(f64, f64)> = None;
            for &c in body.colliders() {
                let Some(collider) = self.colliders.get(c) else {
                    continue;
                };
                let hit = query::intersection_test(
                    &region_pose,
                    &pad_region,
                    collider.position(),
                    collider.shape(),
                )
                .unwrap_or(false);
                if !hit {
                    continue;
                }
                let local = tcp.inverse() * collider.position();
                let aabb = collider.shape().compute_aabb(&local);
                let (lo, hi) = (aabb.mins.y.max(-half_open), aabb.maxs.y.min(half_open));
                span = Some(span.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))));
            }
            if let Some((lo, hi)) = span {
                let width = hi - lo;
                if best.is_none_or(|(_, w, _)| width > w) {
                    best = Some((i, width, (hi + lo) / 2.0));
                }
            }
        }
        let Some((index, width, _)) = best else {
            self.set_opening(0.0);
            return GraspOutcome::Nothing;
        };
        let name = self.objects[index].name.clone();
        // An object that fills the whole opening is wider than the hand: the pads would
        // close on nothing but its sides' corners.
        if width >= self.gripper.opening - 1e-4 {
            self.set_opening(0.0);
            return GraspOutcome::TooWide {
                object: name,
                width,
            };
        }
        let body = self.objects[index].body;
        let object_pose = self.bodies.get(body).map_or(tcp, |b| *b.position());
        let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_FIXED_AXES)
            .local_frame1(tcp.inverse() * object_pose)
            .local_frame2(Isometry3::identity())
            .contacts_enabled(false)
            // A grip is firm but not rigid: a prop on a rail stays on its rail when the hand
            // pulls a little askew, as fingers give and slip on a real handle.
            .softness(SpringCoefficients::new(GRIP_STIFFNESS_HZ, 1.0))
            .build();
        let handle = self.joints.insert(self.gripper.body, body, joint, true);
        self.gripper.held = Some((index, handle, tcp.inverse() * object_pose));
        self.set_opening(width);
        GraspOutcome::Grasped {
            object: name,
            width,
        }
    }

    /// Opens the gripper, handing what it held back to physics.
    pub fn open_gripper(&mut self) -> Option<String> {
        let released = self.gripper.held.take().map(|(index, handle, _)| {
            self.joints.remove(handle, true);
            if let Some(b) = self.bodies.get_mut(self.objects[index].body) {
                b.wake_up(true);
            }
            self.objects[index].name.clone()
        });
        self.set_opening(gripper::MAX_OPENING);
        released
    }

    /// The opening between the pads now, metres.
    pub fn gripper_opening(&self) -> f64 {
        self.gripper.opening
    }

    /// The name of the object the gripper holds, if any.
    pub fn held(&self) -> Option<&str> {
        self.gripper
            .held
            .map(|(i, _, _)| self.objects[i].name.as_str())
    }

    fn set_opening(&mut self, opening: f64) {
        self.gripper.opening = opening;
        for (k, &c) in self.gripper.fingers.iter().enumerate() {
            if let Some(collider) = self.colliders.get_mut(c) {
                collider.set_position_wrt_parent(finger_pose(k, opening));
            }
        }
    }

    fn gripper_pose(&self) -> &Isometry3<f64> {
        self.bodies
            .get(self.gripper.body)
            .map_or(&IDENTITY, |b| b.position())
    }

    /// The objects' parts (and with `with_gripper` the gripper's) where they are now.
    pub fn drawables(&self, with_gripper: bool) -> Vec<Drawable> {
        let mut out: Vec<Drawable> = self
            .parts
            .iter()
            .filter_map(|p| {
                let body = self.bodies.get(p.body)?;
                Some(Drawable {
                    shape: p.shape.clone(),
                    pose: body.position() * p.local,
                    color: p.color,
                })
            })
            .collect();
        if with_gripper {
            let tcp = *self.gripper_pose();
            for (k, d) in self.gripper_parts.iter().enumerate() {
                let local = match k {
                    0 => d.pose,
                    _ => finger_pose(k - 1, self.gripper.opening),
                };
                out.push(Drawable {
                    shape: d.shape.clone(),
                    pose: tcp * local,
                    color: d.color,
                });
            }
        }
        out
    }

    /// How deep the gripper is in each object it penetrates now, from rapier's contacts
    /// (the narrow phase of the last step): per object its deepest point and the gripper part
    /// it is in. The table counts as an object (named [`TABLE`]). A legitimate push presses a
    /// little into what it pushes (rapier's contacts interpenetrate by a millimetre or so);
    /// the point is to see the gripper cut into what it should not touch.
    pub fn gripper_penetrations(&self) -> Vec<Penetration> {
        let Some(gripper) = self.bodies.get(self.gripper.body) else {
            return Vec::new();
        };
        let mut deepest: Vec<Penetration> = Vec::new();
        for &part in gripper.colliders() {
            for pair in self.narrow_phase.contact_pairs_with(part) {
                let other = if pair.collider1 == part {
                    pair.collider2
                } else {
                    pair.collider1
                };
                let Some((_, contact)) = pair.find_deepest_contact() else {
                    continue;
                };
                if contact.dist >= 0.0 {
                    continue;
                }
                let Some(object) = self.object_of(other) else {
                    continue;
                };
                let found = Penetration {
                    object,
                    part: self.gripper_part_name(part),
                    depth: -contact.dist,
                };
                match deepest.iter_mut().find(|p| p.object == found.object) {
                    Some(p) if p.depth >= found.depth => {}
                    Some(p) => *p = found,
                    None => deepest.push(found),
                }
            }
        }
        deepest
    }

    /// The object (or the table) a collider belongs to; `None` for the gripper's own.
    fn object_of(&self, collider: ColliderHandle) -> Option<String> {
        let body = self.colliders.get(collider)?.parent()?;
        if body == self.gripper.body {
            return None;
        }
        Some(
            self.objects
                .iter()
                .find(|o| o.body == body)
                .map_or_else(|| TABLE.to_string(), |o| o.name.clone()),
        )
    }

    fn gripper_part_name(&self, collider: ColliderHandle) -> String {
        match self.gripper.fingers.iter().position(|&f| f == collider) {
            Some(0) => "finger +y".into(),
            Some(_) => "finger -y".into(),
            None => "palm".into(),
        }
    }

    /// Every object's pose, bounding box and joint travel now.
    pub fn snapshot(&self) -> Snapshot {
        let objects = self
            .objects
            .iter()
            .filter_map(|o| {
                let body = self.bodies.get(o.body)?;
                let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
                let mut hi = -lo;
                for &c in body.colliders() {
                    if let Some(collider) = self.colliders.get(c) {
                        let aabb = collider.compute_aabb();
                        lo = lo.inf(&aabb.mins);
                        hi = hi.sup(&aabb.maxs);
                    }
                }
                let joint = o.joint.as_ref().map(|j| (j.kind, self.travel(j, body)));
                Some((
                    o.name.clone(),
                    ObjectState {
                        pose: *body.position(),
                        aabb_min: lo,
                        aabb_max: hi,
                        joint,
                    },
                ))
            })
            .collect();
        Snapshot {
            time: self.time,
            objects,
        }
    }

    fn travel(&self, j: &ObjectJoint, body: &RigidBody) -> f64 {
        let parent = j
            .parent
            .and_then(|p| self.bodies.get(p))
            .map_or(Isometry3::identity(), |b| *b.position());
        let now = parent.inverse() * body.position();
        match j.kind {
            JointKind::Prismatic => (now.translation.vector - j.rest.translation.vector)
                .dot(&(j.rest.rotation * *j.axis)),
            JointKind::Revolute => {
                let delta = j.rest.rotation.inverse() * now.rotation;
                delta.scaled_axis().dot(&j.axis)
            }
        }
    }
}

static IDENTITY: Isometry3<f64> = Isometry3::from_parts(
    Translation3::new(0.0, 0.0, 0.0),
    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(1.0, 0.0, 0.0, 0.0)),
);

impl Gripper {
    fn build(
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
        tcp: &Isometry3<f64>,
    ) -> (Gripper, Vec<Drawable>) {
        let body = bodies.insert(RigidBodyBuilder::kinematic_position_based().pose(*tcp));
        let palm_pose = Isometry3::translation(0.0, 0.0, gripper::PALM_Z);
        let [px, py, pz] = gripper::PALM_HALF;
        colliders.insert_with_parent(
            ColliderBuilder::cuboid(px, py, pz)
                .position(palm_pose)
                .friction(1.0),
            body,
            bodies,
        );
        let [fx, fy, fz] = gripper::FINGER_HALF;
        let fingers = [0, 1].map(|k| {
            colliders.insert_with_parent(
                ColliderBuilder::cuboid(fx, fy, fz)
                    .position(finger_pose(k, gripper::MAX_OPENING))
                    .friction(1.5),
                body,
                bodies,
            )
        });
        let dark = [60, 60, 66];
        let finger = SharedShape::cuboid(fx, fy, fz);
        let parts = vec![
            Drawable {
                shape: SharedShape::cuboid(px, py, pz),
                pose: palm_pose,
                color: dark,
            },
            Drawable {
                shape: finger.clone(),
                pose: Isometry3::identity(),
                color: dark,
            },
            Drawable {
                shape: finger,
                pose: Isometry3::identity(),
                color: dark,
            },
        ];
        (
            Gripper {
                body,
                fingers,
                opening: gripper::MAX_OPENING,
                held: None,
            },
            parts,
        )
    }
}

/// Finger `k` (0: +y, 1: −y) with the pads `opening` apart.
fn finger_pose(k: usize, opening: f64) -> Isometry3<f64> {
    let y = opening / 2.0 + gripper::FINGER_HALF[1];
    Isometry3::translation(0.0, if k == 0 { y } else { -y }, gripper::FINGER_Z)
}

fn body_for(o: &Object) -> RigidBodyBuilder {
    let builder = if o.fixed {
        RigidBodyBuilder::fixed()
    } else {
        RigidBodyBuilder::dynamic()
            .linear_damping(0.1)
            .angular_damping(0.3)
            .ccd_enabled(true)
    };
    builder.pose(o.pose)
}

fn collider_for(shape: &Shape) -> ColliderBuilder {
    match shape {
        Shape::Box { half_extents: h } => ColliderBuilder::cuboid(h.x, h.y, h.z),
        Shape::Cylinder {
            radius,
            half_height,
        } => ColliderBuilder::cylinder(*half_height, *radius),
        Shape::Sphere { radius } => ColliderBuilder::ball(*radius),
        Shape::Mesh { vertices, .. } => {
            let points: Vec<Point3<f64>> = vertices.iter().map(|v| Point3::from(*v)).collect();
            // A dynamic body needs a volume: its mesh's convex hull (a fixed one could keep
            // the triangles, but one rule is simpler).
            ColliderBuilder::convex_hull(&points).unwrap_or_else(|| ColliderBuilder::ball(0.01))
        }
    }
}

/// The shape the camera sees (a mesh keeps its triangles).
fn render_shape(shape: &Shape) -> SharedShape {
    match shape {
        Shape::Box { half_extents: h } => SharedShape::cuboid(h.x, h.y, h.z),
        Shape::Cylinder {
            radius,
            half_height,
        } => SharedShape::cylinder(*half_height, *radius),
        Shape::Sphere { radius } => SharedShape::ball(*radius),
        Shape::Mesh {
            vertices,
            triangles,
        } => {
            let points: Vec<Point3<f64>> = vertices.iter().map(|v| Point3::from(*v)).collect();
            SharedShape::trimesh(points, triangles.clone())
                .unwrap_or_else(|_| SharedShape::ball(0.01))
        }
    }
}

/// parry's cylinders stand along y; the scene's along z.
fn shape_frame(shape: &Shape) -> Isometry3<f64> {
    match shape {
        Shape::Cylinder { .. } => Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2),
        _ => Isometry3::identity(),
    }
}

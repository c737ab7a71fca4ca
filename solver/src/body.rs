//! The moving geometry as spheres: every collision primitive of the robot is covered by a few
//! spheres (a conservative cover: each sphere contains one cell of a grid over the primitive),
//! so every distance the solver needs is a point query against the scene. The spheres riding
//! on the last chain frame (wrist 3 and the gripper) are also kept in the TCP frame, which lets
//! the subgoal search place the hand at a candidate pose without solving IK first.
//!
//! Spheres cover a box badly: a cell's sphere bulges past the box's faces by most of the
//! cell's size (the gripper body's 3 cm spheres by up to 1.6 cm). So such a sphere carries
//! the spheres of its sub-cells as its parts, each inside it; near the scene a sphere's
//! distance is measured on its parts, which bulge a third as far.

use nalgebra::{Isometry3, Point3, Vector3};
use trex_robot::{CollisionShape, Robot};

use crate::collision::SceneView;

/// A sphere fixed to one chain frame of the robot.
#[derive(Clone, Debug, PartialEq)]
pub struct BodySphere {
    /// The frame of `Robot::link_frames` it rides on.
    pub chain_index: usize,
    /// The URDF link whose collision shape it covers.
    pub link: String,
    /// The sphere and its parts, in its chain frame (metres).
    pub ball: Ball,
}

/// A sphere of the cover, and its parts: finer spheres inside it that cover what it covers.
#[derive(Clone, Debug, PartialEq)]
pub struct Ball {
    /// Centre, in the frame it rides in.
    pub centre: Point3<f64>,
    /// Metres.
    pub radius: f64,
    /// Centres of the parts, in the same frame; none where the sphere is tight already.
    pub parts: Vec<Point3<f64>>,
    /// Radius of each part.
    pub part_radius: f64,
}

/// Cover spheres at least this far from the scene are not measured on their parts: no cost
/// term looks this far (the solver's collision margin is 5 cm, its clearances a centimetre),
/// and a sphere's distance bounds its parts' from below.
pub const REFINE_WITHIN: f64 = 0.06;

/// A box cell's sphere gets parts when it bulges past the cell's thinnest side by more
/// than this: the gripper body's do (16 mm), the fingers' do not (4 mm).
const TIGHT_BULGE: f64 = 0.005;
/// A split cell's parts: k × k × k cells of a k-th of its size, each sphere bulging a k-th
/// as far (the gripper body's 16 mm → 5 mm).
const PARTS_PER_AXIS: usize = 3;

impl Ball {
    /// The same sphere and parts in the frame `frame_from_own` takes them to.
    pub fn moved(&self, frame_from_own: &Isometry3<f64>) -> Ball {
        Ball {
            centre: frame_from_own * self.centre,
            radius: self.radius,
            parts: self.parts.iter().map(|p| frame_from_own * p).collect(),
            part_radius: self.part_radius,
        }
    }

    /// Its signed distance, placed at `place`, to what `scene_distance` measures from a
    /// point: the sphere's own, or where that is under [`REFINE_WITHIN`], the nearest part's
    /// (never nearer: the parts lie inside the sphere).
    pub fn distance(
        &self,
        place: &Isometry3<f64>,
        scene_distance: impl Fn(&Point3<f64>) -> f64,
    ) -> f64 {
        let coarse = scene_distance(&(place * self.centre)) - self.radius;
        self.refined(coarse, place, scene_distance)
    }

    /// `coarse` (its own distance, placed at `place`), or its parts' smallest where it is near.
    fn refined(
        &self,
        coarse: f64,
        place: &Isometry3<f64>,
        scene_distance: impl Fn(&Point3<f64>) -> f64,
    ) -> f64 {
        if coarse >= REFINE_WITHIN || self.parts.is_empty() {
            return coarse;
        }
        self.parts
            .iter()
            .map(|p| scene_distance(&(place * p)) - self.part_radius)
            .fold(f64::INFINITY, f64::min)
    }
}

/// Sphere covers of the robot, built once per robot.
#[derive(Clone, Debug)]
pub struct BodyModel {
    /// All spheres, each in its chain frame.
    pub spheres: Vec<BodySphere>,
    /// The spheres on the last chain frame, in the TCP frame.
    pub hand: Vec<Ball>,
    /// The spheres of each link, for the self-collision broad phase.
    links: Vec<LinkGroup>,
    /// Pairs of links (indices into `links`) checked for self-collision: at least two chain
    /// frames apart and not already touching at the home pose (those touch by construction).
    self_pairs: Vec<(usize, usize)>,
    dof: usize,
}

/// One link's spheres and a bound on how far they reach from the first one's centre (rigid,
/// so the bound holds in any configuration).
#[derive(Clone, Debug)]
struct LinkGroup {
    spheres: Vec<usize>,
    reach: f64,
}

/// Target half-size of the cells a primitive is cut into, relative to its smallest
/// half-extent: smaller cells mean tighter but more spheres.
const CELL_FRACTION: f64 = 0.6;
/// No cell is cut finer than this (metres): thin parts would otherwise explode the count.
const MIN_CELL: f64 = 0.006;

impl BodyModel {
    /// Covers every collision primitive of `robot` with spheres and picks the link pairs the
    /// self-collision check compares.
    pub fn new(robot: &Robot) -> BodyModel {
        let dof = robot.dof();
        let mut spheres = Vec::new();
        for c in robot.collision() {
            for ball in cover(&c.shape) {
                spheres.push(BodySphere {
                    chain_index: c.chain_index,
                    link: c.link.clone(),
                    ball: ball.moved(&c.origin),
                });
            }
        }
        let home = robot.home();
        let frames = robot.link_frames(&home);
        let tcp = robot.fk(&home);
        let tcp_from_last = tcp.inverse() * frames[dof];
        let hand = spheres
            .iter()
            .filter(|s| s.chain_index == dof)
            .map(|s| s.ball.moved(&tcp_from_last))
            .collect();
        let world: Vec<Point3<f64>> = spheres
            .iter()
            .map(|s| frames[s.chain_index] * s.ball.centre)
            .collect();
        let mut links: Vec<(String, LinkGroup)> = Vec::new();
        for (i, sphere) in spheres.iter().enumerate() {
            match links.iter_mut().find(|(name, _)| *name == sphere.link) {
                Some((_, group)) => group.spheres.push(i),
                None => links.push((
                    sphere.link.clone(),
                    LinkGroup {
                        spheres: vec![i],
                        reach: 0.0,
                    },
                )),
            }
        }
        for (_, group) in &mut links {
            let first = world[group.spheres[0]];
            group.reach = group
                .spheres
                .iter()
                .map(|&i| (world[i] - first).norm() + spheres[i].ball.radius)
                .fold(0.0, f64::max);
        }
        let gap = |a: &LinkGroup, b: &LinkGroup| -> f64 {
            let mut best = f64::INFINITY;
            for &i in &a.spheres {
                for &j in &b.spheres {
                    best = best.min(
                        (world[i] - world[j]).norm()
                            - spheres[i].ball.radius
                            - spheres[j].ball.radius,
                    );
                }
            }
            best
        };
        let mut self_pairs = Vec::new();
        for a in 0..links.len() {
            for b in a + 1..links.len() {
                let chain = |g: &LinkGroup| spheres[g.spheres[0]].chain_index;
                let (ga, gb) = (&links[a].1, &links[b].1);
                if chain(ga).abs_diff(chain(gb)) >= 2 && gap(ga, gb) >= 0.0 {
                    self_pairs.push((a, b));
                }
            }
        }
        let links = links.into_iter().map(|(_, g)| g).collect();
        BodyModel {
            spheres,
            hand,
            links,
            self_pairs,
            dof,
        }
    }

    /// World centres of all spheres for joint values `q` (`frames` is a reused buffer).
    pub fn world_spheres(
        &self,
        robot: &Robot,
        world_from_base: &Isometry3<f64>,
        q: &[f64],
        frames: &mut Vec<Isometry3<f64>>,
        out: &mut Vec<Point3<f64>>,
    ) {
        robot.link_frames_into(q, frames);
        for f in frames.iter_mut() {
            *f = world_from_base * *f;
        }
        out.clear();
        out.extend(
            self.spheres
                .iter()
                .map(|s| frames[s.chain_index] * s.ball.centre),
        );
    }

    /// Smallest gap between spheres of links that may collide (negative: overlapping), given
    /// the world centres from [`BodyModel::world_spheres`]; with the pair of spheres attaining
    /// it. Link pairs whose bounds are further apart than the best gap so far are skipped.
    pub fn self_distance(&self, centres: &[Point3<f64>]) -> (f64, Option<(usize, usize)>) {
        let mut best = (f64::INFINITY, None);
        for &(a, b) in &self.self_pairs {
            let (ga, gb) = (&self.links[a], &self.links[b]);
            let bound =
                (centres[ga.spheres[0]] - centres[gb.spheres[0]]).norm() - ga.reach - gb.reach;
            if bound >= best.0 {
                continue;
            }
            for &i in &ga.spheres {
                for &j in &gb.spheres {
                    let gap = (centres[i] - centres[j]).norm()
                        - self.spheres[i].ball.radius
                        - self.spheres[j].ball.radius;
                    if gap < best.0 {
                        best = (gap, Some((i, j)));
                    }
                }
            }
        }
        best
    }

    /// Per sphere, how fast its centre can move per unit of each joint's motion, in any
    /// configuration ([`Robot::point_motion_bounds`]): the continuous collision check's
    /// Lipschitz constants.
    pub fn sphere_rates(&self, robot: &Robot) -> Vec<Vec<f64>> {
        self.spheres
            .iter()
            .map(|s| {
                // A refined distance is its parts': the fastest of centre and parts bounds it.
                let mut rates = robot.point_motion_bounds(s.chain_index, &s.ball.centre);
                for p in &s.ball.parts {
                    for (r, rp) in rates
                        .iter_mut()
                        .zip(robot.point_motion_bounds(s.chain_index, p))
                    {
                        *r = r.max(rp);
                    }
                }
                rates
            })
            .collect()
    }

    /// Signed distance of sphere `i` to `scene` given the world chain frames and centres of
    /// [`BodyModel::world_spheres`] (refined on its parts where near, see [`Ball`]); base
    /// spheres ignore the table they stand on.
    pub fn sphere_scene_distance(
        &self,
        scene: &SceneView,
        frames: &[Isometry3<f64>],
        centres: &[Point3<f64>],
        i: usize,
    ) -> f64 {
        let s = &self.spheres[i];
        let on_base = s.chain_index == 0;
        let distance = |p: &Point3<f64>| {
            if on_base {
                scene.signed_distance_above_table(p)
            } else {
                scene.signed_distance(p)
            }
        };
        s.ball.refined(
            distance(&centres[i]) - s.ball.radius,
            &frames[s.chain_index],
            distance,
        )
    }

    /// How many link pairs the self-collision check looks at (the length of
    /// [`BodyModel::self_gaps`]' output).
    pub fn self_pair_count(&self) -> usize {
        self.self_pairs.len()
    }

    /// Per self-collision link pair, how fast the gap between the two links can change per
    /// unit of each joint's motion: only the joints between the two links' frames move one
    /// relative to the other, each by at most the largest rate of the outer link's spheres.
    pub fn self_pair_rates(&self, sphere_rates: &[Vec<f64>]) -> Vec<Vec<f64>> {
        self.self_pairs
            .iter()
            .map(|&(a, b)| {
                let chain = |g: &LinkGroup| self.spheres[g.spheres[0]].chain_index;
                let (ga, gb) = (&self.links[a], &self.links[b]);
                let (inner, outer) = if chain(ga) <= chain(gb) {
                    (ga, gb)
                } else {
                    (gb, ga)
                };
                let from = chain(inner);
                (0..self.dof)
                    .map(|j| {
                        if j < from {
                            return 0.0;
                        }
                        outer
                            .spheres
                            .iter()
                            .map(|&i| sphere_rates[i][j])
                            .fold(0.0, f64::max)
                    })
                    .collect()
            })
            .collect()
    }

    /// Per self-collision link pair, a lower bound on the gap between the two links (the
    /// exact smallest sphere gap where the links are within `near` of each other, the
    /// bounding-sphere distance otherwise), into `out`.
    pub fn self_gaps(&self, centres: &[Point3<f64>], near: f64, out: &mut Vec<f64>) {
        out.clear();
        for &(a, b) in &self.self_pairs {
            let (ga, gb) = (&self.links[a], &self.links[b]);
            let bound =
                (centres[ga.spheres[0]] - centres[gb.spheres[0]]).norm() - ga.reach - gb.reach;
            if bound > near {
                out.push(bound);
                continue;
            }
            let mut best = f64::INFINITY;
            for &i in &ga.spheres {
                for &j in &gb.spheres {
                    best = best.min(
                        (centres[i] - centres[j]).norm()
                            - self.spheres[i].ball.radius
                            - self.spheres[j].ball.radius,
                    );
                }
            }
            out.push(best);
        }
    }

    /// The names of the links of self-collision pair `pair` (an index into
    /// [`BodyModel::self_gaps`]' output).
    pub fn self_pair_links(&self, pair: usize) -> (&str, &str) {
        let (a, b) = self.self_pairs[pair];
        (
            &self.spheres[self.links[a].spheres[0]].link,
            &self.spheres[self.links[b].spheres[0]].link,
        )
    }

    /// Smallest signed distance from the arm (all spheres not on the last frame, which the
    /// hand covers) to the scene; base spheres ignore the table they stand on.
    pub fn arm_scene_distance(
        &self,
        scene: &SceneView,
        frames: &[Isometry3<f64>],
        centres: &[Point3<f64>],
    ) -> f64 {
        (0..self.spheres.len())
            .filter(|&i| self.spheres[i].chain_index != self.dof)
            .map(|i| self.sphere_scene_distance(scene, frames, centres, i))
            .fold(f64::INFINITY, f64::min)
    }

    /// The robot's number of moving joints.
    pub fn dof(&self) -> usize {
        self.dof
    }
}

/// Spheres covering a primitive, in its own frame, with their parts.
pub fn cover(shape: &CollisionShape) -> Vec<Ball> {
    let plain = |spheres: Vec<(Point3<f64>, f64)>| {
        spheres
            .into_iter()
            .map(|(centre, radius)| Ball {
                centre,
                radius,
                parts: Vec::new(),
                part_radius: 0.0,
            })
            .collect()
    };
    match *shape {
        CollisionShape::Sphere { radius } => plain(vec![(Point3::origin(), radius)]),
        CollisionShape::Box { half_extents } => cover_box(&half_extents),
        CollisionShape::Cylinder {
            radius,
            half_length,
        } => plain(cover_rod(radius, half_length, true)),
        CollisionShape::Capsule {
            radius,
            half_length,
        } => plain(cover_rod(radius, half_length, false)),
    }
}

/// A grid of cells over the box, a sphere through each cell's corners; where that bulges
/// past the cell's thinnest side by more than [`TIGHT_BULGE`], the spheres of its
/// [`PARTS_PER_AXIS`]³ sub-cells as its parts (each through its sub-cell's corners, so inside
/// the cell's sphere).
fn cover_box(h: &Vector3<f64>) -> Vec<Ball> {
    let smallest = h.min().max(0.0);
    let target = (smallest * CELL_FRACTION).max(MIN_CELL);
    let n: Vec<usize> = (0..3)
        .map(|a| ((h[a] / target).ceil() as usize).max(1))
        .collect();
    let cell = Vector3::new(h.x / n[0] as f64, h.y / n[1] as f64, h.z / n[2] as f64);
    let radius = cell.norm();
    let split = radius - cell.min() > TIGHT_BULGE;
    let mut out = Vec::with_capacity(n[0] * n[1] * n[2]);
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let c = Point3::new(
                    -h.x + cell.x * (2 * i + 1) as f64,
                    -h.y + cell.y * (2 * j + 1) as f64,
                    -h.z + cell.z * (2 * k + 1) as f64,
                );
                let parts = if split {
                    (0..PARTS_PER_AXIS.pow(3))
                        .map(|part| {
                            // Part (i, j, l) of the cell's k × k × k, centred in it.
                            let at = |axis: u32| {
                                let i = part / PARTS_PER_AXIS.pow(axis) % PARTS_PER_AXIS;
                                (2 * i + 1) as f64 / PARTS_PER_AXIS as f64 - 1.0
                            };
                            c + Vector3::new(at(0) * cell.x, at(1) * cell.y, at(2) * cell.z)
                        })
                        .collect()
                } else {
                    Vec::new()
                };
                out.push(Ball {
                    centre: c,
                    radius,
                    parts,
                    part_radius: if split {
                        radius / PARTS_PER_AXIS as f64
                    } else {
                        0.0
                    },
                });
            }
        }
    }
    out
}

/// Cylinder (flat ends) or capsule (round ends) along z.
fn cover_rod(radius: f64, half_length: f64, flat: bool) -> Vec<(Point3<f64>, f64)> {
    if !flat {
        // Spheres along the segment, spaced s apart: radius √(r² + (s/2)²) covers the
        // cylinder between neighbours, and the end spheres the round caps.
        let n = ((2.0 * half_length / (0.5 * radius.max(MIN_CELL))).ceil() as usize).max(1);
        let half_gap = half_length / n as f64;
        let r = (radius * radius + half_gap * half_gap).sqrt();
        return (0..=n)
            .map(|i| {
                let z = -half_length + 2.0 * half_length * i as f64 / n as f64;
                (Point3::new(0.0, 0.0, z), r)
            })
            .collect();
    }
    // Slices of half-height c; a sphere of radius √(r² + c²) at a slice centre contains it.
    let c_target = (0.5 * radius).max(MIN_CELL);
    let n = ((half_length / c_target).ceil() as usize).max(1);
    let c = half_length / n as f64;
    let r = (radius * radius + c * c).sqrt();
    (0..n)
        .map(|i| {
            (
                Point3::new(0.0, 0.0, -half_length + c * (2 * i + 1) as f64),
                r,
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::Shape;

    /// Every sampled point of the primitive lies in some sphere of its cover and, where that
    /// sphere has parts, in one of them; every part lies inside its sphere.
    fn covered(shape: &CollisionShape, exact: &Shape) {
        let balls = cover(shape);
        for b in &balls {
            for p in &b.parts {
                assert!((p - b.centre).norm() + b.part_radius <= b.radius + 1e-12);
            }
        }
        let r = exact.bounding_radius();
        use trex_geometry::SeededRng;
        let mut rng = trex_geometry::SplitMix64::new(3);
        let mut inside = 0;
        for _ in 0..20_000 {
            let p = Point3::new(rng.uniform(-r, r), rng.uniform(-r, r), rng.uniform(-r, r));
            if exact.signed_distance_local(&p) <= 0.0 {
                inside += 1;
                let leaves = balls.iter().flat_map(|b| {
                    let own = b.parts.is_empty().then_some((b.centre, b.radius));
                    let parts = b.parts.iter().map(|c| (*c, b.part_radius));
                    own.into_iter().chain(parts)
                });
                assert!(
                    leaves.clone().any(|(c, rad)| (p - c).norm() <= rad + 1e-12),
                    "{p} of {shape:?} is not covered"
                );
            }
        }
        assert!(inside > 100);
    }

    #[test]
    fn covers_contain_their_primitives() {
        covered(
            &CollisionShape::Box {
                half_extents: Vector3::new(0.01, 0.006, 0.025),
            },
            &Shape::Box {
                half_extents: [0.01, 0.006, 0.025],
            },
        );
        // The gripper body's box: its cells' spheres get parts.
        covered(
            &CollisionShape::Box {
                half_extents: Vector3::new(0.035, 0.0625, 0.0425),
            },
            &Shape::Box {
                half_extents: [0.035, 0.0625, 0.0425],
            },
        );
        covered(
            &CollisionShape::Cylinder {
                radius: 0.05,
                half_length: 0.2125,
            },
            &Shape::Cylinder {
                radius: 0.05,
                half_length: 0.2125,
            },
        );
        covered(
            &CollisionShape::Capsule {
                radius: 0.03,
                half_length: 0.1,
            },
            &Shape::Capsule {
                radius: 0.03,
                half_length: 0.1,
            },
        );
    }

    /// How far a box's cover reaches past its faces: the spheres', and the leaves' (parts
    /// where there are, else spheres), along each face's normal.
    fn box_bulge(h: [f64; 3]) -> (f64, f64) {
        let balls = cover(&CollisionShape::Box {
            half_extents: Vector3::from(h),
        });
        let mut bulge = (0.0f64, 0.0f64);
        for b in &balls {
            for a in 0..3 {
                bulge.0 = bulge.0.max(b.centre[a].abs() + b.radius - h[a]);
                let leaf = if b.parts.is_empty() {
                    b.centre[a].abs() + b.radius
                } else {
                    b.parts
                        .iter()
                        .map(|p| p[a].abs() + b.part_radius)
                        .fold(0.0, f64::max)
                };
                bulge.1 = bulge.1.max(leaf - h[a]);
            }
        }
        bulge
    }

    #[test]
    fn a_big_box_is_measured_on_parts_that_bulge_a_third_as_far() {
        let (spheres, leaves) = box_bulge([0.035, 0.0625, 0.0425]);
        assert!(spheres > 0.015, "{spheres}");
        assert!(leaves < 0.4 * spheres, "{leaves} vs {spheres}");
        // A finger is tight already: its spheres have no parts.
        let finger = cover(&CollisionShape::Box {
            half_extents: Vector3::new(0.01, 0.006, 0.025),
        });
        assert!(finger.iter().all(|b| b.parts.is_empty()));
    }

    #[test]
    fn a_sphere_near_the_scene_is_measured_on_its_parts_far_on_itself() {
        let ball = cover(&CollisionShape::Box {
            half_extents: Vector3::new(0.035, 0.0625, 0.0425),
        })
        .swap_remove(0);
        assert_eq!(ball.parts.len(), 27);
        // A wall (the plane x = w) beside the box's cell.
        let place = Isometry3::identity();
        let wall = |w: f64| move |p: &Point3<f64>| w - p.x;
        let own = |w: f64| w - ball.centre.x - ball.radius;
        let parts =
            |w: f64| w - ball.parts.iter().map(|p| p.x).fold(f64::MIN, f64::max) - ball.part_radius;
        let near = ball.centre.x + ball.radius + 0.01;
        assert!((ball.distance(&place, wall(near)) - parts(near)).abs() < 1e-12);
        assert!(parts(near) > own(near) + 0.005);
        let far = ball.centre.x + ball.radius + REFINE_WITHIN + 0.01;
        assert!((ball.distance(&place, wall(far)) - own(far)).abs() < 1e-12);
    }

    #[test]
    fn covers_are_not_much_fatter_than_their_primitives() {
        let spheres = cover(&CollisionShape::Cylinder {
            radius: 0.05,
            half_length: 0.2,
        });
        let reach = spheres
            .iter()
            .map(|b| b.centre.coords.xy().norm() + b.radius)
            .fold(0.0, f64::max);
        assert!(reach < 0.05 * 1.15, "{reach}");
    }

    #[test]
    fn some_random_configurations_collide_with_themselves() {
        let robot = Robot::ur5e();
        let body = BodyModel::new(&robot);
        let mut rng = trex_robot::XorShift64::new(5);
        let (mut frames, mut centres) = (Vec::new(), Vec::new());
        let mut colliding = 0;
        for _ in 0..2000 {
            let q = robot.random_joints(&mut rng);
            body.world_spheres(
                &robot,
                &Isometry3::identity(),
                &q,
                &mut frames,
                &mut centres,
            );
            let (gap, pair) = body.self_distance(&centres);
            // The broad phase never hides a collision the full check finds.
            let brute = body
                .self_pairs
                .iter()
                .flat_map(|&(a, b)| {
                    let (ga, gb) = (&body.links[a], &body.links[b]);
                    ga.spheres
                        .iter()
                        .flat_map(move |&i| gb.spheres.iter().map(move |&j| (i, j)))
                })
                .map(|(i, j)| {
                    (centres[i] - centres[j]).norm()
                        - body.spheres[i].ball.radius
                        - body.spheres[j].ball.radius
                })
                .fold(f64::INFINITY, f64::min);
            assert!((gap - brute).abs() < 1e-12);
            if gap < 0.0 {
                colliding += 1;
                assert!(pair.is_some());
            }
        }
        assert!(colliding > 20 && colliding < 1800, "{colliding} of 2000");
    }

    #[test]
    fn ur5e_model_has_a_hand_and_no_self_collision_at_home() {
        let robot = Robot::ur5e();
        let body = BodyModel::new(&robot);
        assert!(!body.hand.is_empty());
        assert!(body.spheres.len() < 300, "{}", body.spheres.len());
        let mut frames = Vec::new();
        let mut centres = Vec::new();
        body.world_spheres(
            &robot,
            &Isometry3::identity(),
            &robot.home(),
            &mut frames,
            &mut centres,
        );
        assert!(body.self_distance(&centres).0 >= 0.0);
        // Hand spheres in the TCP frame agree with the chain at another configuration.
        let q = [0.3, -1.2, 1.4, -1.9, -1.4, 0.7];
        body.world_spheres(
            &robot,
            &Isometry3::identity(),
            &q,
            &mut frames,
            &mut centres,
        );
        let tcp = robot.fk(&q);
        let on_last: Vec<Point3<f64>> = body
            .spheres
            .iter()
            .zip(&centres)
            .filter(|(s, _)| s.chain_index == robot.dof())
            .map(|(_, c)| *c)
            .collect();
        for (ball, world) in body.hand.iter().zip(&on_last) {
            assert!((tcp * ball.centre - world).norm() < 1e-9);
        }
    }
}

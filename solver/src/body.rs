//! The moving geometry as spheres: every collision primitive of the robot is covered by a few
//! spheres (a conservative cover: each sphere contains one cell of a grid over the primitive),
//! so every distance the solver needs is a point query against the scene. The spheres riding
//! on the last chain frame (wrist 3 and the gripper) are also kept in the TCP frame, which lets
//! the subgoal search place the hand at a candidate pose without solving IK first.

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
    /// Centre, in its chain frame (metres).
    pub centre: Point3<f64>,
    /// Metres.
    pub radius: f64,
}

/// Sphere covers of the robot, built once per robot.
#[derive(Clone, Debug)]
pub struct BodyModel {
    /// All spheres, each in its chain frame.
    pub spheres: Vec<BodySphere>,
    /// The spheres on the last chain frame, in the TCP frame: (centre, radius).
    pub hand: Vec<(Point3<f64>, f64)>,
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
            for (centre, radius) in cover(&c.shape) {
                spheres.push(BodySphere {
                    chain_index: c.chain_index,
                    link: c.link.clone(),
                    centre: c.origin * centre,
                    radius,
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
            .map(|s| (tcp_from_last * s.centre, s.radius))
            .collect();
        let world: Vec<Point3<f64>> = spheres
            .iter()
            .map(|s| frames[s.chain_index] * s.centre)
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
                .map(|&i| (world[i] - first).norm() + spheres[i].radius)
                .fold(0.0, f64::max);
        }
        let gap = |a: &LinkGroup, b: &LinkGroup| -> f64 {
            let mut best = f64::INFINITY;
            for &i in &a.spheres {
                for &j in &b.spheres {
                    best = best
                        .min((world[i] - world[j]).norm() - spheres[i].radius - spheres[j].radius);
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
                .map(|s| frames[s.chain_index] * s.centre),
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
                        - self.spheres[i].radius
                        - self.spheres[j].radius;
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
            .map(|s| robot.point_motion_bounds(s.chain_index, &s.centre))
            .collect()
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
                            - self.spheres[i].radius
                            - self.spheres[j].radius,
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
    pub fn arm_scene_distance(&self, scene: &SceneView, centres: &[Point3<f64>]) -> f64 {
        let mut d = f64::INFINITY;
        for (i, s) in self.spheres.iter().enumerate() {
            if s.chain_index == self.dof {
                continue;
            }
            let di = if s.chain_index == 0 {
                scene.signed_distance_above_table(&centres[i])
            } else {
                scene.signed_distance(&centres[i])
            } - s.radius;
            d = d.min(di);
        }
        d
    }

    /// The robot's number of moving joints.
    pub fn dof(&self) -> usize {
        self.dof
    }
}

/// Spheres covering a primitive, in its own frame.
pub fn cover(shape: &CollisionShape) -> Vec<(Point3<f64>, f64)> {
    match *shape {
        CollisionShape::Sphere { radius } => vec![(Point3::origin(), radius)],
        CollisionShape::Box { half_extents } => cover_box(&half_extents),
        CollisionShape::Cylinder {
            radius,
            half_length,
        } => cover_rod(radius, half_length, true),
        CollisionShape::Capsule {
            radius,
            half_length,
        } => cover_rod(radius, half_length, false),
    }
}

fn cover_box(h: &Vector3<f64>) -> Vec<(Point3<f64>, f64)> {
    let smallest = h.min().max(0.0);
    let target = (smallest * CELL_FRACTION).max(MIN_CELL);
    let n: Vec<usize> = (0..3)
        .map(|a| ((h[a] / target).ceil() as usize).max(1))
        .collect();
    let cell = Vector3::new(h.x / n[0] as f64, h.y / n[1] as f64, h.z / n[2] as f64);
    let radius = cell.norm();
    let mut out = Vec::with_capacity(n[0] * n[1] * n[2]);
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let c = Point3::new(
                    -h.x + cell.x * (2 * i + 1) as f64,
                    -h.y + cell.y * (2 * j + 1) as f64,
                    -h.z + cell.z * (2 * k + 1) as f64,
                );
                out.push((c, radius));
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

    /// Every sampled point of the primitive lies in some sphere of its cover.
    fn covered(shape: &CollisionShape, exact: &Shape) {
        let spheres = cover(shape);
        let r = exact.bounding_radius();
        use trex_geometry::SeededRng;
        let mut rng = trex_geometry::SplitMix64::new(3);
        let mut inside = 0;
        for _ in 0..20_000 {
            let p = Point3::new(rng.uniform(-r, r), rng.uniform(-r, r), rng.uniform(-r, r));
            if exact.signed_distance_local(&p) <= 0.0 {
                inside += 1;
                assert!(
                    spheres.iter().any(|(c, rad)| (p - c).norm() <= rad + 1e-12),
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

    #[test]
    fn covers_are_not_much_fatter_than_their_primitives() {
        let spheres = cover(&CollisionShape::Cylinder {
            radius: 0.05,
            half_length: 0.2,
        });
        let reach = spheres
            .iter()
            .map(|(c, r)| c.coords.xy().norm() + r)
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
                        - body.spheres[i].radius
                        - body.spheres[j].radius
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
        for ((local, _), world) in body.hand.iter().zip(&on_last) {
            assert!((tcp * local - world).norm() < 1e-9);
        }
    }
}

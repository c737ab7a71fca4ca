//! Continuous collision checking: a proof that the moving spheres (arm, gripper, held object)
//! keep a clearance all along a motion between two checked configurations, not only at them.
//!
//! The bound: a sphere centre riding on chain frame k moves at most `Σ_j ρ_j · |Δq_j|` over any
//! joint motion in which joint j travels |Δq_j|, with ρ_j its largest possible distance from
//! joint j's axis ([`trex_robot::Robot::point_motion_bounds`]); a signed distance changes no
//! faster than the point it is measured from. So with clearances d_a and d_b at the two ends
//! and a travel bound δ, the clearance anywhere between is at least
//! `min(d_a, d_b, (d_a + d_b − δ) / 2)`. Where that is not enough, the motion is split in two
//! and each half checked the same way (halving δ), until either every piece is proven or a
//! configuration in between is found that violates the requirement. Pieces whose travel bound
//! is within twice the tolerance are accepted: the proof is "never below the requirement by
//! more than the tolerance" between checked configurations, exactly at them. Self-collision
//! works the same way per link pair, with the relative motion of the two links (only the
//! joints between them count).

use nalgebra::{Isometry3, Point3};
use trex_robot::Robot;

use crate::body::BodyModel;
use crate::collision::SceneView;
use crate::problem::Held;

/// Pairs of links this far apart (bounding spheres) are not measured exactly.
const SELF_NEAR: f64 = 0.3;

/// Everything that moves, with the Lipschitz constants of its spheres.
pub(crate) struct Mover<'a> {
    robot: &'a Robot,
    body: &'a BodyModel,
    world_from_base: Isometry3<f64>,
    /// The held object's spheres in the TCP frame.
    held: Vec<(Point3<f64>, f64)>,
    /// Per sphere (the body's, then the held object's), per joint.
    rates: Vec<Vec<f64>>,
    /// Per self-collision link pair, per joint.
    pair_rates: Vec<Vec<f64>>,
    frames: Vec<Isometry3<f64>>,
    centres: Vec<Point3<f64>>,
}

/// The clearances of one configuration.
#[derive(Clone, Debug)]
pub(crate) struct Probe {
    /// Signed distance of each sphere to the scene.
    pub scene: Vec<f64>,
    /// Lower bound on each self-collision pair's gap.
    pub gaps: Vec<f64>,
}

/// The smallest of `values` and its index (infinity and 0 for none).
fn smallest(values: &[f64]) -> (f64, usize) {
    values.iter().enumerate().fold(
        (f64::INFINITY, 0),
        |best, (i, d)| {
            if *d < best.0 { (*d, i) } else { best }
        },
    )
}

impl Probe {
    /// The smallest scene distance and the sphere attaining it.
    pub fn min_scene(&self) -> (f64, usize) {
        smallest(&self.scene)
    }

    /// The smallest self gap and the pair attaining it.
    pub fn min_self(&self) -> (f64, usize) {
        smallest(&self.gaps)
    }
}

/// What a piece of motion must keep.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Required {
    /// Least signed distance to the scene.
    pub scene: f64,
    /// Least gap between links.
    pub own: f64,
}

/// A proven piece of motion: the lower bounds it was proven with.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Proven {
    /// Lower bound on the scene clearance along the motion.
    pub scene: f64,
    /// Lower bound on the self gap along the motion.
    pub own: f64,
}

/// A configuration between the ends that breaks the requirement.
#[derive(Clone, Debug)]
pub(crate) struct Breach {
    /// Where along the motion (0 at its start, 1 at its end).
    pub at: f64,
    /// Its clearances.
    pub probe: Probe,
}

impl<'a> Mover<'a> {
    pub fn new(
        robot: &'a Robot,
        body: &'a BodyModel,
        world_from_base: &Isometry3<f64>,
        held: Option<&Held>,
    ) -> Mover<'a> {
        let mut rates = body.sphere_rates(robot);
        let pair_rates = body.self_pair_rates(&rates);
        let dof = robot.dof();
        let home = robot.home();
        let last_from_tcp = robot.link_frames(&home)[dof].inverse() * robot.fk(&home);
        let held: Vec<(Point3<f64>, f64)> = held.map(|h| h.spheres.clone()).unwrap_or_default();
        for (c, _) in &held {
            rates.push(robot.point_motion_bounds(dof, &(last_from_tcp * c)));
        }
        Mover {
            robot,
            body,
            world_from_base: *world_from_base,
            held,
            rates,
            pair_rates,
            frames: Vec::new(),
            centres: Vec::new(),
        }
    }

    /// The name of what sphere `i` belongs to.
    pub fn sphere_name(&self, i: usize) -> String {
        match self.body.spheres.get(i) {
            Some(s) => s.link.clone(),
            None => "the held object".to_string(),
        }
    }

    /// The names of self pair `i`'s links.
    pub fn pair_name(&self, i: usize) -> String {
        let (a, b) = self.body.self_pair_links(i);
        format!("{a} and {b}")
    }

    /// The clearances at `q` in `scene`.
    pub fn probe(&mut self, scene: &SceneView, q: &[f64]) -> Probe {
        self.body.world_spheres(
            self.robot,
            &self.world_from_base,
            q,
            &mut self.frames,
            &mut self.centres,
        );
        let mut d: Vec<f64> = (0..self.body.spheres.len())
            .map(|i| {
                self.body
                    .sphere_scene_distance(scene, &self.frames, &self.centres, i)
            })
            .collect();
        let tcp = self.world_from_base * self.robot.fk(q);
        d.extend(
            self.held
                .iter()
                .map(|(c, r)| scene.sphere_distance(&(tcp * c), *r)),
        );
        let mut gaps = Vec::with_capacity(self.body.self_pair_count());
        self.body.self_gaps(&self.centres, SELF_NEAR, &mut gaps);
        Probe { scene: d, gaps }
    }

    /// Proves the motion from `a` to `b` (probes in `scene`) keeps what `required` asks of
    /// each configuration (the smaller of the two ends' asks in between), within `tolerance`.
    /// `at(λ)` is the configuration a fraction λ along the motion, and `travel[j]` bounds
    /// joint j's travel over the whole motion (a piece of fraction f travels at most f of it).
    #[allow(clippy::too_many_arguments)]
    pub fn prove(
        &mut self,
        scene: &SceneView,
        a: &Probe,
        b: &Probe,
        travel: &[f64],
        tolerance: f64,
        required: &dyn Fn(&Probe) -> Required,
        at: &dyn Fn(f64) -> Vec<f64>,
    ) -> Result<Proven, Breach> {
        let mut proven = Proven {
            scene: f64::INFINITY,
            own: f64::INFINITY,
        };
        let (ra, rb) = (required(a), required(b));
        let mut stack = vec![(0.0, a.clone(), ra, 1.0, b.clone(), rb)];
        while let Some((l0, p0, r0, l1, p1, r1)) = stack.pop() {
            let fraction = l1 - l0;
            let step: Vec<f64> = travel.iter().map(|t| t * fraction).collect();
            let (scene_lb, scene_delta) = lower_bound(&p0.scene, &p1.scene, &self.rates, &step);
            let (own_lb, own_delta) = lower_bound(&p0.gaps, &p1.gaps, &self.pair_rates, &step);
            let need = Required {
                scene: r0.scene.min(r1.scene),
                own: r0.own.min(r1.own),
            };
            let scene_ok = scene_lb >= need.scene - tolerance || scene_delta <= 2.0 * tolerance;
            let own_ok = own_lb >= need.own - tolerance || own_delta <= 2.0 * tolerance;
            if scene_ok && own_ok {
                proven.scene = proven.scene.min(scene_lb);
                proven.own = proven.own.min(own_lb);
                continue;
            }
            let lm = 0.5 * (l0 + l1);
            let pm = self.probe(scene, &at(lm));
            let rm = required(&pm);
            if pm.min_scene().0 < rm.scene || pm.min_self().0 < rm.own {
                return Err(Breach { at: lm, probe: pm });
            }
            stack.push((lm, pm.clone(), rm, l1, p1, r1));
            stack.push((l0, p0, r0, lm, pm, rm));
        }
        Ok(proven)
    }
}

/// The smallest of `min(d_a, d_b, (d_a + d_b − δ) / 2)` over the items, δ = rates · travel,
/// and the largest δ.
fn lower_bound(a: &[f64], b: &[f64], rates: &[Vec<f64>], travel: &[f64]) -> (f64, f64) {
    let mut lb = f64::INFINITY;
    let mut largest = 0.0f64;
    for ((da, db), rate) in a.iter().zip(b).zip(rates) {
        let delta: f64 = rate.iter().zip(travel).map(|(r, t)| r * t).sum();
        largest = largest.max(delta);
        lb = lb.min(da.min(*db).min(0.5 * (da + db - delta)));
    }
    (lb, largest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::{CollisionWorld, Shape};
    use nalgebra::Translation3;

    /// Per-joint travel of the straight joint-space move from `a` to `b`.
    fn straight_travel(a: &[f64], b: &[f64]) -> Vec<f64> {
        a.iter().zip(b).map(|(x, y)| (y - x).abs()).collect()
    }

    /// The configuration a fraction `t` along the straight joint-space move from `a` to `b`.
    fn lerp(a: &[f64], b: &[f64], t: f64) -> Vec<f64> {
        a.iter().zip(b).map(|(x, y)| x + (y - x) * t).collect()
    }

    /// A thin wall the hand sweeps through between two configurations on either side of it:
    /// both ends are clear, the midpoint check of old would miss a wall this thin, the sweep
    /// check finds the breach; with the wall moved away it proves the motion.
    #[test]
    fn a_thin_wall_between_two_clear_configurations_is_found() {
        let robot = Robot::ur5e();
        let body = BodyModel::new(&robot);
        let base = Isometry3::identity();
        let mut a = robot.home();
        let mut b = a.clone();
        a[0] = -0.4;
        b[0] = 0.4;
        // The wrist's flange a third of the way along.
        let flange = robot.link_frames(&lerp(&a, &b, 0.37))[robot.dof()];
        let wall = |offset: f64| {
            CollisionWorld::empty()
                .with_shape(
                    None,
                    Translation3::from(
                        flange.translation.vector + nalgebra::Vector3::new(0.0, 0.0, offset),
                    )
                    .into(),
                    Shape::Sphere { radius: 0.005 },
                )
                .view(&[])
        };
        let need = |_: &Probe| Required {
            scene: 0.0,
            own: 0.0,
        };
        for (offset, blocked) in [(0.0, true), (0.5, false)] {
            let scene = wall(offset);
            let mut mover = Mover::new(&robot, &body, &base, None);
            let (pa, pb) = (mover.probe(&scene, &a), mover.probe(&scene, &b));
            assert!(pa.min_scene().0 > 0.0 && pb.min_scene().0 > 0.0);
            let pm = mover.probe(&scene, &lerp(&a, &b, 0.5));
            assert!(pm.min_scene().0 > 0.0, "the midpoint sees the wall already");
            let result = mover.prove(
                &scene,
                &pa,
                &pb,
                &straight_travel(&a, &b),
                5e-4,
                &need,
                &|t| lerp(&a, &b, t),
            );
            match (result, blocked) {
                (Err(breach), true) => {
                    assert!(breach.probe.min_scene().0 < 0.0);
                    assert!(breach.at > 0.0 && breach.at < 0.5, "{}", breach.at);
                }
                (Ok(proven), false) => assert!(proven.scene > 0.0),
                (other, _) => panic!("offset {offset}: {other:?}"),
            }
        }
    }
}

//! One stage as the optimisers see it: the robot, the scene without the grasped or held
//! object, the representations (the held object's moving rigidly with the hand), the stage's
//! constraint functions, and the options every solver phase shares.

use std::fmt;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3};
use trex_constraints::{ConstraintError, Evaluator, Rep, Reps};
use trex_robot::Robot;

use crate::body::BodyModel;
use crate::collision::{Exclusion, SceneView};

/// Tunables of the solver. The defaults are the ones the reference problems and the bench use.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverOptions {
    /// A constraint holds when its cost is at most this (1 mm for the usual distance costs;
    /// ReKep's 1e-4 asks for a precision no extraction delivers).
    pub constraint_tolerance: f64,
    /// Seed of every random choice: the same inputs give the same trajectory.
    pub seed: u64,
    /// Cost evaluations the subgoal search may spend in all (global + local).
    pub subgoal_evaluations: usize,
    /// Candidate poses scored in the subgoal's global phase.
    pub global_samples: usize,
    /// Best distinct candidates refined by the local phase (it stops at the first success).
    pub local_starts: usize,
    /// Cost evaluations the path search may spend on free control points.
    pub path_evaluations: usize,
    /// Clearance the cost pushes towards (metres): distances below it cost.
    pub collision_margin: f64,
    /// Clearance every path sample must keep from the scene away from its ends (metres).
    pub path_clearance: f64,
    /// Radius of the sphere placed at each point of a held object's representation.
    pub held_object_radius: f64,
    /// Cloud points (and unnamed shapes) within this of a grasped or held object's
    /// representation are left out of its collision scene.
    pub exclusion_radius: f64,
    /// Grasp approach: the pre-grasp pose is this far back along the approach axis.
    pub approach_distance: f64,
    /// Path sampling: at most this far (m) and this much turn (rad) between samples.
    pub sample_step: f64,
    /// The turn part of the path sampling: at most this much rotation (rad) between samples.
    pub sample_turn: f64,
    /// Box trust region (rad per joint) of the smoothing QP about the collision-free path.
    pub smoothing_trust: f64,
    /// Fraction of each joint's URDF speed limit the timing plans at (the global speed
    /// fraction; the safety gate allows the full limit).
    pub speed_fraction: f64,
    /// Cap on the TCP's speed (m/s): no segment between path samples is faster on average.
    pub max_tcp_speed: f64,
    /// Time allowed for the gripper to open or close (s).
    pub gripper_time: f64,
    /// TCP workspace in the world frame (min, max corners).
    pub workspace: ([f64; 3], [f64; 3]),
    /// Largest joint step (rad) between consecutive path samples: more is a branch flip.
    pub max_joint_step: f64,
    /// Wall-clock time one stage may take, subgoal and path (default 10 s; a stage of the
    /// bundled tasks takes milliseconds to a second). Checked after every constraint
    /// evaluation: past it the stage fails with status `error` and a reason naming the stage
    /// and the function that was running. Each call is bounded by the constraint engine's own
    /// time budget ([`trex_constraints::DEFAULT_TIME_BUDGET`]), so a stage ends at most one
    /// call after its limit.
    pub stage_time_limit: Duration,
    /// Wall-clock time the whole plan may take (default 60 s), checked as the stage limit is
    /// and before each stage starts: a stage that finds it spent fails as above, and the plan
    /// ends there like after any failed stage.
    pub plan_time_limit: Duration,
    /// Joint acceleration and jerk limits (UR5e defaults) the timing plans within and the
    /// safety gate enforces, with the URDF's velocity limits.
    pub motion: crate::timing::MotionConfig,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            constraint_tolerance: 1e-3,
            seed: 0x7472_6578,
            subgoal_evaluations: 5000,
            global_samples: 200,
            local_starts: 6,
            path_evaluations: 3000,
            collision_margin: 0.05,
            path_clearance: 0.01,
            held_object_radius: 0.02,
            exclusion_radius: 0.06,
            approach_distance: 0.05,
            sample_step: 0.02,
            sample_turn: 0.1,
            smoothing_trust: 0.02,
            speed_fraction: 0.5,
            max_tcp_speed: 0.25,
            gripper_time: 0.5,
            workspace: ([-1.2, -1.2, -0.05], [1.2, 1.2, 1.3]),
            max_joint_step: 0.35,
            stage_time_limit: Duration::from_secs(10),
            plan_time_limit: Duration::from_secs(60),
            motion: crate::timing::MotionConfig::default(),
        }
    }
}

/// Which time limit a [`Deadline`] enforces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeLimit {
    /// [`SolverOptions::stage_time_limit`].
    Stage(Duration),
    /// [`SolverOptions::plan_time_limit`].
    Plan(Duration),
}

impl fmt::Display for TimeLimit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TimeLimit::Stage(limit) => {
                write!(f, "the stage's time limit ({} s)", limit.as_secs_f64())
            }
            TimeLimit::Plan(limit) => {
                write!(f, "the plan's time limit ({} s)", limit.as_secs_f64())
            }
        }
    }
}

/// When a stage must be done by, and which limit says so.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Deadline {
    /// The instant it passes.
    pub at: Instant,
    /// The limit it comes from, for the error that names it.
    pub limit: TimeLimit,
}

impl Deadline {
    /// The earlier of the stage's limit from `stage_start` and the plan's from `plan_start`.
    pub fn for_stage(
        options: &SolverOptions,
        plan_start: Instant,
        stage_start: Instant,
    ) -> Deadline {
        let stage = Deadline {
            at: stage_start + options.stage_time_limit,
            limit: TimeLimit::Stage(options.stage_time_limit),
        };
        let plan = Deadline {
            at: plan_start + options.plan_time_limit,
            limit: TimeLimit::Plan(options.plan_time_limit),
        };
        if plan.at < stage.at { plan } else { stage }
    }

    /// Whether the deadline has passed, now.
    pub fn passed(&self) -> bool {
        Instant::now() >= self.at
    }
}

/// A grasped object travelling with the hand.
#[derive(Clone, Debug, PartialEq)]
pub struct Held {
    /// The object's name.
    pub object: String,
    /// World TCP pose when the object was grasped (its representation in `reps` is as
    /// observed then): at TCP pose T it is at `T · ee_at_grasp⁻¹` applied to that.
    pub ee_at_grasp: Isometry3<f64>,
    /// Collision spheres of the object in the TCP frame.
    pub spheres: Vec<(Point3<f64>, f64)>,
}

impl Held {
    /// The object grasped with the TCP at `ee_at_grasp`: a sphere at each anchor point of its
    /// representation (a vector's two ends only: spheres all along a hammer's axis made its
    /// head collide with the button it must press), as large as `radius` but never larger
    /// than that point's clearance in `scene` at the grasp (less 2 mm) — a cup's base point
    /// stands on the table, and a sphere about it would start the next stage in collision.
    pub fn new(
        object: &str,
        ee_at_grasp: Isometry3<f64>,
        reps: &Reps,
        radius: f64,
        scene: &SceneView,
    ) -> Held {
        let inverse = ee_at_grasp.inverse();
        let spheres = reps
            .get(object)
            .map(anchor_points)
            .unwrap_or_default()
            .into_iter()
            .map(|p| {
                let r = radius.min(scene.signed_distance(&p) - 0.002).max(0.0);
                (inverse * p, r)
            })
            .collect();
        Held {
            object: object.to_string(),
            ee_at_grasp,
            spheres,
        }
    }

    /// The world motion the object has made when the TCP is at `ee`.
    pub fn delta(&self, ee: &Isometry3<f64>) -> Isometry3<f64> {
        ee * self.ee_at_grasp.inverse()
    }
}

/// The points that stand for a representation's extent: its points, both ends of its vectors,
/// a pose's origin.
pub fn anchor_points(rep: &Rep) -> Vec<Point3<f64>> {
    match rep {
        Rep::Points { points, .. } => points.clone(),
        Rep::Vectors(vectors) => vectors.iter().flat_map(|(s, e)| [*s, *e]).collect(),
        Rep::Pose(pose) => vec![Point3::from(pose.translation.vector)],
        Rep::StateMachine { .. } | Rep::Order(_) => Vec::new(),
    }
}

/// Points no further apart than `spacing` along each of a representation's
/// [`anchor_spans`], ends included (at most 100 steps a span): a point stands for itself.
pub fn anchor_samples(rep: &Rep, spacing: f64) -> Vec<Point3<f64>> {
    anchor_spans(rep)
        .into_iter()
        .flat_map(|(start, end)| {
            let steps = ((end - start).norm() / spacing).ceil().clamp(0.0, 100.0) as usize;
            // A zero-length span's one sample is its start (steps 0 would divide by it).
            let per_step = (end - start) / steps.max(1) as f64;
            (0..=steps).map(move |i| start + per_step * i as f64)
        })
        .collect()
}

/// The segments an object's representation covers: each point (a span of zero length), each
/// vector from start to end, a pose's origin. A vector is taken to run along its object, as
/// a principal axis does; one drawn from the object towards something else (a VLM's motion)
/// covers what lies along it too.
pub fn anchor_spans(rep: &Rep) -> Vec<(Point3<f64>, Point3<f64>)> {
    match rep {
        Rep::Vectors(vectors) => vectors.clone(),
        _ => anchor_points(rep).into_iter().map(|p| (p, p)).collect(),
    }
}

/// An exclusion for `object` around its representation in `reps` (none if it has no geometry).
pub fn exclusion_for(object: &str, reps: &Reps, radius: f64) -> Exclusion {
    Exclusion {
        object: object.to_string(),
        spans: reps.get(object).map(anchor_spans).unwrap_or_default(),
        radius,
    }
}

/// One stage, ready for `solve_subgoal` and `solve_path`.
pub struct StageProblem<'a> {
    /// The stage's name in the plan (errors and reports name it).
    pub name: String,
    /// The robot model: kinematics, limits, IK.
    pub robot: &'a Robot,
    /// The robot's sphere covers, for collision.
    pub body: &'a BodyModel,
    /// The robot base's pose in the world.
    pub world_from_base: Isometry3<f64>,
    /// The scene without the stage's grasped object and the held one (and, in a stage that
    /// neither grasps nor holds, without the objects its constraints name: it pushes them —
    /// its approach is planned and checked with them, see `crate::contact`).
    pub scene: &'a SceneView,
    /// The scene without those, without the objects the stage's constraints name and without
    /// the table: what the hand must keep `path_clearance` from at the subgoal (it may touch
    /// the objects it works with, never anything else).
    pub clear_of: &'a SceneView,
    /// Representations at the start of the stage (a held object as at its grasp).
    pub reps: &'a Reps,
    /// The stage's subgoal constraint functions, by name: they must hold at the end.
    pub subgoal_functions: Vec<String>,
    /// The stage's path constraint functions, by name: they must hold all along (and so at
    /// the end too).
    pub path_functions: Vec<String>,
    /// Objects named by the stage's constraints: the global phase seeds near them.
    pub objects: Vec<String>,
    /// The object this stage grasps at its end: top-down preference and a straight approach.
    pub grasp: Option<String>,
    /// True if the stage ends by opening the gripper.
    pub release: bool,
    /// The object in the hand during the stage, if any: it moves with the TCP.
    pub held: Option<Held>,
    /// When the stage must be done by (none: no limit).
    pub deadline: Option<Deadline>,
}

impl<'a> StageProblem<'a> {
    /// The same stage in another scene (a touching stage's approach, see `crate::contact`).
    pub(crate) fn in_scene<'b>(&self, scene: &'b SceneView) -> StageProblem<'b>
    where
        'a: 'b,
    {
        StageProblem {
            name: self.name.clone(),
            robot: self.robot,
            body: self.body,
            world_from_base: self.world_from_base,
            scene,
            clear_of: self.clear_of,
            reps: self.reps,
            subgoal_functions: self.subgoal_functions.clone(),
            path_functions: self.path_functions.clone(),
            objects: self.objects.clone(),
            grasp: self.grasp.clone(),
            release: self.release,
            held: self.held.clone(),
            deadline: self.deadline,
        }
    }

    /// The world in the robot base's frame: the inverse of `world_from_base`.
    pub fn base_from_world(&self) -> Isometry3<f64> {
        self.world_from_base.inverse()
    }

    /// Points the script at the representations as they are with the TCP at `ee` (only a
    /// held object moves).
    pub(crate) fn update_reps(&self, eval: &mut Evaluator<'_>, ee: &Isometry3<f64>) {
        if let Some(held) = &self.held {
            eval.set_reps(&self.reps.moved_with(&held.object, &held.delta(ee)));
        }
    }

    /// Costs of `functions` at `ee`, into `out`; past the stage's deadline, an error naming
    /// the function whose call crossed it (the one that spends the time, most likely).
    pub(crate) fn costs(
        &self,
        eval: &mut Evaluator<'_>,
        ee: &Isometry3<f64>,
        functions: &[String],
        out: &mut Vec<f64>,
    ) -> Result<(), SolveError> {
        out.clear();
        for f in functions {
            out.push(eval.cost(f, ee)?);
            if let Some(deadline) = &self.deadline
                && deadline.passed()
            {
                return Err(SolveError::OutOfTime {
                    stage: self.name.clone(),
                    limit: deadline.limit,
                    function: Some(f.clone()),
                });
            }
        }
        Ok(())
    }

    /// Calls `visit(signed distance)` for every hand and held-object sphere at TCP pose `ee`.
    pub(crate) fn hand_distances(&self, ee: &Isometry3<f64>, visit: impl FnMut(f64)) {
        self.hand_distances_in(self.scene, ee, visit);
    }

    /// The same, to `scene` instead of the stage's.
    pub(crate) fn hand_distances_in(
        &self,
        scene: &SceneView,
        ee: &Isometry3<f64>,
        mut visit: impl FnMut(f64),
    ) {
        for ball in &self.body.hand {
            visit(ball.distance(ee, |p| scene.signed_distance(p)));
        }
        if let Some(held) = &self.held {
            for (c, r) in &held.spheres {
                visit(scene.sphere_distance(&(ee * c), *r));
            }
        }
    }

    /// Smallest hand/held distance at `ee` to what it must keep clear of.
    pub fn hand_clearance_from_bystanders(&self, ee: &Isometry3<f64>) -> f64 {
        let mut d = f64::INFINITY;
        self.hand_distances_in(self.clear_of, ee, |di| d = d.min(di));
        d
    }

    /// Smallest hand/held distance at `ee`.
    pub fn hand_clearance(&self, ee: &Isometry3<f64>) -> f64 {
        let mut d = f64::INFINITY;
        self.hand_distances(ee, |di| d = d.min(di));
        d
    }

    /// World TCP pose for joint values `q`.
    pub fn tcp(&self, q: &[f64]) -> Isometry3<f64> {
        self.world_from_base * self.robot.fk(q)
    }

    /// Every function of the stage (subgoal first), with its role.
    pub fn all_functions(&self) -> Vec<(String, crate::trajectory::ConstraintRole)> {
        use crate::trajectory::ConstraintRole;
        self.subgoal_functions
            .iter()
            .map(|f| (f.clone(), ConstraintRole::Subgoal))
            .chain(
                self.path_functions
                    .iter()
                    .map(|f| (f.clone(), ConstraintRole::Path)),
            )
            .collect()
    }
}

/// Errors of the solver's entry points. Script errors name the stage and function (see
/// `trex_constraints::ConstraintError`). Every variant is the inputs' fault — the start, the
/// base pose or the plan's code; a stage the solver cannot solve is a status in the
/// trajectory, not an error.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    /// The stage's constraint code failed to compile or to run.
    #[error(transparent)]
    Constraint(#[from] ConstraintError),
    /// The start configuration has the wrong length or is outside the joint limits.
    #[error("start joints: {0}")]
    BadStart(String),
    /// The robot's base pose is not a finite rigid transform.
    #[error("world_from_base is not a finite rigid transform")]
    BadBase,
    /// A constraint of the stage names a function its code does not define.
    #[error(
        "stage \"{stage}\": constraint \"{constraint}\" names function {function}, which the code does not define (it has: {})",
        available.join(", ")
    )]
    UndefinedFunction {
        /// The stage.
        stage: String,
        /// The constraint's text.
        constraint: String,
        /// The function it names.
        function: String,
        /// The functions the code does define.
        available: Vec<String>,
    },
    /// A stage ran out of time: while `function` was being evaluated, or (none) before the
    /// stage started.
    #[error(
        "stage \"{stage}\": {limit} ran out {}",
        match function {
            Some(f) => format!("while evaluating function {f}"),
            None => "before the stage started".to_owned(),
        }
    )]
    OutOfTime {
        /// The stage.
        stage: String,
        /// Which limit ran out.
        limit: TimeLimit,
        /// The function being evaluated when it did, if any.
        function: Option<String>,
    },
    /// The motion limits in the options do not fit the robot.
    #[error(transparent)]
    Motion(#[from] crate::timing::TimingError),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchor_samples_run_the_length_of_a_vector_and_keep_points_as_they_are() {
        let (start, end) = (Point3::new(0.4, 0.0, 0.02), Point3::new(0.56, 0.0, 0.02));
        let samples = anchor_samples(&Rep::Vectors(vec![(start, end)]), 0.03);
        assert_eq!(
            samples.len(),
            7,
            "16 cm in steps of at most 3 cm: {samples:?}"
        );
        assert_eq!((samples[0], samples[6]), (start, end));
        assert!(
            samples
                .windows(2)
                .all(|w| (w[1] - w[0]).norm() <= 0.03 + 1e-12)
        );
        let points = Rep::Points {
            points: vec![start, end],
            names: Vec::new(),
        };
        assert_eq!(anchor_samples(&points, 0.03), vec![start, end]);
    }
}

//! `trex-host solve`: a plan and its representations in, `trajectory.json` out, through the
//! shared solver, with the collision world taken from the frame's depth when one is given.

use crate::frames::SelfFilter;
use std::path::Path;
use trex_constraints::Reps;
use trex_frame::Frame;
use trex_geometry::{isometry_from_row_major, row_major};
use trex_plan::Plan;
use trex_robot::{Isometry3, Robot};
use trex_solver::{CollisionWorld, SolverOptions, cloud_from_depth, solve_plan};
use trex_trajectory::PlanTrajectory;

/// What the solve command needs besides the files it reads.
pub struct SolveSetup {
    /// The robot; its base is the world frame (ARCHITECTURE.md, "Frames").
    pub robot: Robot,
    /// Joint positions the first stage starts from; the robot's home pose when `None`.
    pub start: Option<Vec<f64>>,
    /// Height of the table top in the world frame, if there is a table to avoid.
    pub table_height: Option<f64>,
    /// Every n-th depth pixel goes into the collision cloud.
    pub cloud_stride: usize,
    /// What a frame directory read for the collision cloud may hold.
    pub frame_limits: trex_frame::FrameLimits,
    /// How a bag given as the frame (`FILE.mcap`) is read.
    pub bag: trex_bag::BagOptions,
}

impl Default for SolveSetup {
    fn default() -> Self {
        SolveSetup {
            robot: Robot::ur5e(),
            start: None,
            table_height: Some(0.0),
            cloud_stride: 2,
            frame_limits: trex_frame::FrameLimits::default(),
            bag: trex_bag::BagOptions::default(),
        }
    }
}

/// Why [`solve_files`] failed.
#[derive(Debug, thiserror::Error)]
pub enum SolveCommandError {
    /// The plan file cannot be read or parsed.
    #[error(transparent)]
    Plan(#[from] trex_plan::PlanError),
    /// The plan parses but is not valid.
    #[error("{file}: {}", problems.join("; "))]
    PlanProblems {
        /// The plan file, as displayed.
        file: String,
        /// What is wrong with the plan, one sentence each.
        problems: Vec<String>,
    },
    /// The representations file cannot be read.
    #[error("{file}: cannot read: {reason}")]
    Read {
        /// The representations file, as displayed.
        file: String,
        /// The I/O error, as text.
        reason: String,
    },
    /// The representations file is not JSON, or not representations.
    #[error("{file}: not representations: {reason}")]
    Reps {
        /// The representations file, as displayed.
        file: String,
        /// The parse error, as text.
        reason: String,
    },
    /// [`SolveSetup::start`] has the wrong number of joint values for the robot.
    #[error("--start has {got} joint values, the robot has {want}")]
    StartLength {
        /// The joint values given.
        got: usize,
        /// The robot's degrees of freedom.
        want: usize,
    },
    /// The frame (a directory or a bag) cannot be loaded within [`SolveSetup::frame_limits`].
    #[error(transparent)]
    Frame(#[from] trex_bag::BagError),
    /// Solving a stage failed.
    #[error(transparent)]
    Solve(#[from] trex_solver::SolveError),
}

/// Reads the plan, the representations and (optionally) the frame — a directory or a bag,
/// self-filtered where the bag records the joints ([`crate::frames::load`]) — within
/// `setup.frame_limits`, and solves every stage. Also says what the self filter did to the
/// frame ([`SelfFilter::NoJoints`] without one).
pub fn solve_files(
    plan_file: &Path,
    reps_file: &Path,
    frame_dir: Option<&Path>,
    setup: &SolveSetup,
) -> Result<(PlanTrajectory, SelfFilter), SolveCommandError> {
    let plan = Plan::from_file(plan_file)?;
    let problems: Vec<String> = plan.problems().iter().map(ToString::to_string).collect();
    if !problems.is_empty() {
        return Err(SolveCommandError::PlanProblems {
            file: plan_file.display().to_string(),
            problems,
        });
    }
    let reps = read_reps(reps_file)?;
    let loaded = frame_dir
        .map(|path| crate::frames::load(path, &setup.bag, &setup.frame_limits, &setup.robot))
        .transpose()?;
    let (frame, self_filter) = match loaded {
        Some(l) => (Some(l.frame), l.filter),
        None => (None, SelfFilter::NoJoints),
    };
    let world = collision_world(frame.as_ref(), setup);
    let start = match &setup.start {
        Some(q) if q.len() != setup.robot.dof() => {
            return Err(SolveCommandError::StartLength {
                got: q.len(),
                want: setup.robot.dof(),
            });
        }
        Some(q) => q.clone(),
        None => setup.robot.home(),
    };
    let trajectory = solve_plan(
        &setup.robot,
        &Isometry3::identity(),
        &start,
        &plan,
        &reps,
        &world,
        &SolverOptions::default(),
    )?;
    Ok((trajectory, self_filter))
}

fn read_reps(file: &Path) -> Result<Reps, SolveCommandError> {
    let name = file.display().to_string();
    let text = std::fs::read_to_string(file).map_err(|e| SolveCommandError::Read {
        file: name.clone(),
        reason: e.to_string(),
    })?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| SolveCommandError::Reps {
            file: name.clone(),
            reason: e.to_string(),
        })?;
    Reps::from_json(&value).map_err(|e| SolveCommandError::Reps {
        file: name,
        reason: e.to_string(),
    })
}

/// The table plane plus, with a frame, its depth back-projected into the world.
pub fn collision_world(frame: Option<&Frame>, setup: &SolveSetup) -> CollisionWorld {
    collision_world_without(frame, setup, &[])
}

/// [`collision_world`] with the depth points inside any of `filtered` (centre, radius) left
/// out: a self filter, for what the robot carries (it is not an obstacle to itself).
pub fn collision_world_without(
    frame: Option<&Frame>,
    setup: &SolveSetup,
    filtered: &[(trex_robot::Point3<f64>, f64)],
) -> CollisionWorld {
    let mut world = CollisionWorld::empty();
    if let Some(height) = setup.table_height {
        world = world.with_table(height);
    }
    if let Some(frame) = frame {
        let k = &frame.intrinsics;
        let cloud = cloud_from_depth(
            &frame.depth,
            frame.width as usize,
            frame.height as usize,
            k.fx,
            k.fy,
            k.cx,
            k.cy,
            &cloud_pose(&frame.world_from_camera),
            setup.cloud_stride.max(1),
        );
        let cloud = without_table(cloud, setup.table_height)
            .into_iter()
            .filter(|p| filtered.iter().all(|(c, r)| (p - c).norm() > *r))
            .collect();
        world = world.with_cloud(cloud);
    }
    world
}

/// The camera pose the depth is back-projected with: the frame's pose through its 4×4 matrix
/// and back (re-orthonormalised), bit for bit the pose the solver was always given, so that a
/// seeded trial's collision world, and with it its trajectory, is the one its results were
/// quoted with. (Differences of 1e-16 in the cloud move an optimised trajectory by up to 1e-7.)
fn cloud_pose(world_from_camera: &Isometry3<f64>) -> Isometry3<f64> {
    // The matrix of an isometry is rigid, so the fallback is never taken.
    isometry_from_row_major(&row_major(world_from_camera)).unwrap_or(*world_from_camera)
}

/// Depth readings of the table top itself, within this of its plane, are the table: the plane
/// already models it exactly, and as points they would put the base the robot stands on and
/// every low grasp in collision. (A D435-class sensor is good to a few mm at arm's length.)
const TABLE_TOLERANCE_M: f64 = 0.006;

fn without_table(
    cloud: Vec<trex_robot::Point3<f64>>,
    table_height: Option<f64>,
) -> Vec<trex_robot::Point3<f64>> {
    match table_height {
        Some(h) => cloud
            .into_iter()
            .filter(|p| p.z > h + TABLE_TOLERANCE_M)
            .collect(),
        None => cloud,
    }
}

//! The closed loop: a plan executed stage by stage while the robot keeps looking.
//!
//! At every stage boundary the executor takes a fresh frame and re-extracts every object the
//! stage reads, so pushed and moved objects are where they really are, and a held object's
//! representation comes from perception as well as from the gripper. It solves the stage from
//! the robot's measured joints and streams the trajectory one target per controller period.
//! Every camera period while it moves ([`LoopOptions::camera_period_s`]) it observes again and
//! tracks the stage's objects on crops around where they were last seen
//! ([`Registry::extract_near`]): a target that moved further than
//! [`LoopOptions::track_tolerance_m`] makes it re-solve the stage from where the arm is,
//! warm-started from the last subgoal; a held object whose representation leaves the gripper
//! by more than [`LoopOptions::slip_tolerance_m`] is a slip; an object not seen for
//! [`LoopOptions::lost_ticks`] ticks in a row stops the arm. A grasp is verified when the
//! gripper closes (something between the pads, the object asked for when the back-end knows)
//! and by the object moving with the hand afterwards. A slipped or missed grasp goes back to
//! the stage that grasps that object, at most [`LoopOptions::retries`] times, as ReKep
//! backtracks. Every detection and recovery is an event.
//!
//! The loop runs on the robot's clock ([`trex_cell::Robot`]): the simulator's physics waits
//! while the executor perceives and solves; the figures in [`LoopStats`] are wall-clock.

use crate::pipeline::Event;
use crate::pipeline::{ExtractionRecord, Failure, Phase, StageRecord, perceive};
use crate::registry::Registry;
use crate::registry::track::Searched;
use crate::solve::{SolveSetup, collision_world_without};

use nalgebra::{Isometry3, Point3};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::time::Instant;
use trex_cell::{Camera, Grip, Notice, Robot};
use trex_constraints::{Rep, Reps};
use trex_frame::Frame;
use trex_plan::{Plan, Stage};
use trex_policy::{Applied, Cursor, Policy};
use trex_render::arm::RobotMask;
use trex_robot::Robot as RobotModel;
use trex_solver::problem::{anchor_points, anchor_samples};
use trex_solver::{
    GripperCommand, PlanTrajectory, RobotState, SolverOptions, StageSolver, StageTrajectory,
    ViewCache, Waypoint,
};

/// How closely the loop watches.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopOptions {
    /// A new frame this often while the arm moves (a D435 streams at 30 Hz).
    pub camera_period_s: f64,
    /// A stage target further than this from where the stage was solved for is re-solved for.
    pub track_tolerance_m: f64,
    /// A held object further than this from where the gripper holds it has slipped.
    pub slip_tolerance_m: f64,
    /// Tracking crops reach this far around an object's last position.
    pub track_radius_m: f64,
    /// Within this of the stage's subgoal the hand is in its final approach: targets are not
    /// re-solved for (the hand hides them; the approach is a straight line).
    pub approach_zone_m: f64,
    /// This many ticks in a row without seeing an object stop the arm.
    pub lost_ticks: usize,
    /// Recoveries allowed (`--retries`): a slip or a missed grasp goes back to the grasp.
    pub retries: u32,
    /// A stage entered more often than this ends the run (a recovery or policy loop).
    pub max_stage_visits: usize,
    /// Depth points this close to the held object's centre are the object itself, not an
    /// obstacle (a self filter for what the hand carries; the bundled objects are at most
    /// 30 cm long and held near their middle).
    pub held_filter_m: f64,
    /// Depth points this close to the held object's extent — every point along a vector
    /// representation (a broom's axis, from handle to head), every point of a points one —
    /// are the object itself too: a long object reaches past the sphere about its centre.
    pub held_extent_filter_m: f64,
    /// Re-solves allowed in one visit of a stage; past them the stage goes on with its last
    /// solution (a target whose perceived centre wanders must not keep the arm restarting).
    pub max_resolves: usize,
    /// Held object and perception must disagree this many ticks in a row to be a slip (one
    /// frame in which the fingers hide most of it is not).
    pub slip_ticks: usize,
}

impl Default for LoopOptions {
    fn default() -> Self {
        LoopOptions {
            camera_period_s: 1.0 / 30.0,
            track_tolerance_m: 0.01,
            slip_tolerance_m: 0.03,
            track_radius_m: 0.12,
            approach_zone_m: 0.1,
            lost_ticks: 15,
            retries: 2,
            max_stage_visits: 8,
            held_filter_m: 0.15,
            // Half the widest bundled head across its axis (the broom's, 16 cm) and 2 cm.
            held_extent_filter_m: 0.10,
            max_resolves: 5,
            slip_ticks: 3,
        }
    }
}

/// Wall-clock figures of the loop's ticks (`report.json`'s `"loop"`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct LoopStats {
    /// Ticks run (each one frame observed and the stage's objects tracked).
    pub ticks: usize,
    /// Whole tick, median and 95th percentile (seconds): observe, extract, maybe re-solve.
    pub tick_p50_s: f64,
    /// See `tick_p50_s`.
    pub tick_p95_s: f64,
    /// Observing (the simulator's render) per tick, 95th percentile.
    pub observe_p95_s: f64,
    /// Tracking extraction per tick, 95th percentile.
    pub extract_p95_s: f64,
    /// Stage solves (at boundaries and re-solves), 95th percentile.
    pub solve_p95_s: f64,
    /// Stage solves, median.
    pub solve_p50_s: f64,
    /// Re-solves mid-stage, warm-started, median (0 when there were none).
    pub resolve_p50_s: f64,
    /// Re-solves mid-stage.
    pub resolves: usize,
    /// Recoveries (back to a grasp stage).
    pub recoveries: usize,
}

/// What a closed-loop run did.
#[derive(Debug, Default)]
pub struct LoopOutcome {
    /// The stages as solved, in the order run (a re-solve replaces its stage's waypoints
    /// from where the arm was; a revisited stage appears again).
    pub trajectory: Option<PlanTrajectory>,
    /// Every extraction result, in `extract --json` form, in the order made.
    pub representations: Vec<Value>,
    /// When each of `representations` was made, on the robot's clock (the run's animation
    /// draws what the robot believed at each moment).
    pub representation_times: Vec<f64>,
    /// Every tool call made.
    pub extractions: Vec<ExtractionRecord>,
    /// Every stage solved.
    pub stages: Vec<StageRecord>,
    /// Detections, recoveries, gripper events.
    pub events: Vec<Event>,
    /// Why the run stopped short, if it did.
    pub failure: Option<Failure>,
    /// Every stage ran to its end.
    pub completed: bool,
    /// Tick figures.
    pub stats: LoopStats,
    /// Seconds spent extracting at stage boundaries and on ticks.
    pub extraction_s: f64,
    /// Seconds spent solving.
    pub solve_s: f64,
}

/// Why a stage did not finish.
enum StageEnd {
    /// A held object left the grip (from perception).
    Slipped { object: String, offset_m: f64 },
    /// The gripper closed on nothing, or on the wrong thing.
    GraspMissed { object: String, grip: Grip },
    /// Not seen for too long: the arm was stopped.
    Lost { object: String, since_s: f64 },
    /// The robot stopped, refused or was lost.
    Robot(String),
    /// Perception failed on a tick in a way tracking cannot go on from.
    Perception(String),
}

/// Where each tracked object was last seen.
#[derive(Default)]
struct Seen {
    anchor: BTreeMap<String, Point3<f64>>,
    missing_since: BTreeMap<String, (usize, f64)>,
    /// Ticks in a row the held object was seen away from the hand.
    away: usize,
    /// Re-solves in this visit of the stage.
    resolves: usize,
    /// Ticks in this visit of the stage.
    tick: usize,
}

/// The executor: the registry that perceives, the solver, and how closely to watch.
pub struct ClosedLoop<'a> {
    registry: &'a Registry,
    robot: &'a RobotModel,
    /// The robot's collision spheres, for the self filter.
    body: trex_solver::BodyModel,
    solver: StageSolver<'a>,
    options: LoopOptions,
    setup: SolveSetup,
}

impl<'a> ClosedLoop<'a> {
    /// An executor for `robot` (its base is the world frame) perceiving through `registry`.
    pub fn new(
        registry: &'a Registry,
        robot: &'a RobotModel,
        solver: &SolverOptions,
        options: LoopOptions,
    ) -> Result<ClosedLoop<'a>, trex_solver::SolveError> {
        Ok(ClosedLoop {
            registry,
            robot,
            body: trex_solver::BodyModel::new(robot),
            solver: StageSolver::new(robot, &Isometry3::identity(), solver)?,
            options,
            setup: SolveSetup {
                robot: robot.clone(),
                ..SolveSetup::default()
            },
        })
    }

    /// Runs `plan` on the cell: `robot` moves, `camera` looks.
    pub fn run(&self, plan: &Plan, robot: &mut dyn Robot, camera: &mut dyn Camera) -> LoopOutcome {
        self.run_watched(plan, robot, camera, &mut ())
    }

    /// [`ClosedLoop::run`], telling `watcher` each extraction result and event as it is made
    /// (the outcome has them all too).
    pub fn run_watched(
        &self,
        plan: &Plan,
        robot: &mut dyn Robot,
        camera: &mut dyn Camera,
        watcher: &mut dyn LoopWatcher,
    ) -> LoopOutcome {
        let mut run = Run {
            lp: self,
            plan,
            watcher,
            out: LoopOutcome::default(),
            state: RobotState::new(&robot.state().q, &Reps::default()),
            ticks: Ticks::default(),
            grasped_at: BTreeMap::new(),
            made_by: BTreeMap::new(),
            placed: Default::default(),
            executed: Vec::new(),
        };
        run.state.time = robot.state().time_s;
        run.all(robot, camera);
        let mut out = run.out;
        out.stats = run.ticks.stats(out.stats.resolves, out.stats.recoveries);
        out.trajectory = Some(PlanTrajectory {
            instruction: plan.instruction.clone(),
            world_from_base: trex_solver::pose::to_rows(&Isometry3::identity()),
            complete: out.completed,
            stages: run.executed,
        });
        out
    }
}

/// Told what the loop learns as it learns it (a live recording's feed). Each method's default
/// ignores it.
pub trait LoopWatcher {
    /// An extraction result (`extract --json` form), made at `time_s` on the robot's clock.
    fn result(&mut self, time_s: f64, result: &Value) {
        let _ = (time_s, result);
    }

    /// An event (a detection, a recovery, a gripper event), as it happens.
    fn event(&mut self, event: &Event) {
        let _ = event;
    }
}

/// Watches nothing.
impl LoopWatcher for () {}

/// Wall-clock samples, summarised into [`LoopStats`].
#[derive(Default)]
struct Ticks {
    tick: Vec<f64>,
    observe: Vec<f64>,
    extract: Vec<f64>,
    solve: Vec<f64>,
    resolve: Vec<f64>,
}

impl Ticks {
    fn stats(&self, resolves: usize, recoveries: usize) -> LoopStats {
        let q = |xs: &[f64], p: f64| trex_geometry::quantile(&mut xs.to_vec(), p).unwrap_or(0.0);
        LoopStats {
            ticks: self.tick.len(),
            tick_p50_s: q(&self.tick, 0.5),
            tick_p95_s: q(&self.tick, 0.95),
            observe_p95_s: q(&self.observe, 0.95),
            extract_p95_s: q(&self.extract, 0.95),
            solve_p95_s: q(&self.solve, 0.95),
            solve_p50_s: q(&self.solve, 0.5),
            resolve_p50_s: q(&self.resolve, 0.5),
            resolves,
            recoveries,
        }
    }
}

impl StageEnd {
    /// The event's words, and the object to back off for (a slip or a missed grasp).
    fn described(&self) -> (String, Option<String>) {
        match self {
            StageEnd::Slipped { object, offset_m } => (
                format!(
                    "slip detected: {object} is {:.0} mm from where the gripper holds it",
                    offset_m * 1e3
                ),
                Some(object.clone()),
            ),
            StageEnd::GraspMissed { object, grip } => (
                format!("grasp not verified: {object} ({grip})"),
                Some(object.clone()),
            ),
            StageEnd::Lost { object, since_s } => (
                format!("lost sight of {object} since t = {since_s:.2} s: the arm is stopped"),
                None,
            ),
            StageEnd::Robot(why) => (format!("robot: {why}"), None),
            StageEnd::Perception(why) => (why.clone(), None),
        }
    }
}

/// What consulting a policy came to.
enum Decided {
    /// Run the stage at the cursor (it did not move).
    Continue,
    /// The cursor moved: start over at its stage.
    Moved,
    /// The run is over (finished, or failed).
    Ended,
}

/// Every stage's policy, compiled (validation compiled them already; this keeps the
/// executor honest on a plan that skipped it).
fn compile_policies(plan: &Plan) -> Result<Vec<Option<Policy>>, trex_policy::PolicyError> {
    plan.stages
        .iter()
        .map(|s| {
            s.policy
                .as_deref()
                .map(|text| Policy::compile(&s.name, text))
                .transpose()
        })
        .collect()
}

/// A stage with nothing to move for: no constraints, no grasp, no release (it exists for
/// its policy).
fn decides_only(stage: &Stage) -> bool {
    stage.constraints.is_empty() && stage.grasp.is_none() && !stage.release
}

/// One run's mutable state.
struct Run<'r, 'a> {
    lp: &'r ClosedLoop<'a>,
    plan: &'r Plan,
    watcher: &'r mut dyn LoopWatcher,
    out: LoopOutcome,
    state: RobotState,
    ticks: Ticks,
    /// The stage that grasped each object last.
    grasped_at: BTreeMap<String, usize>,
    /// The tool whose answer each object's representation is.
    made_by: BTreeMap<String, String>,
    /// Objects the hand put down (and has not grasped since): their representation is where
    /// the hand put them, which perception only overrules when it sees them elsewhere.
    placed: std::collections::BTreeSet<String>,
    executed: Vec<StageTrajectory>,
}

impl Run<'_, '_> {
    fn event(&mut self, time_s: f64, stage: &str, what: impl Into<String>) {
        let event = Event {
            time: time_s,
            stage: stage.to_string(),
            what: what.into(),
        };
        self.watcher.event(&event);
        self.out.events.push(event);
    }

    fn notices(&mut self, stage: &str, notices: Vec<Notice>) {
        for n in notices {
            self.event(n.time_s, stage, n.what);
        }
    }

    fn fail(&mut self, phase: Phase, reason: String) {
        self.out.failure = Some(Failure { phase, reason });
    }

    fn all(&mut self, robot: &mut dyn Robot, camera: &mut dyn Camera) {
        let plan = self.plan;
        let policies = match compile_policies(plan) {
            Ok(p) => p,
            Err(e) => {
                self.fail(Phase::Planning, e.to_string());
                return;
            }
        };
        // Visits per stage and element: a repeat enters its block once per element.
        let mut visits: BTreeMap<(usize, Option<String>), usize> = BTreeMap::new();
        let mut retries = self.lp.options.retries;
        let mut cursor = Cursor::new();
        sync(&mut self.state, self.lp.robot, robot);
        self.first_look(robot, camera);
        while !cursor.done(plan) {
            let i = cursor.index();
            let name = plan.stages[i].name.clone();
            let entered = visits
                .entry((i, cursor.item().map(str::to_string)))
                .or_default();
            *entered += 1;
            if *entered > self.lp.options.max_stage_visits {
                let reason = format!(
                    "stage '{name}' was entered {} times; giving up",
                    *entered - 1
                );
                self.fail(Phase::Execution, reason);
                return;
            }
            let notices = robot.stage_started(&name);
            self.notices(&name, notices);
            sync(&mut self.state, self.lp.robot, robot);
            if let Some(policy) = policies[i].as_ref().filter(|_| cursor.needs_decision(plan)) {
                match self.decide(policy, &mut cursor, robot, camera) {
                    Decided::Continue => {}
                    Decided::Moved => continue,
                    Decided::Ended => return,
                }
            }
            let Some(stage) = cursor.stage(plan) else {
                break;
            };
            self.state.reps.set_item(cursor.item().map(str::to_string));
            if decides_only(&stage) {
                // A stage that only decides (its policy ran above) moves nothing.
                cursor.advance();
                continue;
            }
            let Some(frame) = self.boundary(&stage, robot, camera) else {
                return;
            };
            let before = self.state.clone();
            let Some(solved) = self.solve(&stage, &frame) else {
                return;
            };
            match self.follow(i, &stage, solved, before, robot, camera) {
                Ok(()) => cursor.advance(),
                Err(end) => {
                    let time = robot.state().time_s;
                    let (what, object) = end.described();
                    self.event(time, &name, what.clone());
                    let back_to = object.as_ref().and_then(|o| {
                        self.grasped_at
                            .get(o)
                            .copied()
                            .or(stage_grasping(&plan.stages, o))
                    });
                    match back_to {
                        Some(g) if retries > 0 => {
                            retries -= 1;
                            self.out.stats.recoveries += 1;
                            let to = plan.stages[g].name.clone();
                            self.recover(robot, &name, &to, object.as_deref());
                            cursor.jump(g);
                        }
                        _ => {
                            robot.stop();
                            self.fail(Phase::Execution, format!("stage '{name}': {what}"));
                            return;
                        }
                    }
                }
            }
        }
        self.out.completed = true;
    }

    /// Consults the policy of the stage at `cursor` on what is seen now (the objects its
    /// tools extract that do not wait for a repeat's element) and moves the cursor as it
    /// decides. Every decision is an event.
    fn decide(
        &mut self,
        policy: &Policy,
        cursor: &mut Cursor,
        robot: &mut dyn Robot,
        camera: &mut dyn Camera,
    ) -> Decided {
        let plan = self.plan;
        let at = cursor.index();
        let mut inputs = plan.stages[at].clone();
        inputs
            .tools
            .retain(|t| !t.object.contains(trex_policy::ITEM));
        if self.boundary(&inputs, robot, camera).is_none() {
            return Decided::Ended;
        }
        let time = robot.state().time_s;
        let action = match policy.decide(&self.state.reps) {
            Ok(action) => action,
            Err(e) => {
                robot.stop();
                self.fail(Phase::Execution, e.to_string());
                return Decided::Ended;
            }
        };
        self.event(time, &inputs.name, format!("policy: {action}"));
        match cursor.apply(plan, &action) {
            Err(e) => {
                robot.stop();
                self.fail(Phase::Execution, e.to_string());
                Decided::Ended
            }
            Ok(Applied::Finished(why)) => {
                self.event(time, &inputs.name, format!("finished: {why}"));
                self.out.completed = true;
                Decided::Ended
            }
            Ok(Applied::Continue) if cursor.index() == at && !cursor.done(plan) => {
                Decided::Continue
            }
            Ok(Applied::Continue) => Decided::Moved,
        }
    }

    /// Back to the stage that grasps `object`: the hand opens, and what the solver believed
    /// it held is forgotten (the next boundary perceives it where it really is).
    fn recover(&mut self, robot: &mut dyn Robot, stage: &str, to: &str, object: Option<&str>) {
        let time = robot.state().time_s;
        if let Err(e) = robot.open_gripper() {
            self.event(time, stage, format!("opening the gripper failed: {e}"));
        }
        if let Some(object) = object {
            self.state.ever_grasped.retain(|o| o != object);
        }
        self.state.held = None;
        self.state.released = None;
        self.event(time, stage, format!("recovering: back to stage '{to}'"));
    }

    /// The newest frame with the arm's own body cut out of its depth at the joints and the
    /// gripper opening measured now (`trex_render::arm::self_filter`): the camera sees the
    /// arm, and neither a tool nor
    /// the collision world may take it for an object. The loop's world is the robot's base
    /// frame (see [`ClosedLoop::run`]).
    fn observe(
        &self,
        robot: &dyn Robot,
        camera: &mut dyn Camera,
    ) -> Result<(Frame, RobotMask), trex_cell::CameraError> {
        let (mut frame, _) = camera.observe()?;
        let state = robot.state();
        let mask = if state.q.len() == self.lp.robot.dof() {
            trex_render::arm::self_filter(
                &mut frame,
                self.lp.robot,
                &Isometry3::identity(),
                &state.q,
                state.gripper_opening_m,
            )
        } else {
            RobotMask {
                mask: Vec::new(),
                removed: 0,
            }
        };
        Ok((frame, mask))
    }

    /// The fresh frame and re-extraction at the start of `stage`; the representations merged
    /// into the state. Not extracted again: an object the plan says not to track, once known,
    /// and the object in the hand (it travels with the hand; the ticks watch it for slips).
    /// An object known from before that this frame does not show (the arm hides it) keeps
    /// where it was last seen, saying so, and so does one the arm hides part of (see
    /// [`Run::keep_where_hidden`]); one never seen fails the stage.
    fn boundary(
        &mut self,
        stage: &Stage,
        robot: &dyn Robot,
        camera: &mut dyn Camera,
    ) -> Option<Frame> {
        let (frame, mask) = match self.observe(robot, camera) {
            Ok(seen) => seen,
            Err(e) => {
                self.fail(
                    Phase::Extraction,
                    format!("stage '{}': no frame: {e}", stage.name),
                );
                return None;
            }
        };
        let known = |state: &RobotState, object: &str| state.reps.get(object).is_some();
        let held = self.state.held.as_ref().map(|h| h.object.clone());
        let wanted: Vec<&trex_plan::ToolChoice> = stage
            .tools
            .iter()
            .filter(|t| {
                !known(&self.state, &t.object) || (t.track && held.as_ref() != Some(&t.object))
            })
            .collect();
        let started = Instant::now();
        let (results, unseen) = self.look(wanted.iter().copied(), &frame);
        for (object, why) in unseen {
            if known(&self.state, &object) {
                let time = self.state.time;
                self.event(
                    time,
                    &stage.name,
                    format!("{object} not seen at the stage's start (hidden?): as last seen"),
                );
            } else {
                self.out.extraction_s += started.elapsed().as_secs_f64();
                self.fail(Phase::Extraction, format!("stage '{}': {why}", stage.name));
                return None;
            }
        }
        self.out.extraction_s += started.elapsed().as_secs_f64();
        let now = robot.state();
        let seen = Looked {
            frame: &frame,
            mask: &mask,
            robot: &now,
        };
        if let Err(e) = self.absorb(stage, results, now.time_s, Some(seen)) {
            self.fail(
                Phase::Extraction,
                format!("the representations cannot be read: {e}"),
            );
            return None;
        }
        Some(frame)
    }

    /// Before the first stage, every object the plan names (outside a repeat's `{item}`) is
    /// looked at in the first frame, before the arm has gone near anything: an object that a
    /// later stage reads first may by then be under the hand (a drawer's handle the hand
    /// already holds when the pull starts). An object this frame does not show is left for
    /// its own stage to find; the stages re-extract what they track as before.
    fn first_look(&mut self, robot: &dyn Robot, camera: &mut dyn Camera) {
        let plan = self.plan;
        let mut choices: Vec<trex_plan::ToolChoice> = Vec::new();
        for t in plan.stages.iter().flat_map(|s| &s.tools) {
            if !t.object.contains(trex_policy::ITEM)
                && !choices.iter().any(|c| c.object == t.object)
            {
                choices.push(t.clone());
            }
        }
        let Some(first) = plan.stages.first() else {
            return;
        };
        // No frame: the first stage's boundary says so.
        let Ok((frame, _)) = self.observe(robot, camera) else {
            return;
        };
        let started = Instant::now();
        let (results, unseen) = self.look(choices.iter(), &frame);
        let time = self.state.time;
        for (object, why) in unseen {
            self.event(
                time,
                &first.name,
                format!("{object} not seen in the first frame ({why}): its stage will look"),
            );
        }
        self.out.extraction_s += started.elapsed().as_secs_f64();
        let now = robot.state().time_s;
        // Results the tools returned always read (the boundary checks the same way); one
        // that does not is the boundary's to report, when its stage extracts it again.
        let _ = self.absorb(first, results, now, None);
    }

    /// Extracts `choices` on `frame`, one call per tool for all its objects; the results, and
    /// each object not given with why. An object a call reports missing is unseen and the
    /// call's others stand (a partial result). A call that failed as a whole for some other
    /// reason (garbage from one object, an internal error) is made again for each of its
    /// objects alone, so that one object's failure does not cost the others.
    fn look<'c>(
        &mut self,
        choices: impl Iterator<Item = &'c trex_plan::ToolChoice> + Clone,
        frame: &Frame,
    ) -> (Vec<Value>, Vec<(String, String)>) {
        let made = self.out.extractions.len();
        let (mut results, _) = perceive(
            self.lp.registry,
            choices.clone(),
            &self.plan.instruction,
            frame,
            &mut self.out.extractions,
        );
        let mut unseen = Vec::new();
        let calls: Vec<ExtractionRecord> = self.out.extractions[made..].to_vec();
        for record in calls {
            let failed_whole = record.error.is_some() && record.objects.len() > 1;
            if !failed_whole {
                unseen.extend(
                    record
                        .unseen()
                        .into_iter()
                        .map(|(o, why)| (o.to_string(), why)),
                );
                continue;
            }
            let fine = if record.granularity == "fine" {
                trex_plan::Granularity::Fine
            } else {
                trex_plan::Granularity::Coarse
            };
            for choice in choices.clone().filter(|c| {
                c.tool == record.tool && c.granularity == fine && record.objects.contains(&c.object)
            }) {
                let at = self.out.extractions.len();
                let (alone, _) = perceive(
                    self.lp.registry,
                    std::iter::once(choice),
                    &self.plan.instruction,
                    frame,
                    &mut self.out.extractions,
                );
                results.extend(alone);
                for r in &self.out.extractions[at..] {
                    unseen.extend(r.unseen().into_iter().map(|(o, why)| (o.to_string(), why)));
                }
            }
        }
        (results, unseen)
    }

    /// Merges extraction `results` made at `now` into the state and the run's record; `seen`
    /// is the frame they came from when the arm may be in it.
    fn absorb(
        &mut self,
        stage: &Stage,
        results: Vec<Value>,
        now: f64,
        seen: Option<Looked>,
    ) -> Result<(), String> {
        let fresh = Reps::from_json(&Value::Array(results.clone())).map_err(|e| e.to_string())?;
        for result in &results {
            if let (Some(tool), Some(objects)) =
                (result["tool"].as_str(), result["objects"].as_object())
            {
                for object in objects.keys() {
                    self.made_by.insert(object.clone(), tool.to_string());
                }
            }
        }
        for result in &results {
            self.watcher.result(now, result);
        }
        self.out
            .representation_times
            .extend(std::iter::repeat_n(now, results.len()));
        self.out.representations.extend(results);
        let ee = self.lp.robot.fk(&self.state.q);
        reanchor_held(&mut self.state, &ee);
        let mut fresh = fresh;
        let moved = self.keep_where_put(stage, &mut fresh);
        if let Some(seen) = seen {
            self.keep_where_hidden(stage, seen, &moved, &mut fresh);
        }
        self.state.reps.0.extend(fresh.0);
        Ok(())
    }

    /// An object the arm now partly hides (the hand in front of the handle it is about to
    /// grasp) is only partly seen: the tool's answer is the centre of the part that shows,
    /// off by up to half the object. When nothing says it moved — its last-seen centre is
    /// hidden, or a surface is still there at the depth it was — it keeps where it was last
    /// seen. It is where it is seen when the arm is not near it (its view is whole), when the
    /// part that shows is further than [`PARTLY_HIDDEN_RADIUS_M`] off (no partial view is off
    /// by more: it moved), when the last-seen centre now shows something deeper (it is gone
    /// from there), when the robot's body stands where it was (the hand pushed it), or when
    /// `moved` names it (it is not where the hand put it). The stage's ticks track it as
    /// before, on crops, and re-solve only for a move beyond the tracking tolerance outside
    /// the final approach.
    fn keep_where_hidden(
        &mut self,
        stage: &Stage,
        seen: Looked,
        moved: &[String],
        fresh: &mut Reps,
    ) {
        let body = trex_render::arm::parts(
            self.lp.robot,
            &Isometry3::identity(),
            &seen.robot.q,
            trex_render::arm::Shapes::All {
                gripper_opening_m: seen.robot.gripper_opening_m,
            },
            0.0,
            trex_render::arm::LINK_COLOR,
        );
        let occupied = |p: &Point3<f64>| body.iter().any(|d| d.shape.contains_point(&d.pose, p));
        let kept: Vec<(String, f64)> = fresh
            .0
            .iter()
            .filter_map(|(object, rep)| {
                if moved.contains(object) {
                    return None;
                }
                let last = self.state.reps.get(object).and_then(centroid)?;
                let off = (centroid(rep)? - last).norm();
                let still_there = hidden(seen.frame, seen.mask, &last)
                    || surface_at(seen.frame, &last).is_some_and(|z| z.abs() <= HIDDEN_MARGIN_M);
                let partly_hidden = off > 0.0
                    && off <= PARTLY_HIDDEN_RADIUS_M
                    && near_the_arm(seen.frame, seen.mask, &last, PARTLY_HIDDEN_RADIUS_M)
                    && still_there
                    && !occupied(&last);
                partly_hidden.then(|| (object.clone(), off))
            })
            .collect();
        for (object, off) in kept {
            fresh.0.remove(&object);
            let time = self.state.time;
            self.event(
                time,
                &stage.name,
                format!(
                    "{object} partly hidden by the arm (the part that shows is centred {:.0} mm \
                     away): as last seen",
                    off * 1e3
                ),
            );
        }
    }

    /// How far `seen` is from where the hand put `object`, if the hand put it down (and both
    /// have a centre).
    fn off_where_put(&self, object: &str, seen: &Rep) -> Option<f64> {
        if !self.placed.contains(object) {
            return None;
        }
        let put = self.state.reps.get(object).and_then(centroid)?;
        Some((centroid(seen)? - put).norm())
    }

    /// Whether `object` is one the hand put down and `seen` is within the slip tolerance of
    /// where it was put.
    fn where_put(&self, object: &str, seen: &Rep) -> bool {
        self.off_where_put(object, seen)
            .is_some_and(|off| off <= self.lp.options.slip_tolerance_m)
    }

    /// An object the hand put down is where the hand put it — the hand knew its pose; a view
    /// of it in a box, half hidden, fits worse — unless perception sees it more than the slip
    /// tolerance away (it fell, or something moved it): then it is where it is seen.
    /// Returns the objects it found moved (taken as seen).
    fn keep_where_put(&mut self, stage: &Stage, fresh: &mut Reps) -> Vec<String> {
        let mut moved = Vec::new();
        let offs: Vec<(String, f64)> = fresh
            .0
            .iter()
            .filter_map(|(o, rep)| Some((o.clone(), self.off_where_put(o, rep)?)))
            .collect();
        for (object, off) in offs {
            if off <= self.lp.options.slip_tolerance_m {
                fresh.0.remove(&object);
            } else {
                self.placed.remove(&object);
                let time = self.state.time;
                self.event(
                    time,
                    &stage.name,
                    format!(
                        "{object} is {:.0} mm from where it was put: as seen",
                        off * 1e3
                    ),
                );
                moved.push(object);
            }
        }
        moved
    }

    /// Solves `stage` from the state (synced to the robot), the collision world from `frame`.
    fn solve(&mut self, stage: &Stage, frame: &Frame) -> Option<StageTrajectory> {
        let world = self.world_seen(frame);
        let mut views = ViewCache::new();
        let started = Instant::now();
        let solved = self
            .lp
            .solver
            .solve(stage, &world, &mut views, &mut self.state);
        let took = started.elapsed().as_secs_f64();
        self.ticks.solve.push(took);
        self.out.solve_s += took;
        self.record(&solved);
        if !solved.status.is_solved() {
            let reason = format!(
                "stage '{}' is {:?}: {}",
                solved.name,
                solved.status,
                solved.report.reason.as_deref().unwrap_or("no reason given")
            );
            self.executed.push(solved);
            self.fail(Phase::Solver, reason);
            return None;
        }
        Some(solved)
    }

    /// Every how many ticks `tool` tracks: 1 for a tool that takes under half a camera period
    /// (by the registry's measured time), more for a slower one.
    fn every(&self, tool: &str) -> usize {
        let period = self.lp.options.camera_period_s;
        let took = self
            .lp
            .registry
            .get(tool)
            .ok()
            .and_then(|t| self.lp.registry.avg_exec_time_s(t))
            .unwrap_or(0.0);
        if took.is_finite() && took > 0.5 * period {
            ((took / period).ceil() as usize).clamp(1, 30)
        } else {
            1
        }
    }

    /// The collision world in `frame` with a self filter: without the robot's own body as
    /// it stands (a real camera sees the arm; what the hand touches now it can only move away
    /// from) and without what the hand holds (the held object is in the depth now, where the
    /// hand has it, and is not an obstacle to itself).
    fn world_seen(&self, frame: &Frame) -> trex_solver::CollisionWorld {
        let ee = self.lp.robot.fk(&self.state.q);
        let mut frames = Vec::new();
        let mut centres = Vec::new();
        self.lp.body.world_spheres(
            self.lp.robot,
            &Isometry3::identity(),
            &self.state.q,
            &mut frames,
            &mut centres,
        );
        let mut filtered: Vec<(Point3<f64>, f64)> = self
            .lp
            .body
            .spheres
            .iter()
            .zip(&centres)
            .map(|(s, c)| (*c, s.ball.radius + ROBOT_FILTER_PAD_M))
            .collect();
        if let Some(held) = &self.state.held {
            filtered.extend(
                held_anchor(&self.state, held, &ee).map(|at| (at, self.lp.options.held_filter_m)),
            );
            let radius = self.lp.options.held_extent_filter_m;
            filtered.extend(
                held_extent(&self.state, held, &ee)
                    .into_iter()
                    .map(|at| (at, radius)),
            );
        }
        collision_world_without(Some(frame), &self.lp.setup, &filtered)
    }

    fn record(&mut self, solved: &StageTrajectory) {
        self.out.stages.push(StageRecord {
            name: solved.name.clone(),
            status: format!("{:?}", solved.status).to_lowercase(),
            reason: solved.report.reason.clone(),
        });
    }

    /// Streams `solved` and watches while it runs; re-solves when a target moves. `before` is
    /// the state the stage was solved from (the solver advanced `self.state` past it).
    #[allow(clippy::too_many_arguments)]
    fn follow(
        &mut self,
        index: usize,
        stage: &Stage,
        mut solved: StageTrajectory,
        before: RobotState,
        robot: &mut dyn Robot,
        camera: &mut dyn Camera,
    ) -> Result<(), StageEnd> {
        // What the stage's targets were solved for.
        let mut solved_for = Self::anchors(stage, &before);
        let mut seen = Seen::default();
        for (object, at) in &solved_for {
            seen.anchor.insert(object.clone(), *at);
        }
        let mut next_tick = robot.state().time_s + self.lp.options.camera_period_s;
        // Whether the last step was a tick's.
        let mut just_ticked = false;
        let mut k = 1;
        while k < solved.waypoints.len() {
            let (from, to) = (solved.waypoints[k - 1].clone(), solved.waypoints[k].clone());
            let gripper = to.gripper;
            let mut notices = Vec::new();
            let mut ticked: Option<Result<Option<StageTrajectory>, StageEnd>> = None;
            let camera_period = self.lp.options.camera_period_s;
            let arrived = trex_cell::move_to(robot, &from, &to, &mut notices, &mut |robot| {
                let now = robot.state().time_s;
                // A real arm's clock runs on while the host looks (the simulator's waits):
                // when the step after a tick finds the next look already due — the tick took
                // longer than a camera period, or came late after time lost between segments
                // (a gripper) — the next look is a period from now, not one at every servo
                // step until the clock is caught up.
                if std::mem::take(&mut just_ticked) && now > next_tick {
                    next_tick = now + camera_period;
                }
                if now + 1e-9 < next_tick {
                    return false;
                }
                next_tick += camera_period;
                just_ticked = true;
                match self.tick(stage, &before, &mut solved_for, &mut seen, robot, camera) {
                    Ok(None) => false,
                    other => {
                        ticked = Some(other);
                        true
                    }
                }
            });
            self.notices(&stage.name, notices);
            arrived.map_err(|e| StageEnd::Robot(e.to_string()))?;
            match ticked {
                Some(Err(end)) => return Err(end),
                Some(Ok(Some(again))) => {
                    // Re-solved: the new trajectory starts where the arm is.
                    solved = again;
                    k = 1;
                    continue;
                }
                Some(Ok(None)) | None => {}
            }
            self.gripper(stage, gripper, robot)?;
            k += 1;
        }
        if let Some(object) = &stage.grasp {
            self.grasped_at.insert(object.clone(), index);
            self.placed.remove(object);
        }
        if stage.release
            && let Some(held) = &before.held
        {
            self.placed.insert(held.object.clone());
        }
        self.executed.push(solved);
        Ok(())
    }

    /// Carries out a waypoint's gripper command, verifying a grasp.
    fn gripper(
        &mut self,
        stage: &Stage,
        command: GripperCommand,
        robot: &mut dyn Robot,
    ) -> Result<(), StageEnd> {
        let time = robot.state().time_s;
        match command {
            GripperCommand::Close => {
                let grip = robot
                    .close_gripper()
                    .map_err(|e| StageEnd::Robot(e.to_string()))?;
                let expected = stage.grasp.clone().unwrap_or_default();
                let verified = match &grip {
                    Grip::Holding { object, .. } => object
                        .as_deref()
                        .is_none_or(|o| expected.is_empty() || o == expected),
                    _ => false,
                };
                self.event(time, &stage.name, grip.to_string());
                if !verified {
                    return Err(StageEnd::GraspMissed {
                        object: expected,
                        grip,
                    });
                }
            }
            GripperCommand::Open => {
                if let Some(object) = robot
                    .open_gripper()
                    .map_err(|e| StageEnd::Robot(e.to_string()))?
                {
                    self.event(time, &stage.name, format!("released {object}"));
                }
            }
            GripperCommand::Hold => {}
        }
        Ok(())
    }

    /// One camera period: observe, track, check the grip, and re-solve if a target moved
    /// (the new trajectory starts where the arm is).
    #[allow(clippy::too_many_arguments)]
    fn tick(
        &mut self,
        stage: &Stage,
        before: &RobotState,
        solved_for: &mut BTreeMap<String, Point3<f64>>,
        seen: &mut Seen,
        robot: &mut dyn Robot,
        camera: &mut dyn Camera,
    ) -> Result<Option<StageTrajectory>, StageEnd> {
        let started = Instant::now();
        let (frame, arm) = self
            .observe(robot, camera)
            .map_err(|e| StageEnd::Perception(format!("no frame: {e}")))?;
        self.ticks.observe.push(started.elapsed().as_secs_f64());
        let now = robot.state();
        let ee = self.lp.robot.fk(&now.q);
        // The object the hand carries in this stage, and where it should be now.
        let carried = before
            .held
            .as_ref()
            .and_then(|h| Some((h.object.clone(), held_anchor(before, h, &ee)?)));
        // In the final approach the hand hides what it goes for.
        let approaching = self.state.last.as_ref().is_some_and(|goal| {
            (isometry(&goal.pose).translation.vector - ee.translation.vector).norm()
                < self.lp.options.approach_zone_m
        });
        let extracting = Instant::now();
        let mut fresh: BTreeMap<String, Rep> = BTreeMap::new();
        seen.tick += 1;
        for choice in stage.tools.iter().filter(|c| c.track) {
            let object = choice.object.as_str();
            // A tool slower than the camera tracks every few ticks, as often as its measured
            // time allows (a pose fit of 0.3 s would otherwise hold every tick up).
            if !seen.tick.is_multiple_of(self.every(&choice.tool)) {
                continue;
            }
            // A held object is looked for where the hand has taken it.
            let near = match &carried {
                Some((held, at)) if held == object => Some(*at),
                _ => seen.anchor.get(object).copied(),
            };
            let Some(near) = near else { continue };
            let result = self.lp.registry.extract_near(
                &choice.tool,
                &frame,
                object,
                &self.plan.instruction,
                &near,
                self.lp.options.track_radius_m,
            );
            match result {
                Ok((found, _searched @ (Searched::Crop | Searched::Frame))) => {
                    self.out.extraction_s += found.elapsed_s;
                    let json = found.world.to_json(&found.tool, found.elapsed_s);
                    if let Ok(reps) = Reps::from_json(&json)
                        && let Some(rep) = reps.get(object)
                    {
                        seen.missing_since.remove(object);
                        if self.where_put(object, rep) {
                            // Seen about where the hand put it: the hand's pose stands.
                            continue;
                        }
                        if let Some(at) = centroid(rep) {
                            seen.anchor.insert(object.to_string(), at);
                        }
                        fresh.insert(object.to_string(), rep.clone());
                    }
                }
                Err(e) => {
                    // Not lost: a target the hand is about to reach, what the gripper reports
                    // it holds, or anything with something nearer the camera where it was
                    // last seen — the hand, or what it carries, hides them.
                    let hidden_by_hand = approaching
                        || now.held.as_deref() == Some(object)
                        || hidden(&frame, &arm, &near);
                    let entry = seen
                        .missing_since
                        .entry(object.to_string())
                        .or_insert((0, now.time_s));
                    if !hidden_by_hand {
                        entry.0 += 1;
                    }
                    if entry.0 >= self.lp.options.lost_ticks {
                        robot.stop();
                        return Err(StageEnd::Lost {
                            object: object.to_string(),
                            since_s: entry.1,
                        });
                    }
                    if !matches!(e, crate::RegistryError::Plugin { ref error, .. } if error.kind == trex_plugin_api::ErrorKind::NotFound)
                    {
                        return Err(StageEnd::Perception(format!("tracking {object}: {e}")));
                    }
                }
            }
        }
        self.ticks.extract.push(extracting.elapsed().as_secs_f64());
        // The grip, from perception: a held object far from where the hand holds it, several
        // ticks in a row, slipped — unless the gripper itself reports holding it (its own
        // sensing beats a view the fingers half hide).
        if let Some((held, expected)) = &carried {
            let gripper_says = now.held.as_deref();
            let seen_at = fresh.get(held).and_then(centroid);
            let offset_m = seen_at.map_or(0.0, |at| (at - expected).norm());
            if offset_m > self.lp.options.slip_tolerance_m && gripper_says != Some(held.as_str()) {
                seen.away += 1;
            } else {
                seen.away = 0;
            }
            if seen.away >= self.lp.options.slip_ticks {
                self.ticks.tick.push(started.elapsed().as_secs_f64());
                return Err(StageEnd::Slipped {
                    object: held.clone(),
                    offset_m,
                });
            }
        }
        // A target that moved: re-solve from here. Not in a stage that pushes with the bare
        // hand: there the target is meant to move, and the next boundary sees where it went.
        // Not in the final approach either: the hand (and what it holds) hides the target and
        // its perceived centre wanders, and the last few centimetres are a straight line.
        let pushes = stage.grasp.is_none() && before.held.is_none();
        let moved: Vec<(String, f64)> = solved_for
            .iter()
            .filter_map(|(object, at)| {
                let now_at = seen.anchor.get(object)?;
                let d = (now_at - at).norm();
                let watch = !pushes && !approaching && fresh.contains_key(object);
                (watch && d > self.lp.options.track_tolerance_m).then(|| (object.clone(), d))
            })
            .collect();
        let mut again = None;
        if !moved.is_empty() && seen.resolves >= self.lp.options.max_resolves {
            if seen.resolves == self.lp.options.max_resolves {
                self.event(
                    now.time_s,
                    &stage.name,
                    format!(
                        "{} re-solves in this stage: going on with the last solution",
                        seen.resolves
                    ),
                );
                seen.resolves += 1;
            }
        } else if !moved.is_empty() {
            seen.resolves += 1;
            let what: Vec<String> = moved
                .iter()
                .map(|(o, d)| format!("{o} moved {:.0} mm", d * 1e3))
                .collect();
            self.event(
                now.time_s,
                &stage.name,
                format!("re-solving: {}", what.join(", ")),
            );
            let mut from = before.clone();
            reanchor_held(&mut from, &ee);
            from.reps.0.extend(fresh.clone());
            // Warm: from the subgoal the stage was solved for (its last waypoint).
            from.warm = self.state.last.as_ref().map(|w| isometry(&w.pose));
            let resolving = Instant::now();
            let from_reps = from.clone();
            let mut state = from;
            sync(&mut state, self.lp.robot, robot);
            let world = self.world_seen(&frame);
            let mut views = ViewCache::new();
            let solved = self.lp.solver.solve(stage, &world, &mut views, &mut state);
            let took = resolving.elapsed().as_secs_f64();
            self.ticks.resolve.push(took);
            self.ticks.solve.push(took);
            self.out.solve_s += took;
            self.out.stats.resolves += 1;
            if solved.status.is_solved() {
                self.record(&solved);
                self.state = state;
                *solved_for = Self::anchors(stage, &from_reps);
                again = Some(solved);
            } else {
                // Go on with the last solution; re-solve again only if the target moves on.
                for (object, _) in &moved {
                    if let Some(at) = seen.anchor.get(object) {
                        solved_for.insert(object.clone(), *at);
                    }
                }
                let reason = solved.report.reason.clone().unwrap_or_default();
                self.event(
                    now.time_s,
                    &stage.name,
                    format!("re-solve failed ({reason}); going on with the last solution"),
                );
            }
        }
        self.ticks.tick.push(started.elapsed().as_secs_f64());
        Ok(again)
    }

    /// Where each object the stage's constraints name is, as `state` (the stage's starting
    /// state) knows it; the object the stage starts holding is not a target.
    fn anchors(stage: &Stage, state: &RobotState) -> BTreeMap<String, Point3<f64>> {
        stage
            .constraints
            .iter()
            .flat_map(|c| c.objects.iter())
            .filter(|o| state.held.as_ref().is_none_or(|h| &h.object != *o))
            .filter_map(|o| Some((o.clone(), centroid(state.reps.get(o)?)?)))
            .collect()
    }
}

/// The padding round the solver's collision spheres within which depth points are the arm,
/// not obstacles: depth noise, and the arm's pose a period old.
///
/// Not a twin of the frame's self filter (`trex_render::arm::self_filter`, the URDF's shapes
/// grown 1 cm): that one removes what the camera sees of the arm, by the arm's geometry; this
/// one keeps the solver's own body model (spheres that reach past the URDF's shapes) from
/// starting in collision with the points just beside the arm that the first filter left.
const ROBOT_FILTER_PAD_M: f64 = 0.01;

/// Nearer than this in front of where an object was, something hides it (a D435's depth
/// noise at arm's length is 2–5 mm).
const HIDDEN_MARGIN_M: f64 = 0.02;

/// Whether `frame` sees something in front of the world point `at`: most of the 5×5 pixels
/// it projects to saw the robot (`arm`, the self filter's mask: the arm or the hand is in
/// front of it), or their median depth is nearer than `at` by [`HIDDEN_MARGIN_M`] (no
/// reading there counts as not hidden).
fn hidden(frame: &Frame, arm: &RobotMask, at: &Point3<f64>) -> bool {
    // Behind the camera (nothing can be in front of it), or far outside the image.
    let Some((u, v, _)) = pixel_of(frame, at) else {
        return false;
    };
    let robot_pixels = (-2..=2)
        .flat_map(|dv| (-2..=2).map(move |du| (u + du, v + dv)))
        .filter(|&(x, y)| arm.at(x, y, frame.width))
        .count();
    robot_pixels > 12 || surface_at(frame, at).is_some_and(|dz| dz < -HIDDEN_MARGIN_M)
}

/// How much nearer (negative) or deeper the surface the camera sees at world point `at` is
/// than `at`, metres: the median of the 5×5 depth readings about its pixel (`None` without a
/// reading there, or behind the camera).
fn surface_at(frame: &Frame, at: &Point3<f64>) -> Option<f64> {
    let (u, v, z) = pixel_of(frame, at)?;
    let (w, h) = (i64::from(frame.width), i64::from(frame.height));
    let mut depths: Vec<f32> = (-2..=2)
        .flat_map(|dv| (-2..=2).map(move |du| (u + du, v + dv)))
        .filter(|&(x, y)| (0..w).contains(&x) && (0..h).contains(&y))
        .filter_map(|(x, y)| frame.depth.get((y * w + x) as usize).copied())
        .filter(|d| *d > 0.0)
        .collect();
    if depths.is_empty() {
        return None;
    }
    depths.sort_by(f32::total_cmp);
    Some(f64::from(depths[depths.len() / 2]) - z)
}

/// Within this of an object's last-seen centre, the arm in the image may hide part of it
/// (half the longest bundled handle, and a little).
const PARTLY_HIDDEN_RADIUS_M: f64 = 0.06;

/// Whether the self filter took any pixel within `radius_m` (at its depth) of world point
/// `at` for the robot: the arm is near enough in the image to hide part of what is there.
fn near_the_arm(frame: &Frame, arm: &RobotMask, at: &Point3<f64>, radius_m: f64) -> bool {
    let Some((u, v, z)) = pixel_of(frame, at) else {
        return false;
    };
    let r = (frame.intrinsics.fx * radius_m / z).ceil();
    if !r.is_finite() {
        return false;
    }
    // Only the part of the disc inside the image: a near object's disc may cover all of it.
    let r = r.min(f64::from(frame.width.max(frame.height))) as i64;
    let (w, h) = (i64::from(frame.width), i64::from(frame.height));
    let rows = (v - r).max(0)..=(v + r).min(h - 1);
    let columns = move || (u - r).max(0)..=(u + r).min(w - 1);
    rows.flat_map(|y| columns().map(move |x| (x, y)))
        .filter(|(x, y)| (x - u) * (x - u) + (y - v) * (y - v) <= r * r)
        .any(|(x, y)| arm.at(x, y, frame.width))
}

/// The pixel world point `at` projects to, rounded, and its camera depth, if it is in front
/// of the camera and within an image's width of the image (further out nothing near it is in
/// the image, and pixel arithmetic stays far from overflow whatever a tool answered).
fn pixel_of(frame: &Frame, at: &Point3<f64>) -> Option<(i64, i64, f64)> {
    let (u, v, z) = frame.project(at)?;
    let margin = f64::from(frame.width.max(frame.height));
    let inside = |x: f64, size: u32| x > -margin && x < f64::from(size) + margin;
    (inside(u, frame.width) && inside(v, frame.height))
        .then(|| (u.round() as i64, v.round() as i64, z))
}

/// A boundary's frame, what of it the self filter took for the robot, and the robot's state
/// when it was taken.
#[derive(Clone, Copy)]
struct Looked<'a> {
    frame: &'a Frame,
    mask: &'a RobotMask,
    robot: &'a trex_cell::RobotState,
}

/// The state's joints and clock from the robot, and a waypoint there as the safety check's
/// continuity reference.
fn sync(state: &mut RobotState, model: &RobotModel, robot: &dyn Robot) {
    let now = robot.state();
    let gripper = state
        .last
        .as_ref()
        .map_or(GripperCommand::Hold, |w| w.gripper);
    state.last = Some(Waypoint {
        pose: trex_solver::pose::to_rows(&model.fk(&now.q)),
        gripper,
        joints: now.q.clone(),
        // The solver starts each stage's motion from rest.
        velocity: Vec::new(),
        acceleration: Vec::new(),
        time: now.time_s,
    });
    state.q = now.q;
    state.time = now.time_s;
}

/// The held object's representation moved to where the hand at `ee` has taken it, and its
/// grasp re-anchored there: the same belief, stated at the hand's pose now, so that a new
/// frame's cloud is excluded where the object is.
fn reanchor_held(state: &mut RobotState, ee: &Isometry3<f64>) {
    if let Some(held) = state.held.as_mut() {
        let delta = held.delta(ee);
        state.reps.move_with(&held.object, &delta);
        held.ee_at_grasp = *ee;
    }
}

/// Where a held object should be with the hand at `ee`: its representation as seen at the
/// grasp, carried rigidly by the hand.
fn held_anchor(
    state: &RobotState,
    held: &trex_solver::Held,
    ee: &Isometry3<f64>,
) -> Option<Point3<f64>> {
    let rep = state.reps.get(&held.object)?;
    centroid(rep).map(|p| held.delta(ee) * p)
}

/// Where the held object's representation is now, as points no further apart than a few
/// centimetres: its points, and every vector sampled from start to end.
fn held_extent(
    state: &RobotState,
    held: &trex_solver::Held,
    ee: &Isometry3<f64>,
) -> Vec<Point3<f64>> {
    const SPACING_M: f64 = 0.03;
    let Some(rep) = state.reps.get(&held.object) else {
        return Vec::new();
    };
    let delta = held.delta(ee);
    anchor_samples(rep, SPACING_M)
        .into_iter()
        .map(|p| delta * p)
        .collect()
}

/// The first stage that grasps `object`.
fn stage_grasping(stages: &[Stage], object: &str) -> Option<usize> {
    stages
        .iter()
        .position(|s| s.grasp.as_deref() == Some(object))
}

/// The mean of a representation's anchor points.
fn centroid(rep: &Rep) -> Option<Point3<f64>> {
    let points = anchor_points(rep);
    if points.is_empty() {
        return None;
    }
    let sum = points
        .iter()
        .fold(nalgebra::Vector3::zeros(), |s, p| s + p.coords);
    Some(Point3::from(sum / points.len() as f64))
}

fn isometry(rows: &[[f64; 4]; 4]) -> Isometry3<f64> {
    let m = nalgebra::Matrix4::from_fn(|r, c| rows[r][c]);
    let rotation = nalgebra::Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Isometry3::from_parts(
        nalgebra::Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

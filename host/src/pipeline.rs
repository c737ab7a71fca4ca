//! The whole job, from a frame to an executed plan: perceive (run each stage's chosen tools
//! on the frame, at the chosen granularity) → solve (the shared solver, the frame's depth as
//! obstacles) → execute (in the simulator) → check (the task's success checks). `demo`,
//! `run` and `bench` are this module with different inputs.
//!
//! A failure of the task is a result, not an error: the report says which phase failed
//! (extraction, solver, execution) and why. Errors are for bad input (an unreadable plan,
//! a scene that names a missing file).

use crate::closed_loop::{ClosedLoop, LoopOptions, LoopStats, LoopWatcher};
use crate::planner::Planner;
#[cfg(feature = "rerun")]
use crate::recording::Live;
use crate::registry::{Granularity, Registry};
use crate::solve::{SolveSetup, collision_world};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use trex_constraints::Reps;
use trex_frame::Frame;
use trex_geometry::{SeededRng, XorShift64};
use trex_plan::Plan;
use trex_robot::{Isometry3, Robot};
use trex_sim::cell::{GripperPenetration, SimCell};
use trex_sim::disturb::{Disturbance, What, When};
use trex_sim::render::render;
use trex_sim::{Scene, Verdict, World};
use trex_solver::{SolverOptions, solve_plan};
use trex_trajectory::PlanTrajectory;

/// Why a run could not be made at all (a failed task is a [`Report`], not an error).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The scene's `robot.start` does not fit its robot.
    #[error("{file}: robot.start has {got} joint values, the robot has {want}")]
    RobotStart {
        /// The scene file.
        file: PathBuf,
        /// Values given.
        got: usize,
        /// The robot's joints.
        want: usize,
    },
    /// The plan does not fit the registry or the frame.
    #[error(transparent)]
    Plan(#[from] crate::planner::PlanningError),
    /// The scene's `robot.urdf` cannot be used.
    #[error("{file}: robot.urdf: {source}")]
    Urdf {
        /// The scene file.
        file: PathBuf,
        /// Why the URDF is unusable.
        source: trex_robot::RobotError,
    },
    /// The solver refused its set-up (a robot description it cannot use).
    #[error("the solver: {0}")]
    Solver(trex_solver::SolveError),
    /// A product could not be written (a runtime failure, not the input's fault).
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// The underlying failure.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The run's animation could not be made (a runtime failure).
    #[error("the animation: {0}")]
    Film(#[source] crate::film::FilmError),
    /// `--rerun` or `--rerun-connect` asked of a host built without the `rerun` feature (bad
    /// usage).
    #[error(
        "--rerun, --rerun-connect: this trex-host was built without the `rerun` feature: build \
         it with `cargo build --release -p trex-cli --features rerun`"
    )]
    RecordingNotBuilt,
    /// `--rerun-connect` with a URL that is not a Rerun gRPC proxy (bad usage).
    #[error(
        "--rerun-connect {url:?}: {reason}; a viewer's address looks like \
         rerun+http://127.0.0.1:9876/proxy"
    )]
    RecordingUrl {
        /// The URL given.
        url: String,
        /// Why it is refused.
        reason: String,
    },
    /// The Rerun recording could not be written (a runtime failure).
    #[cfg(feature = "rerun")]
    #[error("the Rerun recording: {0}")]
    Recording(#[source] crate::recording::RecordingError),
}

impl PipelineError {
    /// True when the scene was at fault; false for a failure to write the products.
    pub fn is_bad_input(&self) -> bool {
        match self {
            PipelineError::Write { .. } | PipelineError::Film(_) => false,
            #[cfg(feature = "rerun")]
            PipelineError::Recording(_) => false,
            PipelineError::Plan(e) => e.is_bad_input(),
            _ => true,
        }
    }
}

/// Where a task failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Getting the plan and checking it against the registry.
    Planning,
    /// The tool calls of the perception phase.
    Extraction,
    /// Solving the stages' constraints into a trajectory.
    Solver,
    /// Running the trajectory in the simulator, and the task's checks.
    Execution,
}

/// Why a task failed (`report.json`'s `failure`).
#[derive(Debug, Clone, Serialize)]
pub struct Failure {
    /// The phase that failed.
    pub phase: Phase,
    /// What went wrong, in words.
    pub reason: String,
}

/// One tool call of the perception phase.
#[derive(Debug, Clone, Serialize)]
pub struct ExtractionRecord {
    /// The tool's registry name.
    pub tool: String,
    /// The objects the tool was asked for.
    pub objects: Vec<String>,
    /// `"coarse"` (the full frame) or `"fine"` (a crop from a sub-image tool).
    pub granularity: &'static str,
    /// Seconds the call took (as the registry measured it when the call succeeded).
    pub elapsed_s: f64,
    /// The tool's error, when the call failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The objects the call answered without, and why (a partial result).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub missing: BTreeMap<String, String>,
}

impl ExtractionRecord {
    /// Each object this call gave no representation of, and why: all of them when the call
    /// failed, else the ones it reported missing.
    pub fn unseen(&self) -> Vec<(&str, String)> {
        match &self.error {
            Some(error) => self
                .objects
                .iter()
                .map(|o| {
                    let call = format!("{} on {}", self.tool, self.objects.join(", "));
                    (o.as_str(), format!("{call}: {error}"))
                })
                .collect(),
            None => self
                .missing
                .iter()
                .map(|(o, why)| (o.as_str(), format!("{}: not found ({o}): {why}", self.tool)))
                .collect(),
        }
    }
}

/// One stage of the solved plan (`report.json`'s `stages`).
#[derive(Debug, Clone, Serialize)]
pub struct StageRecord {
    /// The stage's name in the plan.
    pub name: String,
    /// The solver's verdict, e.g. `solved`, `unreachable`, `unsafe`.
    pub status: String,
    /// Why the stage is not solved, when the solver says.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// Where a run's time went (`report.json`'s `times`), seconds.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Times {
    /// Tool calls, summed.
    pub extraction_s: f64,
    /// The solver, all stages.
    pub solve_s: f64,
    /// Planning as the paper counts it: from the frame to the action sequence (plan
    /// validation or VLM planning, extraction, solving).
    pub planning_s: f64,
    /// Simulated seconds of execution (the settling included).
    pub execution_sim_s: f64,
    /// Wall-clock seconds the whole run took.
    pub wall_s: f64,
}

/// What `report.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The scene's name, or `frame` for a run on a recorded frame.
    pub task: String,
    /// The task instruction: the scene's, or the plan's when the scene gives none.
    pub instruction: String,
    /// The seed that randomised the scene, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// True if the run planned, solved and executed every stage and every check passed (a run
    /// on a frame, which does not execute, succeeds when it plans and solves).
    pub success: bool,
    /// Why the run failed, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<Failure>,
    /// The tool that replaced every tool choice ([`Pipeline::fixed_tool`]), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fixed_tool: Option<String>,
    /// Where the time went.
    pub times: Times,
    /// Every tool call, in order.
    pub extractions: Vec<ExtractionRecord>,
    /// Every stage of the solved plan.
    pub stages: Vec<StageRecord>,
    /// What happened during the run, in time order.
    pub events: Vec<Event>,
    /// The scene's success checks, judged on the run's trace.
    pub checks: Vec<Verdict>,
    /// The closed loop's tick figures (absent for an open-loop run).
    #[serde(rename = "loop", skip_serializing_if = "Option::is_none")]
    pub closed_loop: Option<LoopStats>,
    /// Per stage, every object (or the table) the simulated gripper went into and how deep
    /// at most: what the solver's scenes let it touch, measured by the physics.
    pub gripper_penetrations: Vec<GripperPenetration>,
}

/// How a simulated run executes.
#[derive(Debug, Clone, PartialEq)]
pub enum Execution {
    /// Look again at every stage and while moving, re-solve, recover ([`crate::closed_loop`]).
    ClosedLoop(LoopOptions),
    /// Perceive once, solve every stage, then play the trajectory blind (the paper's system,
    /// and the comparison for the closed loop).
    OpenLoop,
}

/// Everything a run needs besides its scene or frame.
pub struct Pipeline<'a> {
    /// The tools to extract with.
    pub registry: &'a Registry,
    /// Closed or open loop.
    pub execution: Execution,
    /// Replaces every tool choice of the plan (the "w/o toolkit" ablation).
    pub fixed_tool: Option<String>,
    /// Longest wait for released objects to come to rest after the last stage, seconds.
    pub settle_s: f64,
    /// Schedule a disturbance per run (`--disturb`; see [`Pipeline::run_scene`]).
    pub disturb: bool,
    /// Options of the trajectory solver.
    pub solver: SolverOptions,
    /// Film a simulated run into `animation.gif` (`demo` and `run` do unless `--no-anim`;
    /// the bench does not).
    pub animate: bool,
    /// Where to send a Rerun recording of the run (`--rerun FILE.rrd`, `--rerun-connect
    /// URL`; needs the `rerun` feature: `trex_host::recording`).
    pub recordings: Vec<RecordingSink>,
}

/// Where a run's Rerun recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RecordingSink {
    /// An .rrd file, replaced if it exists (`--rerun FILE.rrd`).
    File(PathBuf),
    /// A running viewer (or `rerun --serve-grpc`, `rerun --save`) at its gRPC proxy URL,
    /// `rerun+http://HOST:PORT/proxy` (`--rerun-connect URL`).
    Connect(String),
}

impl std::fmt::Display for RecordingSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RecordingSink::File(path) => write!(f, "{}", path.display()),
            RecordingSink::Connect(url) => write!(f, "the viewer at {url}"),
        }
    }
}

/// Stands in for the recording in a host built without the `rerun` feature, where `--rerun`
/// is refused before the run.
#[cfg(not(feature = "rerun"))]
struct Live;

#[cfg(not(feature = "rerun"))]
impl LoopWatcher for Live {}

/// Tells `watcher` of extraction results made before anything moved (time 0).
fn tell_results(watcher: &mut dyn LoopWatcher, results: &[Value]) {
    results.iter().for_each(|r| watcher.result(0.0, r));
}

/// Runs `add`, which adds events to `report`, and tells `watcher` of the ones it added.
fn telling<T>(
    watcher: &mut dyn LoopWatcher,
    report: &mut Report,
    add: impl FnOnce(&mut Report) -> T,
) -> T {
    let since = report.events.len();
    let out = add(report);
    report.events[since..].iter().for_each(|e| watcher.event(e));
    out
}

/// The intermediate products of a run, kept to write them out.
struct Products {
    frame: Frame,
    /// The planner's transcript, when it keeps one.
    transcript: Option<crate::planner::TranscriptText>,
    plan: Option<Plan>,
    representations: Vec<Value>,
    trajectory: Option<PlanTrajectory>,
    final_frame: Option<Frame>,
    /// The TCP's path along `trajectory`, in the world (drawn on the overlay).
    tcp_path: Vec<trex_geometry::Point3<f64>>,
    /// `animation.gif`, when the run was filmed.
    animation: Option<Vec<u8>>,
}

impl Products {
    fn of(frame: Frame) -> Products {
        Products {
            frame,
            transcript: None,
            plan: None,
            representations: Vec::new(),
            trajectory: None,
            final_frame: None,
            tcp_path: Vec::new(),
            animation: None,
        }
    }
}

impl<'a> Pipeline<'a> {
    /// A pipeline over `registry` with the default solver and executor; `fixed_tool`, if
    /// given, must be registered.
    pub fn new(
        registry: &'a Registry,
        fixed_tool: Option<String>,
    ) -> Result<Pipeline<'a>, crate::RegistryError> {
        if let Some(tool) = &fixed_tool {
            registry.get(tool)?;
        }
        Ok(Pipeline {
            registry,
            execution: Execution::ClosedLoop(LoopOptions::default()),
            fixed_tool,
            settle_s: 2.0,
            disturb: false,
            solver: SolverOptions::default(),
            animate: false,
            recordings: Vec::new(),
        })
    }
}

impl Pipeline<'_> {
    /// An empty report: nothing done yet, nothing succeeded.
    fn report(&self, task: &str, instruction: String, seed: Option<u64>) -> Report {
        Report {
            task: task.to_string(),
            instruction,
            seed,
            success: false,
            failure: None,
            fixed_tool: self.fixed_tool.clone(),
            times: Times::default(),
            extractions: Vec::new(),
            stages: Vec::new(),
            events: Vec::new(),
            checks: Vec::new(),
            closed_loop: None,
            gripper_penetrations: Vec::new(),
        }
    }

    /// Renders the scene (randomised by `seed`), plans on that first frame, then executes in
    /// the simulator — closed loop (perceiving and solving stage by stage) or open loop
    /// (perceiving and solving once, then following blind) — and judges the scene's checks.
    pub fn run_scene(
        &self,
        scene: &Scene,
        seed: Option<u64>,
        planner: &dyn Planner,
        out: Option<&Path>,
    ) -> Result<Report, PipelineError> {
        self.check_recording()?;
        let wall = Instant::now();
        let SimSetup {
            scene,
            robot,
            start,
            world,
            frame,
        } = SimSetup::new(scene, seed)?;
        let instruction = scene
            .task
            .as_ref()
            .map_or_else(String::new, |t| t.instruction.clone());
        let mut report = self.report(&scene.name, instruction, seed);
        let mut products = Products::of(frame);
        let cell = SimCell::new(
            &scene,
            world,
            robot.clone(),
            Isometry3::identity(),
            start.clone(),
            seed.unwrap_or(0) ^ 0x5eed_c10c,
        );
        // The recording animates the arm along the stills too, as they are taken.
        if self.animate || !self.recordings.is_empty() {
            cell.film(crate::film::FPS, crate::film::SCALE);
        }
        let mut recording = self.start_recording(&robot, &products.frame, Some(&cell))?;
        // What the run learns goes to the recording as it is learnt.
        let mut unrecorded = ();
        let watcher: &mut dyn LoopWatcher = match recording.as_mut() {
            Some(live) => live,
            None => &mut unrecorded,
        };
        let mut representation_times = Vec::new();
        let executed = match &self.execution {
            Execution::OpenLoop => {
                let planned =
                    self.plan_and_solve(&robot, &start, planner, &mut report, &mut products)?;
                tell_results(watcher, &products.representations);
                match (planned, products.trajectory.as_ref()) {
                    (true, Some(trajectory)) => {
                        let plan = products.plan.clone();
                        telling(watcher, &mut report, |report| {
                            self.schedule_disturbance(&cell, &scene, plan.as_ref(), seed, report);
                            let followed = trex_cell::follow(&mut cell.robot(), trajectory);
                            report
                                .events
                                .extend(followed.events.into_iter().map(Event::from));
                        });
                        true
                    }
                    _ => false,
                }
            }
            Execution::ClosedLoop(options) => {
                let planning = Instant::now();
                let plan = self.plan(planner, &mut report, &mut products)?;
                let plan_s = planning.elapsed().as_secs_f64();
                match plan {
                    Some(plan) => {
                        telling(watcher, &mut report, |report| {
                            self.schedule_disturbance(&cell, &scene, Some(&plan), seed, report)
                        });
                        let executor =
                            ClosedLoop::new(self.registry, &robot, &self.solver, options.clone())
                                .map_err(PipelineError::Solver)?;
                        let outcome = executor.run_watched(
                            &plan,
                            &mut cell.robot(),
                            &mut cell.camera(),
                            watcher,
                        );
                        report.extractions = outcome.extractions;
                        report.stages = outcome.stages;
                        report.events.extend(outcome.events);
                        report.times.extraction_s = outcome.extraction_s;
                        report.times.solve_s = outcome.solve_s;
                        report.times.planning_s = plan_s + outcome.extraction_s + outcome.solve_s;
                        report.closed_loop = Some(outcome.stats);
                        report.failure = outcome.failure;
                        products.representations = outcome.representations;
                        representation_times = outcome.representation_times;
                        products.trajectory = outcome.trajectory;
                        true
                    }
                    None => false,
                }
            }
        };
        if executed {
            let settling = cell.settle(self.settle_s);
            telling(watcher, &mut report, |report| {
                report.events.extend(settling.into_iter().map(|n| Event {
                    time: n.time_s,
                    stage: "settle".into(),
                    what: n.what,
                }))
            });
            report.times.execution_sim_s = cell.time_s();
            let trace = cell.trace();
            report.checks = scene.checks.iter().map(|c| c.judge(&trace)).collect();
            report.gripper_penetrations = cell.gripper_penetrations();
            let completed = report.failure.is_none();
            report.success = completed && report.checks.iter().all(|v| v.passed);
            if completed && !report.success {
                report.failure = Some(check_failure(&report));
            }
            // The hand would hide what it did: the final frame shows the objects alone.
            products.final_frame = Some(cell.render_objects());
        }
        if let Some(t) = &products.trajectory {
            products.tcp_path = crate::film::tcp_path(&robot, t);
        }
        let stills = cell.take_stills();
        if self.animate && !stills.is_empty() {
            let knowledge = crate::film::Knowledge {
                results: &products.representations,
                result_times: &representation_times,
                trajectory: products.trajectory.as_ref(),
                robot: &robot,
            };
            products.animation =
                Some(crate::film::animate(&stills, &knowledge).map_err(PipelineError::Film)?);
        }
        report.times.wall_s = wall.elapsed().as_secs_f64();
        if let Some(out) = out {
            write_products(out, &report, &products)?;
        }
        self.finish_recording(recording, &report, &products)?;
        Ok(report)
    }

    /// Refuses `--rerun` before any work when this host was built without the feature, and a
    /// `--rerun-connect` URL that is not a viewer's.
    fn check_recording(&self) -> Result<(), PipelineError> {
        if self.recordings.is_empty() {
            return Ok(());
        }
        if !cfg!(feature = "rerun") {
            return Err(PipelineError::RecordingNotBuilt);
        }
        #[cfg(feature = "rerun")]
        for sink in &self.recordings {
            if let RecordingSink::Connect(url) = sink
                && let Err(reason) = crate::recording::check_url(url)
            {
                return Err(PipelineError::RecordingUrl {
                    url: url.clone(),
                    reason,
                });
            }
        }
        Ok(())
    }

    /// Opens the Rerun recording, if asked for, with the first frame, and has the simulated
    /// `cell`, if there is one, feed it each still as it is taken (a connected viewer watches
    /// the run as it goes).
    #[cfg(feature = "rerun")]
    fn start_recording(
        &self,
        robot: &Robot,
        frame: &Frame,
        cell: Option<&SimCell>,
    ) -> Result<Option<Live>, PipelineError> {
        if self.recordings.is_empty() {
            return Ok(None);
        }
        let live = Live::open(&self.recordings, frame).map_err(PipelineError::Recording)?;
        if let Some(cell) = cell {
            cell.watch_stills(live.still_watcher(robot));
        }
        Ok(Some(live))
    }

    /// Nothing to record: `check_recording` refused `--rerun` when the run started.
    #[cfg(not(feature = "rerun"))]
    fn start_recording(
        &self,
        _: &Robot,
        _: &Frame,
        _: Option<&SimCell>,
    ) -> Result<Option<Live>, PipelineError> {
        Ok(None)
    }

    /// Records what the run leaves — the plan as executed, the report — and flushes.
    #[cfg(feature = "rerun")]
    fn finish_recording(
        &self,
        recording: Option<Live>,
        report: &Report,
        products: &Products,
    ) -> Result<(), PipelineError> {
        let Some(live) = recording else {
            return Ok(());
        };
        // Plain data with string keys: serialising it cannot fail.
        let report_json = serde_json::to_string_pretty(report).unwrap_or_default();
        let end = crate::recording::End {
            trajectory: products.trajectory.as_ref(),
            tcp_path: &products.tcp_path,
            report_json: &report_json,
        };
        live.finish(&end).map_err(PipelineError::Recording)
    }

    #[cfg(not(feature = "rerun"))]
    fn finish_recording(
        &self,
        _: Option<Live>,
        _: &Report,
        _: &Products,
    ) -> Result<(), PipelineError> {
        Ok(())
    }

    /// With `--disturb`: one of the scene's disturbances (picked by the trial's seed), or by
    /// default the next target moved 5–10 cm in a seeded direction (see
    /// `default_disturbance`); said in the report's events.
    fn schedule_disturbance(
        &self,
        cell: &SimCell,
        scene: &Scene,
        plan: Option<&Plan>,
        seed: Option<u64>,
        report: &mut Report,
    ) {
        if !self.disturb {
            return;
        }
        let mut rng = XorShift64::new(seed.unwrap_or(0) ^ 0x00d1_570b);
        let chosen = if scene.disturbances.is_empty() {
            plan.and_then(|p| default_disturbance(p, scene, &mut rng))
        } else {
            let i = (rng.next_u64() % scene.disturbances.len() as u64) as usize;
            Some(scene.disturbances[i].clone())
        };
        let what = match &chosen {
            Some(d) => format!("disturbance scheduled: {}", describe_disturbance(d)),
            None => "no disturbance: the plan grasps nothing free to move".into(),
        };
        report.events.push(Event {
            time: 0.0,
            stage: String::new(),
            what,
        });
        cell.disturb(chosen.into_iter().collect());
    }

    /// Perceives and solves on a real frame; nothing is executed (`--backend dry-run`).
    pub fn run_frame(
        &self,
        frame: Frame,
        planner: &dyn Planner,
        out: Option<&Path>,
    ) -> Result<Report, PipelineError> {
        self.check_recording()?;
        let wall = Instant::now();
        let robot = Robot::ur5e();
        let start = robot.home();
        let mut report = self.report("frame", String::new(), None);
        let mut recording = self.start_recording(&robot, &frame, None)?;
        let mut products = Products::of(frame);
        // With no execution there is nothing to check: a dry run succeeds when it plans.
        report.success =
            self.plan_and_solve(&robot, &start, planner, &mut report, &mut products)?;
        if let Some(live) = recording.as_mut() {
            tell_results(live, &products.representations);
        }
        if let Some(t) = &products.trajectory {
            products.tcp_path = crate::film::tcp_path(&robot, t);
        }
        report.times.wall_s = wall.elapsed().as_secs_f64();
        if let Some(out) = out {
            write_products(out, &report, &products)?;
        }
        // Nothing moved: the frame, the representations and the plan.
        self.finish_recording(recording, &report, &products)?;
        Ok(report)
    }

    /// The plan for the run's first frame, checked against the registry (an unfit plan is bad
    /// input), with the ablation's tool swapped in; `None` (with `report.failure` set) when
    /// the planner found none.
    fn plan(
        &self,
        planner: &dyn Planner,
        report: &mut Report,
        products: &mut Products,
    ) -> Result<Option<Plan>, PipelineError> {
        let planned = planner.plan(&products.frame);
        products.transcript = planned.transcript;
        let mut plan = match planned.plan {
            Ok(plan) => plan,
            Err(e) => {
                report.failure = Some(Failure {
                    phase: Phase::Planning,
                    reason: e.to_string(),
                });
                return Ok(None);
            }
        };
        let instruction = if report.instruction.is_empty() {
            plan.instruction.clone()
        } else {
            report.instruction.clone()
        };
        let (checked, _) = crate::planner::check_plan(
            self.registry,
            &plan,
            "the plan",
            &products.frame,
            &instruction,
        );
        checked?;
        if let Some(tool) = &self.fixed_tool {
            for stage in &mut plan.stages {
                for choice in &mut stage.tools {
                    choice.tool = tool.clone();
                }
            }
        }
        if report.instruction.is_empty() {
            report.instruction = plan.instruction.clone();
        }
        products.plan = Some(plan.clone());
        Ok(Some(plan))
    }

    /// Plans, perceives and solves; false (with `report.failure` set) when a phase failed.
    /// A plan that does not fit the registry (an unknown tool, code that does not compile) is
    /// bad input, refused before any tool runs.
    fn plan_and_solve(
        &self,
        robot: &Robot,
        start: &[f64],
        planner: &dyn Planner,
        report: &mut Report,
        products: &mut Products,
    ) -> Result<bool, PipelineError> {
        let planning = Instant::now();
        let Some(plan) = self.plan(planner, report, products)? else {
            return Ok(false);
        };
        if let Some(stage) = plan.stages.iter().find(|s| s.policy.is_some()) {
            // A policy decides from what the robot sees when its stage starts: a trajectory
            // solved ahead of time has nothing to decide on.
            report.failure = Some(Failure {
                phase: Phase::Planning,
                reason: format!(
                    "stage '{}' has a policy, and policies run in the closed loop only \
                     (run without --open-loop)",
                    stage.name
                ),
            });
            return Ok(false);
        }
        let (representations, extraction_error) = perceive(
            self.registry,
            plan.tool_uses().into_iter().map(|(_, choice)| choice),
            &plan.instruction,
            &products.frame,
            &mut report.extractions,
        );
        products.representations = representations;
        report.times.extraction_s = report.extractions.iter().map(|e| e.elapsed_s).sum();
        if let Some(reason) = extraction_error {
            report.times.planning_s = planning.elapsed().as_secs_f64();
            report.failure = Some(Failure {
                phase: Phase::Extraction,
                reason,
            });
            return Ok(false);
        }
        let reps = match Reps::from_json(&Value::Array(products.representations.clone())) {
            Ok(reps) => reps,
            Err(e) => {
                report.failure = Some(Failure {
                    phase: Phase::Extraction,
                    reason: format!("the representations cannot be read: {e}"),
                });
                return Ok(false);
            }
        };
        let setup = SolveSetup {
            robot: robot.clone(),
            start: Some(start.to_vec()),
            ..SolveSetup::default()
        };
        let obstacles = collision_world(Some(&products.frame), &setup);
        let solving = Instant::now();
        let solved = solve_plan(
            robot,
            &Isometry3::identity(),
            start,
            &plan,
            &reps,
            &obstacles,
            &self.solver,
        );
        report.times.solve_s = solving.elapsed().as_secs_f64();
        report.times.planning_s = planning.elapsed().as_secs_f64();
        let trajectory = match solved {
            Ok(t) => t,
            Err(e) => {
                report.failure = Some(Failure {
                    phase: Phase::Solver,
                    reason: e.to_string(),
                });
                return Ok(false);
            }
        };
        report.stages = trajectory
            .stages
            .iter()
            .map(|s| StageRecord {
                name: s.name.clone(),
                status: format!("{:?}", s.status).to_lowercase(),
                reason: s.report.reason.clone(),
            })
            .collect();
        let unsolved = trajectory
            .stages
            .iter()
            .find(|s| !s.status.is_solved())
            .map(|s| {
                format!(
                    "stage '{}' is {:?}: {}",
                    s.name,
                    s.status,
                    s.report.reason.as_deref().unwrap_or("no reason given")
                )
            });
        products.trajectory = Some(trajectory);
        if let Some(reason) = unsolved {
            report.failure = Some(Failure {
                phase: Phase::Solver,
                reason,
            });
            return Ok(false);
        }
        Ok(true)
    }
}

/// Runs every (tool, granularity) of `choices` on the objects it was chosen for, once each.
/// Returns the `extract --json`-shaped results (of what was found: a call that found some of
/// its objects gives those) and the first failure or object not found.
pub fn perceive<'c>(
    registry: &Registry,
    choices: impl IntoIterator<Item = &'c trex_plan::ToolChoice>,
    instruction: &str,
    frame: &Frame,
    records: &mut Vec<ExtractionRecord>,
) -> (Vec<Value>, Option<String>) {
    let mut calls: BTreeMap<(String, bool), Vec<String>> = BTreeMap::new();
    for choice in choices {
        let fine = choice.granularity == trex_plan::Granularity::Fine;
        let objects = calls.entry((choice.tool.clone(), fine)).or_default();
        if !objects.contains(&choice.object) {
            objects.push(choice.object.clone());
        }
    }
    let mut results = Vec::new();
    let mut first_error = None;
    for ((tool, fine), objects) in calls {
        let names: Vec<&str> = objects.iter().map(String::as_str).collect();
        let granularity = if fine {
            Granularity::Fine
        } else {
            Granularity::Coarse
        };
        let started = Instant::now();
        let result = registry.extract_at(&tool, frame, &names, instruction, granularity);
        let mut record = ExtractionRecord {
            tool: tool.clone(),
            objects: objects.clone(),
            granularity: if fine { "fine" } else { "coarse" },
            elapsed_s: started.elapsed().as_secs_f64(),
            error: None,
            missing: BTreeMap::new(),
        };
        match result {
            Ok(r) => {
                record.elapsed_s = r.elapsed_s;
                results.push(r.world.to_json(&r.tool, r.elapsed_s));
                record.missing = r.world.missing.into_iter().collect();
                if let Some((object, why)) = record.missing.iter().next() {
                    first_error.get_or_insert(format!("{tool}: not found ({object}): {why}"));
                }
            }
            Err(e) => {
                let message = format!("{tool} on {}: {e}", objects.join(", "));
                record.error = Some(e.to_string());
                first_error.get_or_insert(message);
            }
        }
        records.push(record);
    }
    (results, first_error)
}

/// Something that happened during a run (`report.json`'s `events`).
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    /// Simulated (robot) seconds.
    pub time: f64,
    /// The stage it happened in.
    pub stage: String,
    /// What, in words.
    pub what: String,
}

impl From<trex_cell::Happened> for Event {
    fn from(h: trex_cell::Happened) -> Event {
        Event {
            time: h.time_s,
            stage: h.stage,
            what: h.what,
        }
    }
}

/// The default disturbance: the first free target of the carrying stage (the one after the
/// first grasp; free: [`Scene::disturbable`], so never one an `unmoved` check guards) moved 5–10 cm in a random horizontal direction when that stage starts; when
/// that target is fixed, the object of the first grasp, when its grasp stage starts.
fn default_disturbance(plan: &Plan, scene: &Scene, rng: &mut XorShift64) -> Option<Disturbance> {
    let free = |o: &str| scene.disturbable(o);
    let grasp = plan.stages.iter().position(|s| s.grasp.is_some())?;
    let held = plan.stages[grasp].grasp.as_deref();
    let target = plan.stages.get(grasp + 1).and_then(|carrying| {
        let object = carrying
            .constraints
            .iter()
            .flat_map(|c| c.objects.iter())
            .find(|o| Some(o.as_str()) != held && free(o))?;
        Some((carrying.name.clone(), object.clone()))
    });
    // A carrying stage whose target is fixed (a box, a bin): the object to grasp moves
    // instead, when its grasp stage starts.
    let (stage, object) = match target {
        Some(found) => found,
        None => {
            let object = held.filter(|o| free(o))?;
            (plan.stages[grasp].name.clone(), object.to_string())
        }
    };
    let distance = rng.uniform(0.05, 0.10);
    let angle = rng.uniform(0.0, std::f64::consts::TAU);
    Some(Disturbance {
        when: When::Stage(stage),
        what: What::Move {
            object,
            offset: nalgebra::Vector3::new(distance * angle.cos(), distance * angle.sin(), 0.0),
            yaw: 0.0,
        },
    })
}

fn describe_disturbance(d: &Disturbance) -> String {
    let when = match &d.when {
        When::Stage(s) => format!("when stage '{s}' starts"),
        When::Time(t) => format!("at t = {t:.2} s"),
    };
    match &d.what {
        What::Move {
            object,
            offset,
            yaw,
        } => format!(
            "{object} moved {:.0} mm and turned {:.0}° {when}",
            offset.norm() * 1e3,
            yaw.to_degrees()
        ),
        What::Knock => format!("the held object knocked out of the grip {when}"),
    }
}

/// The failed checks and what happened, as a failure of the execution phase.
fn check_failure(report: &Report) -> Failure {
    let failed: Vec<String> = report
        .checks
        .iter()
        .filter(|v| !v.passed)
        .map(|v| format!("{}: {}", v.check, v.detail))
        .collect();
    let events: Vec<String> = report.events.iter().map(|e| e.what.clone()).collect();
    Failure {
        phase: Phase::Execution,
        reason: format!("{} (events: {})", failed.join("; "), events.join(", ")),
    }
}

/// A scene made ready: randomised, in the physics, the robot at its start, the first frame
/// rendered.
struct SimSetup {
    scene: Scene,
    robot: Robot,
    start: Vec<f64>,
    world: World,
    frame: Frame,
}

impl SimSetup {
    fn new(scene: &Scene, seed: Option<u64>) -> Result<SimSetup, PipelineError> {
        let scene = match seed {
            Some(s) => scene.randomized(&mut XorShift64::new(s)),
            None => scene.clone(),
        };
        let robot = scene_robot(&scene)?;
        let start = match &scene.robot.start {
            Some(q) if q.len() == robot.dof() => q.clone(),
            Some(q) => {
                return Err(PipelineError::RobotStart {
                    file: scene.file.clone(),
                    got: q.len(),
                    want: robot.dof(),
                });
            }
            None => robot.home(),
        };
        let tcp = robot.fk(&start);
        let mut world = World::new(&scene, &tcp);
        // Let contacts take up their slack before the camera looks.
        for _ in 0..60 {
            world.step(&tcp);
        }
        let camera = scene.camera.camera();
        let mut noise_rng = XorShift64::new(seed.unwrap_or(0) ^ 0x5eed);
        let noise = (scene.camera.depth_noise_m > 0.0).then_some((
            scene.camera.depth_noise_m,
            &mut noise_rng as &mut dyn SeededRng,
        ));
        // The camera sees the arm at its start, as a real camera would; the self filter cuts
        // it out of the depth (the hand open, as the world starts it) before anything
        // perceives.
        let mut parts = world.drawables(true);
        parts.extend(trex_sim::render::arm(
            &robot,
            &Isometry3::identity(),
            &start,
        ));
        let mut frame = render(&camera, &scene.table, &parts, noise);
        let _arm = trex_render::arm::self_filter(
            &mut frame,
            &robot,
            &Isometry3::identity(),
            &start,
            Some(world.gripper_opening()),
        );
        Ok(SimSetup {
            scene,
            robot,
            start,
            world,
            frame,
        })
    }
}

/// The first frame of `scene` (randomised by `seed`), as `run --backend dry-run` sees it.
pub fn render_scene(scene: &Scene, seed: Option<u64>) -> Result<Frame, PipelineError> {
    SimSetup::new(scene, seed).map(|s| s.frame)
}

fn scene_robot(scene: &Scene) -> Result<Robot, PipelineError> {
    match &scene.robot.urdf {
        None => Ok(Robot::ur5e()),
        Some(urdf) => {
            Robot::from_urdf_file(urdf, "base_link", "tcp").map_err(|source| PipelineError::Urdf {
                file: scene.file.clone(),
                source,
            })
        }
    }
}

fn write_products(out: &Path, report: &Report, p: &Products) -> Result<(), PipelineError> {
    fn fail<E: std::error::Error + Send + Sync + 'static>(
        path: &Path,
    ) -> impl FnOnce(E) -> PipelineError + '_ {
        move |e| PipelineError::Write {
            path: path.to_path_buf(),
            source: Box::new(e),
        }
    }
    std::fs::create_dir_all(out).map_err(fail(out))?;
    // What this run did not produce must not be left over from an earlier run in `out`.
    let stale = [
        ("transcript.json", p.transcript.is_none()),
        ("plan.json", p.plan.is_none()),
        ("trajectory.json", p.trajectory.is_none()),
        ("final", p.final_frame.is_none()),
        ("animation.gif", p.animation.is_none()),
    ];
    for (name, absent) in stale {
        let path = out.join(name);
        if absent && path.exists() {
            let removed = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            removed.map_err(fail(&path))?;
        }
    }
    let frame_dir = out.join("frame");
    p.frame.write_dir(&frame_dir).map_err(fail(&frame_dir))?;
    let write_text = |name: &str, text: String| -> Result<(), PipelineError> {
        let path = out.join(name);
        crate::fsutil::write_atomically(&path, (text + "\n").as_bytes()).map_err(fail(&path))
    };
    let write_json = |name: &str, value: &dyn erased::Json| -> Result<(), PipelineError> {
        let text = value.pretty().map_err(fail(&out.join(name)))?;
        write_text(name, text)
    };
    if let Some(transcript) = &p.transcript {
        write_text("transcript.json", transcript.json.clone())?;
    }
    if let Some(plan) = &p.plan {
        write_json("plan.json", plan)?;
    }
    write_json("representations.json", &p.representations)?;
    if let Some(t) = &p.trajectory {
        write_text("trajectory.json", t.to_json())?;
    }
    let overlay = out.join("overlay.png");
    crate::overlay::draw(&p.frame, &first_sightings(&p.representations), &p.tcp_path)
        .save(&overlay)
        .map_err(fail(&overlay))?;
    if let Some(gif) = &p.animation {
        let path = out.join("animation.gif");
        crate::fsutil::write_atomically(&path, gif).map_err(fail(&path))?;
    }
    if let Some(f) = &p.final_frame {
        let dir = out.join("final");
        f.write_dir(&dir).map_err(fail(&dir))?;
    }
    write_json("report.json", report)
}

/// The results with each object only where it was first perceived: what the first frame
/// (the one the overlay is drawn on) shows. The closed loop perceives again at every stage,
/// after the hand has moved things.
fn first_sightings(results: &[Value]) -> Vec<Value> {
    let mut seen = std::collections::BTreeSet::new();
    results
        .iter()
        .map(|r| {
            let mut r = r.clone();
            if let Some(objects) = r.get_mut("objects").and_then(Value::as_object_mut) {
                objects.retain(|name, _| seen.insert(name.clone()));
            }
            r
        })
        .collect()
}

/// JSON-writable things of different types behind one reference.
mod erased {
    pub trait Json {
        fn pretty(&self) -> serde_json::Result<String>;
    }
    impl<T: serde::Serialize> Json for T {
        fn pretty(&self) -> serde_json::Result<String> {
            serde_json::to_string_pretty(self)
        }
    }
}

/// A short human summary of a report.
pub fn summary(report: &Report) -> String {
    let mut s = format!(
        "{}: {} — \"{}\"\n",
        report.task,
        if report.success { "SUCCESS" } else { "FAILED" },
        report.instruction
    );
    for e in &report.extractions {
        s += &format!(
            "  extract  {} [{}] on {}: {:.1} ms{}\n",
            e.tool,
            e.granularity,
            e.objects.join(", "),
            e.elapsed_s * 1e3,
            e.error
                .as_ref()
                .map_or(String::new(), |e| format!(" — {e}"))
        );
    }
    for st in &report.stages {
        s += &format!(
            "  solve    {}: {}{}\n",
            st.name,
            st.status,
            st.reason
                .as_ref()
                .map_or(String::new(), |r| format!(" — {r}"))
        );
    }
    for e in &report.events {
        s += &format!("  execute  t = {:5.2} s  {}: {}\n", e.time, e.stage, e.what);
    }
    for c in &report.checks {
        s += &format!(
            "  check    {} {}: {}\n",
            if c.passed { "✓" } else { "✗" },
            c.check,
            c.detail
        );
    }
    if let Some(f) = &report.failure {
        s += &format!("  failed in {:?}: {}\n", f.phase, f.reason);
    }
    s += &format!(
        "  times    planning {:.2} s (extraction {:.3} s, solver {:.2} s), execution {:.1} s simulated, {:.1} s wall",
        report.times.planning_s,
        report.times.extraction_s,
        report.times.solve_s,
        report.times.execution_sim_s,
        report.times.wall_s
    );
    s
}

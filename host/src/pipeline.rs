//! The whole job, from a frame to an executed plan: perceive (run each stage's chosen tools
//! on the frame, at the chosen granularity) → solve (the shared solver, the frame's depth as
//! obstacles) → execute (in the simulator) → check (the task's success checks). `demo`,
//! `run` and `bench` are this module with different inputs.
//!
//! A failure of the task is a result, not an error: the report says which phase failed
//! (extraction, solver, execution) and why. Errors are for bad input (an unreadable plan,
//! a scene that names a missing file).

use crate::registry::{Granularity, Registry};
use crate::solve::{SolveSetup, collision_world};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;
use trex_constraints::Reps;
use trex_frame::Frame;
use trex_geometry::{SeededRng, XorShift64};
use trex_plan::Plan;
use trex_robot::{Isometry3, Robot};
use trex_sim::execute::{Event, ExecOptions, execute};
use trex_sim::render::{Camera, render};
use trex_sim::{Scene, Verdict, World};
use trex_solver::{PlanTrajectory, SolverOptions, solve_plan};

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("{0}")]
    BadInput(String),
    #[error("cannot write {path}: {reason}")]
    Write { path: String, reason: String },
}

/// Where a task failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Planning,
    Extraction,
    Solver,
    Execution,
}

#[derive(Debug, Clone, Serialize)]
pub struct Failure {
    pub phase: Phase,
    pub reason: String,
}

/// One tool call of the perception phase.
#[derive(Debug, Clone, Serialize)]
pub struct ExtractionRecord {
    pub tool: String,
    pub objects: Vec<String>,
    pub granularity: &'static str,
    pub elapsed_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct StageRecord {
    pub name: String,
    pub status: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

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
    pub task: String,
    pub instruction: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    pub success: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<Failure>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fixed_tool: Option<String>,
    pub times: Times,
    pub extractions: Vec<ExtractionRecord>,
    pub stages: Vec<StageRecord>,
    pub events: Vec<Event>,
    pub checks: Vec<Verdict>,
}

/// How the plan for a frame is obtained: a file, or a planner (the CoG with a VLM).
pub type Planner<'a> = dyn Fn(&Frame) -> Result<Plan, String> + 'a;

/// Everything a run needs besides its scene or frame.
pub struct Pipeline<'a> {
    pub registry: &'a Registry,
    /// Replaces every tool choice of the plan (the "w/o toolkit" ablation).
    pub fixed_tool: Option<String>,
    pub exec: ExecOptions,
    pub solver: SolverOptions,
}

/// The intermediate products of a run, kept to write them out.
struct Products {
    frame: Frame,
    plan: Option<Plan>,
    representations: Vec<Value>,
    trajectory: Option<PlanTrajectory>,
    final_frame: Option<Frame>,
}

impl Products {
    fn of(frame: Frame) -> Products {
        Products {
            frame,
            plan: None,
            representations: Vec::new(),
            trajectory: None,
            final_frame: None,
        }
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
        }
    }

    /// Renders the scene (randomised by `seed`), then perceives, solves, executes and checks.
    pub fn run_scene(
        &self,
        scene: &Scene,
        seed: Option<u64>,
        planner: &Planner<'_>,
        out: Option<&Path>,
    ) -> Result<Report, PipelineError> {
        let wall = Instant::now();
        let SimSetup {
            scene,
            robot,
            start,
            mut world,
            camera,
            frame,
        } = SimSetup::new(scene, seed)?;
        let base = Isometry3::identity();
        let instruction = scene
            .task
            .as_ref()
            .map_or_else(String::new, |t| t.instruction.clone());
        let mut report = self.report(&scene.name, instruction, seed);
        let mut products = Products::of(frame);
        let planned = self.plan_and_solve(&robot, &start, planner, &mut report, &mut products);
        if let (true, Some(trajectory)) = (planned, products.trajectory.as_ref()) {
            let execution = execute(&mut world, &robot, &base, &start, trajectory, &self.exec);
            report.times.execution_sim_s = execution.sim_time_s;
            report.events = execution.events;
            report.checks = scene
                .checks
                .iter()
                .map(|c| c.judge(&execution.trace))
                .collect();
            report.success = report.checks.iter().all(|v| v.passed);
            if !report.success {
                let failed: Vec<String> = report
                    .checks
                    .iter()
                    .filter(|v| !v.passed)
                    .map(|v| format!("{}: {}", v.check, v.detail))
                    .collect();
                let events: Vec<String> = report.events.iter().map(|e| e.what.clone()).collect();
                report.failure = Some(Failure {
                    phase: Phase::Execution,
                    reason: format!("{} (events: {})", failed.join("; "), events.join(", ")),
                });
            }
            // The hand would hide what it did: the final frame shows the objects alone.
            products.final_frame =
                Some(render(&camera, &scene.table, &world.drawables(false), None));
        }
        report.times.wall_s = wall.elapsed().as_secs_f64();
        if let Some(out) = out {
            write_products(out, &report, &products)?;
        }
        Ok(report)
    }

    /// Perceives and solves on a real frame; nothing is executed (`--backend dry-run`).
    pub fn run_frame(
        &self,
        frame: Frame,
        planner: &Planner<'_>,
        out: Option<&Path>,
    ) -> Result<Report, PipelineError> {
        let wall = Instant::now();
        let robot = Robot::ur5e();
        let start = robot.home();
        let mut report = self.report("frame", String::new(), None);
        let mut products = Products::of(frame);
        // With no execution there is nothing to check: a dry run succeeds when it plans.
        report.success = self.plan_and_solve(&robot, &start, planner, &mut report, &mut products);
        report.times.wall_s = wall.elapsed().as_secs_f64();
        if let Some(out) = out {
            write_products(out, &report, &products)?;
        }
        Ok(report)
    }

    /// Plans, perceives and solves; false (with `report.failure` set) when a phase failed.
    fn plan_and_solve(
        &self,
        robot: &Robot,
        start: &[f64],
        planner: &Planner<'_>,
        report: &mut Report,
        products: &mut Products,
    ) -> bool {
        let planning = Instant::now();
        let mut plan = match planner(&products.frame) {
            Ok(plan) => plan,
            Err(reason) => {
                report.failure = Some(Failure {
                    phase: Phase::Planning,
                    reason,
                });
                return false;
            }
        };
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
        let (representations, extraction_error) =
            self.perceive(&plan, &products.frame, &mut report.extractions);
        products.representations = representations;
        report.times.extraction_s = report.extractions.iter().map(|e| e.elapsed_s).sum();
        if let Some(reason) = extraction_error {
            report.times.planning_s = planning.elapsed().as_secs_f64();
            report.failure = Some(Failure {
                phase: Phase::Extraction,
                reason,
            });
            return false;
        }
        let reps = match Reps::from_json(&Value::Array(products.representations.clone())) {
            Ok(reps) => reps,
            Err(e) => {
                report.failure = Some(Failure {
                    phase: Phase::Extraction,
                    reason: format!("the representations cannot be read: {e}"),
                });
                return false;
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
                return false;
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
            return false;
        }
        true
    }

    /// Runs every (tool, granularity) the plan chose on the objects it chose it for, once.
    /// Returns the `extract --json`-shaped results and the first failure.
    fn perceive(
        &self,
        plan: &Plan,
        frame: &Frame,
        records: &mut Vec<ExtractionRecord>,
    ) -> (Vec<Value>, Option<String>) {
        let mut calls: BTreeMap<(String, bool), Vec<String>> = BTreeMap::new();
        for (_, choice) in plan.tool_uses() {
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
            let result =
                self.registry
                    .extract_at(&tool, frame, &names, &plan.instruction, granularity);
            let mut record = ExtractionRecord {
                tool: tool.clone(),
                objects: objects.clone(),
                granularity: if fine { "fine" } else { "coarse" },
                elapsed_s: started.elapsed().as_secs_f64(),
                error: None,
            };
            match result {
                Ok(r) => {
                    record.elapsed_s = r.elapsed_s;
                    results.push(r.world.to_json(&r.tool, r.elapsed_s));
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
}

/// A scene made ready: randomised, in the physics, the robot at its start, the first frame
/// rendered.
struct SimSetup {
    scene: Scene,
    robot: Robot,
    start: Vec<f64>,
    world: World,
    camera: Camera,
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
                return Err(PipelineError::BadInput(format!(
                    "{}: robot.start has {} joint values, the robot has {}",
                    scene.file.display(),
                    q.len(),
                    robot.dof()
                )));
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
        let frame = render(&camera, &scene.table, &world.drawables(false), noise);
        Ok(SimSetup {
            scene,
            robot,
            start,
            world,
            camera,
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
        Some(urdf) => Robot::from_urdf_file(urdf, "base_link", "tcp").map_err(|e| {
            PipelineError::BadInput(format!("{}: robot.urdf: {e}", scene.file.display()))
        }),
    }
}

fn write_products(out: &Path, report: &Report, p: &Products) -> Result<(), PipelineError> {
    let fail = |path: &Path, e: &dyn std::fmt::Display| PipelineError::Write {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    std::fs::create_dir_all(out).map_err(|e| fail(out, &e))?;
    // What this run did not produce must not be left over from an earlier run in `out`.
    let stale = [
        ("plan.json", p.plan.is_none()),
        ("trajectory.json", p.trajectory.is_none()),
        ("final", p.final_frame.is_none()),
    ];
    for (name, absent) in stale {
        let path = out.join(name);
        if absent && path.exists() {
            let removed = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            removed.map_err(|e| fail(&path, &e))?;
        }
    }
    let frame_dir = out.join("frame");
    p.frame
        .write_dir(&frame_dir)
        .map_err(|e| fail(&frame_dir, &e))?;
    let write_json = |name: &str, value: &dyn erased::Json| -> Result<(), PipelineError> {
        let path = out.join(name);
        let text = value.pretty().map_err(|e| fail(&path, &e))?;
        crate::fsutil::write_atomically(&path, (text + "\n").as_bytes())
            .map_err(|e| fail(&path, &e))
    };
    if let Some(plan) = &p.plan {
        write_json("plan.json", plan)?;
    }
    write_json("representations.json", &p.representations)?;
    if let Some(t) = &p.trajectory {
        let path = out.join("trajectory.json");
        crate::fsutil::write_atomically(&path, (t.to_json() + "\n").as_bytes())
            .map_err(|e| fail(&path, &e))?;
    }
    let overlay = out.join("overlay.png");
    crate::overlay::draw(&p.frame, &p.representations)
        .save(&overlay)
        .map_err(|e| fail(&overlay, &e))?;
    if let Some(f) = &p.final_frame {
        let dir = out.join("final");
        f.write_dir(&dir).map_err(|e| fail(&dir, &e))?;
    }
    write_json("report.json", report)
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

//! Seeded randomised trials of simulated tasks, summed up like the paper's Table 1: per task,
//! successes, mean planning time and mean (simulated) execution time; every failure with its
//! phase and cause.

use crate::pipeline::{Pipeline, PipelineError, Report};
use crate::planner::Planner;
use crate::tasks::Task;
use serde_json::{Value, json};
use std::fmt::Write;
use std::path::PathBuf;

/// What to run: each task `trials` times, trial `i` randomised by `seed + i`.
pub struct Bench<'a> {
    /// The pipeline every trial runs.
    pub pipeline: Pipeline<'a>,
    /// The tasks, each with the planner for its trials.
    pub tasks: Vec<(Task, Box<dyn Planner + 'a>)>,
    /// Trials per task.
    pub trials: u32,
    /// The first trial's seed.
    pub seed: u64,
    /// Write each trial's products to `out/<task>-<trial>/`.
    pub out: Option<PathBuf>,
}

/// One task's line of the table.
#[derive(Debug, Clone)]
pub struct Row {
    /// The task's name.
    pub task: String,
    /// Trials that succeeded.
    pub successes: usize,
    /// Trials run.
    pub trials: usize,
    /// Mean planning time (plan, extraction and solving), seconds.
    pub planning_s: f64,
    /// Mean simulated execution time, seconds.
    pub execution_s: f64,
    /// Recoveries (back to a grasp after a slip or a missed grasp) over the trials.
    pub recoveries: usize,
    /// The median over the trials of each closed-loop trial's 95th-percentile tick, seconds
    /// (none open loop).
    pub tick_p95_s: Option<f64>,
}

/// Every trial's report and the table over them.
pub struct Results {
    /// One row per task, in the order run.
    pub rows: Vec<Row>,
    /// Every trial's report, task by task.
    pub reports: Vec<Report>,
}

impl Bench<'_> {
    /// Runs every trial; `progress(done, total, task)` is told before each and at the end.
    pub fn run(
        &self,
        progress: &mut dyn FnMut(usize, usize, &str),
    ) -> Result<Results, PipelineError> {
        let total = self.tasks.len() * self.trials as usize;
        let mut done = 0;
        let mut results = Results {
            rows: Vec::new(),
            reports: Vec::new(),
        };
        for (task, planner) in &self.tasks {
            let scene = &task.scene;
            let mut reports = Vec::new();
            for trial in 0..self.trials {
                progress(done, total, &scene.name);
                let seed = self.seed.wrapping_add(u64::from(trial));
                let out = self
                    .out
                    .as_ref()
                    .map(|d| d.join(format!("{}-{trial}", scene.name)));
                let report =
                    self.pipeline
                        .run_scene(scene, Some(seed), planner.as_ref(), out.as_deref())?;
                done += 1;
                reports.push(report);
            }
            results.rows.push(Row::of(&scene.name, &reports));
            results.reports.extend(reports);
        }
        progress(done, total, "done");
        Ok(results)
    }
}

impl Row {
    /// The row of `task` over its trials' reports.
    pub fn of(task: &str, reports: &[Report]) -> Row {
        let n = reports.len().max(1) as f64;
        Row {
            task: task.to_string(),
            successes: reports.iter().filter(|r| r.success).count(),
            trials: reports.len(),
            planning_s: reports.iter().map(|r| r.times.planning_s).sum::<f64>() / n,
            execution_s: reports.iter().map(|r| r.times.execution_sim_s).sum::<f64>() / n,
            recoveries: reports
                .iter()
                .filter_map(|r| r.closed_loop.as_ref())
                .map(|l| l.recoveries)
                .sum(),
            tick_p95_s: trex_geometry::median(
                &mut reports
                    .iter()
                    .filter_map(|r| r.closed_loop.as_ref())
                    .filter(|l| l.ticks > 0)
                    .map(|l| l.tick_p95_s)
                    .collect::<Vec<_>>(),
            ),
        }
    }

    /// The row as JSON (`bench --json`'s `tasks`).
    pub fn to_json(&self) -> Value {
        json!({"task": self.task, "successes": self.successes, "trials": self.trials,
               "mean_planning_s": self.planning_s, "mean_execution_sim_s": self.execution_s,
               "recoveries": self.recoveries, "median_tick_p95_s": self.tick_p95_s})
    }
}

impl Results {
    /// The table, a total line, and every failure with its phase and cause; `fixed_tool`
    /// names the ablation's tool in a heading.
    pub fn table(&self, fixed_tool: Option<&str>) -> String {
        let mut s = String::new();
        if let Some(tool) = fixed_tool {
            let _ = writeln!(s, "w/o toolkit: every tool choice replaced by {tool}");
        }
        let _ = writeln!(
            s,
            "{:<28} {:>9} {:>14} {:>16} {:>11} {:>14}",
            "task", "success", "planning (s)", "execution (s)", "recoveries", "tick p95 (ms)"
        );
        for r in &self.rows {
            let tick = r
                .tick_p95_s
                .map_or_else(|| "-".to_string(), |t| format!("{:.1}", t * 1e3));
            let _ = writeln!(
                s,
                "{:<28} {:>4}/{:<4} {:>14.2} {:>16.1} {:>11} {:>14}",
                r.task, r.successes, r.trials, r.planning_s, r.execution_s, r.recoveries, tick
            );
        }
        let successes: usize = self.rows.iter().map(|r| r.successes).sum();
        let trials: usize = self.rows.iter().map(|r| r.trials).sum();
        let n = self.rows.len().max(1) as f64;
        let _ = writeln!(
            s,
            "{:<28} {:>4}/{:<4} {:>14.2} {:>16.1} {:>11}",
            "total",
            successes,
            trials,
            self.rows.iter().map(|r| r.planning_s).sum::<f64>() / n,
            self.rows.iter().map(|r| r.execution_s).sum::<f64>() / n,
            self.rows.iter().map(|r| r.recoveries).sum::<usize>()
        );
        // Every failure, once per task and cause: a task that cannot run a way (a policy
        // open loop) says so once, with the seeds it applies to.
        let mut failures: Vec<(&str, String, Vec<u64>)> = Vec::new();
        for r in self.reports.iter().filter(|r| !r.success) {
            if let Some(f) = &r.failure {
                let cause = format!("{:?}: {}", f.phase, f.reason);
                let seed = r.seed.unwrap_or(0);
                match failures
                    .iter_mut()
                    .find(|(task, c, _)| *task == r.task && *c == cause)
                {
                    Some((_, _, seeds)) => seeds.push(seed),
                    None => failures.push((&r.task, cause, vec![seed])),
                }
            }
        }
        for (task, cause, seeds) in failures {
            let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
            let label = if seeds.len() == 1 { "seed" } else { "seeds" };
            let _ = writeln!(s, "  {task} {label} {}: {cause}", seeds.join(", "));
        }
        s
    }

    /// `bench --json`: the settings, the table's rows and every report.
    pub fn to_json(&self, trials: u32, seed: u64, fixed_tool: Option<&str>) -> Value {
        json!({
            "trials": trials,
            "seed": seed,
            "fixed_tool": fixed_tool,
            "tasks": self.rows.iter().map(Row::to_json).collect::<Vec<_>>(),
            "reports": self.reports,
        })
    }
}

//! Seeded randomised trials of simulated tasks, summed up like the paper's Table 1: per task,
//! successes, mean planning time and mean (simulated) execution time; every failure with its
//! phase and cause. Several plan variants of each task (the adaptive plan and the paper's
//! baselines written as plans, [`crate::tasks::Variant`]) run side by side; a variant whose
//! toolkit cannot express a task says so once, and runs nothing.

use crate::pipeline::{Pipeline, PipelineError, Report};
use crate::planner::Planner;
use crate::tasks::Task;
use serde_json::{Value, json};
use std::fmt::Write;
use std::path::PathBuf;

/// How one variant's trials of a task are planned.
pub enum Planning<'a> {
    /// Every trial asks this planner on its own first frame.
    Planner(Box<dyn Planner + 'a>),
    /// The variant's toolkit cannot express the task: the reason. No trial runs.
    CannotExpress(String),
}

/// One variant of a task: its name (a column of the table) and how it plans.
pub struct Entry<'a> {
    /// The variant's name, e.g. `adaptive`, `points-only`, `rekep`, `vlm`.
    pub variant: String,
    /// Its planner, or why it has none.
    pub planning: Planning<'a>,
}

/// What to run: each task's variants `trials` times each, trial `i` randomised by `seed + i`.
pub struct Bench<'a> {
    /// The pipeline every trial runs.
    pub pipeline: Pipeline<'a>,
    /// The tasks, each with its variants, in the order of the table's columns.
    pub tasks: Vec<(Task, Vec<Entry<'a>>)>,
    /// Trials per task and variant.
    pub trials: u32,
    /// The first trial's seed.
    pub seed: u64,
    /// Write each trial's products to `out/<task>-<trial>/` (the `adaptive` variant) or
    /// `out/<task>.<variant>-<trial>/`.
    pub out: Option<PathBuf>,
}

/// One task's line of the table, for one variant.
#[derive(Debug, Clone)]
pub struct Row {
    /// The task's name.
    pub task: String,
    /// The variant's name.
    pub variant: String,
    /// Why the variant cannot express the task (then no trial ran).
    pub cannot_express: Option<String>,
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

/// One trial: the variant that planned it and its report.
#[derive(Debug, Clone)]
pub struct Trial {
    /// The variant's name.
    pub variant: String,
    /// The trial's report.
    pub report: Report,
}

/// Every trial's report and the table over them.
pub struct Results {
    /// One row per task and variant, in the order run.
    pub rows: Vec<Row>,
    /// Every trial, task by task and variant by variant.
    pub trials: Vec<Trial>,
}

impl Bench<'_> {
    /// Runs every trial; `progress(done, total, task)` is told before each and at the end.
    pub fn run(
        &self,
        progress: &mut dyn FnMut(usize, usize, &str),
    ) -> Result<Results, PipelineError> {
        let runnable = self
            .tasks
            .iter()
            .flat_map(|(_, entries)| entries)
            .filter(|e| matches!(e.planning, Planning::Planner(_)))
            .count();
        let total = runnable * self.trials as usize;
        let mut done = 0;
        let mut results = Results {
            rows: Vec::new(),
            trials: Vec::new(),
        };
        for (task, entries) in &self.tasks {
            let scene = &task.scene;
            for entry in entries {
                let planner = match &entry.planning {
                    Planning::Planner(planner) => planner,
                    Planning::CannotExpress(reason) => {
                        results
                            .rows
                            .push(Row::cannot_express(&scene.name, &entry.variant, reason));
                        continue;
                    }
                };
                let label = if entry.variant == "adaptive" {
                    scene.name.clone()
                } else {
                    format!("{}.{}", scene.name, entry.variant)
                };
                let mut reports = Vec::new();
                for trial in 0..self.trials {
                    progress(done, total, &label);
                    let seed = self.seed.wrapping_add(u64::from(trial));
                    let out = self
                        .out
                        .as_ref()
                        .map(|d| d.join(format!("{label}-{trial}")));
                    let report = self.pipeline.run_scene(
                        scene,
                        Some(seed),
                        planner.as_ref(),
                        out.as_deref(),
                    )?;
                    done += 1;
                    reports.push(report);
                }
                let mut row = Row::of(&scene.name, &reports);
                row.variant = entry.variant.clone();
                results.rows.push(row);
                results
                    .trials
                    .extend(reports.into_iter().map(|report| Trial {
                        variant: entry.variant.clone(),
                        report,
                    }));
            }
        }
        progress(done, total, "done");
        Ok(results)
    }
}

impl Row {
    /// The row of `task` over its trials' reports (variant `adaptive`).
    pub fn of(task: &str, reports: &[Report]) -> Row {
        let n = reports.len().max(1) as f64;
        Row {
            task: task.to_string(),
            variant: "adaptive".to_string(),
            cannot_express: None,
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

    /// The row of a variant that cannot express `task`: no trials.
    pub fn cannot_express(task: &str, variant: &str, reason: &str) -> Row {
        Row {
            cannot_express: Some(reason.to_string()),
            variant: variant.to_string(),
            ..Row::of(task, &[])
        }
    }

    /// The row as JSON (`bench --json`'s `tasks`).
    pub fn to_json(&self) -> Value {
        json!({"task": self.task, "variant": self.variant,
               "cannot_express": self.cannot_express,
               "successes": self.successes, "trials": self.trials,
               "mean_planning_s": self.planning_s, "mean_execution_sim_s": self.execution_s,
               "recoveries": self.recoveries, "median_tick_p95_s": self.tick_p95_s})
    }
}

impl Results {
    /// The variants in the order of the table's columns.
    pub fn variants(&self) -> Vec<&str> {
        let mut variants: Vec<&str> = Vec::new();
        for r in &self.rows {
            if !variants.contains(&r.variant.as_str()) {
                variants.push(&r.variant);
            }
        }
        variants
    }

    /// The table, a total line, and every failure with its phase and cause; `fixed_tool`
    /// names the ablation's tool in a heading. One variant: a row per task with its
    /// recoveries and ticks; several: the variants side by side (successes, mean planning
    /// and execution time), a "cannot express" cell where a variant has no plan, its reason
    /// once under the table.
    pub fn table(&self, fixed_tool: Option<&str>) -> String {
        let mut s = String::new();
        if let Some(tool) = fixed_tool {
            let _ = writeln!(s, "every tool choice replaced by {tool}");
        }
        let variants = self.variants();
        if variants.len() > 1 {
            self.side_by_side(&mut s, &variants);
        } else {
            if let Some(v) = variants.first().filter(|v| **v != "adaptive") {
                let _ = writeln!(s, "variant: {v}");
            }
            self.one_variant(&mut s);
        }
        // Every failure, once per task, variant and cause: a task that cannot run a way (a
        // policy open loop) says so once, with the seeds it applies to.
        let several = variants.len() > 1;
        let mut failures: Vec<(String, String, Vec<u64>)> = Vec::new();
        for t in self.trials.iter().filter(|t| !t.report.success) {
            let r = &t.report;
            if let Some(f) = &r.failure {
                let cause = format!("{:?}: {}", f.phase, f.reason);
                let who = if several {
                    format!("{} ({})", r.task, t.variant)
                } else {
                    r.task.clone()
                };
                let seed = r.seed.unwrap_or(0);
                match failures
                    .iter_mut()
                    .find(|(w, c, _)| *w == who && *c == cause)
                {
                    Some((_, _, seeds)) => seeds.push(seed),
                    None => failures.push((who, cause, vec![seed])),
                }
            }
        }
        for (who, cause, seeds) in failures {
            let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
            let label = if seeds.len() == 1 { "seed" } else { "seeds" };
            let _ = writeln!(s, "  {who} {label} {}: {cause}", seeds.join(", "));
        }
        s
    }

    fn one_variant(&self, s: &mut String) {
        let _ = writeln!(
            s,
            "{:<28} {:>9} {:>14} {:>16} {:>11} {:>14}",
            "task", "success", "planning (s)", "execution (s)", "recoveries", "tick p95 (ms)"
        );
        for r in &self.rows {
            if let Some(reason) = &r.cannot_express {
                let _ = writeln!(s, "{:<28} cannot express: {reason}", r.task);
                continue;
            }
            let tick = r
                .tick_p95_s
                .map_or_else(|| "-".to_string(), |t| format!("{:.1}", t * 1e3));
            let _ = writeln!(
                s,
                "{:<28} {:>4}/{:<4} {:>14.2} {:>16.1} {:>11} {:>14}",
                r.task, r.successes, r.trials, r.planning_s, r.execution_s, r.recoveries, tick
            );
        }
        let run: Vec<&Row> = self
            .rows
            .iter()
            .filter(|r| r.cannot_express.is_none())
            .collect();
        let (successes, trials, planning, execution) = totals(&run);
        let _ = writeln!(
            s,
            "{:<28} {:>4}/{:<4} {:>14.2} {:>16.1} {:>11}",
            "total",
            successes,
            trials,
            planning,
            execution,
            run.iter().map(|r| r.recoveries).sum::<usize>()
        );
    }

    fn side_by_side(&self, s: &mut String, variants: &[&str]) {
        const CELL: usize = 29;
        let mut line = format!("{:<26}", "");
        for v in variants {
            let _ = write!(line, " | {v:<CELL$}");
        }
        let _ = writeln!(s, "{}", line.trim_end());
        let mut line = format!("{:<26}", "task");
        for _ in variants {
            let _ = write!(
                line,
                " | {:>9} {:>9} {:>9}",
                "success", "plan (s)", "exec (s)"
            );
        }
        let _ = writeln!(s, "{line}");
        let mut tasks: Vec<&str> = Vec::new();
        for r in &self.rows {
            if !tasks.contains(&r.task.as_str()) {
                tasks.push(&r.task);
            }
        }
        let mut notes: Vec<String> = Vec::new();
        for task in &tasks {
            let mut line = format!("{task:<26}");
            for v in variants {
                let row = self
                    .rows
                    .iter()
                    .find(|r| r.task == *task && r.variant == *v);
                let cell = match row {
                    None => "-".to_string(),
                    Some(r) => match &r.cannot_express {
                        Some(reason) => {
                            notes.push(format!("{task}, {v}: cannot express: {reason}"));
                            format!("cannot express [{}]", notes.len())
                        }
                        None => format!(
                            "{:>9} {:>9.2} {:>9.1}",
                            format!("{}/{}", r.successes, r.trials),
                            r.planning_s,
                            r.execution_s
                        ),
                    },
                };
                let _ = write!(line, " | {cell:<CELL$}");
            }
            let _ = writeln!(s, "{}", line.trim_end());
        }
        let mut line = format!("{:<26}", "total");
        for v in variants {
            let run: Vec<&Row> = self
                .rows
                .iter()
                .filter(|r| r.variant == *v && r.cannot_express.is_none())
                .collect();
            let (successes, trials, planning, execution) = totals(&run);
            let _ = write!(
                line,
                " | {:>9} {:>9.2} {:>9.1}",
                format!("{successes}/{trials}"),
                planning,
                execution
            );
        }
        let _ = writeln!(s, "{line}");
        for (i, note) in notes.iter().enumerate() {
            let _ = writeln!(s, "[{}] {note}", i + 1);
        }
    }

    /// `bench --json`: the settings, the table's rows (one per task and variant) and every
    /// report (with the variant that planned it).
    pub fn to_json(&self, trials: u32, seed: u64, fixed_tool: Option<&str>) -> Value {
        let reports: Vec<Value> = self
            .trials
            .iter()
            .map(|t| {
                let mut report = serde_json::to_value(&t.report).unwrap_or(Value::Null);
                if let Value::Object(fields) = &mut report {
                    fields.insert("variant".into(), Value::String(t.variant.clone()));
                }
                report
            })
            .collect();
        json!({
            "trials": trials,
            "seed": seed,
            "fixed_tool": fixed_tool,
            "variants": self.variants(),
            "tasks": self.rows.iter().map(Row::to_json).collect::<Vec<_>>(),
            "reports": reports,
        })
    }
}

/// Successes, trials and the mean planning and execution time over `rows` (means of the
/// rows' means).
fn totals(rows: &[&Row]) -> (usize, usize, f64, f64) {
    let n = rows.len().max(1) as f64;
    (
        rows.iter().map(|r| r.successes).sum(),
        rows.iter().map(|r| r.trials).sum(),
        rows.iter().map(|r| r.planning_s).sum::<f64>() / n,
        rows.iter().map(|r| r.execution_s).sum::<f64>() / n,
    )
}

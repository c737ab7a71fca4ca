//! Tasks for the simulator: a scene and, usually, the plan that solves it. The bundled ones
//! (`host/tasks/scenes/<task>.toml` with `host/tasks/plans/<task>.json`) are compiled into the
//! library, so `demo` and `bench` work from any directory; any other scene file is read from
//! disk with the plan its `[task] plan` names.

use std::path::{Path, PathBuf};
use trex_plan::Plan;
use trex_sim::{Scene, SceneError};

/// A bundled task as compiled in (see `build.rs`).
struct Bundled {
    name: &'static str,
    scene: &'static str,
    plan: Option<&'static str>,
}

const BUNDLED: &[Bundled] = include!(concat!(env!("OUT_DIR"), "/tasks.rs"));

/// Where a task's plan comes from.
#[derive(Debug, Clone)]
enum PlanSource {
    Bundled(&'static str),
    File(PathBuf),
    None,
}

/// A scene to run and where its plan is.
#[derive(Debug, Clone)]
pub struct Task {
    /// The scene, with its name (the bundled task's, or the file's stem).
    pub scene: Scene,
    plan: PlanSource,
}

/// Why a task cannot be had.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// Neither a bundled task nor an existing scene file.
    #[error("no task '{name}' ({looked}); the bundled tasks are: {known}")]
    Unknown {
        /// What was asked for.
        name: String,
        /// Where it was looked for.
        looked: String,
        /// The bundled tasks' names.
        known: String,
    },
    /// The scene file is unreadable or invalid.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The scene names no plan and none was given.
    #[error("{file} names no plan ([task] plan = \"…\"); give --plan FILE or --vlm")]
    NoPlan {
        /// The scene file.
        file: String,
    },
    /// The plan is unreadable.
    #[error(transparent)]
    PlanFile(#[from] trex_plan::PlanError),
    /// The plan is structurally wrong.
    #[error("{file}: {}", problems.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    PlanProblems {
        /// The plan file (or the bundled plan's name).
        file: String,
        /// What is wrong with it, by stage and field.
        problems: Vec<trex_plan::PlanProblem>,
    },
}

/// The bundled tasks' names, sorted.
pub fn names() -> Vec<&'static str> {
    BUNDLED.iter().map(|b| b.name).collect()
}

/// A bundled task by name, or a scene file by path (a name ending in `.toml` or with a `/`).
pub fn load(task: &str) -> Result<Task, TaskError> {
    let is_path = task.ends_with(".toml") || task.contains('/');
    if !is_path && let Some(bundled) = BUNDLED.iter().find(|b| b.name == task) {
        return bundled_task(bundled);
    }
    let path = Path::new(task);
    if !is_path || !path.is_file() {
        return Err(TaskError::Unknown {
            name: task.to_string(),
            looked: if is_path {
                format!("{} does not exist", path.display())
            } else {
                "not a bundled task".to_string()
            },
            known: names().join(", "),
        });
    }
    let scene = Scene::load(path)?;
    let plan = match scene.task.as_ref().and_then(|t| t.plan.clone()) {
        Some(file) => PlanSource::File(file),
        None => PlanSource::None,
    };
    Ok(Task { scene, plan })
}

fn bundled_task(bundled: &Bundled) -> Result<Task, TaskError> {
    // Relative paths in a bundled scene would resolve against this made-up directory: the
    // bundled scenes name none but their plan, which is compiled in beside them.
    let file = Path::new("bundled").join(format!("{}.toml", bundled.name));
    let scene = Scene::parse(&file, bundled.scene)?;
    let plan = match bundled.plan {
        Some(text) => PlanSource::Bundled(text),
        None => PlanSource::None,
    };
    Ok(Task { scene, plan })
}

impl Task {
    /// The task's own plan, checked for structural problems.
    pub fn plan(&self) -> Result<Plan, TaskError> {
        match &self.plan {
            PlanSource::Bundled(text) => {
                let name = format!("the bundled plan of {}", self.scene.name);
                checked(&name, Plan::from_json_str(&name, text))
            }
            PlanSource::File(file) => checked(&file.display().to_string(), Plan::from_file(file)),
            PlanSource::None => Err(TaskError::NoPlan {
                file: self.scene.file.display().to_string(),
            }),
        }
    }
}

/// A plan file, checked for structural problems (the checks that need no registry).
pub fn read_plan(file: &Path) -> Result<Plan, TaskError> {
    checked(&file.display().to_string(), Plan::from_file(file))
}

fn checked(name: &str, plan: Result<Plan, trex_plan::PlanError>) -> Result<Plan, TaskError> {
    let plan = plan?;
    let problems = plan.problems();
    if problems.is_empty() {
        Ok(plan)
    } else {
        Err(TaskError::PlanProblems {
            file: name.to_string(),
            problems,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bundled_task_has_its_scene_and_a_valid_plan() {
        let names = names();
        assert!(names.len() >= 10, "{names:?}");
        for name in names {
            let task = load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(task.scene.name, name);
            task.plan().unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }

    #[test]
    fn a_bundled_scene_names_the_plan_it_is_bundled_with() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/scenes");
        for name in names() {
            let file = dir.join(format!("{name}.toml"));
            let scene = Scene::load(&file).unwrap_or_else(|e| panic!("{e}"));
            let named = scene.task.and_then(|t| t.plan).expect("a plan");
            let bundled = dir.join(format!("../plans/{name}.json"));
            assert_eq!(named, bundled, "{name}");
        }
    }

    #[test]
    fn the_prompts_worked_example_is_the_bundled_stacking_plan() {
        let prompts = trex_cog::Prompts::builtin();
        let examples = prompts.template("examples.md").expect("examples.md");
        let start = examples.find("```json\n").expect("a JSON block") + "```json\n".len();
        let end = start + examples[start..].find("\n```").expect("its end");
        let example = Plan::from_json_str("examples.md", &examples[start..end]).unwrap();
        assert_eq!(example, load("stack-blocks").unwrap().plan().unwrap());
    }

    #[test]
    fn an_unknown_task_lists_the_bundled_ones() {
        let e = load("no-such-task").unwrap_err().to_string();
        assert!(
            e.contains("stack-blocks") && e.contains("no-such-task"),
            "{e}"
        );
        let e = load("missing/scene.toml").unwrap_err().to_string();
        assert!(e.contains("missing/scene.toml does not exist"), "{e}");
    }
}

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

/// A bundled plan variant as compiled in: `plans/<task>.<variant>.json`.
struct BundledVariant {
    task: &'static str,
    variant: &'static str,
    text: &'static str,
}

/// `plans/<task>.<variant>.json`, compiled in from this crate's own directory. (Listed here
/// rather than by `build.rs`: a build script's output directory is shared by every checkout
/// that builds into one target directory, a file named here is not.)
macro_rules! variant {
    ($task:literal, $variant:literal) => {
        BundledVariant {
            task: $task,
            variant: $variant,
            text: include_str!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/tasks/plans/",
                $task,
                ".",
                $variant,
                ".json"
            )),
        }
    };
}

/// Every bundled variant file (`cli/tests/variants.rs` checks that none in `plans/` is left
/// out).
const VARIANTS: &[BundledVariant] = &[
    variant!("blocks-in-box-ordered", "points-only"),
    variant!("blocks-in-box-ordered", "rekep"),
    variant!("close-laptop", "points-only"),
    variant!("close-laptop", "rekep"),
    variant!("hammer-button", "points-only"),
    variant!("hammer-button", "rekep"),
    variant!("insert-tools", "points-only"),
    variant!("insert-tools", "rekep"),
    variant!("open-drawer-if-closed", "points-only"),
    variant!("open-drawer-if-closed", "rekep"),
    variant!("open-bottle", "points-only"),
    variant!("open-bottle", "rekep"),
    variant!("open-drawer", "points-only"),
    variant!("open-drawer", "rekep"),
    variant!("pack-shoes", "points-only"),
    variant!("pack-shoes", "rekep"),
    variant!("plush-toys-upright", "points-only"),
    variant!("plush-toys-upright", "rekep"),
    variant!("pour", "points-only"),
    variant!("pour", "rekep"),
    variant!("recycle-can", "points-only"),
    variant!("recycle-can", "rekep"),
    variant!("stack-blocks", "points-only"),
    variant!("stack-blocks", "rekep"),
    variant!("sweep-trash", "points-only"),
    variant!("sweep-trash", "rekep"),
    variant!("toys-in-box", "points-only"),
    variant!("toys-in-box", "rekep"),
];

/// Who planned a task: the adaptive planner with the whole registry (the task's own plan), or
/// a VLM restricted to one toolkit, the paper's baselines written as plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// The task's own plan (`plans/<task>.json`): any tool of the registry.
    Adaptive,
    /// "w/o Toolkit (SP)": the simplest point extractor, `CenterPointExtractor`, only;
    /// constraints over centre points (`plans/<task>.points-only.json`).
    PointsOnly,
    /// ReKep: `SemanticKeypointExtractor` only; constraints over keypoints, selected by
    /// where they lie (`plans/<task>.rekep.json`).
    Rekep,
}

impl Variant {
    /// Every variant, in the table's order.
    pub const ALL: [Variant; 3] = [Variant::Adaptive, Variant::PointsOnly, Variant::Rekep];

    /// The name `bench --variant` takes and the file suffix.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Adaptive => "adaptive",
            Variant::PointsOnly => "points-only",
            Variant::Rekep => "rekep",
        }
    }

    /// The variant named `name`, or an error listing the known ones.
    pub fn parse(name: &str) -> Result<Variant, TaskError> {
        Variant::ALL
            .into_iter()
            .find(|v| v.name() == name)
            .ok_or_else(|| TaskError::UnknownVariant {
                name: name.to_string(),
                known: Variant::ALL.map(Variant::name).join(", "),
            })
    }

    /// The tools a plan of this variant may choose (none: any registered tool).
    pub fn toolkit(self) -> Option<&'static [&'static str]> {
        match self {
            Variant::Adaptive => None,
            Variant::PointsOnly => Some(&["CenterPointExtractor"]),
            Variant::Rekep => Some(&["SemanticKeypointExtractor"]),
        }
    }
}

/// A variant plan's tool choice outside the variant's toolkit.
#[derive(Debug, thiserror::Error)]
#[error(
    "{file}: stage '{stage}' chooses {tool} for '{object}', outside the {variant} toolkit ({toolkit})"
)]
pub struct OutsideToolkit {
    /// The variant file.
    pub file: String,
    /// The variant.
    pub variant: &'static str,
    /// The stage that chooses it.
    pub stage: String,
    /// The object it is chosen for.
    pub object: String,
    /// The tool.
    pub tool: String,
    /// The tools the variant allows.
    pub toolkit: String,
}

/// A variant's plan for a task, or why its toolkit cannot express the task.
#[derive(Debug, Clone)]
pub enum VariantPlan {
    /// The plan, checked for structural problems and for tools outside the toolkit.
    Plan(Plan),
    /// The toolkit cannot express the task: the reason, in words.
    CannotExpress(String),
}

/// A variant file that says the toolkit cannot express the task.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Inexpressible {
    cannot_express: String,
}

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
    /// `bench --variant` names no known variant.
    #[error("no plan variant '{name}'; the variants are: {known}")]
    UnknownVariant {
        /// What was asked for.
        name: String,
        /// The known variants.
        known: String,
    },
    /// The task has no plan of this variant.
    #[error("{task} has no {variant} plan ({looked})")]
    NoVariant {
        /// The task.
        task: String,
        /// The variant.
        variant: &'static str,
        /// Where it was looked for.
        looked: String,
    },
    /// A variant plan chooses a tool outside its variant's toolkit.
    #[error(transparent)]
    OutsideToolkit(Box<OutsideToolkit>),
    /// A variant file's `cannot_express` reason is empty.
    #[error("{file}: cannot_express needs a reason")]
    EmptyReason {
        /// The variant file.
        file: String,
    },
    /// A variant file cannot be read.
    #[error("{file}: {source}")]
    VariantFile {
        /// The variant file.
        file: String,
        /// Why it cannot be read.
        source: std::io::Error,
    },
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

impl Task {
    /// The plan of `variant`: the task's own for [`Variant::Adaptive`]; otherwise the bundled
    /// `plans/<task>.<variant>.json`, or for a task read from a scene file, the file
    /// `<plan stem>.<variant>.json` beside its plan. A variant file holds a plan (checked for
    /// structural problems and for tools outside the toolkit) or `{"cannot_express":
    /// "reason"}`.
    pub fn variant(&self, variant: Variant) -> Result<VariantPlan, TaskError> {
        let Some(toolkit) = variant.toolkit() else {
            return self.plan().map(VariantPlan::Plan);
        };
        let (file, text) = match &self.plan {
            PlanSource::Bundled(_) => {
                let found = VARIANTS
                    .iter()
                    .find(|v| v.task == self.scene.name && v.variant == variant.name());
                match found {
                    Some(v) => (
                        format!("the bundled {} plan of {}", variant.name(), self.scene.name),
                        v.text.to_string(),
                    ),
                    None => {
                        return Err(TaskError::NoVariant {
                            task: self.scene.name.clone(),
                            variant: variant.name(),
                            looked: "none is bundled".into(),
                        });
                    }
                }
            }
            PlanSource::File(plan) => {
                let stem = plan.file_stem().map_or_else(
                    || self.scene.name.clone(),
                    |s| s.to_string_lossy().into_owned(),
                );
                let path = plan.with_file_name(format!("{stem}.{}.json", variant.name()));
                let file = path.display().to_string();
                match std::fs::read_to_string(&path) {
                    Ok(text) => (file, text),
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                        return Err(TaskError::NoVariant {
                            task: self.scene.name.clone(),
                            variant: variant.name(),
                            looked: format!("{file} does not exist"),
                        });
                    }
                    Err(source) => return Err(TaskError::VariantFile { file, source }),
                }
            }
            PlanSource::None => {
                return Err(TaskError::NoPlan {
                    file: self.scene.file.display().to_string(),
                });
            }
        };
        if let Ok(Inexpressible { cannot_express }) = serde_json::from_str(&text) {
            if cannot_express.trim().is_empty() {
                return Err(TaskError::EmptyReason { file });
            }
            return Ok(VariantPlan::CannotExpress(cannot_express));
        }
        let plan = checked(&file, Plan::from_json_str(&file, &text))?;
        for stage in &plan.stages {
            for choice in &stage.tools {
                if !toolkit.contains(&choice.tool.as_str()) {
                    return Err(TaskError::OutsideToolkit(Box::new(OutsideToolkit {
                        file,
                        variant: variant.name(),
                        stage: stage.name.clone(),
                        object: choice.object.clone(),
                        tool: choice.tool.clone(),
                        toolkit: toolkit.join(", "),
                    })));
                }
            }
        }
        Ok(VariantPlan::Plan(plan))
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

//! Where a plan with policies is: which stage runs next, and for which element of a repeat.
//!
//! The executor owns the robot, the camera and the solver; the cursor owns only the plan's
//! control flow, so that it can be tested without any of them. At each stage the executor
//! asks [`Cursor::needs_decision`]; if so it perceives the stage's objects, calls the stage's
//! [`Policy::decide`](crate::Policy::decide) and hands the [`Action`] to [`Cursor::apply`].
//! It then runs [`Cursor::stage`] (the stage with `"{item}"` filled in) with
//! [`Cursor::item`] bound as `reps.item`, and calls [`Cursor::advance`] when the stage is done
//! (or [`Cursor::jump`] to back off to an earlier stage after a failure).

use trex_plan::{Plan, Stage};

use crate::{Action, ITEM};

/// A repeated block being run: stages `first..=last`, once per element.
#[derive(Clone, Debug, PartialEq)]
struct Block {
    first: usize,
    last: usize,
    items: Vec<String>,
    /// The element being run.
    k: usize,
}

/// What applying a decision came to.
#[derive(Clone, Debug, PartialEq)]
pub enum Applied {
    /// Run the stage the cursor is at now (it may have moved).
    Continue,
    /// The plan is finished, for this reason.
    Finished(String),
}

/// Why a decision cannot be applied (a name computed at run time that validation could not
/// see).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CursorError {
    /// `go_to` or `repeat(…, through)` named a stage the plan does not have.
    #[error(
        "stage \"{stage}\": the policy named the stage '{named}', which the plan does not have"
    )]
    UnknownStage {
        /// The stage whose policy decided.
        stage: String,
        /// The name it gave.
        named: String,
    },
    /// `repeat(…, through)` named a stage before the one deciding.
    #[error(
        "stage \"{stage}\": the policy's repeat ends at '{named}', before the stage itself; a block runs forwards"
    )]
    BackwardsBlock {
        /// The stage whose policy decided.
        stage: String,
        /// The name it gave.
        named: String,
    },
}

/// The position in a plan: a stage index and the repeat, if any, it runs in.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cursor {
    index: usize,
    block: Option<Block>,
    finished: bool,
}

impl Cursor {
    /// At the plan's first stage.
    pub fn new() -> Cursor {
        Cursor::default()
    }

    /// The index of the stage to run next.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Whether the plan is done: finished by a policy or past its last stage.
    pub fn done(&self, plan: &Plan) -> bool {
        self.finished || self.index >= plan.stages.len()
    }

    /// Whether the stage at the cursor has a policy to consult now: it has one, and the
    /// cursor is not already running the block that policy started (a repeat decides once,
    /// then runs its block for every element).
    pub fn needs_decision(&self, plan: &Plan) -> bool {
        let Some(stage) = plan.stages.get(self.index) else {
            return false;
        };
        stage.policy.is_some() && self.block.as_ref().is_none_or(|b| b.first != self.index)
    }

    /// The element of the repeat being run, if any: `reps.item` for the stage's code.
    pub fn item(&self) -> Option<&str> {
        self.block.as_ref().map(|b| b.items[b.k].as_str())
    }

    /// The stage at the cursor, with `"{item}"` replaced by the element being run (as is
    /// when there is none).
    pub fn stage(&self, plan: &Plan) -> Option<Stage> {
        let stage = plan.stages.get(self.index)?;
        Some(match self.item() {
            Some(item) => instantiate(stage, item),
            None => stage.clone(),
        })
    }

    /// Carries out the decision of the stage at the cursor.
    pub fn apply(&mut self, plan: &Plan, action: &Action) -> Result<Applied, CursorError> {
        let here = plan.stages.get(self.index).map_or("", |s| s.name.as_str());
        let find = |named: &str| {
            plan.stages
                .iter()
                .position(|s| s.name == named)
                .ok_or_else(|| CursorError::UnknownStage {
                    stage: here.to_string(),
                    named: named.to_string(),
                })
        };
        match action {
            Action::Run => {}
            Action::Repeat { items, through } => {
                let last = match through {
                    Some(name) => find(name)?,
                    None => self.index,
                };
                if last < self.index {
                    return Err(CursorError::BackwardsBlock {
                        stage: here.to_string(),
                        named: through.clone().unwrap_or_default(),
                    });
                }
                if items.is_empty() {
                    // Nothing to repeat for: the block is skipped.
                    self.block = None;
                    self.index = last + 1;
                } else {
                    self.block = Some(Block {
                        first: self.index,
                        last,
                        items: items.clone(),
                        k: 0,
                    });
                }
            }
            Action::Goto(name) => {
                let to = find(name)?;
                self.jump(to);
            }
            Action::Finish(why) => {
                self.finished = true;
                return Ok(Applied::Finished(why.clone()));
            }
        }
        Ok(Applied::Continue)
    }

    /// The stage at the cursor is done: on to the next, or back to the block's first stage
    /// for its next element.
    pub fn advance(&mut self) {
        if let Some(block) = self.block.as_mut()
            && self.index == block.last
        {
            block.k += 1;
            if block.k < block.items.len() {
                self.index = block.first;
                return;
            }
            self.block = None;
        }
        self.index += 1;
    }

    /// Continues at stage `index` (a `go_to`, or a back-off after a failure): inside the
    /// running block it keeps its element, outside it leaves the block.
    pub fn jump(&mut self, index: usize) {
        if self
            .block
            .as_ref()
            .is_some_and(|b| index < b.first || index > b.last)
        {
            self.block = None;
        }
        self.index = index;
    }
}

/// `stage` run for `item`: `"{item}"` in its grasp, its tools' objects and its constraints'
/// objects replaced by the element's name.
pub fn instantiate(stage: &Stage, item: &str) -> Stage {
    let fill = |s: &str| s.replace(ITEM, item);
    let mut out = stage.clone();
    out.grasp = stage.grasp.as_deref().map(fill);
    for tool in &mut out.tools {
        tool.object = fill(&tool.object);
    }
    for constraint in &mut out.constraints {
        for object in &mut constraint.objects {
            *object = fill(object);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(stages: &[(&str, Option<&str>)]) -> Plan {
        let stages: Vec<serde_json::Value> = stages
            .iter()
            .map(|(name, policy)| {
                serde_json::json!({
                    "name": name, "constraints": [],
                    "tools": [{"object": "{item}", "tool": "T"}],
                    "code": "", "grasp": "{item}", "policy": policy,
                })
            })
            .collect();
        serde_json::from_value(serde_json::json!({"instruction": "i", "stages": stages})).unwrap()
    }

    /// The stages a cursor visits under `decide`, with their elements.
    fn walk(plan: &Plan, mut decide: impl FnMut(&str) -> Action) -> (Vec<String>, Option<String>) {
        let mut cursor = Cursor::new();
        let mut visited = Vec::new();
        let mut finished = None;
        while !cursor.done(plan) && visited.len() < 50 {
            if cursor.needs_decision(plan) {
                let name = plan.stages[cursor.index()].name.clone();
                if let Applied::Finished(why) = cursor.apply(plan, &decide(&name)).unwrap() {
                    finished = Some(why);
                    break;
                }
                if cursor.done(plan) {
                    break;
                }
            }
            let stage = cursor.stage(plan).unwrap();
            visited.push(match cursor.item() {
                Some(item) => format!("{}:{item}:{}", stage.name, stage.grasp.unwrap()),
                None => stage.name,
            });
            cursor.advance();
        }
        (visited, finished)
    }

    #[test]
    fn a_repeat_runs_its_block_once_per_element_and_decides_once() {
        let plan = plan(&[
            ("choose", Some("p")),
            ("grasp", None),
            ("drop", None),
            ("after", None),
        ]);
        let mut decisions = 0;
        let (visited, finished) = walk(&plan, |_| {
            decisions += 1;
            Action::Repeat {
                items: vec!["duck".into(), "car".into()],
                through: Some("drop".into()),
            }
        });
        assert_eq!(decisions, 1);
        assert_eq!(finished, None);
        assert_eq!(
            visited,
            [
                "choose:duck:duck",
                "grasp:duck:duck",
                "drop:duck:duck",
                "choose:car:car",
                "grasp:car:car",
                "drop:car:car",
                "after"
            ]
        );
    }

    #[test]
    fn an_empty_repeat_skips_its_block() {
        let plan = plan(&[("choose", Some("p")), ("grasp", None), ("after", None)]);
        let (visited, _) = walk(&plan, |_| Action::Repeat {
            items: vec![],
            through: Some("grasp".into()),
        });
        assert_eq!(visited, ["after"]);
    }

    #[test]
    fn go_to_and_finish_move_the_cursor() {
        let plan = plan(&[("check", Some("p")), ("open", None), ("done", None)]);
        let (visited, finished) = walk(&plan, |_| Action::Goto("done".into()));
        assert_eq!(visited, ["done"]);
        assert_eq!(finished, None);
        let (visited, finished) = walk(&plan, |_| Action::Finish("already open".into()));
        assert!(visited.is_empty());
        assert_eq!(finished.as_deref(), Some("already open"));
        let (visited, _) = walk(&plan, |_| Action::Run);
        assert_eq!(visited, ["check", "open", "done"]);
    }

    #[test]
    fn a_name_the_plan_does_not_have_is_an_error_naming_both() {
        let plan = plan(&[("check", Some("p")), ("open", None)]);
        let mut cursor = Cursor::new();
        let err = cursor
            .apply(&plan, &Action::Goto("shut".into()))
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "stage \"check\": the policy named the stage 'shut', which the plan does not have"
        );
        let mut cursor = Cursor::new();
        cursor.jump(1);
        let err = cursor
            .apply(
                &plan,
                &Action::Repeat {
                    items: vec!["a".into()],
                    through: Some("check".into()),
                },
            )
            .unwrap_err();
        assert!(matches!(err, CursorError::BackwardsBlock { .. }), "{err}");
    }

    #[test]
    fn backing_off_inside_a_block_keeps_its_element() {
        let plan = plan(&[("choose", Some("p")), ("grasp", None), ("drop", None)]);
        let mut cursor = Cursor::new();
        cursor
            .apply(
                &plan,
                &Action::Repeat {
                    items: vec!["duck".into(), "car".into()],
                    through: Some("drop".into()),
                },
            )
            .unwrap();
        cursor.advance();
        cursor.advance();
        cursor.advance(); // the duck is done
        cursor.advance(); // choose, for the car
        assert_eq!((cursor.index(), cursor.item()), (1, Some("car")));
        cursor.advance();
        cursor.jump(1); // the drop failed: back to the grasp
        assert_eq!((cursor.index(), cursor.item()), (1, Some("car")));
        cursor.jump(0);
        assert_eq!(cursor.item(), Some("car"));
    }
}

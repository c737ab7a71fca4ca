//! Repair: sending what was wrong back to the VLM, a bounded number of times.
//!
//! Two kinds of repair share one budget (`--repairs N`):
//! * an answer that is not the schema's JSON is asked again in the same conversation (the bad
//!   answer, then `reanswer.md` with the parse error), so the model sees what it wrote;
//! * a plan that parses but fails validation goes back as a fresh `repair.md` call holding the
//!   plan and the numbered problems, answered as a whole plan — in every mode, so that a
//!   problem born in phase 3 can be fixed even though phase 4 was the last call.

use trex_plan::PlanProblem;

use crate::client::{ChatRequest, Message};

/// How many repair calls are left.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    left: u32,
    used: u32,
}

impl Budget {
    /// A budget of `repairs` calls, none used.
    pub fn new(repairs: u32) -> Budget {
        Budget {
            left: repairs,
            used: 0,
        }
    }

    /// Spends one repair; false when none is left.
    pub fn take(&mut self) -> bool {
        if self.left == 0 {
            return false;
        }
        self.left -= 1;
        self.used += 1;
        true
    }

    /// Repairs spent so far.
    pub fn used(&self) -> u32 {
        self.used
    }
}

/// The problems as a numbered list, one per line: `1. stages[0].code: …`.
pub fn problems_text(problems: &[PlanProblem]) -> String {
    problems
        .iter()
        .enumerate()
        .map(|(i, p)| format!("{}. {p}", i + 1))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The same conversation, continued: the unusable answer, then the request to answer again.
pub fn reanswer(request: &ChatRequest, bad_answer: &str, follow_up: String) -> ChatRequest {
    let mut next = request.clone();
    next.messages.push(Message::assistant(bad_answer));
    next.messages.push(Message::user(follow_up));
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_budget_runs_out() {
        let mut budget = Budget::new(2);
        assert!(budget.take());
        assert!(budget.take());
        assert!(!budget.take());
        assert_eq!(budget.used(), 2);
        assert!(!Budget::new(0).take());
    }

    #[test]
    fn problems_are_numbered_one_per_line() {
        let problems = [
            PlanProblem {
                at: "stages[0].code".into(),
                message: "does not compile".into(),
            },
            PlanProblem {
                at: "stages[1].tools[0].tool".into(),
                message: "'X' is not a registered tool".into(),
            },
        ];
        assert_eq!(
            problems_text(&problems),
            "1. stages[0].code: does not compile\n2. stages[1].tools[0].tool: 'X' is not a registered tool"
        );
    }
}

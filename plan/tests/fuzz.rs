//! A bounded fuzz run of the plan reader (`plan.json`): seeded mutations of every bundled
//! task's plan. Reading and checking a plan must never panic; a plan that reads must
//! survive its own writer, and a refusal names the file in a bounded message.

#[path = "../../tests/fuzz/mutate.rs"]
mod mutate;

use std::cell::Cell;
use std::path::Path;
use trex_plan::Plan;

fn bundled_plans() -> Vec<Vec<u8>> {
    mutate::files_in(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../host/tasks/plans"),
        "json",
    )
}

#[test]
fn mutated_plans_are_read_and_checked_or_refused_never_a_panic() {
    let plans = bundled_plans();
    assert!(plans.len() >= 10, "{} bundled plans", plans.len());
    let (read, refused) = (Cell::new(0), Cell::new(0));
    mutate::run(0x706c_616e, 3000, &plans, |bytes| {
        let Ok(text) = std::str::from_utf8(bytes) else {
            return; // Files are read as UTF-8 text before the reader sees them.
        };
        match Plan::from_json_str("fuzzed.json", text) {
            Ok(plan) => {
                let _ = plan.problems();
                let json = serde_json::to_string(&plan).expect("a plan serialises");
                let again =
                    Plan::from_json_str("again.json", &json).expect("its own output reads back");
                assert_eq!(again, plan);
                read.set(read.get() + 1);
            }
            Err(e) => {
                let text = e.to_string();
                assert!(text.starts_with("fuzzed.json"), "{text:.300}");
                mutate::assert_short(&text, 2000);
                refused.set(refused.get() + 1);
            }
        }
    });
    assert!(
        read.get() > 100 && refused.get() > 500,
        "{} read, {} refused",
        read.get(),
        refused.get()
    );
}

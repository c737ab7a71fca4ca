//! A bounded fuzz run of the representations reader (`representations.json`, `solve
//! --reps`): seeded mutations of a valid document with every kind. It must never panic, and
//! whatever it accepts must survive its own writer: `from_json(to_json(r)) == r`.

#[path = "../../tests/fuzz/mutate.rs"]
mod mutate;

use std::cell::Cell;
use trex_constraints::Reps;

const VALID: &str = r#"[{"tool": "CenterPointExtractor", "elapsed_s": 0.004,
 "objects": {
   "red block":  {"kind": "points",  "points": [[0.41, -0.12, 0.025], [0.4, 0.1, 0.2]], "score": 0.9},
   "hammer":     {"kind": "vectors", "vectors": [{"start": [0.5, 0.0, 0.02], "end": [0.5, 0.2, 0.02]}]},
   "plush cat":  {"kind": "pose",    "pose": [[0.0, -1.0, 0.0, 0.3], [1.0, 0.0, 0.0, 0.1], [0.0, 0.0, 1.0, 0.05], [0.0, 0.0, 0.0, 1.0]]},
   "drawer":     {"kind": "state_machine", "states": ["closed", "open"], "current": "closed",
                  "transitions": [{"from": "closed", "to": "open", "trigger": "pull handle"}]},
   "stack":      {"kind": "order",   "order": ["top block", "middle block"]},
   "dog legs":   {"kind": "sub_image", "offset": [10, 20], "size": [64, 48], "path": "legs.png"}}},
 {"tool": "Fine", "objects": {"red block": {"kind": "points", "points": [[0.41, -0.12, 0.03]]}}}]"#;

#[test]
fn mutated_representations_are_read_or_refused_never_a_panic() {
    let inputs = vec![VALID.as_bytes().to_vec()];
    let (read, refused) = (Cell::new(0), Cell::new(0));
    mutate::run(0x7265_7073, 4000, &inputs, |bytes| {
        // The reader's input is parsed JSON; text that is not JSON never reaches it.
        let Ok(value) = serde_json::from_slice::<serde_json::Value>(bytes) else {
            return;
        };
        match Reps::from_json(&value) {
            Ok(reps) => {
                let again = Reps::from_json(&reps.to_json()).expect("its own output reads back");
                assert_eq!(again, reps);
                read.set(read.get() + 1);
            }
            Err(e) => {
                let text = e.to_string();
                mutate::assert_short(&text, 2000);
                refused.set(refused.get() + 1);
            }
        }
    });
    assert!(
        read.get() > 100 && refused.get() > 100,
        "{} read, {} refused",
        read.get(),
        refused.get()
    );
}

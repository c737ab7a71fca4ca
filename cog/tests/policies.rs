//! Policies validated with the plan: the two example plans that need one (an order, a state
//! machine) pass, and each way a policy or its `"{item}"` can be wrong is reported by stage
//! and field.

mod common;

use common::{catalogue, crate_dir, example_plan};
use trex_cog::{Capabilities, Catalogue, CatalogueTool, Plan, validate};
use trex_constraints::Engine;

/// The test catalogue with the two classical tools that give orders and states.
fn catalogue_with_states_and_orders() -> Catalogue {
    let mut catalogue = catalogue();
    catalogue.tools.push(CatalogueTool::new(
        "OcclusionOrderSorter",
        &["rgb_image", "depth_image", "object_list"],
        "order",
    ));
    catalogue.tools.push(CatalogueTool::new(
        "PositionStateEstimator",
        &["rgb_image", "depth_image", "object_list"],
        "state_machine",
    ));
    catalogue
}

fn problems(plan: &Plan) -> Vec<String> {
    validate(
        plan,
        &catalogue_with_states_and_orders(),
        &Capabilities::frame(640, 480, &plan.instruction),
        &Engine::default(),
    )
    .iter()
    .map(ToString::to_string)
    .collect()
}

fn toys() -> Plan {
    example_plan("toys-in-box-ordered.json")
}

fn drawer() -> Plan {
    trex_plan::Plan::from_file(&crate_dir().join("../host/tasks/plans/open-drawer-if-closed.json"))
        .expect("the bundled plan")
}

#[test]
fn the_plans_over_an_order_and_a_state_validate() {
    assert_eq!(problems(&toys()), Vec::<String>::new());
    assert_eq!(problems(&drawer()), Vec::<String>::new());
}

#[test]
fn a_stage_a_policy_names_must_exist_and_a_block_runs_forwards() {
    let mut plan = drawer();
    plan.stages[0].policy = Some(
        "fn policy(reps) {\n    if reps[\"orange drawer\"].state == \"closed\" {\n        \
         go_to(\"open the drawr\")\n    } else {\n        repeat([], \"check the drawer\")\n    }\n}"
            .into(),
    );
    plan.stages[2].policy =
        Some("fn policy(reps) { repeat([\"x\"], \"check the drawer\") }".into());
    assert_eq!(
        problems(&plan),
        [
            "stages[0].policy: names the stage 'open the drawr' (line 3), but the plan has no such \
             stage; its stages are 'check the drawer', 'move in front of drawer handle', 'grasp \
             drawer handle', 'pull drawer open'",
            "stages[2].policy: repeat(names, 'check the drawer') (line 1) ends its block at a \
             stage before this one; a block runs forwards, from this stage through its last",
        ]
    );
}

#[test]
fn a_policy_that_does_not_compile_names_the_line() {
    let mut plan = drawer();
    plan.stages[0].policy = Some("fn policy(reps) {\n    let x = ;\n}".into());
    let found = problems(&plan);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("stages[0].policy: does not compile (line 2): "),
        "{found:?}"
    );

    plan.stages[0].policy = Some("fn policy(reps) {\n    open_drawer()\n}".into());
    let found = problems(&plan);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with(
            "stages[0].policy: does not compile (line 2): unknown function `open_drawer`"
        ),
        "{found:?}"
    );

    plan.stages[0].policy = Some("fn decide(reps) { run() }".into());
    assert_eq!(
        problems(&plan),
        ["stages[0].policy: defines no fn policy(reps); it defines decide/1"]
    );

    plan.stages[0].policy = Some("  ".into());
    assert_eq!(
        problems(&plan),
        ["stages[0].policy: is empty: a stage without a policy has \"policy\": null"]
    );
}

#[test]
fn item_is_only_for_stages_a_repeat_covers_and_code_reads_it_as_reps_item() {
    let mut plan = toys();
    // Without the repeat, nothing binds "{item}".
    plan.stages[0].policy = Some("fn policy(reps) { run() }".into());
    // And constraint code that names it literally.
    plan.stages[2].code = plan.stages[2]
        .code
        .replace("reps[reps.item]", "reps[\"{item}\"]");
    assert_eq!(
        problems(&plan),
        [
            "stages[1].grasp: \"{item}\" stands for the element of a policy's repeat, but no stage \
             at or before this one has a policy that calls repeat (found '{item}')",
            "stages[1].tools[0].object: \"{item}\" stands for the element of a policy's repeat, \
             but no stage at or before this one has a policy that calls repeat (found '{item}')",
            "stages[1].constraints[0].objects: \"{item}\" stands for the element of a policy's \
             repeat, but no stage at or before this one has a policy that calls repeat (found \
             '{item}')",
            "stages[2].tools[0].object: \"{item}\" stands for the element of a policy's repeat, \
             but no stage at or before this one has a policy that calls repeat (found '{item}')",
            "stages[2].constraints[0].objects: \"{item}\" stands for the element of a policy's \
             repeat, but no stage at or before this one has a policy that calls repeat (found \
             '{item}')",
            "stages[2].code: reads \"{item}\" literally; constraint code reads the element a \
             repeat binds as reps[reps.item]",
        ]
    );
}

#[test]
fn a_trial_on_placeholders_finds_type_errors_but_not_value_dependent_failures() {
    let mut plan = drawer();
    let mut trial = |policy: &str| {
        plan.stages[0].policy = Some(policy.into());
        problems(&plan)
    };
    // The drawer is a state machine: it has no order.
    assert_eq!(
        trial("fn policy(reps) {\n    repeat(reps[\"orange drawer\"].order)\n}"),
        [
            "stages[0].policy: fails on placeholder representations of the kinds this stage's \
             tools output (line 2): reps[\"orange drawer\"] is a state_machine representation: it \
             has .state and .states and .transitions, not .order"
        ]
    );
    // An object this stage extracts no representation of.
    let found = trial("fn policy(reps) { go_to(reps[\"green cabinet\"].state) }");
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].contains("reps has no object \"green cabinet\""),
        "{found:?}"
    );
    // No action.
    let found = trial("fn policy(reps) { reps[\"orange drawer\"].state }");
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with(
            "stages[0].policy: fails on placeholder representations of the kinds this stage's \
             tools output: the policy returned a string; it must return run()"
        ),
        "{found:?}"
    );
    // reps.item where no repeat binds it.
    let found = trial("fn policy(reps) { go_to(reps.item) }");
    assert!(found[0].contains("reps.item is not set"), "{found:?}");
    // A loop: stopped, and a problem.
    let found = trial("fn policy(reps) { loop { } }");
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].contains("stopped at the limit on"), "{found:?}");
    // Depends on the values: a throw for a state the placeholder happens to be in is fine.
    assert_eq!(
        trial(
            "fn policy(reps) {\n    let s = reps[\"orange drawer\"].state;\n    if s == \"closed\" \
             { go_to(\"pull drawer open\") } else if s == \"open\" { finish(\"open\") } else \
             { throw \"unknown state \" + s }\n}"
        ),
        Vec::<String>::new()
    );
}

#[test]
fn inside_a_repeated_block_the_trial_binds_reps_item_to_the_item_tool() {
    let mut plan = toys();
    // A policy on the grasp stage, covered by the repeat of stage 0: reps.item is bound, and
    // reps[reps.item] is the "{item}" tool's points.
    plan.stages[1].policy = Some(
        "fn policy(reps) {\n    if reps[reps.item].point.z > 0.3 { finish(\"out of reach\") } \
         else { run() }\n}"
            .into(),
    );
    assert_eq!(problems(&plan), Vec::<String>::new());
    // Read as the wrong kind, it is found.
    plan.stages[1].policy = Some("fn policy(reps) { repeat(reps[reps.item].order) }".into());
    let found = problems(&plan);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].contains("reps[\"{item}\"] is a points representation"),
        "{found:?}"
    );
}

//! Validation against the registry and the constraint engine: the bundled example plans pass,
//! and a deliberate mistake in each validated field is reported precisely.

mod common;

use common::{catalogue, example_plan, stacking_plan};
use trex_cog::{Capabilities, Plan, validate};
use trex_constraints::Engine;

fn problems(plan: &Plan) -> Vec<String> {
    problems_with(plan, &Capabilities::frame(640, 480, &plan.instruction))
}

fn problems_with(plan: &Plan, capabilities: &Capabilities) -> Vec<String> {
    validate(plan, &catalogue(), capabilities, &Engine::default())
        .iter()
        .map(ToString::to_string)
        .collect()
}

#[test]
fn the_example_plans_validate() {
    assert_eq!(
        problems(&stacking_plan()),
        Vec::<String>::new(),
        "the worked example"
    );
    for name in ["place-toy-upright.json", "insert-tool-handle-up.json"] {
        let plan = example_plan(name);
        assert_eq!(problems(&plan), Vec::<String>::new(), "{name}");
    }
}

#[test]
fn each_mistake_is_reported_by_stage_and_field() {
    let mut plan = stacking_plan();
    // An unknown tool.
    plan.stages[0].tools[0].tool = "CentrePointExtractor".into();
    // A constraint naming a function the code lacks.
    plan.stages[1].constraints[1].function = "keep_down".into();
    // Code reading an object no tool of the stage extracts, and a field of the wrong kind.
    plan.stages[1].code = plan.stages[1]
        .code
        .replace("reps[\"green block\"].point", "reps[\"blue block\"].point")
        .replace("reps[\"red block\"].point", "reps[\"red block\"].pose.pos");
    assert_eq!(
        problems(&plan),
        [
            "stages[0].tools[0].tool: 'CentrePointExtractor' is not a registered tool; choose one of: \
             CenterPointExtractor, SE3PoseEstimator, VLMTaskVectorExtractor, LocalSubImageExtractor",
            "stages[1].constraints[1].fn: 'keep_down' is not defined in stages[1].code as fn keep_down(ee, reps); \
             it defines red_on_green, stay_down",
            "stages[1].code: reads reps[\"blue block\"], but no tool in this stage extracts 'blue block' \
             (tools extract: red block, green block)",
            "stages[1].code: reads reps[\"red block\"].pose, but 'red block' comes from CenterPointExtractor \
             which outputs points (readable: .point, .points)",
        ]
    );
}

#[test]
fn code_that_does_not_compile_names_the_line() {
    let mut plan = stacking_plan();
    plan.stages[1].code =
        "fn red_on_green(ee, reps) {\n    let x = ;\n}\nfn stay_down(ee, reps) { 0 }".into();
    let found = problems(&plan);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("stages[1].code: does not compile (line 2): "),
        "{found:?}"
    );
}

#[test]
fn inputs_the_scene_cannot_supply_are_reported() {
    let plan = example_plan("insert-tool-handle-up.json");
    let no_depth = Capabilities {
        depth_image: false,
        instruction: false,
        ..Capabilities::frame(640, 480, "")
    };
    let found = problems_with(&plan, &no_depth);
    assert!(found.contains(
        &"stages[0].tools[0].tool: VLMTaskVectorExtractor needs instruction, but the instruction is empty".to_string()
    ), "{found:?}");
    assert!(found.contains(
        &"stages[1].tools[1].tool: CenterPointExtractor needs depth_image, but the frame has no depth image".to_string()
    ), "{found:?}");
}

#[test]
fn regions_objects_and_unreadable_kinds_are_checked() {
    let mut plan = stacking_plan();
    plan.stages[0].tools[0].region = Some([600, 0, 100, 50]);
    plan.stages[1].constraints[0].objects.push("table".into());
    plan.stages[1].tools[1].tool = "LocalSubImageExtractor".into();
    assert_eq!(
        problems(&plan),
        [
            "stages[0].tools[0].region: [600, 0, 100, 50] is not a non-empty box inside the 640×480 image",
            "stages[1].constraints[0].objects: 'table' has no tool in this stage; add it to tools \
             (tools extract: red block, green block)",
            "stages[1].code: reads reps[\"green block\"].point, but 'green block' comes from \
             LocalSubImageExtractor which outputs sub_image, which constraint code cannot read",
        ]
    );
}

#[test]
fn structural_problems_come_first_from_the_plan_itself() {
    let mut plan = stacking_plan();
    plan.stages[0].grasp = Some("green block".into());
    let found = problems(&plan);
    assert_eq!(
        found,
        ["stages[0].grasp: 'green block' is grasped but no tool in this stage extracts it"]
    );
}

#[test]
fn a_function_that_fails_whatever_the_values_is_found_before_anything_runs() {
    // Each of these compiles, and failed only in `solve` before validation tried them.
    let cases = [
        ("relu(ee.z.z > 0)", "relu"),
        ("\"far\"", "returned"),
        ("ee.pos + 1", "+"),
    ];
    for (body, says) in cases {
        let mut plan = stacking_plan();
        plan.stages[0].code = plan.stages[0]
            .code
            .replace("norm(ee.pos - reps[\"red block\"].point)", body);
        assert_ne!(
            plan.stages[0].code,
            stacking_plan().stages[0].code,
            "the example changed"
        );
        let found = problems(&plan);
        assert_eq!(found.len(), 1, "{body}: {found:#?}");
        assert!(
            found[0].starts_with("stages[0].constraints[0].fn: 'reach_red' fails on placeholder")
                && found[0].contains(says),
            "{body}: {}",
            found[0]
        );
    }
    // What the values may cause is left to run time: a zero-length direction, a NaN cost,
    // an index past a placeholder's one point.
    for body in [
        "norm(normalize(ee.pos - ee.pos))",
        "sqrt(-1.0)",
        "norm(ee.pos - reps[\"red block\"].points[3])",
    ] {
        let mut plan = stacking_plan();
        plan.stages[0].code = plan.stages[0]
            .code
            .replace("norm(ee.pos - reps[\"red block\"].point)", body);
        assert_eq!(problems(&plan), Vec::<String>::new(), "{body}");
    }
}

#[test]
fn named_points_are_readable_only_from_a_tool_that_names_them() {
    let mut plan = stacking_plan();
    assert!(plan.stages[1].code.contains("reps[\"red block\"].point"));
    plan.stages[1].code = plan.stages[1].code.replace(
        "reps[\"red block\"].point",
        "reps[\"red block\"].named[\"top\"]",
    );
    let capabilities = Capabilities::frame(640, 480, &plan.instruction);
    let check = |plan: &Plan, catalogue: &trex_cog::Catalogue| -> Vec<String> {
        validate(plan, catalogue, &capabilities, &Engine::default())
            .iter()
            .map(ToString::to_string)
            .collect()
    };
    let unnamed = check(&plan, &catalogue());
    assert!(
        unnamed.iter().any(|p| p.contains(
            "reads reps[\"red block\"].named, but CenterPointExtractor does not name its points"
        )),
        "{unnamed:?}"
    );
    let mut named = catalogue();
    let tool = named
        .tools
        .iter_mut()
        .find(|t| t.name == "CenterPointExtractor")
        .expect("in the catalogue");
    *tool = tool.clone().with_point_names(&["top"]);
    assert_eq!(check(&plan, &named), Vec::<String>::new());
    // A name the tool does not give fails on the placeholders, naming the ones it does.
    plan.stages[1].code = plan.stages[1]
        .code
        .replace("named[\"top\"]", "named[\"bottom\"]");
    let wrong = check(&plan, &named).join("\n");
    assert!(
        wrong.contains("has no point \"bottom\"; its points are \"top\""),
        "{wrong}"
    );
}

//! The conformance kit, on the tool linked in and on the built library, with the shipped
//! registry file's config and scripted VLM answers: every check runs, none is skipped.

use trex_vlm_task_point::VlmTaskPoint;

#[test]
fn the_kit_passes_in_process_and_on_the_built_library_with_no_check_skipped() {
    trex_conformance::assert_conformant_as_registered::<VlmTaskPoint>(
        "trex-vlm-task-point",
        include_str!("../../../registry.d/vlm-task-point.toml"),
    );
}

//! The conformance kit, on the tool linked in and on the built library, with the shipped
//! registry file's config (which configures the fixture's blocks): every check runs, none is
//! skipped.

use trex_position_state::PositionState;

#[test]
fn the_kit_passes_in_process_and_on_the_built_library_with_no_check_skipped() {
    trex_conformance::assert_conformant_as_registered::<PositionState>(
        "trex-position-state",
        include_str!("../../../registry.d/position-state.toml"),
    );
}

//! The conformance kit, on the tool linked in and on the built library, with the shipped
//! registry file's config: every check runs, none is skipped.

use trex_occlusion_order::OcclusionOrder;

#[test]
fn the_kit_passes_in_process_and_on_the_built_library_with_no_check_skipped() {
    trex_conformance::assert_conformant_as_registered::<OcclusionOrder>(
        "trex-occlusion-order",
        include_str!("../../../registry.d/occlusion-order.toml"),
    );
}

//! The conformance kit, on the tool linked in and on the built library, with the shipped
//! registry file's config and scripted VLM answers: every check runs, none is skipped.

use serde_json::Value;
use trex_conformance::{OPTIONS_KEY, Status, check_plugin};
use trex_vlm_topo_sorter::VlmTopoSorter;

/// `registry.d/vlm-topo-sorter.toml`'s `[config]`, with its `[conformance]` as the kit's options.
fn registry_config() -> Value {
    let text = include_str!("../../../registry.d/vlm-topo-sorter.toml");
    let table: toml::Table = toml::from_str(text).expect("the registry file is TOML");
    let mut config = serde_json::to_value(&table["config"]).expect("config as JSON");
    let options = serde_json::to_value(&table["conformance"]).expect("conformance as JSON");
    config[OPTIONS_KEY] = options;
    config
}

#[test]
fn the_kit_passes_in_process_and_on_the_built_library_with_no_check_skipped() {
    let config = registry_config();
    let report = check_plugin::<VlmTopoSorter>(&config);
    for check in &report.checks {
        assert_eq!(
            check.status,
            Status::Pass,
            "{}: {}",
            check.name,
            check.reason
        );
    }
    trex_conformance::assert_conformant::<VlmTopoSorter>("trex-vlm-topo-sorter", &config);
}

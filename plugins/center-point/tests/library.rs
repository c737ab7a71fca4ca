//! The built shared library, loaded the way the host loads it.

use std::path::PathBuf;
use trex_conformance::fixtures::Scene;
use trex_plugin_api::std_types::{RStr, RString};
use trex_plugin_api::{ErrorKind, OfflineServices, Representation};

/// The crate's cdylib as cargo built it for this test run: `cargo test` leaves it in
/// `target/<profile>/deps/` next to the test binary (only `cargo build` copies it up to
/// `target/<profile>/`), so look there first.
fn library_path() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let deps = exe.parent().expect("target/<profile>/deps/<test>");
    let file = format!(
        "{}trex_center_point{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    [Some(deps), deps.parent()]
        .into_iter()
        .flatten()
        .map(|dir| dir.join(&file))
        .find(|p| p.exists())
        .unwrap_or_else(|| deps.join(&file))
}

#[test]
fn the_library_loads_and_answers_through_the_abi() {
    let path = library_path();
    let module = trex_plugin_api::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let manifest = module.manifest()().into_result().expect("a manifest");
    assert_eq!(manifest.name, "CenterPointExtractor");
    assert_eq!(manifest.problems(), Vec::<String>::new());
    assert_eq!(
        trex_plugin_api::panic_strategy(&path),
        Some(trex_plugin_api::PanicStrategy::Unwind),
        "the workspace builds with the default panic = \"unwind\""
    );
    assert_eq!(
        trex_plugin_api::debug_build(&path),
        Some(cfg!(debug_assertions)),
        "the library is built in this test's profile"
    );
    let panic = module.probe_panic_guard()()
        .into_result()
        .expect_err("the probe panics");
    assert_eq!(panic.kind, ErrorKind::Internal);

    let bad = module.open()(RStr::from(r#"{"bogus": 1}"#))
        .into_result()
        .err()
        .expect("unknown key");
    assert_eq!(bad.kind, ErrorKind::BadInput);
    let tool = module.open()(RStr::from(r#"{"backend": "color"}"#))
        .into_result()
        .expect("opens");

    let frame = Scene::blocks().render();
    let objects = [RStr::from("red block")];
    let request = frame.request(&objects, "");
    let services = OfflineServices;
    let result = tool
        .extract(&request, &services.handle())
        .into_result()
        .expect("found");
    assert!(matches!(result.get("red block"), Some(Representation::Points(p)) if p.len() == 1));
    assert_eq!(result.objects[0].object, RString::from("red block"));
}

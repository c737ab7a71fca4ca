//! What every plugin crate's own tests and benches do the same way: assert the kit passes
//! (on the type linked in and on the built library), and time calls on a fixture frame.

use crate::fixtures::{Frame, Scene, WORKBENCH_OBJECTS};
use crate::{built_library, check_library, check_plugin};
use serde_json::Value;
use std::time::Instant;
use trex_plugin_api::std_types::RStr;
use trex_plugin_api::{ErrorKind, Extraction, Host, OfflineServices, Plugin, PluginError};

/// Runs the kit on `P` in process and on `package`'s built cdylib, printing both reports, and
/// panics (failing the test) unless both pass.
pub fn assert_conformant<P: Plugin>(package: &str, config: &Value) {
    let in_process = check_plugin::<P>(config);
    let _ = in_process.write_text(&mut std::io::stdout());
    assert!(in_process.passed(), "{package}: the kit failed in process");
    let library = match built_library(package) {
        Ok(path) => path,
        Err(e) => panic!("{e}"),
    };
    let loaded = check_library(&library, config);
    let _ = loaded.write_text(&mut std::io::stdout());
    assert!(
        loaded.passed(),
        "{package}: the kit failed on {}",
        library.display()
    );
}

/// [`assert_conformant`] with what `trex-host check` gives the tool from its registry file
/// (`toml_text`): the `[config]`, and the `[conformance]` table as the kit's options. Also
/// fails if any check was skipped: a registry file that scripts the VLM's answers lets
/// every check run.
pub fn assert_conformant_as_registered<P: Plugin>(package: &str, toml_text: &str) {
    let config = registry_file_config(toml_text).unwrap_or_else(|e| panic!("{package}: {e}"));
    let report = check_plugin::<P>(&config);
    for check in &report.checks {
        assert_eq!(
            check.status,
            crate::Status::Pass,
            "{package}: {}: {}",
            check.name,
            check.reason
        );
    }
    assert_conformant::<P>(package, &config);
}

/// A registry file's `[config]` as JSON, with its `[conformance]` table under
/// [`crate::OPTIONS_KEY`]; `{}` when the file has no `[config]`.
///
/// # Errors
/// A message when the text is not TOML or a table cannot be written as JSON.
pub fn registry_file_config(toml_text: &str) -> Result<Value, String> {
    let table: toml::Table =
        toml::from_str(toml_text).map_err(|e| format!("the registry file is not TOML: {e}"))?;
    let json = |key: &str| {
        table
            .get(key)
            .map(serde_json::to_value)
            .transpose()
            .map_err(|e| format!("[{key}] as JSON: {e}"))
    };
    let mut config = json("config")?.unwrap_or_else(|| Value::Object(Default::default()));
    if let Some(options) = json("conformance")? {
        config[crate::OPTIONS_KEY] = options;
    }
    Ok(config)
}

/// The median seconds of `calls` calls of `tool` on `frame` asking for `objects` (no VLM);
/// the first error ends the timing. At least one call is made, whatever `calls` says.
///
/// # Errors
/// The tool's first error.
pub fn median_call_s<P: Plugin>(
    tool: &P,
    frame: &Frame,
    objects: &[&str],
    calls: usize,
) -> Result<f64, PluginError> {
    let names: Vec<RStr<'_>> = objects.iter().map(|o| RStr::from_str(o)).collect();
    let request = frame.request(&names, "");
    let services = OfflineServices;
    let handle = services.handle();
    let host = Host::new(&handle);
    let mut times = Vec::with_capacity(calls.max(1));
    for _ in 0..calls.max(1) {
        let start = Instant::now();
        tool.extract(&request, &host)?;
        times.push(start.elapsed().as_secs_f64());
    }
    // At least one call was timed, so there is a median.
    Ok(trex_geometry::median(&mut times).unwrap_or_default())
}

/// A plugin's `cargo bench`: the median of `calls` calls on the 640×480 workbench frame
/// ([`Scene::workbench`]), once per object in `singles` and once for all five objects,
/// printed one line each, the five-object line with the goal, if any. Panics (failing the
/// bench) on a tool error.
pub fn bench_workbench<P: Plugin>(
    tool_name: &str,
    tool: &P,
    singles: &[&str],
    calls: usize,
    goal_ms: Option<f64>,
) {
    let frame = Scene::workbench().render();
    let mut cases: Vec<(String, Vec<&str>)> = singles
        .iter()
        .map(|o| (format!("1 object ({o})"), vec![*o]))
        .collect();
    cases.push(("5 objects".to_string(), WORKBENCH_OBJECTS.to_vec()));
    for (label, objects) in &cases {
        let median = match median_call_s(tool, &frame, objects, calls) {
            Ok(s) => 1e3 * s,
            Err(e) => panic!("{tool_name}, {label}: {e}"),
        };
        let goal = match goal_ms {
            Some(goal) if objects.len() == WORKBENCH_OBJECTS.len() => {
                let verdict = if median <= goal { "met" } else { "MISSED" };
                format!(" (goal <= {goal} ms: {verdict})")
            }
            _ => String::new(),
        };
        println!(
            "{tool_name}, 640x480 workbench, {label}: median {median:.3} ms over {calls} calls{goal}"
        );
    }
}

/// For a tool's own tests: why `object` was not found in `answer`, which either reports it
/// missing (a partial result) or fails as `not found` naming it; the host takes both. Panics,
/// showing the answer, when it did neither.
pub fn not_found_reason(answer: &Result<Extraction, PluginError>, object: &str) -> String {
    match answer {
        Ok(x) => match x.missing_reason(object) {
            Some(why) => why.to_string(),
            None => panic!("'{object}' should be not found, but the answer was {x:?}"),
        },
        Err(e) if e.kind == ErrorKind::NotFound && e.object() == Some(object) => {
            e.message.to_string()
        }
        Err(e) => panic!("'{object}' should be not found, but the error was {e}"),
    }
}

/// For a tool's own tests that need every object: `answer`, or a `not found` error for the
/// first object it reports missing.
pub fn all_found(answer: Result<Extraction, PluginError>) -> Result<Extraction, PluginError> {
    let x = answer?;
    match x.missing.first() {
        Some(m) => Err(PluginError::not_found(&m.object, m.reason.as_str())),
        None => Ok(x),
    }
}

//! The conformance checks, run in this process against a loaded plugin module.

use crate::fixtures::{Frame, Scene};
use crate::report::{CheckResult, Report, Status, Timing};
use serde_json::Value;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use trex_plugin_api::std_types::{RResult, RStr, RString};
use trex_plugin_api::{
    ABORT_BUILD, ABORT_BUILD_FIX, CompletionRequest, ErrorKind, Extraction, HostServices,
    HostServices_TO, InputKind, LogLevel, Manifest, PanicStrategy, Plugin, PluginError,
    PluginModRef, Representation, Request, ToolBox, abi_version, format,
};

/// Every check the kit runs, in the order it runs them and reports them.
pub const CHECK_NAMES: [&str; 13] = [
    "loads",
    "manifest",
    "panic guard",
    "opens",
    "output",
    "deterministic",
    "no objects",
    "absent object",
    "partial result",
    "empty frame",
    "mismatched frame",
    "no depth",
    "timing",
];

/// The config key the kit reads its own options from (and removes before the plugin sees the
/// config): `{"trex_conformance": {"objects": ["…"], "instruction": "…"}}` sets what the
/// fixture request asks for, e.g. the model ids of a `predefined_object_id` tool;
/// `"vlm_answers": ["…", …]` scripts the answers of the kit's VLM, so that the checks also
/// run for a tool that needs one.
pub const OPTIONS_KEY: &str = "trex_conformance";

/// An object that is not in the fixture scene.
pub const ABSENT_OBJECT: &str = "purple unicorn";

const FIXTURE_OBJECTS: [&str; 2] = ["red block", "green block"];
const FIXTURE_INSTRUCTION: &str = "put the red block on the green block";
const TIMING_CALLS: usize = 5;

/// Loads the library at `path` and runs every check on it, in this process. A plugin that
/// aborts or segfaults takes the caller down with it; use [`crate::run_isolated`] where that
/// matters.
pub fn check_library(path: &Path, config: &Value) -> Report {
    check_library_with(path, config, &mut |_| {})
}

/// Runs the checks on a root module the caller has loaded already.
pub fn check_module(module: PluginModRef, library: &Path, config: &Value) -> Report {
    check_module_with(module, library, Build::of(library), config, &mut |_| {})
}

/// Runs the checks on a [`Plugin`] type linked into this binary (a plugin crate's own tests,
/// with `crate-type = ["cdylib", "rlib"]`). The load-time layout check does not apply.
pub fn check_plugin<P: Plugin>(config: &Value) -> Report {
    let library = format!("in-process:{}", std::any::type_name::<P>());
    // A type linked in is built as this binary is.
    let build = Build {
        panic: None,
        debug: Some(cfg!(debug_assertions)),
    };
    check_module_with(
        trex_plugin_api::export::root_module::<P>(),
        Path::new(&library),
        build,
        config,
        &mut |_| {},
    )
}

/// [`check_library`], telling `on_check` about each result as soon as it is known (so that
/// a parent process learns how far a child got before it died).
pub(crate) fn check_library_with(
    path: &Path,
    config: &Value,
    on_check: &mut dyn FnMut(&CheckResult),
) -> Report {
    match trex_plugin_api::load(path) {
        Ok(module) => check_module_with(module, path, Build::of(path), config, on_check),
        Err(e) => {
            let mut rec = Recorder::new(on_check);
            rec.record("loads", Status::Fail, e.to_string());
            rec.skip_rest("not run: the library did not load");
            rec.into_report(path.display().to_string(), path, None)
        }
    }
}

/// How the library under test says it was built (`None`: it does not say).
struct Build {
    panic: Option<PanicStrategy>,
    debug: Option<bool>,
}

impl Build {
    /// What the library file at `library` exports about its build.
    fn of(library: &Path) -> Build {
        Build {
            panic: trex_plugin_api::panic_strategy(library),
            debug: trex_plugin_api::debug_build(library),
        }
    }
}

fn check_module_with(
    module: PluginModRef,
    library: &Path,
    build: Build,
    config: &Value,
    on_check: &mut dyn FnMut(&CheckResult),
) -> Report {
    let mut rec = Recorder::new(on_check);
    rec.record(
        "loads",
        Status::Pass,
        format!("{} loaded ({})", library.display(), abi_version()),
    );
    let (tool, timing) = run_checks(&mut rec, module, build, config);
    rec.into_report(
        tool.unwrap_or_else(|| library.display().to_string()),
        library,
        timing,
    )
}

/// Collects results in order and passes each on as it is recorded.
struct Recorder<'a> {
    checks: Vec<CheckResult>,
    on_check: &'a mut dyn FnMut(&CheckResult),
}

impl<'a> Recorder<'a> {
    fn new(on_check: &'a mut dyn FnMut(&CheckResult)) -> Self {
        Recorder {
            checks: Vec::new(),
            on_check,
        }
    }

    fn record(&mut self, name: &str, status: Status, reason: impl Into<String>) {
        let check = CheckResult::new(name, status, reason);
        (self.on_check)(&check);
        self.checks.push(check);
    }

    fn verdict(&mut self, name: &str, (status, reason): Verdict) {
        self.record(name, status, reason);
    }

    /// Skips every check not recorded yet.
    fn skip_rest(&mut self, reason: &str) {
        for name in CHECK_NAMES {
            if !self.checks.iter().any(|c| c.name == name) {
                self.record(name, Status::Skip, reason);
            }
        }
    }

    fn into_report(self, tool: String, library: &Path, timing: Option<Timing>) -> Report {
        Report {
            tool,
            library: library.to_path_buf(),
            checks: self.checks,
            timing,
        }
    }
}

type Verdict = (Status, String);

fn pass(reason: impl Into<String>) -> Verdict {
    (Status::Pass, reason.into())
}

fn fail(reason: impl Into<String>) -> Verdict {
    (Status::Fail, reason.into())
}

fn skip(reason: impl Into<String>) -> Verdict {
    (Status::Skip, reason.into())
}

/// Runs checks 2–13; returns the tool's name (if the manifest gave one) and the timing.
fn run_checks(
    rec: &mut Recorder<'_>,
    module: PluginModRef,
    build: Build,
    config: &Value,
) -> (Option<String>, Option<Timing>) {
    let manifest = (module.manifest())().into_result();
    let tool = manifest
        .as_ref()
        .ok()
        .map(|m| m.name.to_string())
        .filter(|n| !n.trim().is_empty());
    rec.verdict("manifest", check_manifest(&manifest));
    rec.verdict("panic guard", check_panic_guard(module, build.panic));
    let Ok(manifest) = manifest else {
        rec.skip_rest("not run: the manifest is needed to know what to ask the tool");
        return (tool, None);
    };
    let (options, plugin_config) = match split_options(config) {
        Ok(split) => split,
        Err(why) => {
            rec.record("opens", Status::Fail, why);
            rec.skip_rest("not run: the kit's options in the config are invalid");
            return (tool, None);
        }
    };
    let opened = (module.open())(RStr::from_str(&plugin_config.to_string())).into_result();
    let tool_box = match opened {
        Ok(t) => t,
        Err(e) => {
            rec.record(
                "opens",
                Status::Fail,
                format!("open(config {}) failed: {e}", brief(&plugin_config)),
            );
            rec.skip_rest("not run: the tool did not open");
            return (tool, None);
        }
    };
    rec.record(
        "opens",
        Status::Pass,
        format!("opened with config {}", brief(&plugin_config)),
    );
    let session = Session::new(manifest, tool_box, options, build.debug == Some(true));
    let timing = session.run(rec);
    (tool, timing)
}

fn check_manifest(manifest: &Result<Manifest, PluginError>) -> Verdict {
    match manifest {
        Err(e) => fail(format!("manifest() returned an error: {e}")),
        Ok(m) => {
            let problems = m.problems();
            if problems.is_empty() {
                pass(format!(
                    "{} {}: inputs [{}], output {}",
                    m.name,
                    m.version,
                    m.inputs
                        .iter()
                        .map(|i| i.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                    m.output_kind
                ))
            } else {
                fail(problems.join("; "))
            }
        }
    }
}

fn check_panic_guard(module: PluginModRef, strategy: Option<PanicStrategy>) -> Verdict {
    // Probing an abort build would end this process: its strategy says enough.
    if strategy == Some(PanicStrategy::Abort) {
        return fail(format!(
            "the library {ABORT_BUILD}, so trex-host refuses to load it in process; \
             {ABORT_BUILD_FIX}"
        ));
    }
    match (module.probe_panic_guard())().into_result() {
        Err(e) if e.kind == ErrorKind::Internal => pass(format!(
            "a panic inside the plugin came back as an error ({e})"
        )),
        Err(e) => fail(format!(
            "the panic probe came back as a {} error, not internal: {e}",
            e.kind.as_str()
        )),
        Ok(()) => {
            fail("the panic probe returned Ok: the plugin's panic guard does not report panics")
        }
    }
}

/// What the kit's options in the config ask for.
#[derive(Default)]
struct Options {
    objects: Option<Vec<String>>,
    instruction: Option<String>,
    /// The scripted VLM's answers (empty: the kit has no VLM).
    vlm_answers: Vec<String>,
}

/// Separates the kit's options from the config the plugin gets.
fn split_options(config: &Value) -> Result<(Options, Value), String> {
    let mut plugin_config = match config {
        Value::Null => Value::Object(Default::default()),
        other => other.clone(),
    };
    let Some(raw) = plugin_config
        .as_object_mut()
        .and_then(|m| m.remove(OPTIONS_KEY))
    else {
        return Ok((Options::default(), plugin_config));
    };
    let options = parse_options(&raw, &format!("config {OPTIONS_KEY}"))?;
    Ok((options, plugin_config))
}

/// Whether `table` (a registry file's `[conformance]`, as JSON) holds only options the kit
/// reads, each of the right type: the host checks it when it parses the file, so a typo is
/// reported with the file at load, not when `check` runs.
pub fn check_options(table: &Value) -> Result<(), String> {
    parse_options(table, "[conformance]").map(|_| ())
}

/// The kit's options in `raw`; errors name them as `name.key`.
fn parse_options(raw: &Value, name: &str) -> Result<Options, String> {
    if !raw.is_object() {
        return Err(format!("{name} must be a table"));
    }
    let objects = match raw.get("objects") {
        None => None,
        Some(v) => Some(
            string_list(v).ok_or_else(|| format!("{name}.objects must be a list of strings"))?,
        ),
    };
    let instruction = match raw.get("instruction") {
        None => None,
        Some(v) => Some(
            v.as_str()
                .map(str::to_string)
                .ok_or_else(|| format!("{name}.instruction must be a string"))?,
        ),
    };
    let vlm_answers = match raw.get("vlm_answers") {
        None => Vec::new(),
        Some(v) => string_list(v)
            .filter(|answers| !answers.is_empty())
            .ok_or_else(|| format!("{name}.vlm_answers must be a non-empty list of strings"))?,
    };
    if let Some(key) = raw
        .as_object()
        .and_then(|m| m.keys().find(|k| !OPTION_NAMES.contains(&k.as_str())))
    {
        return Err(format!(
            "{name}.{key} is not a kit option (known: {})",
            OPTION_NAMES.join(", ")
        ));
    }
    Ok(Options {
        objects,
        instruction,
        vlm_answers,
    })
}

/// The kit's options, under [`OPTIONS_KEY`].
const OPTION_NAMES: [&str; 3] = ["objects", "instruction", "vlm_answers"];

fn string_list(value: &Value) -> Option<Vec<String>> {
    value
        .as_array()?
        .iter()
        .map(|v| v.as_str().map(str::to_string))
        .collect()
}

/// The host services the kit offers: logs to stderr, and a VLM that answers from the
/// `vlm_answers` option — or, without it, no VLM, like [`trex_plugin_api::OfflineServices`].
/// It counts completion requests so that a failure caused by the missing VLM can be told from
/// a real one.
#[derive(Default)]
struct KitServices {
    completions: AtomicUsize,
    answers: Vec<String>,
    /// The next answer of the current request.
    next: AtomicUsize,
}

impl KitServices {
    fn scripted(&self) -> bool {
        !self.answers.is_empty()
    }

    /// Starts a request: its first completion gets the first answer again.
    fn rewind(&self) {
        self.next.store(0, Ordering::SeqCst);
    }
}

impl HostServices for KitServices {
    fn complete(&self, request: RStr<'_>) -> RResult<RString, PluginError> {
        self.completions.fetch_add(1, Ordering::SeqCst);
        // What the host does first, too: a request it cannot read is the plugin's mistake.
        if let Err(e) = serde_json::from_str::<CompletionRequest>(request.as_str()) {
            return RResult::RErr(PluginError::bad_input(format!(
                "the completion request is not valid: {e}"
            )));
        }
        if !self.scripted() {
            return RResult::RErr(PluginError::internal(format!(
                "no VLM is configured in this host (offline services; script its answers with \
                 config {OPTIONS_KEY}.vlm_answers)"
            )));
        }
        // Answers in turn, cycling when a request asks more often than there are answers.
        let i = self.next.fetch_add(1, Ordering::SeqCst);
        RResult::ROk(RString::from(self.answers[i % self.answers.len()].as_str()))
    }

    fn log(&self, level: LogLevel, message: RStr<'_>) {
        eprintln!("[plugin {level:?}] {message}");
    }
}

/// One call's result.
struct Outcome {
    result: Result<Extraction, PluginError>,
    /// The plugin asked for a VLM completion during the call.
    used_vlm: bool,
    /// The kit's VLM answers from the `vlm_answers` option: its failures are real failures.
    scripted_vlm: bool,
    elapsed: Duration,
}

impl Outcome {
    /// The call failed because the kit has no VLM to offer.
    fn needs_vlm(&self) -> Option<&PluginError> {
        match &self.result {
            Err(e)
                if !self.scripted_vlm
                    && (self.used_vlm || e.message.to_lowercase().contains("vlm")) =>
            {
                Some(e)
            }
            _ => None,
        }
    }
}

/// An opened tool and everything the checks after `opens` need.
struct Session {
    manifest: Manifest,
    tool: ToolBox,
    services: KitServices,
    frame: Frame,
    /// The objects the fixture request names (empty when the tool names none).
    objects: Vec<String>,
    instruction: String,
    /// The fixture cannot serve the tool's object ids (it declares `predefined_object_id` and
    /// the config names none).
    needs_object_ids: bool,
    /// The library is a debug build: its times are not the ones the host will measure.
    debug_build: bool,
}

impl Session {
    fn new(manifest: Manifest, tool: ToolBox, options: Options, debug_build: bool) -> Self {
        let names_objects = manifest
            .input_kinds()
            .into_iter()
            .any(InputKind::names_objects);
        let needs_object_ids =
            manifest.needs(InputKind::PredefinedObjectId) && options.objects.is_none();
        let mut objects: Vec<String> = match options.objects {
            Some(objects) => objects,
            None if names_objects => FIXTURE_OBJECTS.iter().map(|s| s.to_string()).collect(),
            None => Vec::new(),
        };
        // A tool that takes one `object` (and no list) gets one.
        if manifest.needs(InputKind::Object) && !manifest.needs(InputKind::ObjectList) {
            objects.truncate(1);
        }
        Session {
            manifest,
            tool,
            services: KitServices {
                answers: options.vlm_answers,
                ..KitServices::default()
            },
            frame: Scene::blocks().render(),
            objects,
            instruction: options
                .instruction
                .unwrap_or_else(|| FIXTURE_INSTRUCTION.to_string()),
            needs_object_ids,
            debug_build,
        }
    }

    fn names_objects(&self) -> bool {
        self.manifest
            .input_kinds()
            .into_iter()
            .any(InputKind::names_objects)
    }

    fn call(&self, request: &Request<'_>) -> Outcome {
        let handle = HostServices_TO::from_ptr(&self.services, abi_stable::sabi_trait::TD_Opaque);
        let before = self.services.completions.load(Ordering::SeqCst);
        self.services.rewind();
        let start = Instant::now();
        let result = self.tool.extract(request, &handle).into_result();
        let elapsed = start.elapsed();
        let used_vlm = self.services.completions.load(Ordering::SeqCst) > before;
        Outcome {
            result,
            used_vlm,
            scripted_vlm: self.services.scripted(),
            elapsed,
        }
    }

    /// Calls the tool on `frame` with `objects` and the fixture instruction.
    fn ask(&self, frame: &Frame, objects: &[String]) -> Outcome {
        let names: Vec<RStr<'_>> = objects.iter().map(|s| RStr::from_str(s)).collect();
        self.call(&frame.request(&names, &self.instruction))
    }

    fn ask_fixture(&self) -> Outcome {
        self.ask(&self.frame, &self.objects)
    }

    /// Runs checks 5–13 and returns the timing.
    fn run(&self, rec: &mut Recorder<'_>) -> Option<Timing> {
        let (verdict, good) = self.check_output();
        rec.verdict("output", verdict);
        rec.verdict("deterministic", self.check_deterministic(good.as_ref()));
        rec.verdict("no objects", self.check_no_objects());
        rec.verdict("absent object", self.check_absent_object());
        rec.verdict("partial result", self.check_partial_result(good.as_ref()));
        rec.verdict("empty frame", self.check_empty_frame());
        rec.verdict("mismatched frame", self.check_mismatched_frame());
        rec.verdict("no depth", self.check_no_depth(good.as_ref()));
        let (verdict, timing) = self.check_timing(good.is_some());
        rec.verdict("timing", verdict);
        timing
    }

    /// Check 5; also returns the answer when there was one, for the checks that repeat it.
    fn check_output(&self) -> (Verdict, Option<Extraction>) {
        let outcome = self.ask_fixture();
        let asked = self.describe_request();
        if let Some(e) = outcome.needs_vlm() {
            return (
                skip(format!(
                    "the tool needs a VLM, which the kit's offline host does not have: {e}"
                )),
                None,
            );
        }
        let extraction = match outcome.result {
            Ok(x) => x,
            Err(e) if self.needs_object_ids => {
                let why = format!(
                    "the tool takes predefined_object_id and the block fixture has none of its models \
                     (name them in config {OPTIONS_KEY}.objects): {asked} failed: {e}"
                );
                return (skip(why), None);
            }
            Err(e) => return (fail(format!("{asked} failed: {e}")), None),
        };
        if self.manifest.kind().is_none() {
            let why = format!(
                "answers not checked: the manifest's output kind '{}' is unknown (see manifest)",
                self.manifest.output_kind
            );
            return (skip(why), Some(extraction));
        }
        let verdict = self.judge_output(&extraction, &asked);
        (verdict, Some(extraction))
    }

    fn judge_output(&self, extraction: &Extraction, asked: &str) -> Verdict {
        let asked_names: Vec<&str> = if self.names_objects() {
            self.objects.iter().map(String::as_str).collect()
        } else {
            Vec::new()
        };
        let mut problems = self.manifest.answer_problems(extraction, &asked_names);
        for m in extraction.missing.iter() {
            problems.push(format!(
                "'{}' is in the scene but was reported missing: {}",
                m.object, m.reason
            ));
        }
        let template = self.manifest.format_json();
        if let Some(template) = &template {
            for o in extraction.objects.iter() {
                let value = o.representation.to_format_json(&o.object);
                if let Err(why) = format::matches(template, &value) {
                    problems.push(format!(
                        "'{}' does not match the manifest's output format: {why}",
                        o.object
                    ));
                }
            }
        }
        if !problems.is_empty() {
            return fail(format!("{asked}: {}", problems.join("; ")));
        }
        let note = if template.is_none() {
            " (output format not checked: it is not JSON, see manifest)"
        } else {
            ""
        };
        pass(format!("{asked}: {}{note}", summarize(extraction)))
    }

    fn describe_request(&self) -> String {
        format!(
            "the block fixture with objects [{}]",
            self.objects.join(", ")
        )
    }

    fn check_deterministic(&self, good: Option<&Extraction>) -> Verdict {
        let Some(first) = good else {
            return skip("not run: the fixture request gave no answer to repeat (see output)");
        };
        match self.ask_fixture().result {
            Err(e) => fail(format!("the same request succeeded once, then failed: {e}")),
            Ok(second) => match difference(first, &second) {
                None => pass("the same request twice gave the same answer"),
                Some(diff) => fail(format!(
                    "the same request twice gave different answers: {diff}"
                )),
            },
        }
    }

    fn check_no_objects(&self) -> Verdict {
        if !self.names_objects() {
            return skip("the tool takes no object names");
        }
        let outcome = self.ask(&self.frame, &[]);
        refused(
            (outcome, &[]),
            &self.manifest,
            &[ErrorKind::BadInput],
            "an empty object list",
            "answered instead of refusing",
        )
    }

    fn check_absent_object(&self) -> Verdict {
        if !self.names_objects() {
            return skip("the tool takes no object names");
        }
        let absent = [ABSENT_OBJECT.to_string()];
        let outcome = self.ask(&self.frame, &absent);
        let what = format!("'{ABSENT_OBJECT}' (not in the scene)");
        refused(
            (outcome, &absent),
            &self.manifest,
            &[ErrorKind::NotFound, ErrorKind::BadInput],
            &what,
            "answered with a guess",
        )
    }

    /// The fixture's objects and one that is not in the scene, together: the tool answers the
    /// ones there are and reports the other missing, or fails as not found naming it (the
    /// host then asks again without it). One object not found must not cost the others.
    fn check_partial_result(&self, good: Option<&Extraction>) -> Verdict {
        if !self.names_objects() {
            return skip("the tool takes no object names");
        }
        if self.manifest.needs(InputKind::Object) && !self.manifest.needs(InputKind::ObjectList) {
            return skip("the tool takes one object per request");
        }
        if good.is_none() {
            return skip("not run: the fixture request gave no answer to build on (see output)");
        }
        let mut objects = self.objects.clone();
        objects.push(ABSENT_OBJECT.to_string());
        let outcome = self.ask(&self.frame, &objects);
        if let Some(e) = outcome.needs_vlm() {
            return skip(format!(
                "the tool needs a VLM, which the kit's offline host does not have: {e}"
            ));
        }
        let what = format!(
            "[{}] ('{ABSENT_OBJECT}' is not in the scene)",
            objects.join(", ")
        );
        let x = match outcome.result {
            Ok(x) => x,
            // The host asks again without the object such an error names.
            Err(e) if e.kind == ErrorKind::NotFound && e.object() == Some(ABSENT_OBJECT) => {
                return pass(format!(
                    "{what}: the whole request failed as not found naming '{ABSENT_OBJECT}' \
                     ({e}); the host asks again without it, one more call (an answer with \
                     Extraction::missing, e.g. from Extraction::per_object, takes one)"
                ));
            }
            Err(e) if e.kind == ErrorKind::NotFound => {
                return fail(format!(
                    "{what}: the whole request failed as not found without naming \
                     '{ABSENT_OBJECT}' ({e}), so the host cannot ask again for the others: \
                     report it in Extraction::missing (Extraction::per_object does), or name \
                     it in the error (PluginError::not_found)"
                ));
            }
            // A name the tool cannot read makes the whole request bad, as it does alone.
            Err(e) if e.kind == ErrorKind::BadInput => {
                return pass(format!(
                    "{what} was refused as bad input, as '{ABSENT_OBJECT}' alone is (a name the \
                     tool cannot read): {e}"
                ));
            }
            Err(e) => return fail(format!("{what} failed: {e}")),
        };
        let names: Vec<&str> = objects.iter().map(String::as_str).collect();
        let mut problems = self.manifest.answer_problems(&x, &names);
        for object in &self.objects {
            if x.get(object).is_none() {
                problems.push(format!(
                    "'{object}' was answered alone but not beside '{ABSENT_OBJECT}'"
                ));
            }
        }
        match x.missing_reason(ABSENT_OBJECT) {
            _ if !problems.is_empty() => fail(format!("{what}: {}", problems.join("; "))),
            Some(why) => pass(format!(
                "{what}: {} answered, '{ABSENT_OBJECT}' reported missing: {why}",
                self.objects.join(", ")
            )),
            None => fail(format!(
                "{what}: '{ABSENT_OBJECT}' was not reported missing"
            )),
        }
    }

    fn check_empty_frame(&self) -> Verdict {
        let names = self.object_names();
        let request = Request {
            width: 0,
            height: 0,
            rgb: (&[][..]).into(),
            depth: (&[][..]).into(),
            ..self.frame.request(&names, &self.instruction)
        };
        refused(
            (self.call(&request), &self.objects),
            &self.manifest,
            &[ErrorKind::BadInput],
            "a 0x0 frame",
            "answered instead of refusing",
        )
    }

    fn check_mismatched_frame(&self) -> Verdict {
        let names = self.object_names();
        let short = &self.frame.depth[..self.frame.depth.len().saturating_sub(1)];
        let request = Request {
            depth: short.into(),
            ..self.frame.request(&names, &self.instruction)
        };
        let what = format!(
            "a {}x{} frame with {} depth values",
            self.frame.width,
            self.frame.height,
            short.len()
        );
        refused(
            (self.call(&request), &self.objects),
            &self.manifest,
            &[ErrorKind::BadInput],
            &what,
            "answered instead of refusing",
        )
    }

    /// A tool that takes depth must refuse a frame without any; one that does not take it
    /// must answer such a frame as it answered the full one (it cannot depend on depth it did
    /// not declare).
    fn check_no_depth(&self, good: Option<&Extraction>) -> Verdict {
        let frame = self.frame.clone().empty_depth();
        if !self.manifest.needs(InputKind::DepthImage) {
            let Some(first) = good else {
                return skip(
                    "the tool does not take depth_image, and the fixture request gave no answer \
                     to compare a depth-less frame's with (see output)",
                );
            };
            return match self.ask(&frame, &self.objects).result {
                Err(e) => fail(format!(
                    "the tool does not take depth_image, but the block fixture without depth \
                     readings failed: {e}"
                )),
                Ok(answer) => match difference(first, &answer) {
                    None => pass(
                        "the tool does not take depth_image and answered the fixture without \
                         depth readings as it did with them",
                    ),
                    Some(diff) => fail(format!(
                        "the tool does not take depth_image, but removing the depth readings \
                         changed its answer: {diff}"
                    )),
                },
            };
        }
        let outcome = self.ask(&frame, &self.objects);
        let kinds = [ErrorKind::NotFound, ErrorKind::BadInput];
        refused(
            (outcome, &self.objects),
            &self.manifest,
            &kinds,
            "the block fixture with no depth readings",
            "answered without any depth",
        )
    }

    fn check_timing(&self, had_answer: bool) -> (Verdict, Option<Timing>) {
        if !had_answer {
            return (
                skip("not run: the fixture request gave no answer to time (see output)"),
                None,
            );
        }
        let mut seconds = Vec::with_capacity(TIMING_CALLS);
        for i in 1..=TIMING_CALLS {
            let outcome = self.ask_fixture();
            if let Err(e) = outcome.result {
                return (
                    fail(format!(
                        "call {i} of {TIMING_CALLS} of the fixture request failed: {e}"
                    )),
                    None,
                );
            }
            seconds.push(outcome.elapsed.as_secs_f64());
        }
        let timing = percentiles(seconds);
        let prior = self.manifest.exec_time_prior_s.into_option();
        let prior = prior
            .map(|p| format!(" (manifest prior {:.3} ms)", p * 1e3))
            .unwrap_or_default();
        let debug = if self.debug_build {
            "; a debug build: its calls are often tens of times slower than a release build's \
             (the one the host should load and time), so build with --release to time it"
        } else {
            ""
        };
        let reason = format!(
            "p50 {:.3} ms, p95 {:.3} ms over {} calls{prior}{debug}",
            timing.p50_s * 1e3,
            timing.p95_s * 1e3,
            timing.calls
        );
        (pass(reason), Some(timing))
    }

    fn object_names(&self) -> Vec<RStr<'_>> {
        self.objects.iter().map(|s| RStr::from_str(s)).collect()
    }
}

/// A request for `asked` that must be refused with an error of one of `kinds` (or, where
/// `not found` is one, answered with every object missing, as the manifest allows).
fn refused(
    (outcome, asked): (Outcome, &[String]),
    manifest: &Manifest,
    kinds: &[ErrorKind],
    what: &str,
    answered: &str,
) -> Verdict {
    if let Some(e) = outcome.needs_vlm() {
        return skip(format!(
            "the tool needs a VLM, which the kit's offline host does not have: {e}"
        ));
    }
    let expected = kinds
        .iter()
        .map(|k| k.as_str())
        .collect::<Vec<_>>()
        .join(" or ");
    match outcome.result {
        // Every object reported missing is the other way to say not found.
        Ok(x) if x.objects.is_empty() && !x.missing.is_empty() => {
            let asked: Vec<&str> = asked.iter().map(String::as_str).collect();
            let problems = manifest.answer_problems(&x, &asked);
            if !problems.is_empty() {
                fail(format!(
                    "{what}: every object was reported missing, but {}",
                    problems.join("; ")
                ))
            } else if kinds.contains(&ErrorKind::NotFound) {
                pass(format!(
                    "{what}: every object was reported missing: {}",
                    summarize(&x)
                ))
            } else {
                fail(format!(
                    "{what} should be refused as {expected}, but every object was reported missing: {}",
                    summarize(&x)
                ))
            }
        }
        Err(e) if kinds.contains(&e.kind) => pass(format!("{what} was refused: {e}")),
        Err(e) => fail(format!(
            "{what} should be refused as {expected}, but the error was {e}"
        )),
        Ok(x) if x.objects.is_empty() => fail(format!(
            "{what} should be refused as {expected}, but the tool answered with nothing: no \
             objects and none reported missing (say why in Extraction::missing, or fail as \
             {expected})"
        )),
        Ok(x) => fail(format!(
            "{what} should be refused as {expected}, but the tool {answered}: {}",
            summarize(&x)
        )),
    }
}

/// Nearest-rank percentiles of call times.
fn percentiles(mut seconds: Vec<f64>) -> Timing {
    seconds.sort_by(f64::total_cmp);
    let rank = |p: f64| {
        let i = (p * seconds.len() as f64).ceil() as usize;
        seconds.get(i.saturating_sub(1)).copied().unwrap_or(0.0)
    };
    Timing {
        calls: seconds.len(),
        p50_s: rank(0.50),
        p95_s: rank(0.95),
    }
}

/// Where two answers differ, if they do. Compared through `Debug`, which prints every field
/// (floats exactly, round-trip), so that a NaN equals itself here: NaN is the `output`
/// check's business, not this one's.
fn difference(a: &Extraction, b: &Extraction) -> Option<String> {
    if format!("{a:?}") == format!("{b:?}") {
        return None;
    }
    let names = |x: &Extraction| {
        x.objects
            .iter()
            .map(|o| o.object.to_string())
            .collect::<Vec<_>>()
    };
    if names(a) != names(b) {
        return Some(format!(
            "objects [{}] then [{}]",
            names(a).join(", "),
            names(b).join(", ")
        ));
    }
    let (x, y) = a
        .objects
        .iter()
        .zip(b.objects.iter())
        .find(|(x, y)| format!("{x:?}") != format!("{y:?}"))?;
    Some(format!(
        "'{}' was {} then {}",
        x.object,
        clip(&value_of(&x.representation, &x.object)),
        clip(&value_of(&y.representation, &y.object))
    ))
}

fn value_of(representation: &Representation, object: &str) -> String {
    representation.to_format_json(object).to_string()
}

/// A short description of an answer: each object's kind and value.
fn summarize(x: &Extraction) -> String {
    if x.objects.is_empty() && x.missing.is_empty() {
        return "nothing (no objects, none reported missing)".to_string();
    }
    let answered = x.objects.iter().map(|o| {
        format!(
            "'{}' {} {}",
            o.object,
            o.representation.kind(),
            clip(&value_of(&o.representation, &o.object))
        )
    });
    let missing = x
        .missing
        .iter()
        .map(|m| format!("'{}' missing ({})", m.object, clip(&m.reason)));
    answered.chain(missing).collect::<Vec<_>>().join(", ")
}

fn brief(value: &Value) -> String {
    clip(&value.to_string())
}

/// Cuts long text (a sub-image, a big config) to keep reasons to a line.
fn clip(text: &str) -> String {
    const MAX: usize = 160;
    match text.char_indices().nth(MAX) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use trex_plugin_api::RepresentationKind;

    #[test]
    fn percentiles_are_nearest_rank() {
        let t = percentiles(vec![0.5, 0.1, 0.3, 0.2, 0.4]);
        assert_eq!((t.calls, t.p50_s, t.p95_s), (5, 0.3, 0.5));
    }

    #[test]
    fn options_are_taken_out_of_the_plugin_config() {
        let config =
            json!({"threshold": 3, OPTIONS_KEY: {"objects": ["mug_01"], "instruction": "grab it"}});
        let (options, plugin) = split_options(&config).expect("valid options");
        assert_eq!(plugin, json!({"threshold": 3}));
        assert_eq!(options.objects, Some(vec!["mug_01".to_string()]));
        assert_eq!(options.instruction.as_deref(), Some("grab it"));
        assert!(split_options(&json!({OPTIONS_KEY: {"objects": "mug"}})).is_err());
        assert_eq!(
            split_options(&Value::Null).expect("null config").1,
            json!({})
        );
    }

    #[test]
    fn vlm_answers_are_a_kit_option() {
        let config = json!({"k": 1, OPTIONS_KEY: {"vlm_answers": ["a", "b"]}});
        let (options, plugin) = split_options(&config).expect("valid options");
        assert_eq!(plugin, json!({"k": 1}));
        assert_eq!(options.vlm_answers, vec!["a".to_string(), "b".to_string()]);
        for bad in [
            json!({OPTIONS_KEY: {"vlm_answers": "a"}}),
            json!({OPTIONS_KEY: {"vlm_answers": []}}),
            json!({OPTIONS_KEY: {"vlm_answer": ["a"]}}),
        ] {
            let e = split_options(&bad).err().expect("refused");
            assert!(e.contains(OPTIONS_KEY), "{e}");
        }
    }

    /// Orders the objects as the VLM says, asking once more when the answer is not a
    /// permutation of them; an object still missing is not found.
    struct OrderTool;

    impl Plugin for OrderTool {
        fn manifest() -> Manifest {
            Manifest::new("OrderByVlm", "0.1.0")
                .inputs(&[
                    InputKind::RgbImage,
                    InputKind::Instruction,
                    InputKind::ObjectList,
                ])
                .output(RepresentationKind::Order, "order : what the VLM says")
                .format(json!({"type": "array", "shape": ["object_id_1", "..."]}))
                .summary("Asks the VLM for an order.")
        }

        fn open(_config: &Value) -> Result<Self, PluginError> {
            Ok(OrderTool)
        }

        fn extract(
            &self,
            request: &Request<'_>,
            host: &trex_plugin_api::Host<'_>,
        ) -> Result<Extraction, PluginError> {
            let asked: Vec<&str> = request.objects().collect();
            let ask = || {
                host.complete(&CompletionRequest {
                    prompt: format!("order {}", asked.join(", ")),
                    image: trex_plugin_api::ImageInput::Frame,
                    ..Default::default()
                })
            };
            // The order, or the first object asked that it lacks.
            let parse = |answer: &str| -> Result<Vec<String>, &str> {
                let order: Vec<String> = serde_json::from_str(answer).map_err(|_| asked[0])?;
                match asked.iter().find(|a| !order.iter().any(|o| o == *a)) {
                    Some(lacking) => Err(lacking),
                    None if order.len() == asked.len() => Ok(order),
                    None => Err(asked[0]),
                }
            };
            // A whole-request not found naming the object: the host asks for the others.
            let order = match parse(&ask()?) {
                Ok(order) => order,
                Err(_) => parse(&ask()?)
                    .map_err(|lacking| PluginError::not_found(lacking, "not in the VLM's order"))?,
            };
            let mut result = Extraction::new();
            for object in &asked {
                let names: Vec<RString> = order.iter().map(|s| RString::from(s.as_str())).collect();
                result.push(object, Representation::Order(names.into()), None);
            }
            Ok(result)
        }
    }

    #[test]
    fn with_scripted_answers_a_vlm_tool_is_checked_not_skipped() {
        let report = check_plugin::<OrderTool>(&json!({}));
        assert_eq!(
            report.check("output").map(|c| c.status),
            Some(Status::Skip),
            "no VLM, no answers: skipped"
        );
        // A bad first answer, repaired by the second, for every request: the answers start
        // from the first again with each request, so the tool is deterministic.
        let config = json!({OPTIONS_KEY: {"vlm_answers": [
            "I think the green one first",
            r#"["green block", "red block"]"#
        ]}});
        let report = check_plugin::<OrderTool>(&config);
        for check in &report.checks {
            assert_eq!(
                check.status,
                Status::Pass,
                "{}: {}",
                check.name,
                check.reason
            );
        }
        let absent = report.check("absent object").expect("ran");
        assert!(absent.reason.contains("not found"), "{}", absent.reason);
        // Its whole-request not found names the object the order lacks.
        let partial = report.check("partial result").expect("ran");
        assert!(
            partial.reason.contains("the host asks again without it"),
            "{}",
            partial.reason
        );
        let depthless = report.check("no depth").expect("ran");
        assert!(
            depthless.reason.contains("does not take depth_image"),
            "{}",
            depthless.reason
        );
        // Answers that are never valid are a failure, not a skip.
        let config = json!({OPTIONS_KEY: {"vlm_answers": ["no"]}});
        let report = check_plugin::<OrderTool>(&config);
        assert_eq!(report.check("output").map(|c| c.status), Some(Status::Fail));
    }

    #[test]
    fn nan_answers_are_equal_to_themselves() {
        let nan = || {
            Extraction::new().with(
                "a",
                Representation::Points(
                    vec![trex_plugin_api::Point3::new(f64::NAN, 0.0, 1.0)].into(),
                ),
            )
        };
        assert_eq!(difference(&nan(), &nan()), None);
        let other = Extraction::new().with(
            "a",
            Representation::Points(vec![trex_plugin_api::Point3::new(0.0, 0.0, 1.0)].into()),
        );
        let diff = difference(&nan(), &other).expect("they differ");
        assert!(diff.starts_with("'a' was"), "{diff}");
    }

    #[test]
    fn clip_keeps_short_text_and_cuts_long_text_on_a_char_boundary() {
        assert_eq!(clip("short"), "short");
        let long = "é".repeat(200);
        assert_eq!(clip(&long).chars().count(), 161);
    }
}

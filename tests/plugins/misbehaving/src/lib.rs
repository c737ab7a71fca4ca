//! A deliberately broken trex plugin for the conformance kit's own tests.
//!
//! Without a fault it is a reasonable points tool on the kit's block fixture: it finds each
//! object by the colour word in its name (red, green, blue) with a crude threshold and
//! returns the mean back-projected point of those pixels, or `NotFound`. So each fault below
//! makes exactly the check it is about fail.
//!
//! * Extraction faults come from the `[config]` field `"fault"`: `panic`, `abort`,
//!   `segfault`, `hang` (never returns), `wrong_kind`, `nan`, `guess`, `nondeterministic`,
//!   `panic_open`, and three ways to get a missing object wrong: `unnamed_not_found` (the
//!   request fails as not found without naming the object), `drop_missing` (the object is
//!   left out of the answer without a word) and `missing_twice` (reported missing twice).
//! * Manifest faults come from the environment variable `TREX_MISBEHAVE_MANIFEST`, because
//!   `manifest()` sees no config: `unknown_input`, `bad_format`, `empty_summary`, `panic`,
//!   `abort`, `segfault`.
//!   Any other value (or none) gives the good manifest.

use std::sync::atomic::{AtomicU64, Ordering};
use trex_plugin_api::{
    ErrorKind, Extraction, Host, InputKind, Manifest, Plugin, PluginError, Point3, Pose,
    Representation, RepresentationKind, Request, export_plugin,
};

/// The environment variable that picks a manifest fault.
pub const MANIFEST_FAULT_VAR: &str = "TREX_MISBEHAVE_MANIFEST";

/// An object needs at least this many pixels of its colour to count as seen.
const MIN_PIXELS: usize = 20;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Fault {
    None,
    Panic,
    Abort,
    Segfault,
    Hang,
    WrongKind,
    Nan,
    Guess,
    Nondeterministic,
    UnnamedNotFound,
    DropMissing,
    MissingTwice,
}

impl Fault {
    /// The extraction fault named in the config, or why the config is bad. `panic_open` never
    /// returns: panicking while opening is that fault.
    fn from_config(config: &serde_json::Value) -> Result<Fault, PluginError> {
        let Some(value) = config.get("fault") else {
            return Ok(Fault::None);
        };
        let name = value.as_str().ok_or_else(|| {
            PluginError::bad_input(format!(
                "config field 'fault' must be a string, not {value}"
            ))
        })?;
        Ok(match name {
            "none" => Fault::None,
            "panic" => Fault::Panic,
            "abort" => Fault::Abort,
            "segfault" => Fault::Segfault,
            "hang" => Fault::Hang,
            "wrong_kind" => Fault::WrongKind,
            "nan" => Fault::Nan,
            "guess" => Fault::Guess,
            "nondeterministic" => Fault::Nondeterministic,
            "unnamed_not_found" => Fault::UnnamedNotFound,
            "drop_missing" => Fault::DropMissing,
            "missing_twice" => Fault::MissingTwice,
            "panic_open" => panic!("misbehaving plugin: fault 'panic_open'"),
            other => return Err(PluginError::bad_input(format!("unknown fault '{other}'"))),
        })
    }
}

/// The colour words the tool understands, each with its crude RGB test.
#[derive(Clone, Copy, Debug)]
enum ColorWord {
    Red,
    Green,
    Blue,
}

impl ColorWord {
    fn in_name(object: &str) -> Option<ColorWord> {
        let lower = object.to_lowercase();
        [
            ("red", ColorWord::Red),
            ("green", ColorWord::Green),
            ("blue", ColorWord::Blue),
        ]
        .into_iter()
        .find(|(word, _)| lower.split_whitespace().any(|w| w == *word))
        .map(|(_, color)| color)
    }

    fn name(self) -> &'static str {
        match self {
            ColorWord::Red => "red",
            ColorWord::Green => "green",
            ColorWord::Blue => "blue",
        }
    }

    /// The channel dominates the other two clearly; shaded faces stay well above 60.
    fn matches(self, [r, g, b]: [u8; 3]) -> bool {
        let (main, others) = match self {
            ColorWord::Red => (r, g.max(b)),
            ColorWord::Green => (g, r.max(b)),
            ColorWord::Blue => (b, r.max(g)),
        };
        main > 60 && u32::from(main) * 10 > u32::from(others) * 18
    }
}

pub struct Misbehaving {
    fault: Fault,
    /// Counts calls, for the `nondeterministic` fault.
    calls: AtomicU64,
}

impl Plugin for Misbehaving {
    fn manifest() -> Manifest {
        let good = Manifest::new("MisbehavingPoints", env!("CARGO_PKG_VERSION"))
            .inputs(&[InputKind::RgbImage, InputKind::DepthImage, InputKind::ObjectList])
            .output(
                RepresentationKind::Points,
                "centre_points : the mean 3D point of each object's coloured pixels, camera frame",
            )
            .format(serde_json::json!([{"x": "float", "y": "float", "z": "float"}, "..."]))
            .summary("Thresholds the colour word in each object's name and averages the back-projected pixels.")
            .prior_s(0.01);
        manifest_fault(good)
    }

    fn open(config: &serde_json::Value) -> Result<Self, PluginError> {
        Ok(Misbehaving {
            fault: Fault::from_config(config)?,
            calls: AtomicU64::new(0),
        })
    }

    fn extract(&self, request: &Request<'_>, _host: &Host<'_>) -> Result<Extraction, PluginError> {
        let call = self.calls.fetch_add(1, Ordering::Relaxed);
        match self.fault {
            Fault::Panic => panic!("misbehaving plugin: fault 'panic'"),
            Fault::Abort => std::process::abort(),
            Fault::Segfault => segfault(),
            Fault::Hang => hang(),
            _ => {}
        }
        let mut result = Extraction::new();
        for object in request.objects() {
            let found = find(request, object);
            let point = match (self.fault, found) {
                (Fault::Guess, Err(_)) => Point3::new(0.0, 0.0, 1.0),
                (Fault::UnnamedNotFound, Err(e)) => {
                    return Err(PluginError::new(ErrorKind::NotFound, e.message.to_string()));
                }
                (Fault::DropMissing, Err(_)) => continue,
                (Fault::MissingTwice, Err(e)) => {
                    result.push_missing(object, e.message.as_str());
                    result.push_missing(object, e.message.as_str());
                    continue;
                }
                (_, found) => found?,
            };
            result = result.with(object, self.represent(point, call));
        }
        Ok(result)
    }
}

impl Misbehaving {
    /// What the tool reports for a found point, faults included.
    fn represent(&self, point: Point3, call: u64) -> Representation {
        match self.fault {
            Fault::WrongKind => {
                let mut matrix = trex_plugin_api::IDENTITY;
                (matrix[3], matrix[7], matrix[11]) = (point.x, point.y, point.z);
                Representation::Pose(Pose { matrix })
            }
            Fault::Nan => {
                Representation::Points(vec![Point3::new(f64::NAN, point.y, point.z)].into())
            }
            Fault::Nondeterministic => Representation::Points(
                vec![Point3::new(point.x + call as f64 * 1e-3, point.y, point.z)].into(),
            ),
            _ => Representation::Points(vec![point].into()),
        }
    }
}

fn manifest_fault(good: Manifest) -> Manifest {
    match std::env::var(MANIFEST_FAULT_VAR).as_deref() {
        Ok("unknown_input") => {
            let mut m = good;
            m.inputs.push("lidar".into());
            m
        }
        Ok("bad_format") => {
            let mut m = good;
            m.output_format = "[{x: float, y: float, z: float}, ...".into();
            m
        }
        Ok("empty_summary") => good.summary(""),
        Ok("panic") => panic!("misbehaving plugin: manifest fault 'panic'"),
        Ok("abort") => std::process::abort(),
        Ok("segfault") => segfault(),
        _ => good,
    }
}

/// Writes through a pointer into the null page. Not null itself: debug builds check
/// `write_volatile`'s non-null precondition and would abort instead of faulting.
fn segfault() -> ! {
    let near_null = std::hint::black_box(16usize) as *mut u32;
    // SAFETY: none — crashing the process with SIGSEGV is this fault's purpose.
    unsafe { std::ptr::write_volatile(near_null, 0xdead) };
    unreachable!("a write into the null page returned")
}

/// Never returns, like a plugin stuck on a dead model server.
fn hang() -> ! {
    loop {
        std::thread::sleep(std::time::Duration::from_secs(3600));
    }
}

/// The mean camera-frame point of the object's coloured pixels that have depth.
fn find(request: &Request<'_>, object: &str) -> Result<Point3, PluginError> {
    let color = ColorWord::in_name(object).ok_or_else(|| {
        PluginError::not_found(
            object,
            "its name has no colour word this tool knows (red, green, blue)",
        )
    })?;
    let region = request.search_region();
    let (mut seen, mut with_depth) = (0usize, 0usize);
    let mut sum = [0.0f64; 3];
    for v in region.y..region.y + region.height {
        for u in region.x..region.x + region.width {
            if !color.matches(request.rgb_at(u, v)) {
                continue;
            }
            seen += 1;
            if let Some(p) = request.point_at(u, v) {
                with_depth += 1;
                sum = [sum[0] + p.x, sum[1] + p.y, sum[2] + p.z];
            }
        }
    }
    if seen < MIN_PIXELS {
        return Err(PluginError::not_found(
            object,
            format!("only {seen} {} pixels, need {MIN_PIXELS}", color.name()),
        ));
    }
    if with_depth == 0 {
        return Err(PluginError::not_found(
            object,
            format!("no depth reading on its {seen} {} pixels", color.name()),
        ));
    }
    let n = with_depth as f64;
    Ok(Point3::new(sum[0] / n, sum[1] / n, sum[2] / n))
}

export_plugin!(Misbehaving);

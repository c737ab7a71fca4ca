//! A scene file's self-test, for `trex-host scene check` and the bundled scenes' test: it
//! loads (the caller did that), every object is in the camera's view, the frame has depth,
//! the untouched scene fails its checks and the hand-placed `[[goal]]` state passes them.
//! A check that guards what must not change (`unmoved`) is the exception: it passes on the
//! untouched scene, and the task's other checks must still fail there.

use crate::render::render;
use crate::{Scene, World};
use nalgebra::Isometry3;

/// Of the frame's pixels, at least this share must read a depth: the table fills the view
/// of every bundled camera, so a frame with less looks past the table's edge.
const MIN_DEPTH_SHARE: f64 = 0.9;

/// One thing the audit looked at.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// Whether it is as it should be.
    pub ok: bool,
    /// What was looked at and what was found, in words.
    pub what: String,
}

/// Everything the audit looked at, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Audit {
    /// The findings.
    pub findings: Vec<Finding>,
}

impl Audit {
    /// Whether every finding is as it should be.
    pub fn ok(&self) -> bool {
        self.findings.iter().all(|f| f.ok)
    }

    /// The findings that are not.
    pub fn problems(&self) -> impl Iterator<Item = &Finding> {
        self.findings.iter().filter(|f| !f.ok)
    }

    fn note(&mut self, ok: bool, what: String) {
        self.findings.push(Finding { ok, what });
    }
}

/// The gripper far above the table, out of every view and contact.
fn far_tcp() -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.0, 1.5)
}

/// Audits `scene`: the view, then the checks on the untouched and the goal state.
pub fn audit(scene: &Scene) -> Audit {
    let mut audit = Audit {
        findings: Vec::new(),
    };
    let mut world = World::new(scene, &far_tcp());
    view(scene, &world, &mut audit);
    audit.note(
        !scene.checks.is_empty(),
        format!("{} [[check]]s decide success", scene.checks.len()),
    );
    audit.note(
        !scene.goals.is_empty(),
        format!("{} [[goal]]s place the solved state", scene.goals.len()),
    );
    let untouched = vec![world.snapshot()];
    for check in &scene.checks {
        let verdict = check.judge(&untouched);
        let guard = check.holds_untouched();
        audit.note(
            verdict.passed == guard,
            format!(
                "untouched, '{}' {} ({}){}",
                verdict.check,
                if verdict.passed { "passes" } else { "fails" },
                verdict.detail,
                match (guard, verdict.passed) {
                    (false, true) => ": the task would succeed without the robot",
                    (true, false) => ": a guard must hold before the robot moves",
                    _ => "",
                }
            ),
        );
    }
    let guards_only = scene.checks.iter().all(|c| c.holds_untouched());
    if !scene.checks.is_empty() && guards_only {
        audit.note(
            false,
            "every check is an `unmoved` guard: the untouched scene would succeed".into(),
        );
    }
    for (name, pose) in &scene.goals {
        audit.note(
            world.teleport(name, pose),
            format!("the goal places '{name}'"),
        );
    }
    let goal = vec![untouched[0].clone(), world.snapshot()];
    for check in &scene.checks {
        let verdict = check.judge(&goal);
        audit.note(
            verdict.passed,
            format!(
                "at the goal, '{}' {} ({})",
                verdict.check,
                if verdict.passed { "passes" } else { "fails" },
                verdict.detail
            ),
        );
    }
    audit
}

/// Every object's centre (of its bounding box) projects into the frame, and the frame reads
/// depth nearly everywhere.
fn view(scene: &Scene, world: &World, audit: &mut Audit) {
    let camera = scene.camera.camera();
    let frame = render(&camera, &scene.table, &world.drawables(false), None);
    let (width, height) = (
        f64::from(scene.camera.width),
        f64::from(scene.camera.height),
    );
    for (name, state) in &world.snapshot().objects {
        let seen = match camera.project(&state.centre()) {
            None => "behind the camera".to_string(),
            Some((u, v)) if (0.0..width).contains(&u) && (0.0..height).contains(&v) => {
                String::new()
            }
            Some((u, v)) => format!("out of view at pixel ({u:.0}, {v:.0})"),
        };
        audit.note(
            seen.is_empty(),
            if seen.is_empty() {
                format!("'{name}' is in view")
            } else {
                format!("'{name}' is {seen}")
            },
        );
    }
    let valid = frame.depth.iter().filter(|&&d| d > 0.0).count();
    let share = valid as f64 / frame.depth.len().max(1) as f64;
    audit.note(
        share >= MIN_DEPTH_SHARE,
        format!(
            "{:.0}% of the frame reads a depth (≥ {:.0}%: else the view leaves the table)",
            100.0 * share,
            100.0 * MIN_DEPTH_SHARE
        ),
    );
}

//! The simulator as a robot cell ([`trex_cell`]): a [`SimRobot`] that follows joint targets
//! one physics step at a time, and a [`SimCamera`] that renders the world as it is now. Both
//! share one [`World`], so what the camera sees is what the robot did.
//!
//! The cell keeps what the success checks need — the recorded snapshots — and gives them
//! back with [`SimCell::trace`].

use crate::check::Snapshot;
use crate::disturb::{Disturbance, When};
use crate::render::{Camera, render};
use crate::scene::{Scene, TableSpec};
use crate::world::{DT, GraspOutcome, Penetration, World};
use nalgebra::Isometry3;
use std::cell::RefCell;
use std::rc::Rc;
use trex_cell::{CameraError, Grip, Notice, RobotError, RobotState};
use trex_frame::Frame;

/// A snapshot every this many physics steps (the `ever` checks look at them).
pub const RECORD_EVERY: usize = 12;

struct Inner {
    world: World,
    robot: trex_robot::Robot,
    world_from_base: Isometry3<f64>,
    q: Vec<f64>,
    steps: usize,
    trace: Vec<Snapshot>,
    camera: Camera,
    table: TableSpec,
    /// Depth noise (metres, 1σ) and its generator's state.
    noise: Option<(f64, trex_geometry::XorShift64)>,
    /// Disturbances still to happen.
    pending: Vec<Disturbance>,
    /// The stage the robot was last told started (empty before the first).
    stage: String,
    /// The gripper's deepest penetration of each object, per stage.
    penetrations: Vec<GripperPenetration>,
    /// Stills for the run's animation, when asked for ([`SimCell::film`]).
    film: Option<Film>,
}

/// What [`SimCell::film`] records: a still every `every` physics steps.
struct Film {
    every: usize,
    camera: Camera,
    stills: Vec<Still>,
    /// Shown each still as it is taken ([`SimCell::watch_stills`]).
    watcher: Option<StillWatcher>,
}

/// What [`SimCell::watch_stills`] calls with each still as it is taken.
pub type StillWatcher = Box<dyn FnMut(&Still)>;

/// One picture of the run as the scene's camera saw it (arm and hand included, no depth
/// noise), for an animation.
#[derive(Debug, Clone)]
pub struct Still {
    /// When, simulated seconds.
    pub time_s: f64,
    /// The stage running then (empty before the first; the settling counts as the last).
    pub stage: String,
    /// The joints then.
    pub q: Vec<f64>,
    /// The camera it was taken with (the scene's, scaled).
    pub camera: Camera,
    /// 8-bit RGB, row-major, `camera.width × camera.height` (no depth: a film is for people,
    /// and a 320×240 still is 0.23 MB without it).
    pub rgb: Vec<u8>,
}

/// The deepest the gripper went into one object during one stage (rapier's contacts).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GripperPenetration {
    /// The stage (empty before the first one starts; the settling after the last stage
    /// counts as the last stage).
    pub stage: String,
    /// The object gone into (a scene object's name, or [`crate::world::TABLE`]).
    pub object: String,
    /// The gripper part: `palm`, `finger +y` or `finger -y`.
    pub part: String,
    /// How deep, metres.
    pub depth_m: f64,
    /// When it was deepest (simulated seconds).
    pub time_s: f64,
}

/// The world, the robot and the camera of one simulated run.
#[derive(Clone)]
pub struct SimCell {
    inner: Rc<RefCell<Inner>>,
}

/// The cell's arm: [`trex_cell::Robot`] over the shared world.
pub struct SimRobot {
    inner: Rc<RefCell<Inner>>,
}

/// The cell's camera: [`trex_cell::Camera`] over the shared world.
pub struct SimCamera {
    inner: Rc<RefCell<Inner>>,
}

impl SimCell {
    /// A cell for `scene` (already randomised) with its world, the robot at `q`, and the
    /// scene's camera (depth noise seeded by `noise_seed`).
    pub fn new(
        scene: &Scene,
        world: World,
        robot: trex_robot::Robot,
        world_from_base: Isometry3<f64>,
        q: Vec<f64>,
        noise_seed: u64,
    ) -> SimCell {
        let noise = (scene.camera.depth_noise_m > 0.0).then(|| {
            (
                scene.camera.depth_noise_m,
                trex_geometry::XorShift64::new(noise_seed),
            )
        });
        let mut inner = Inner {
            world,
            robot,
            world_from_base,
            q,
            steps: 0,
            trace: Vec::new(),
            camera: scene.camera.camera(),
            table: scene.table.clone(),
            noise,
            pending: Vec::new(),
            stage: String::new(),
            penetrations: Vec::new(),
            film: None,
        };
        inner.record();
        SimCell {
            inner: Rc::new(RefCell::new(inner)),
        }
    }

    /// Schedules `disturbances` (each happens once: when its stage starts or its time comes).
    pub fn disturb(&self, disturbances: Vec<Disturbance>) {
        self.inner.borrow_mut().pending.extend(disturbances);
    }

    /// The arm.
    pub fn robot(&self) -> SimRobot {
        SimRobot {
            inner: self.inner.clone(),
        }
    }

    /// The camera.
    pub fn camera(&self) -> SimCamera {
        SimCamera {
            inner: self.inner.clone(),
        }
    }

    /// Holds the robot still until the objects rest (at least a quarter second, at most
    /// `settle_s`), recording as it goes.
    pub fn settle(&self, settle_s: f64) -> Vec<Notice> {
        let mut inner = self.inner.borrow_mut();
        let q = inner.q.clone();
        let steps = (settle_s / DT).ceil() as usize;
        let min_steps = (0.25 / DT) as usize;
        let mut notices = Vec::new();
        for k in 0..steps {
            notices.extend(inner.step(&q));
            if k >= min_steps && inner.world.settled() {
                break;
            }
        }
        inner.record();
        notices
    }

    /// From now on, keeps a still of the scene every `1 / fps` simulated seconds, from the
    /// scene's camera with its image scaled by `scale` (0.5: half the width and height, a
    /// quarter of the rendering time). Without depth noise: a film is for people.
    pub fn film(&self, fps: f64, scale: f64) {
        let mut inner = self.inner.borrow_mut();
        let every = ((1.0 / (fps * DT)).round() as usize).max(1);
        let camera = scaled(&inner.camera, scale);
        inner.film = Some(Film {
            every,
            camera,
            stills: Vec::new(),
            watcher: None,
        });
        inner.still();
    }

    /// Calls `watcher` with the stills taken so far, then with every later one as it is taken
    /// (a live viewer's feed); the stills are kept for [`SimCell::take_stills`] too. Does
    /// nothing unless filming.
    pub fn watch_stills(&self, mut watcher: StillWatcher) {
        if let Some(film) = self.inner.borrow_mut().film.as_mut() {
            film.stills.iter().for_each(&mut watcher);
            film.watcher = Some(watcher);
        }
    }

    /// The stills recorded since [`SimCell::film`], in time order (and the recording stops).
    pub fn take_stills(&self) -> Vec<Still> {
        self.inner
            .borrow_mut()
            .film
            .take()
            .map(|f| f.stills)
            .unwrap_or_default()
    }

    /// The simulated seconds so far.
    pub fn time_s(&self) -> f64 {
        self.inner.borrow().world.time()
    }

    /// Per stage and object, the deepest the gripper went into it (objects it never entered
    /// are not listed), in the order first entered.
    pub fn gripper_penetrations(&self) -> Vec<GripperPenetration> {
        self.inner.borrow().penetrations.clone()
    }

    /// The recorded snapshots, for the success checks.
    pub fn trace(&self) -> Vec<Snapshot> {
        self.inner.borrow().trace.clone()
    }

    /// The scene as it is now, without the gripper (the final frame of a run).
    pub fn render_objects(&self) -> Frame {
        let inner = self.inner.borrow();
        render(
            &inner.camera,
            &inner.table,
            &inner.world.drawables(false),
            None,
        )
    }

    /// Applies `f` to the world (a scripted disturbance, a test's teleport).
    pub fn with_world<T>(&self, f: impl FnOnce(&mut World) -> T) -> T {
        f(&mut self.inner.borrow_mut().world)
    }
}

impl Inner {
    fn tcp(&self, q: &[f64]) -> Isometry3<f64> {
        self.world_from_base * self.robot.fk(q)
    }

    fn record(&mut self) {
        self.trace.push(self.world.snapshot());
    }

    /// What the camera sees now: the objects, the hand and the arm.
    fn seen(&self) -> Vec<crate::world::Drawable> {
        let mut parts = self.world.drawables(true);
        parts.extend(crate::render::arm(
            &self.robot,
            &self.world_from_base,
            &self.q,
        ));
        parts
    }

    fn still(&mut self) {
        let parts = self.seen();
        let Some(film) = self.film.as_mut() else {
            return;
        };
        let frame = render(&film.camera, &self.table, &parts, None);
        film.stills.push(Still {
            time_s: self.world.time(),
            stage: self.stage.clone(),
            q: self.q.clone(),
            camera: film.camera,
            rgb: frame.rgb,
        });
        if let (Some(watcher), Some(still)) = (film.watcher.as_mut(), film.stills.last()) {
            watcher(still);
        }
    }

    fn step(&mut self, q: &[f64]) -> Vec<Notice> {
        let now = self.world.time();
        let mut notices = self.happen(|when| matches!(when, When::Time(t) if *t <= now));
        let tcp = self.tcp(q);
        let slipped = self.world.step(&tcp);
        let now = self.world.time();
        for p in self.world.gripper_penetrations() {
            self.note_penetration(p, now);
        }
        self.q = q.to_vec();
        self.steps += 1;
        if self.steps.is_multiple_of(RECORD_EVERY) {
            self.record();
        }
        if self
            .film
            .as_ref()
            .is_some_and(|f| self.steps.is_multiple_of(f.every))
        {
            self.still();
        }
        notices.extend(slipped.map(|object| Notice {
            time_s: self.world.time(),
            what: format!("{object} slipped out of the grip"),
        }));
        notices
    }

    /// Keeps `p` if it is the deepest into its object in this stage so far.
    fn note_penetration(&mut self, p: Penetration, time_s: f64) {
        let stage = &self.stage;
        let seen = self
            .penetrations
            .iter_mut()
            .find(|k| k.stage == *stage && k.object == p.object);
        match seen {
            Some(k) if k.depth_m >= p.depth => {}
            Some(k) => {
                k.part = p.part;
                k.depth_m = p.depth;
                k.time_s = time_s;
            }
            None => self.penetrations.push(GripperPenetration {
                stage: stage.clone(),
                object: p.object,
                part: p.part,
                depth_m: p.depth,
                time_s,
            }),
        }
    }

    /// Applies (once) the pending disturbances whose time has come.
    fn happen(&mut self, due: impl Fn(&When) -> bool) -> Vec<Notice> {
        let (now, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(|d| due(&d.when));
        self.pending = later;
        now.iter()
            .map(|d| Notice {
                time_s: self.world.time(),
                what: d.apply(&mut self.world),
            })
            .collect()
    }
}

impl trex_cell::Robot for SimRobot {
    fn period_s(&self) -> f64 {
        DT
    }

    fn state(&self) -> RobotState {
        let inner = self.inner.borrow();
        RobotState {
            q: inner.q.clone(),
            time_s: inner.world.time(),
            held: inner.world.held().map(str::to_string),
            gripper_opening_m: Some(inner.world.gripper_opening()),
        }
    }

    fn servo(&mut self, q: &[f64]) -> Result<Vec<Notice>, RobotError> {
        let mut inner = self.inner.borrow_mut();
        if q.len() != inner.q.len() || q.iter().any(|v| !v.is_finite()) {
            return Err(RobotError::Refused(format!(
                "{} finite joint values are needed, got {q:?}",
                inner.q.len()
            )));
        }
        Ok(inner.step(q))
    }

    fn close_gripper(&mut self) -> Result<Grip, RobotError> {
        Ok(match self.inner.borrow_mut().world.close_gripper() {
            GraspOutcome::Grasped { object, width } => Grip::Holding {
                object: Some(object),
                width_m: width,
            },
            GraspOutcome::Nothing => Grip::Empty,
            GraspOutcome::TooWide { object, width } => Grip::Refused {
                object: Some(object),
                width_m: width,
            },
        })
    }

    fn open_gripper(&mut self) -> Result<Option<String>, RobotError> {
        Ok(self.inner.borrow_mut().world.open_gripper())
    }

    fn stop(&mut self) {}

    fn stage_started(&mut self, name: &str) -> Vec<Notice> {
        let mut inner = self.inner.borrow_mut();
        inner.stage = name.to_string();
        inner.happen(|when| matches!(when, When::Stage(s) if s == name))
    }
}

impl trex_cell::Camera for SimCamera {
    fn observe(&mut self) -> Result<(Frame, f64), CameraError> {
        let mut inner = self.inner.borrow_mut();
        let inner = &mut *inner;
        // The camera sees the arm and the hand as they are, as a real camera would (the
        // self filter, told the gripper's opening, cuts them out again).
        let drawables = inner.seen();
        let noise = inner
            .noise
            .as_mut()
            .map(|(sigma, rng)| (*sigma, rng as &mut dyn trex_geometry::SeededRng));
        let frame = render(&inner.camera, &inner.table, &drawables, noise);
        Ok((frame, inner.world.time()))
    }
}

/// `camera` with its image scaled by `scale` (intrinsics with it): the same view, fewer pixels.
fn scaled(camera: &Camera, scale: f64) -> Camera {
    let scale = if scale.is_finite() && scale > 0.0 {
        scale
    } else {
        1.0
    };
    let width = ((f64::from(camera.width) * scale).round() as u32).max(1);
    let height = ((f64::from(camera.height) * scale).round() as u32).max(1);
    let (sx, sy) = (
        f64::from(width) / f64::from(camera.width),
        f64::from(height) / f64::from(camera.height),
    );
    let k = camera.intrinsics;
    Camera {
        width,
        height,
        intrinsics: trex_plugin_api::Intrinsics {
            fx: k.fx * sx,
            fy: k.fy * sy,
            // Pixel centres at integers: the centre of the scaled image's pixel u is the
            // original's (u + 0.5) / s - 0.5.
            cx: (k.cx + 0.5) * sx - 0.5,
            cy: (k.cy + 0.5) * sy - 0.5,
        },
        world_from_camera: camera.world_from_camera,
    }
}

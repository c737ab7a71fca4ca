//! Where a stage that touches objects with the bare hand (a push, a press, a lid swung shut)
//! starts touching them. Such a stage has two scenes: the **approach** scene, with the
//! touched objects as obstacles like anything else, and the **contact** scene without them
//! (as far round their representations as the hand is wide). Only the press may use the
//! contact scene: the hand reaching over a standing lid must not cut into it.
//!
//! The subgoal is sought in the contact scene (the constraints may put the hand on the
//! object). How contact is determined, along the stage's path (its samples, about 2 cm
//! apart):
//! - The path is planned in the approach scene when it can be, so that the hand keeps the
//!   usual path clearance from the touched objects everywhere except where the path's ends
//!   make that impossible (a subgoal on the object: the path may come in towards it no
//!   deeper than the end, see `path::Tracer::required`). A stage whose *path* constraints
//!   name a touched object works it along the way (a lid swung about its hinge): its path
//!   goes through where the object stands, and is planned in the contact scene; so is the
//!   path of a stage that has no path in the approach scene (a push whose subgoal lies beyond
//!   the object), which is what every touching stage did before.
//! - **Contact begins** at the first path sample where the hand, the held object or the arm
//!   comes closer to a touched object than `path_clearance` (1 cm: the clearance every other
//!   sample keeps from the scene), measured in the approach scene — "to a touched object"
//!   meaning the approach scene is nearer there than the contact scene — and lasts to the
//!   stage's end (a push pushes until its subgoal).
//! - The safety gate checks the motion up to the last sample before contact in the approach
//!   scene and the rest in the contact scene ([`crate::safety::GateScenes`]).
//!
//! A depth cloud has no inside: the face of an object the camera does not see (a standing
//! lid's back, 1 cm behind its screen) is in neither scene, and only the path clearance keeps
//! the hand off it.

use nalgebra::{Isometry3, Point3};

use crate::collision::SceneView;
use crate::problem::StageProblem;
use crate::timing::TimedPath;

/// The scene a touching stage approaches in, and how its constraints touch.
#[derive(Clone, Copy)]
pub(crate) struct Touching<'a> {
    /// The stage's scene with the touched objects in it.
    pub approach: &'a SceneView,
    /// A path constraint names a touched object: the stage works it along its path.
    pub along_path: bool,
}

/// Smallest signed distance of the hand, the held object and the arm at joints `q` to
/// `scene` (`frames` and `centres` are reused buffers).
fn clearance_in(
    problem: &StageProblem<'_>,
    scene: &SceneView,
    q: &[f64],
    frames: &mut Vec<Isometry3<f64>>,
    centres: &mut Vec<Point3<f64>>,
) -> f64 {
    let ee = problem.tcp(q);
    let mut d = f64::INFINITY;
    problem.hand_distances_in(scene, &ee, |di| d = d.min(di));
    problem
        .body
        .world_spheres(problem.robot, &problem.world_from_base, q, frames, centres);
    d.min(problem.body.arm_scene_distance(scene, frames, centres))
}

/// The first of `joints` (path samples) at which contact begins: closer than `gap` to
/// something of `approach` that `contact` (the problem's scene, without the touched objects)
/// does not have. `None`: the path never touches them.
pub(crate) fn first_contact(
    problem: &StageProblem<'_>,
    approach: &SceneView,
    joints: &[Vec<f64>],
    gap: f64,
) -> Option<usize> {
    let (mut frames, mut centres) = (Vec::new(), Vec::new());
    joints.iter().position(|q| {
        let with = clearance_in(problem, approach, q, &mut frames, &mut centres);
        // Only the touched objects make the approach scene nearer than the contact scene.
        with < gap && with < clearance_in(problem, problem.scene, q, &mut frames, &mut centres)
    })
}

/// When the gate switches to the contact scene, on the plan's clock: the time the motion
/// passes the last sample before `contact` (samples dropped by the timing as repeats count
/// as the one they repeat); before the stage (minus infinity) when it touches from its
/// first sample.
pub(crate) fn contact_time(timed: &TimedPath, contact: usize, start_time: f64) -> f64 {
    (0..contact)
        .rev()
        .find_map(|i| timed.time_of_sample(i))
        .map_or(f64::NEG_INFINITY, |t| start_time + t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::BodyModel;
    use crate::collision::{CollisionWorld, Exclusion, Shape};
    use nalgebra::{Translation3, Vector3};
    use trex_constraints::Reps;
    use trex_robot::Robot;

    /// Contact begins at the first sample near a touched object, not near anything else (the
    /// table is in both scenes), and never on a path that stays clear of it.
    #[test]
    fn contact_begins_where_the_hand_first_nears_a_touched_object() {
        let robot = Robot::ur5e();
        let body = BodyModel::new(&robot);
        let home = robot.home();
        let tcp = robot.fk(&home);
        // A 1 cm slab 25 cm beyond the TCP along world x, the table far below.
        let slab_at = tcp.translation.vector + Vector3::new(0.25, 0.0, 0.0);
        let world = CollisionWorld::empty()
            .with_table(tcp.translation.vector.z - 0.5)
            .with_shape(
                Some("lid"),
                Translation3::from(slab_at).into(),
                Shape::Box {
                    half_extents: [0.005, 0.1, 0.1],
                },
            );
        let approach = world.view(&[]);
        let contact = world.view(&[Exclusion::around_points(
            "lid",
            &[Point3::from(slab_at)],
            0.1,
        )]);
        let reps = Reps::default();
        let problem = StageProblem {
            name: "push".into(),
            robot: &robot,
            body: &body,
            world_from_base: Isometry3::identity(),
            scene: &contact,
            clear_of: &contact,
            reps: &reps,
            subgoal_functions: Vec::new(),
            path_functions: Vec::new(),
            objects: vec!["lid".into()],
            grasp: None,
            release: false,
            held: None,
            deadline: None,
        };
        // The hand moving straight towards the slab, 5 mm a sample.
        let mut towards = vec![home.clone()];
        for k in 1..50 {
            let pose = Translation3::new(0.005 * k as f64, 0.0, 0.0) * tcp;
            let seed = towards.last().unwrap().clone();
            towards.push(robot.ik(&pose, &seed).expect("reachable").q);
        }
        let (mut f, mut c) = (Vec::new(), Vec::new());
        let mut clearance = |q: &[f64]| clearance_in(&problem, &approach, q, &mut f, &mut c);
        let expected = towards
            .iter()
            .position(|q| clearance(q) < 0.01)
            .expect("the hand comes within 1 cm of the slab");
        assert!(expected > 0, "the start is already in contact");
        assert!(clearance(&towards[expected - 1]) >= 0.01);
        assert_eq!(
            first_contact(&problem, &approach, &towards, 0.01),
            Some(expected)
        );
        // A path that stays put, clear of the slab: no contact.
        let still = vec![home.clone(); 3];
        assert_eq!(first_contact(&problem, &approach, &still, 0.01), None);
        // The table near the hand is in both scenes: not contact, however near.
        let low = CollisionWorld::empty()
            .with_table(tcp.translation.vector.z - 0.05)
            .view(&[]);
        let on_table = problem.in_scene(&low);
        assert_eq!(first_contact(&on_table, &low, &still, 0.5), None);
    }
}

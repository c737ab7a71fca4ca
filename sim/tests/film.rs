//! A filmed cell shows its stills to a watcher as they are taken: the ones taken before it
//! was set first, then each new one, the same stills `take_stills` returns.

use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;
use trex_sim::cell::SimCell;
use trex_sim::{Scene, World};

#[test]
fn a_watcher_sees_every_still_as_it_is_taken() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../host/tasks/scenes/stack-blocks.toml");
    let scene = Scene::load(&file).unwrap_or_else(|e| panic!("{e}"));
    let robot = trex_robot::Robot::ur5e();
    let q = robot.home();
    let world = World::new(&scene, &robot.fk(&q));
    let cell = SimCell::new(&scene, world, robot, nalgebra::Isometry3::identity(), q, 1);
    // Filming takes the first still at once, before anyone watches.
    cell.film(10.0, 0.25);
    let seen: Rc<RefCell<Vec<f64>>> = Rc::default();
    let log = Rc::clone(&seen);
    cell.watch_stills(Box::new(move |still| log.borrow_mut().push(still.time_s)));
    assert_eq!(*seen.borrow(), [0.0], "the still taken before the watcher");
    cell.settle(1.0);
    let watched = seen.borrow().len();
    // While settling: the watcher is called from inside the simulation, still by still.
    assert!(
        watched >= 3,
        "{watched} stills over at least a quarter second at 10/s"
    );
    let stills = cell.take_stills();
    let times: Vec<f64> = stills.iter().map(|s| s.time_s).collect();
    assert_eq!(*seen.borrow(), times);
}

//! `cargo bench -p trex-robot`: FK, closed-form IK and numerical IK of the bundled UR5e over
//! 10,000 random poses (FK of random joint vectors within the limits), each from a random seed.
//! A plain timing harness: per-call times with `Instant`, medians, means and tails printed.

use std::hint::black_box;
use std::time::Instant;

use trex_robot::{IkOptions, Isometry3, Robot, UR5E_URDF, XorShift64};

const POSES: usize = 10_000;

struct Timings {
    micros: Vec<f64>,
}

impl Timings {
    fn new() -> Timings {
        Timings {
            micros: Vec::with_capacity(POSES),
        }
    }

    fn time<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        let out = f();
        self.micros.push(start.elapsed().as_secs_f64() * 1e6);
        out
    }

    fn print(&mut self, name: &str, extra: &str) {
        self.micros.sort_by(f64::total_cmp);
        let n = self.micros.len();
        let mean = self.micros.iter().sum::<f64>() / n as f64;
        let pct = |p: f64| self.micros[((n as f64 * p) as usize).min(n - 1)];
        println!(
            "{name:<44} mean {mean:>8.3} µs  median {:>8.3}  p99 {:>8.3}  max {:>9.3}  (n = {n}){extra}",
            pct(0.5),
            pct(0.99),
            self.micros[n - 1],
        );
    }
}

/// Random reachable targets and random seeds, the same for every solver.
fn problems(robot: &Robot, seed: u64) -> Vec<(Isometry3<f64>, Vec<f64>)> {
    let mut rng = XorShift64::new(seed);
    (0..POSES)
        .map(|_| {
            let target = robot.fk(&robot.random_joints(&mut rng));
            (target, robot.random_joints(&mut rng))
        })
        .collect()
}

/// Very short calls are timed in blocks of `BLOCK` so that `Instant`'s own cost (~20 ns)
/// does not dominate; each sample is the per-call time of one block.
const BLOCK: usize = 100;

fn bench_fk(robot: &Robot) {
    let mut rng = XorShift64::new(1);
    let qs: Vec<Vec<f64>> = (0..POSES).map(|_| robot.random_joints(&mut rng)).collect();
    let mut fk = Timings::new();
    let mut frames = Timings::new();
    let mut jac = Timings::new();
    let mut buffer = Vec::new();
    for block in qs.chunks(BLOCK) {
        fk.time(|| {
            block.iter().for_each(|q| {
                black_box(robot.fk(black_box(q)));
            })
        });
        frames.time(|| {
            block
                .iter()
                .for_each(|q| robot.link_frames_into(black_box(q), black_box(&mut buffer)))
        });
        jac.time(|| {
            block.iter().for_each(|q| {
                black_box(robot.jacobian(black_box(q)));
            })
        });
    }
    for t in [&mut fk, &mut frames, &mut jac] {
        t.micros.iter_mut().for_each(|v| *v /= BLOCK as f64);
    }
    fk.print("FK base_link → tcp", " per call, blocks of 100");
    frames.print("link_frames_into", " per call, blocks of 100");
    jac.print("jacobian", " per call, blocks of 100");
}

fn bench_closed_form(robot: &Robot) {
    let problems = problems(robot, 2);
    let mut ik = Timings::new();
    let mut all = Timings::new();
    let (mut ok, mut solutions) = (0, 0);
    for (target, seed) in &problems {
        ok += ik
            .time(|| black_box(robot.ik(black_box(target), black_box(seed))))
            .is_ok() as usize;
        solutions += all
            .time(|| black_box(robot.ik_closed_form(black_box(target))))
            .len();
    }
    ik.print(
        "closed-form ik (nearest to a random seed)",
        &format!(
            ", success {ok}/{POSES} = {:.2}%",
            100.0 * ok as f64 / POSES as f64
        ),
    );
    all.print(
        "ik_closed_form (all branches)",
        &format!(
            ", {:.2} solutions per pose",
            solutions as f64 / POSES as f64
        ),
    );
}

fn bench_numerical(name: &str, robot: &Robot, from_home: bool, seed: u64) {
    let options = IkOptions::default();
    let home = robot.home();
    let mut t = Timings::new();
    let (mut ok, mut iterations) = (0, 0);
    for (target, random_seed) in &problems(robot, seed) {
        let seed = if from_home { &home } else { random_seed };
        if let Ok(sol) = t.time(|| black_box(robot.ik_numerical(black_box(target), seed, &options)))
        {
            ok += 1;
            iterations += sol.iterations;
        }
    }
    t.print(
        name,
        &format!(
            ", success {ok}/{POSES} = {:.2}%, {:.1} iterations per solved pose",
            100.0 * ok as f64 / POSES as f64,
            iterations as f64 / ok.max(1) as f64
        ),
    );
}

/// What a failure costs: targets 2 m out in random directions and orientations.
fn bench_unreachable(robot: &Robot, numerical: &Robot) {
    let mut rng = XorShift64::new(6);
    let targets: Vec<Isometry3<f64>> = (0..1000)
        .map(|_| {
            let reachable = robot.fk(&robot.random_joints(&mut rng));
            let direction = reachable.translation.vector.normalize();
            Isometry3::from_parts((direction * 2.0).into(), reachable.rotation)
        })
        .collect();
    let seed = robot.home();
    let (mut closed, mut numeric) = (Timings::new(), Timings::new());
    let (mut closed_ok, mut numeric_ok) = (0, 0);
    for target in &targets {
        closed_ok += closed.time(|| black_box(robot.ik(target, &seed))).is_ok() as usize;
        numeric_ok += numeric
            .time(|| black_box(numerical.ik_numerical(target, &seed, &IkOptions::default())))
            .is_ok() as usize;
    }
    closed.print(
        "closed-form ik, unreachable (2 m)",
        &format!(", {closed_ok} wrongly solved"),
    );
    numeric.print(
        "numerical IK, unreachable (2 m)",
        &format!(", {numeric_ok} wrongly solved"),
    );
}

fn main() {
    // `cargo bench` passes `--bench`; anything else (e.g. a filter) is ignored.
    let robot = Robot::ur5e();
    println!("trex-robot IK benchmark: UR5e + gripper (base_link → tcp), {POSES} random poses");
    bench_fk(&robot);
    bench_closed_form(&robot);
    let numerical = robot.clone().without_closed_form();
    bench_numerical("numerical IK, UR5e, random seed", &numerical, false, 3);
    bench_numerical("numerical IK, UR5e, from home", &numerical, true, 4);
    bench_unreachable(&robot, &numerical);
    let rail = UR5E_URDF.replacen(
        r#"<link name="base_link"/>"#,
        r#"<link name="rail"/><joint name="rail_joint" type="prismatic"><parent link="rail"/>
           <child link="base_link"/><axis xyz="1 0 0"/>
           <limit lower="0" upper="1" effort="1000" velocity="0.5"/></joint><link name="base_link"/>"#,
        1,
    );
    match Robot::from_urdf_str(&rail, "rail", "tcp") {
        Ok(r) => bench_numerical("numerical IK, UR5e on a 1 m rail (7 dof)", &r, false, 5),
        Err(e) => println!("rail robot failed to load: {e}"),
    }
    println!(
        "for scale (published, UR5, 10k random poses): TRAC-IK 99.6% at 360 µs mean, KDL 32% at 3.5 ms"
    );
}

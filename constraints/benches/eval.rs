//! Per-call cost of constraint evaluation. A plain timing harness (no criterion): each case
//! runs in batches and prints the median time per call.
//!
//! `cargo bench -p trex-constraints`

use std::hint::black_box;
use std::time::Instant;

use trex_constraints::{Engine, Isometry3, Limits, Point3, Rep, Reps, Vector3};

const FUNCTIONS: [&str; 11] = [
    "zero",
    "make_vec",
    "make_vecf",
    "get_pos",
    "get_rep",
    "arith",
    "above",
    "tilt",
    "top_down",
    "same_orientation",
    "centroid",
];

const SCRIPT: &str = r#"
fn above(ee, reps) {
    let target = reps["green block"].point + vec3(0, 0, 0.05);
    norm(ee.pos - target)
}
fn tilt(ee, reps) {
    abs(angle(reps["cup"].vector.dir, vec3(0, 0, 1)) - rad(60))
}
fn top_down(ee, reps) {
    1 - dot(ee.z, vec3(0, 0, -1))
}
fn same_orientation(ee, reps) {
    let a = reps["plush cat"].pose;
    rot_angle(ee, a) + distance(ee.pos, a.pos + vec3(0.1, 0, 0))
}
fn zero(ee, reps) { 0.0 }
fn make_vec(ee, reps) { vec3(0, 0, 1); 0.0 }
fn make_vecf(ee, reps) { vec3(0.0, 0.0, 1.0); 0.0 }
fn get_pos(ee, reps) { ee.pos; 0.0 }
fn get_rep(ee, reps) { reps["green block"]; 0.0 }
fn arith(ee, reps) { 1.0 + 2.0 * 3.0 - 1.0 }
fn centroid(ee, reps) {
    distance(ee.pos, mean(reps["cloud"].points))
}
"#;

fn reps() -> Reps {
    let mut reps = Reps::default();
    reps.insert(
        "green block",
        Rep::points(vec![Point3::new(0.4, 0.1, 0.02)]),
    );
    reps.insert(
        "cup",
        Rep::Vectors(vec![(
            Point3::new(0.5, 0.0, 0.0),
            Point3::new(0.5, 0.0, 0.1),
        )]),
    );
    reps.insert(
        "plush cat",
        Rep::Pose(Isometry3::new(
            Vector3::new(0.3, -0.2, 0.05),
            Vector3::new(0.0, 0.0, 0.7),
        )),
    );
    let cloud = (0..20)
        .map(|i| Point3::new(0.3 + 0.001 * i as f64, 0.0, 0.1))
        .collect();
    reps.insert("cloud", Rep::points(cloud));
    reps
}

/// (median, fastest) over `batches` of the mean time per call within a batch of `per_batch`
/// calls. The fastest batch is the least disturbed by other work on a shared machine.
fn timing_ns(batches: usize, per_batch: usize, mut f: impl FnMut()) -> (f64, f64) {
    let mut times: Vec<f64> = (0..batches)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..per_batch {
                f();
            }
            start.elapsed().as_nanos() as f64 / per_batch as f64
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], times[0])
}

/// Medians of `a` and `b` timed in alternating batches, so that load on a shared machine
/// falls on both alike.
fn interleaved_ns(
    batches: usize,
    per_batch: usize,
    mut a: impl FnMut(),
    mut b: impl FnMut(),
) -> (f64, f64) {
    let batch = |f: &mut dyn FnMut()| {
        let start = Instant::now();
        for _ in 0..per_batch {
            f();
        }
        start.elapsed().as_nanos() as f64 / per_batch as f64
    };
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    for _ in 0..batches {
        ta.push(batch(&mut a));
        tb.push(batch(&mut b));
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (median(ta), median(tb))
}

fn report(what: &str, (median, fastest): (f64, f64)) {
    println!(
        "  {what:<31} median {:>7.2} µs   fastest batch {:>7.2} µs",
        median / 1000.0,
        fastest / 1000.0
    );
}

fn main() {
    let engine = Engine::default();
    let script = engine
        .compile("bench", SCRIPT)
        .expect("the bench script compiles");
    let reps = reps();
    let mut eval = script.bind(&engine, &reps);
    let ee = Isometry3::new(Vector3::new(0.4, 0.1, 0.2), Vector3::new(3.0, 0.0, 0.0));

    // The same engine without a wall-clock budget: no progress callback at all, so the
    // difference is what the time budget costs a call.
    let unclocked = Engine::new(Limits {
        time_budget: None,
        ..Limits::default()
    });
    let unclocked_script = unclocked
        .compile("bench", SCRIPT)
        .expect("the bench script compiles");
    let mut unclocked_eval = unclocked_script.bind(&unclocked, &reps);

    println!("constraint evaluation, median per call:");
    for function in FUNCTIONS {
        // Warm up, and fail loudly rather than time an error path.
        eval.cost(function, &ee)
            .expect("the bench function evaluates");
        let t = timing_ns(51, 2_000, || {
            black_box(eval.cost(black_box(function), black_box(&ee)).ok());
        });
        report(&format!("cost {function}"), t);
    }
    println!("the same without the time budget (interleaved batches, median per call):");
    for function in FUNCTIONS {
        let (clocked, plain) = interleaved_ns(
            51,
            2_000,
            || {
                black_box(eval.cost(black_box(function), black_box(&ee)).ok());
            },
            || {
                black_box(
                    unclocked_eval
                        .cost(black_box(function), black_box(&ee))
                        .ok(),
                );
            },
        );
        println!(
            "  {function:<18} with budget {:>6.3} µs   without {:>6.3} µs   ({:+.1} %)",
            clocked / 1000.0,
            plain / 1000.0,
            100.0 * (clocked - plain) / plain
        );
    }
    let t = timing_ns(51, 2_000, || {
        eval.set_reps(black_box(&reps));
    });
    report("set_reps (4 objects, same)", t);
    let moved = [
        reps.moved_with("cup", &Isometry3::translation(0.0, 0.0, 0.01)),
        reps.moved_with("cup", &Isometry3::translation(0.0, 0.0, 0.02)),
    ];
    let mut i = 0;
    let t = timing_ns(51, 2_000, || {
        i += 1;
        eval.set_reps(black_box(&moved[i % 2]));
    });
    report("set_reps (4 objects, 1 moved)", t);
    let t = timing_ns(51, 2_000, || {
        i += 1;
        black_box(reps.moved_with(
            "cup",
            &Isometry3::translation(0.0, 0.0, 0.01 * (i % 2) as f64),
        ));
    });
    report("Reps::moved_with (4 objects)", t);
    let t = timing_ns(21, 200, || {
        black_box(engine.compile("bench", black_box(SCRIPT)).ok());
    });
    report("compile (whole script)", t);
    let t = timing_ns(11, 10, || {
        black_box(Engine::default());
    });
    report("Engine::new", t);
}

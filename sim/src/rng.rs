//! The seeded generator behind trial randomisation and sensor noise: the robot crate's
//! xorshift, so one seed reproduces a whole trial.

pub use trex_robot::XorShift64 as Rng;

/// A standard normal sample (Box–Muller).
pub fn normal(rng: &mut Rng) -> f64 {
    let u1 = rng.next_f64().max(1e-300);
    let u2 = rng.next_f64();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

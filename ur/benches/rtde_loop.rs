//! `cargo bench -p trex-ur --bench rtde_loop [-- SECONDS]`: the UR back-end's servo loop
//! against the loopback controller emulator. `UrRobot::servo` is called back to back for
//! SECONDS (default 10) with a slow sine on every joint; each call writes the target
//! registers and returns when the emulator's next 500 Hz data package has arrived, so the
//! loop's period is the client's whole round: send, the controller's tick, receive, decode.
//!
//! Prints the loop period (median, p1, p99), the jitter (|period − 2 ms|: median, p99, max),
//! the packages the loop skipped (controller timestamps more than one period apart) and the
//! achieved rate. The emulator sleeps to each tick and yields for its last 300 µs
//! (`EmulatorConfig::spin_us`). Client and emulator share this machine's cores: on a real controller the
//! emulator's tick is the controller's, and the network adds its latency.

use std::time::Instant;
use trex_cell::Robot;
use trex_ur::emulator::{Emulator, EmulatorConfig};
use trex_ur::{GripperChoice, UrConfig, UrRobot};

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn ms(s: f64) -> String {
    format!("{:.3} ms", s * 1e3)
}

fn main() {
    let seconds: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(10.0);
    // The emulated controller's clock: sleep, then yield for the last 300 µs of each tick.
    let emu = Emulator::start(EmulatorConfig {
        spin_us: 300,
        ..EmulatorConfig::default()
    })
    .expect("emulator");
    let config = UrConfig {
        gripper: GripperChoice::None,
        ..UrConfig::default()
    };
    let mut robot = UrRobot::connect(&emu.address(), config).expect("connect to the emulator");
    let period = robot.period_s();
    let q0 = robot.state().q;
    // 0.2 rad amplitude at 0.5 Hz: 0.63 rad/s at most, under the default --max-speed 1.
    let (amplitude, omega) = (0.2, std::f64::consts::PI);
    let start = Instant::now();
    let mut last = start;
    let mut periods = Vec::new();
    let mut stamps = Vec::new();
    let mut k = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        k += 1;
        let t = k as f64 * period;
        let q: Vec<f64> = q0
            .iter()
            .map(|q| q + amplitude * (1.0 - (omega * t).cos()))
            .collect();
        robot.servo(&q).expect("servo");
        let now = Instant::now();
        periods.push((now - last).as_secs_f64());
        stamps.push(robot.state().time_s);
        last = now;
    }
    // The first period includes connecting; leave it out.
    periods.remove(0);
    let mut jitter: Vec<f64> = periods.iter().map(|p| (p - period).abs()).collect();
    periods.sort_by(f64::total_cmp);
    jitter.sort_by(f64::total_cmp);
    let skipped: usize = stamps
        .windows(2)
        .map(|w| (((w[1] - w[0]) / period).round() as i64 - 1).max(0) as usize)
        .sum();
    let elapsed = start.elapsed().as_secs_f64();
    println!(
        "UrRobot::servo against the emulator, {:.0} Hz controller, {} calls in {:.1} s ({:.1} Hz)",
        1.0 / period,
        k,
        elapsed,
        k as f64 / elapsed
    );
    println!(
        "  loop period  median {}  p1 {}  p99 {}",
        ms(quantile(&periods, 0.5)),
        ms(quantile(&periods, 0.01)),
        ms(quantile(&periods, 0.99))
    );
    println!(
        "  jitter       median {}  p99 {}  max {}",
        ms(quantile(&jitter, 0.5)),
        ms(quantile(&jitter, 0.99)),
        ms(quantile(&jitter, 1.0))
    );
    println!("  controller packages the loop skipped: {skipped}");
    let goal = quantile(&jitter, 0.99) <= 1e-3;
    println!(
        "  goal (500 Hz, p99 jitter <= 1 ms): {}",
        if goal { "met" } else { "NOT met" }
    );
}

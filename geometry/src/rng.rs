//! The seeded random number generators: small, deterministic, any seed is fine.
//!
//! Two algorithms, because seeded results are quoted per seed (the bench's trials, the
//! solver's restarts) and each keeps the sequence it has always drawn:
//! [`XorShift64`] (xorshift64*) for the simulator's trial randomisation and sensor noise, the
//! robot's IK restarts and the fixtures' depth noise; [`SplitMix64`] for the solver's starting
//! points and the frames' depth holes. Both give the same derived samples through
//! [`SeededRng`]. Not for cryptography.

/// Uniform and normal samples drawn from a stream of 64-bit words.
pub trait SeededRng {
    /// The next 64 random bits.
    fn next_u64(&mut self) -> u64;

    /// Uniform in [0, 1), from the top 53 bits of one word.
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// A standard normal sample (Box–Muller, two uniforms per sample).
    fn normal(&mut self) -> f64 {
        // The clamp keeps ln finite for the one word in 2^53 that gives exactly 0.
        let u1 = self.next_f64().max(1e-300);
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Marsaglia's xorshift64 with Vigna's multiplicative output scramble (xorshift64*), its state
/// seeded through one SplitMix64 step so that 0 (a fixed point of plain xorshift) and
/// neighbouring seeds give unrelated streams.
#[derive(Debug, Clone)]
pub struct XorShift64 {
    state: u64,
}

impl XorShift64 {
    /// The generator for `seed`; every seed, 0 included, is fine.
    pub fn new(seed: u64) -> XorShift64 {
        let z = splitmix_output(seed.wrapping_add(GOLDEN_GAMMA));
        XorShift64 {
            state: if z == 0 { XORSHIFT_MULTIPLIER } else { z },
        }
    }
}

impl SeededRng for XorShift64 {
    fn next_u64(&mut self) -> u64 {
        let mut x = self.state;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.state = x;
        x.wrapping_mul(XORSHIFT_MULTIPLIER)
    }
}

/// Vigna's SplitMix64: a Weyl sequence (the state, stepping by the golden gamma) through a
/// mixing function. The state starts at the seed itself.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// The generator for `seed`; every seed, 0 included, is fine.
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64 { state: seed }
    }
}

impl SeededRng for SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN_GAMMA);
        splitmix_output(self.state)
    }
}

const GOLDEN_GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;
const XORSHIFT_MULTIPLIER: u64 = 0x2545_F491_4F6C_DD1D;

/// SplitMix64's output function (Stafford's variant 13 mixer).
fn splitmix_output(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first words of each stream, recorded from the generators this module replaced
    /// (trex-robot's XorShift64 and trex-solver's Rng): seeded results quoted per seed depend
    /// on these exact sequences.
    #[test]
    fn the_streams_are_the_ones_results_are_quoted_with() {
        let mut x = XorShift64::new(1);
        let mut s = SplitMix64::new(1);
        let xs: Vec<u64> = (0..3).map(|_| x.next_u64()).collect();
        let ss: Vec<u64> = (0..3).map(|_| s.next_u64()).collect();
        assert_eq!(xs, XORSHIFT_SEED_1);
        assert_eq!(ss, SPLITMIX_SEED_1);
        assert_eq!(XorShift64::new(1).uniform(-1.0, 2.0), -0.11785983437390513);
        assert_eq!(SplitMix64::new(1).normal(), -0.028249746095854702);
    }

    const XORSHIFT_SEED_1: [u64; 3] = [
        5424204624148110235,
        15555979849632202484,
        6851360858507811590,
    ];
    const SPLITMIX_SEED_1: [u64; 3] = [
        10451216379200822465,
        13757245211066428519,
        17911839290282890590,
    ];

    #[test]
    fn deterministic_in_range_and_uniform_enough() {
        for mut rng in [
            Box::new(XorShift64::new(0)) as Box<dyn SeededRng>,
            Box::new(SplitMix64::new(0)),
        ] {
            let mut mean = 0.0;
            for _ in 0..10_000 {
                let x = rng.next_f64();
                assert!((0.0..1.0).contains(&x));
                mean += x / 10_000.0;
            }
            assert!((mean - 0.5).abs() < 0.02, "mean {mean}");
        }
        let (mut a, mut b) = (XorShift64::new(7), XorShift64::new(7));
        assert!((0..1000).all(|_| a.next_u64() == b.next_u64()));
        assert_ne!(XorShift64::new(1).next_u64(), XorShift64::new(2).next_u64());
        assert_ne!(SplitMix64::new(1).next_u64(), SplitMix64::new(2).next_u64());
    }

    #[test]
    fn uniform_and_normal_samples_have_their_moments() {
        let mut rng = SplitMix64::new(3);
        let u: Vec<f64> = (0..20_000).map(|_| rng.uniform(-2.0, 4.0)).collect();
        assert!(u.iter().all(|x| (-2.0..4.0).contains(x)));
        let mean = u.iter().sum::<f64>() / u.len() as f64;
        assert!((mean - 1.0).abs() < 0.05, "{mean}");
        let mut rng = XorShift64::new(3);
        let n: Vec<f64> = (0..20_000).map(|_| rng.normal()).collect();
        let mean = n.iter().sum::<f64>() / n.len() as f64;
        let var = n.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }
}

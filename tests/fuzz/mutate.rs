//! Seeded mutation of valid inputs into hostile ones, for the bounded fuzz tests of the
//! parsers (frame reader, registry files, history, plan.json, representations). Each crate's
//! `tests/fuzz.rs` includes this file by path (`#[path = ".../tests/fuzz/mutate.rs"]`), so
//! one mutator serves them all without a crate of its own.
//!
//! Deterministic: the same seed gives the same inputs, so a failure names the seed and
//! iteration that reproduce it.

#![allow(dead_code)]

/// SplitMix64: enough spread for choosing mutations, and no dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Tokens that break parsers more often than random bytes do: numbers JSON and TOML cannot
/// hold or that overflow integer types, quotes and brackets, huge and deeply nested values.
const TOKENS: &[&str] = &[
    "NaN",
    "nan",
    "-inf",
    "inf",
    "Infinity",
    "1e309",
    "-1e309",
    "1e-320",
    "-0",
    "0",
    "-1",
    "4294967296",
    "18446744073709551616",
    "-9223372036854775809",
    "1.7976931348623157e308",
    "null",
    "true",
    "\"\"",
    "\"",
    "'",
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    "=",
    "\\",
    "\\u0000",
    "\u{feff}",
    "é",
    "\"\"\"",
    "[[",
    "]]",
    "#",
    "\n",
    "\r\n",
    "\t",
];

/// `input` changed by one to four random edits: flip, delete, duplicate or truncate a
/// range, insert a token, a long run of one character or a deep nesting.
pub fn mutate(input: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut out = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = if out.is_empty() {
            0
        } else {
            rng.below(out.len() + 1)
        };
        match rng.below(8) {
            0 if !out.is_empty() => {
                let i = rng.below(out.len());
                out[i] ^= 1 << rng.below(8);
            }
            1 if !out.is_empty() => {
                let end = (at + 1 + rng.below(16)).min(out.len());
                out.drain(at.min(end)..end);
            }
            2 if !out.is_empty() => {
                let end = (at + 1 + rng.below(32)).min(out.len());
                let piece = out[at.min(end)..end].to_vec();
                out.splice(at..at, piece);
            }
            3 => out.truncate(at),
            4 => {
                let run = [b'a', b'9', b'[', b'{', b'"'][rng.below(5)];
                let n = [10, 1000, 100_000][rng.below(3)];
                out.splice(at..at, std::iter::repeat_n(run, n));
            }
            5 => {
                let depth = 1 + rng.below(300);
                let deep = format!("{}1{}", "[".repeat(depth), "]".repeat(depth));
                out.splice(at..at, deep.into_bytes());
            }
            _ => {
                let token = TOKENS[rng.below(TOKENS.len())].as_bytes().to_vec();
                // Replace a number-ish run at `at`, if there is one, else insert.
                let end = out[at..]
                    .iter()
                    .position(|b| !(b.is_ascii_digit() || b"-+.eE".contains(b)))
                    .map_or(out.len(), |n| at + n);
                out.splice(at..end, token);
            }
        }
    }
    out
}

/// The files of `dir` whose names end in `.ext`, sorted by name and read whole: the valid
/// inputs a fuzz run mutates.
pub fn files_in(dir: &std::path::Path, ext: &str) -> Vec<Vec<u8>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    files.sort();
    files
        .iter()
        .map(|f| std::fs::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display())))
        .collect()
}

/// A refusal's message stays under `max_bytes` whatever the input held (parsers echo it).
pub fn assert_short(message: &str, max_bytes: usize) {
    assert!(
        message.len() < max_bytes,
        "a {}-byte message: {message:.300}",
        message.len()
    );
}

/// Runs `check` on `iterations` mutations of `inputs` (round robin), turning a panic into a
/// failure that names the seed, the iteration and the start of the input that caused it.
pub fn run(seed: u64, iterations: usize, inputs: &[Vec<u8>], check: impl Fn(&[u8])) {
    let mut rng = Rng::new(seed);
    for i in 0..iterations {
        let input = mutate(&inputs[i % inputs.len()], &mut rng);
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check(&input)));
        if outcome.is_err() {
            let shown = String::from_utf8_lossy(&input[..input.len().min(400)]).into_owned();
            panic!("seed {seed}, iteration {i}: the parser panicked on:\n{shown}");
        }
    }
}

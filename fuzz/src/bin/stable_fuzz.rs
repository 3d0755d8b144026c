//! The fuzz targets' bodies on the stable toolchain, for machines without nightly (where
//! `cargo fuzz` cannot build its sanitizer-instrumented binaries).
//!
//! Not coverage-guided: it mutates the seed corpus (`fuzz/seeds/<target>/`, plus
//! `fuzz/corpus/<target>/` when a `cargo fuzz` run left one) at random, with a fixed seed so a
//! run can be repeated, and runs the same checks as the libFuzzer targets and the proptests.
//! A failing input is written to `fuzz/artifacts/<target>/crash-<hash>`; copy it to
//! `fuzz/regressions/<target>/` to have `cargo test` replay it from then on.
//!
//! ```sh
//! cd fuzz && cargo run --release --bin stable_fuzz -- dataset --seconds 60
//! ```

#[allow(dead_code)] // each target uses one of the checks
#[path = "../../../tests/it/decoders/checks.rs"]
mod checks;

#[allow(dead_code)]
#[path = "../../../tests/it/kuka/kuka_checks.rs"]
mod kuka_checks;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const TARGETS: &[(&str, fn(&[u8]))] = &[
    ("simple_message", checks::simple_message),
    ("robot_codec", checks::robot_codec),
    ("sensor_codec", checks::sensor_codec),
    ("operator_request", checks::operator_request),
    ("operator_reply", checks::operator_reply),
    ("dataset", checks::dataset),
    ("config", checks::config),
    ("ur_rtde", checks::ur_rtde),
    ("export_source", checks::export_source),
    ("genicam_payload", checks::genicam_payload),
    ("kuka_eki", kuka_checks::kuka_eki),
    ("kuka_kvp", kuka_checks::kuka_kvp),
];

/// Largest input the mutator builds (the big formats' seeds are a few kB).
const MAX_INPUT: usize = 64 * 1024;

/// Bytes that make decoders take unusual branches.
const INTERESTING: &[&[u8]] = &[
    b"\n",
    b"\r\n",
    b"*",
    b"SCPS",
    b"\x01",
    b"\x00\x00\x00\x80",
    b"\xff\xff\xff\xff",
    b"\x00\x00\x01\x00",
    b"\"",
    b"{",
    b"}",
    b"[",
    b"]",
    b",",
    b":",
    b"=",
    b"nan",
    b"inf",
    b"1e999",
    b"-0",
    b"18446744073709551616",
    b"\xc3\x28",
    b"\xed\xa0\x80",
    b"\\u0000",
    b"null",
    b"[[",
    b"]]",
];

/// xorshift64*: enough randomness for mutation, repeatable from the seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

fn mutate(rng: &mut Rng, pool: &[Vec<u8>], input: &mut Vec<u8>) {
    for _ in 0..1 + rng.below(8) {
        let n = input.len();
        let at = rng.below(n + 1);
        match rng.below(9) {
            0 if n > 0 => input[at.min(n - 1)] ^= 1 << rng.below(8),
            1 if n > 0 => input[at.min(n - 1)] = rng.next() as u8,
            2 => input.truncate(at),
            3 => {
                let len = 1 + rng.below(64);
                input.drain(at..(at + len).min(n));
            }
            4 => {
                let piece = INTERESTING[rng.below(INTERESTING.len())];
                input.splice(at..at, piece.iter().copied());
            }
            5 => {
                let len = 1 + rng.below(256);
                let piece = input[at..(at + len).min(n)].to_vec();
                let to = rng.below(n + 1);
                input.splice(to..to, piece);
            }
            6 => {
                let other = &pool[rng.below(pool.len())];
                let from = rng.below(other.len() + 1);
                input.truncate(at);
                input.extend_from_slice(&other[from..]);
            }
            7 if n >= 4 => {
                // A little-endian length or count field set to a boundary value.
                let value: u32 =
                    [0, 1, 0x7fff_ffff, 0xffff_ffff, 131_116, 16_384, 65_536][rng.below(7)];
                let at = at.min(n - 4);
                input[at..at + 4].copy_from_slice(&value.to_le_bytes());
            }
            _ => {
                let len = 1 + rng.below(32);
                input.extend((0..len).map(|_| rng.next() as u8));
            }
        }
    }
    input.truncate(MAX_INPUT);
}

fn files(dir: &Path) -> Vec<Vec<u8>> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(Result::ok).map(|e| e.path()).collect();
    paths.sort();
    paths
        .iter()
        .filter(|p| p.is_file())
        .filter_map(|p| std::fs::read(p).ok())
        .collect()
}

fn fnv(data: &[u8]) -> u64 {
    data.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

struct Args {
    target: String,
    seconds: u64,
    iterations: u64,
    seed: u64,
}

fn parse_args() -> Result<Args, String> {
    let mut args = std::env::args().skip(1);
    let target = args
        .next()
        .ok_or("usage: stable_fuzz TARGET [--seconds N] [--iterations N] [--seed N]")?;
    let mut parsed = Args {
        target,
        seconds: 60,
        iterations: u64::MAX,
        seed: 1,
    };
    while let Some(flag) = args.next() {
        let value = args.next().ok_or(format!("{flag} needs a value"))?;
        let value: u64 = value
            .parse()
            .map_err(|_| format!("{flag}: not a number: {value}"))?;
        match flag.as_str() {
            "--seconds" => parsed.seconds = value,
            "--iterations" => parsed.iterations = value,
            "--seed" => parsed.seed = value.max(1),
            _ => return Err(format!("unknown option {flag}")),
        }
    }
    Ok(parsed)
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let Some(&(name, check)) = TARGETS.iter().find(|(n, _)| *n == args.target) else {
        let names: Vec<&str> = TARGETS.iter().map(|(n, _)| *n).collect();
        eprintln!(
            "unknown target {}; targets: {}",
            args.target,
            names.join(", ")
        );
        std::process::exit(2);
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut pool = files(&root.join("seeds").join(name));
    pool.extend(files(&root.join("corpus").join(name)));
    pool.extend(files(&root.join("regressions").join(name)));
    if pool.is_empty() {
        pool.push(Vec::new());
    }
    // Silence the default hook: a failure is reported once, below, with its file.
    std::panic::set_hook(Box::new(|_| {}));
    let mut rng = Rng(args.seed);
    let deadline = Instant::now() + Duration::from_secs(args.seconds);
    let mut runs = 0u64;
    let mut input = Vec::new();
    while runs < args.iterations && Instant::now() < deadline {
        // The pool itself first, then mutations of it.
        if (runs as usize) < pool.len() {
            input.clone_from(&pool[runs as usize]);
        } else {
            input.clone_from(&pool[rng.below(pool.len())]);
            mutate(&mut rng, &pool, &mut input);
        }
        runs += 1;
        if let Err(panic) = std::panic::catch_unwind(|| check(&input)) {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            let dir = root.join("artifacts").join(name);
            let path = dir.join(format!("crash-{:016x}", fnv(&input)));
            let saved = std::fs::create_dir_all(&dir).and_then(|()| std::fs::write(&path, &input));
            eprintln!("{name}: run {runs} failed: {message}");
            match saved {
                Ok(()) => eprintln!("input saved to {}", path.display()),
                Err(e) => eprintln!("cannot save the input to {}: {e}", path.display()),
            }
            std::process::exit(1);
        }
    }
    println!(
        "{name}: {runs} runs, no failure (seed {}, {} inputs in the pool)",
        args.seed,
        pool.len()
    );
}

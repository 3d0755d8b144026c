//! The KUKA decoders against hostile input (seeded proptests over `kuka_checks`), and the fuzz
//! seed corpora `fuzz/seeds/kuka_eki/` and `fuzz/seeds/kuka_kvp/` replayed.

use super::kuka_checks::{kuka_eki, kuka_kvp};
use proptest::prelude::*;
use std::path::Path;

const STATE: &str = r#"<ScpState Version="1" Tick="1" Ack="7" Result="1" Reason="0" Done="6" Busy="TRUE" Stops="0" Dropped="0" Moving="TRUE" Mode="3" Drives="TRUE" Estop="FALSE" StopMess="FALSE" Ov="100"><Axis A1="1.0" A2="2.0" A3="3.0" A4="4.0" A5="5.0" A6="6.0" /></ScpState>"#;
const ANSWER: &[u8] = b"\x00\x01\x00\x09\x00\x00\x03100\x00\x01\x01";
const VALUE: &str = "{SCP_STATE_T: ACK 7, RESULT 1, REASON 0, DONE 6, STOPS 0, DROPPED 0, LOSTS 0, BEAT 981, BUSY TRUE}";

fn seeds(target: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/seeds")
        .join(target);
    let mut out: Vec<Vec<u8>> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| std::fs::read(e.unwrap().path()).unwrap())
        .collect();
    out.sort();
    assert!(!out.is_empty(), "no seeds in {}", dir.display());
    out
}

#[test]
fn the_seed_corpora_pass_the_checks() {
    for seed in seeds("kuka_eki") {
        kuka_eki(&seed);
    }
    for seed in seeds("kuka_kvp") {
        kuka_kvp(&seed);
    }
}

/// A byte flip, a cut and a splice of a known-good input.
fn mutated(good: &'static [u8]) -> impl Strategy<Value = Vec<u8>> {
    (any::<u8>(), 0..good.len(), any::<u8>(), 0..=good.len()).prop_map(
        move |(chunk, at, byte, cut)| {
            let mut v = vec![chunk];
            v.extend_from_slice(good);
            v[1 + at] = byte;
            v.truncate(1 + cut.max(at));
            v.extend_from_slice(good);
            v
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, rng_seed: proptest::test_runner::RngSeed::Fixed(27), ..ProptestConfig::default() })]

    #[test]
    fn eki_never_panics_on_bytes(data in proptest::collection::vec(any::<u8>(), 0..600)) {
        kuka_eki(&data);
    }

    #[test]
    fn eki_never_panics_on_near_misses(data in mutated(STATE.as_bytes())) {
        kuka_eki(&data);
    }

    #[test]
    fn kvp_never_panics_on_bytes(data in proptest::collection::vec(any::<u8>(), 0..600)) {
        kuka_kvp(&data);
    }

    #[test]
    fn kvp_never_panics_on_near_misses(data in mutated(ANSWER)) {
        kuka_kvp(&data);
    }

    #[test]
    fn krl_values_never_panic_on_near_misses(data in mutated(VALUE.as_bytes())) {
        kuka_kvp(&data);
    }
}

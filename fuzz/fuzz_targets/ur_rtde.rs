//! `cargo fuzz run ur_rtde`: the checks of `tests/it/decoders/checks.rs` under libFuzzer
//! (RTDE framing and packages, the link's recipe, the mock's URScript reader).
#![no_main]

#[allow(dead_code)] // each target uses one of the checks
#[path = "../../tests/it/decoders/checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::ur_rtde(data));

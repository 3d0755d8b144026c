//! `cargo fuzz run gocator_data`: the checks of `tests/it/gocator/gocator_decoders/checks.rs` under libFuzzer.
#![no_main]

#[allow(dead_code)] // each target uses one of the checks
#[path = "../../tests/it/gocator/gocator_decoders/checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::gocator_data(data));

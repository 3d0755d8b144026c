//! `cargo fuzz run opcua_users`: the checks of `tests/it/decoders/checks.rs` under libFuzzer.
#![no_main]

#[allow(dead_code)] // each target uses one of the checks
#[path = "../../tests/it/decoders/checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::opcua_users(data));

//! `cargo fuzz run kuka_kvp`: the checks of `tests/it/kuka/kuka_checks.rs` under libFuzzer
//! (KUKAVARPROXY framing both ways, KRL value text).
#![no_main]

#[allow(dead_code)] // each target uses one of the checks
#[path = "../../tests/it/kuka/kuka_checks.rs"]
mod kuka_checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| kuka_checks::kuka_kvp(data));

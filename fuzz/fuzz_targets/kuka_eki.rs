//! `cargo fuzz run kuka_eki`: the checks of `tests/it/kuka/kuka_checks.rs` under libFuzzer
//! (EthernetKRL's XML stream cutter, state and command documents).
#![no_main]

#[allow(dead_code)] // each target uses one of the checks
#[path = "../../tests/it/kuka/kuka_checks.rs"]
mod kuka_checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| kuka_checks::kuka_eki(data));

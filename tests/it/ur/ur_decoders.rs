//! The UR decoders against hostile input (the checks are shared with the fuzz target
//! `fuzz/fuzz_targets/ur_rtde.rs`): arbitrary bytes, mutations of the documented packages,
//! random well-formed packages in both directions, random data packages for the link's
//! recipe, and the URScript the client writes for any finite target.

use crate::decoders::checks;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use scpcal::devices::robot::ur::recipe::Value;
use scpcal::devices::robot::ur::rtde::{ClientPackage, ControllerPackage, RawPackage};
use scpcal::devices::robot::ur::script::{move_program, JointMove};
use scpcal::devices::robot::ur::state::UrState;
use scpcal::mock::ur::script::{parse_program, take_program, Statement};

fn seeded(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(14),
        ..Config::default()
    }
}

/// The documented packages, concatenated (a whole handshake and stream).
fn documented() -> Vec<u8> {
    let doc = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/ur.md"));
    let mut bytes = Vec::new();
    let mut inside = false;
    for line in doc.lines() {
        if line.starts_with("```hex") {
            inside = true;
        } else if line.starts_with("```") {
            inside = false;
        } else if inside {
            bytes.extend(
                line.split_whitespace()
                    .filter_map(|b| u8::from_str_radix(b, 16).ok()),
            );
        }
    }
    bytes
}

fn name() -> impl Strategy<Value = String> {
    "[a-z_0-9]{1,24}"
}

proptest! {
    #![proptest_config(seeded(256))]

    #[test]
    fn arbitrary_bytes(data in proptest::collection::vec(any::<u8>(), 0..2048)) {
        checks::ur_rtde(&data);
    }

    #[test]
    fn mutated_documented_packages(
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
        cut in any::<usize>(),
    ) {
        let mut data = documented();
        for (at, byte) in flips {
            let i = at % data.len();
            data[i] ^= byte;
        }
        data.truncate(cut % (data.len() + 1));
        checks::ur_rtde(&[&[0u8][..], &data].concat());
        checks::ur_rtde(&[&[255u8][..], &data].concat());
    }

    #[test]
    fn setup_packages_round_trip(
        frequency_hz in 0.001f64..1e6,
        variables in proptest::collection::vec(name(), 0..40),
    ) {
        let p = ClientPackage::SetupOutputs { frequency_hz, variables };
        let raw = p.encode().unwrap();
        prop_assert_eq!(ClientPackage::decode(&raw).unwrap(), p);
        let reply = ControllerPackage::SetupOutputs { recipe_id: 1, types: vec!["DOUBLE".into(); 3] };
        prop_assert_eq!(ControllerPackage::decode(&reply.encode().unwrap()).unwrap(), reply);
    }

    #[test]
    fn data_packages_of_the_link_recipe_round_trip(
        q in proptest::array::uniform6(-10.0f64..10.0),
        qd in proptest::array::uniform6(-5.0f64..5.0),
        modes in (any::<i32>(), any::<i32>(), any::<u32>(), any::<u32>()),
    ) {
        let state = UrState {
            timestamp_s: 3.25,
            actual_q_rad: q,
            actual_qd_rad_s: qd,
            target_q_rad: q,
            robot_mode: modes.0,
            safety_mode: modes.1,
            runtime_state: modes.2,
            robot_status_bits: modes.3,
        };
        let recipe = UrState::recipe(1);
        let body = recipe.encode(&state.to_values()).unwrap();
        let raw = ControllerPackage::Data { recipe_id: 1, body }.encode().unwrap();
        let bytes = raw.to_bytes().unwrap();
        checks::ur_rtde(&[&[7u8][..], &bytes].concat());
        let ControllerPackage::Data { recipe_id, body } = ControllerPackage::decode(&raw).unwrap() else {
            panic!("not a data package");
        };
        let back = UrState::from_values(&recipe.decode(recipe_id, &body).unwrap()).unwrap();
        prop_assert_eq!(back, state);
        // A wrong value type is refused, not written.
        let mut values = UrState::recipe(1).fields.iter().map(|_| Value::Bool(true)).collect::<Vec<_>>();
        values.truncate(8);
        prop_assert!(recipe.encode(&values).is_err());
    }

    #[test]
    fn unknown_package_types_are_named(kind in any::<u8>(), payload in proptest::collection::vec(any::<u8>(), 0..64)) {
        let raw = RawPackage { kind, payload };
        if !b"VvMUOISP".contains(&kind) {
            prop_assert!(ClientPackage::decode(&raw).unwrap_err().to_string().contains("unknown"));
            prop_assert!(ControllerPackage::decode(&raw).unwrap_err().to_string().contains("unknown"));
        }
    }

    #[test]
    fn the_mock_reads_every_program_the_client_writes(
        q in proptest::collection::vec(-7.0f64..7.0, 6),
        v in 0.0001f64..10.0,
        a in 0.0001f64..100.0,
    ) {
        let m = JointMove { q_rad: q, v_rad_s: v, a_rad_s2: a }.as_written();
        let text = move_program(&m);
        let (program, used) = take_program(text.as_bytes()).unwrap();
        prop_assert_eq!(used, text.len());
        let parsed = parse_program(&program).unwrap();
        prop_assert_eq!(parsed.statement, Statement::MoveJ { q_rad: m.q_rad, a_rad_s2: m.a_rad_s2, v_rad_s: m.v_rad_s });
    }

    #[test]
    fn arbitrary_script_text(text in "(def [a-z]{1,4}\\(\\):\n)?[ -~]{0,80}\n(end\n)?") {
        checks::ur_rtde(text.as_bytes());
    }
}

#[test]
fn the_fuzz_seeds_pass_the_checks() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/ur_rtde");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("fuzz/seeds/ur_rtde") {
        let path = entry.unwrap().path();
        checks::ur_rtde(&std::fs::read(&path).unwrap());
        n += 1;
    }
    assert!(n >= 2, "seeds in {}", dir.display());
}

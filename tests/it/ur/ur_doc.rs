//! `protocol/ur.md` is what the code does: every hex example decodes in its direction and
//! encodes back to the same bytes, the data package is the state the text describes, the
//! configuration example parses, and the programs shown are the ones the client writes.

use scpcal::devices::robot::ur::recipe::Recipe;
use scpcal::devices::robot::ur::rtde::{split_all, ClientPackage, ControllerPackage};
use scpcal::devices::robot::ur::script::{move_program, stop_program, JointMove};
use scpcal::devices::robot::ur::state::{UrState, OUTPUT_VARIABLES};
use scpcal::devices::robot::{LinkConfig, RobotLinkConfig};
use std::f64::consts::{FRAC_PI_2, PI};

const DOC: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/ur.md"));

/// `(info string, body)` of every fenced block whose info string starts with `tag`.
fn fenced(tag: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut current: Option<(String, String)> = None;
    for line in DOC.lines() {
        match (current.as_mut(), line.trim_start().strip_prefix("```")) {
            (None, Some(info)) if info.starts_with(tag) => {
                current = Some((info.trim().to_string(), String::new()))
            }
            (Some(_), Some(_)) => out.push(current.take().unwrap_or_default()),
            (Some((_, body)), None) => {
                body.push_str(line);
                body.push('\n');
            }
            _ => {}
        }
    }
    out
}

fn hex(text: &str) -> Vec<u8> {
    text.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap_or_else(|_| panic!("bad hex byte {b}")))
        .collect()
}

#[test]
fn every_hex_example_decodes_and_encodes_back_to_its_bytes() {
    let blocks = fenced("hex");
    assert_eq!(blocks.len(), 11, "the examples changed: update this test");
    let mut client = Vec::new();
    let mut controller = Vec::new();
    for (info, body) in &blocks {
        let bytes = hex(body);
        let (packages, error) = split_all(&bytes);
        assert!(error.is_none() && packages.len() == 1, "{info}: {body}");
        let raw = &packages[0];
        match info.as_str() {
            "hex client" => {
                let p = ClientPackage::decode(raw).unwrap_or_else(|e| panic!("{e}: {body}"));
                assert_eq!(p.encode().unwrap().to_bytes().unwrap(), bytes);
                client.push(p);
            }
            "hex controller" => {
                let p = ControllerPackage::decode(raw).unwrap_or_else(|e| panic!("{e}: {body}"));
                assert_eq!(p.encode().unwrap().to_bytes().unwrap(), bytes);
                controller.push(p);
            }
            other => panic!("unknown direction `{other}`"),
        }
    }
    let variables: Vec<String> = OUTPUT_VARIABLES.iter().map(|v| v.to_string()).collect();
    assert_eq!(
        client,
        vec![
            ClientPackage::RequestProtocolVersion(2),
            ClientPackage::GetUrcontrolVersion,
            ClientPackage::SetupOutputs {
                frequency_hz: 125.0,
                variables: variables.clone()
            },
            ClientPackage::Start,
        ]
    );
    let ControllerPackage::SetupOutputs { recipe_id, types } = &controller[2] else {
        panic!("{:?}", controller[2]);
    };
    let recipe = Recipe::from_setup_reply(&variables, *recipe_id, types).unwrap();
    assert_eq!(recipe, UrState::recipe(1));
    let ControllerPackage::Data { recipe_id, body } = &controller[4] else {
        panic!("{:?}", controller[4]);
    };
    let state = UrState::from_values(&recipe.decode(*recipe_id, body).unwrap()).unwrap();
    let q = [0.0, -1.5, 1.5, 0.0, 1.5, 0.25];
    assert_eq!(state.timestamp_s, 12.5);
    assert_eq!((state.actual_q_rad, state.target_q_rad), (q, q));
    assert_eq!(state.actual_qd_rad_s, [0.0; 6]);
    let engine = state.controller_state(0.05);
    assert!(engine.ready_for_motion() && !engine.in_motion, "{engine:?}");
    let ControllerPackage::SetupOutputs { recipe_id, types } = &controller[5] else {
        panic!("{:?}", controller[5]);
    };
    let typo = ["timestamp".to_string(), "actual_qq".to_string()];
    let err = Recipe::from_setup_reply(&typo, *recipe_id, types).unwrap_err();
    assert!(err.to_string().contains("`actual_qq` (NOT_FOUND)"), "{err}");
    assert!(matches!(
        &controller[6],
        ControllerPackage::Text { message, source, level: 3 }
            if message == "Program scpcal_move started" && source == "URControl"
    ));
}

#[test]
fn the_configuration_and_program_examples_are_what_the_code_reads_and_writes() {
    let toml_block = fenced("toml").pop().expect("a toml example").1;
    let section = toml_block.replace("[links.robot]\n", "");
    let config: RobotLinkConfig = toml::from_str(&section).expect("the example parses");
    config.validate().expect("and is valid");
    let LinkConfig::Ur(ur) = &config.link else {
        panic!("{config:?}");
    };
    assert_eq!((ur.rtde_port, ur.script_port), (30004, 30002));
    let programs: Vec<String> = fenced("text").into_iter().map(|(_, b)| b).collect();
    let m = JointMove {
        q_rad: vec![0.0, -FRAC_PI_2, 1.0, 0.0, 0.5, -PI],
        v_rad_s: 0.314159,
        a_rad_s2: 0.1396263,
    };
    assert_eq!(programs[0], move_program(&m));
    assert_eq!(programs[1], stop_program(80f64.to_radians()));
}

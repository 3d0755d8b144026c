//! `protocol/kuka.md`: every example parses, and the ones scpcal sends are byte for byte what
//! its encoders write.

use bytes::BytesMut;
use scpcal::devices::robot::kuka::eki::{self, EkiCommand};
use scpcal::devices::robot::kuka::krl_value::KrlValue;
use scpcal::devices::robot::kuka::kvp::{KvpAnswer, KvpClientCodec, KvpRequest, KvpServerCodec};
use scpcal::devices::robot::kuka::kvp_wire::apply_program_state;
use scpcal::devices::robot::kuka::state::{CommandResult, KukaMode, Refusal};
use scpcal::devices::robot::kuka::xml::{parse_document, Element, Parsed};
use tokio_util::codec::Decoder;

const DOC: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/kuka.md"));

/// The contents of every fenced block whose info string is exactly `info`.
fn blocks(info: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut current: Option<String> = None;
    for line in DOC.lines() {
        let fence = line.trim_start().strip_prefix("```");
        match (current.take(), fence) {
            (None, Some(i)) if i.trim() == info => current = Some(String::new()),
            (Some(b), Some(_)) => out.push(b),
            (Some(mut b), None) => {
                b.push_str(line);
                b.push('\n');
                current = Some(b);
            }
            (None, _) => {}
        }
    }
    assert!(!out.is_empty(), "no ```{info} block in protocol/kuka.md");
    out
}

fn document(text: &str) -> Element {
    match parse_document(text.as_bytes()) {
        Ok(Parsed::Document { element, consumed }) => {
            assert!(
                text[consumed..].trim().is_empty(),
                "one document per block: {text}"
            );
            element
        }
        other => panic!("{text}: {other:?}"),
    }
}

/// The frames of a hex block, one per line, `;` comments dropped.
fn frames(block: &str) -> Vec<Vec<u8>> {
    block
        .lines()
        .map(|l| l.split(';').next().unwrap_or(""))
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            l.split_whitespace()
                .map(|h| u8::from_str_radix(h, 16).unwrap_or_else(|_| panic!("{h} in {l}")))
                .collect()
        })
        .collect()
}

#[test]
fn eki_commands_are_what_the_encoder_writes() {
    let commands = blocks("xml eki-command");
    assert_eq!(commands.len(), 2);
    let mv = EkiCommand::from_document(&document(&commands[0])).unwrap();
    assert_eq!(
        mv,
        EkiCommand::Move {
            seq: 7,
            vel_pct: 10.0,
            axes_deg: [12.5, -30.0, 60.0, 0.0, 45.0, -90.0],
        }
    );
    assert_eq!(mv.to_document().to_xml(), commands[0].trim());
    let stop = EkiCommand::from_document(&document(&commands[1])).unwrap();
    assert_eq!(stop, EkiCommand::Stop);
    assert_eq!(stop.to_document().to_xml(), commands[1].trim());
}

#[test]
fn eki_states_parse_whatever_their_layout() {
    let states: Vec<_> = blocks("xml eki-state")
        .iter()
        .map(|b| eki::parse_state(&document(b)).unwrap())
        .collect();
    assert_eq!(states.len(), 2);
    let (moving, refused) = (&states[0], &states[1]);
    assert_eq!(
        (moving.ack, moving.result, moving.done),
        (7, CommandResult::Accepted, 6)
    );
    assert!(moving.busy && moving.moving && moving.drives && !moving.estop);
    assert_eq!(moving.mode, KukaMode::Aut);
    assert_eq!(moving.axes_deg[0], 3.2146);
    assert!(moving.controller_state().in_motion);
    assert_eq!(
        refused.result,
        CommandResult::Refused(Refusal::SoftwareLimits)
    );
    assert_eq!((refused.mode, refused.override_pct), (KukaMode::T1, 50));
    assert_eq!(refused.axes_deg, [0.0, -30.0, 60.0, 0.0, 45.0, -90.0]);
    // The mock writes the same document the doc shows for the first state.
    assert_eq!(
        eki::state_document(moving).to_xml(),
        blocks("xml eki-state")[0].trim()
    );
}

#[test]
fn kvp_frames_parse_and_requests_are_byte_exact() {
    let requests: Vec<Vec<u8>> = blocks("text kvp-request")
        .iter()
        .flat_map(|b| frames(b))
        .collect();
    assert_eq!(requests.len(), 2);
    for bytes in &requests {
        let request = KvpServerCodec
            .decode(&mut BytesMut::from(&bytes[..]))
            .unwrap()
            .unwrap()
            .unwrap();
        let mut again = BytesMut::new();
        request.encode(&mut again).unwrap();
        assert_eq!(&again[..], &bytes[..], "{request:?}");
    }
    let answers: Vec<KvpAnswer> = blocks("text kvp-answer")
        .iter()
        .flat_map(|b| frames(b))
        .map(|bytes| {
            let answer = KvpClientCodec
                .decode(&mut BytesMut::from(&bytes[..]))
                .unwrap()
                .unwrap();
            let mut again = BytesMut::new();
            answer.encode(&mut again).unwrap();
            assert_eq!(&again[..], &bytes[..]);
            answer
        })
        .collect();
    let summary: Vec<(u16, u8, &str, bool)> = answers
        .iter()
        .map(|a| (a.id, a.mode, a.value.as_str(), a.ok))
        .collect();
    assert_eq!(
        summary,
        [
            (1, 0, "100", true),
            (2, 1, "8", true),
            (3, 1, "{A1 x}", false),
            (4, 0, "", true)
        ]
    );
    let _: KvpRequest = KvpServerCodec
        .decode(&mut BytesMut::from(&requests[1][..]))
        .unwrap()
        .unwrap()
        .unwrap();
}

#[test]
fn krl_values_parse_and_bad_ones_are_refused() {
    let good = &blocks("text krl-value")[0];
    let values: Vec<KrlValue> = good
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| KrlValue::parse(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect();
    assert_eq!(values.len(), 7);
    let mut state =
        scpcal::devices::robot::kuka::eki::parse_state(&document(&blocks("xml eki-state")[0]))
            .unwrap();
    apply_program_state(&mut state, &values[1]).unwrap();
    assert_eq!((state.ack, state.tick, state.busy), (7, 981, true));
    for line in blocks("text krl-value-bad")[0].lines() {
        assert!(KrlValue::parse(line).is_err(), "{line:?} parsed");
    }
}

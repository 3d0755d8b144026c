//! `protocol/sensor.md`'s examples against the codec: every hex example decodes to what it
//! claims and encodes back byte for byte.

use crate::harness::sensor::*;
use bytes::BytesMut;
use nalgebra::Vector2;
use scpcal::devices::sensor::codec::{
    Message, ReplyKind, SensorCodec, WireFivePoints, WireProfile,
};
use tokio_util::codec::Decoder;

/// The `hex example=<name>` blocks of protocol/sensor.md.
fn examples() -> Vec<(String, Vec<u8>)> {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/sensor.md"))
        .unwrap();
    let mut out = Vec::new();
    let mut current: Option<(String, Vec<u8>)> = None;
    for line in doc.lines() {
        if let Some(name) = line.strip_prefix("```hex example=") {
            current = Some((name.trim().to_string(), Vec::new()));
        } else if line.starts_with("```") {
            out.extend(current.take());
        } else if let Some((_, bytes)) = current.as_mut() {
            for h in line.split_whitespace() {
                bytes.push(u8::from_str_radix(h, 16).unwrap());
            }
        }
    }
    out
}

fn mm(y: f64, z: f64) -> Option<Vector2<f64>> {
    Some(Vector2::new(y, z))
}

#[test]
fn protocol_examples_decode() {
    let expected = [
        (
            "trigger-profile",
            Message::Trigger {
                trigger_id: 7,
                reply: ReplyKind::Profile,
            },
        ),
        (
            "profile",
            Message::Profile(WireProfile {
                trigger_id: 7,
                frame_counter: 42,
                timestamp_us: 123_456_789,
                unit_nm: 1000,
                points: vec![
                    Some([-1250, 250_000]),
                    None,
                    Some([75, 249_820]),
                    Some([150, 249_805]),
                ],
            }),
        ),
        (
            "trigger-five-points",
            Message::Trigger {
                trigger_id: 8,
                reply: ReplyKind::FivePoints,
            },
        ),
        (
            "five-points",
            Message::FivePoints(WireFivePoints {
                trigger_id: 8,
                frame_counter: 43,
                timestamp_us: 123_556_789,
                unit_nm: 1000,
                points: [
                    Some([-31_480, 233_120]),
                    Some([-15_020, 216_700]),
                    Some([1_210, 200_340]),
                    Some([15_890, 216_950]),
                    Some([30_440, 233_410]),
                ],
            }),
        ),
        ("ping", Message::Ping { nonce: 9 }),
        (
            "pong",
            Message::Pong {
                nonce: 9,
                timestamp_us: 123_600_000,
            },
        ),
    ];
    let examples = examples();
    let names: Vec<&str> = examples.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, expected.iter().map(|(n, _)| *n).collect::<Vec<_>>());
    for ((name, bytes), (_, message)) in examples.iter().zip(&expected) {
        let mut codec = SensorCodec::new();
        let mut buf = BytesMut::from(bytes.as_slice());
        let decoded = codec.decode(&mut buf).unwrap();
        assert_eq!(decoded.as_ref(), Some(message), "example {name}");
        assert!(buf.is_empty(), "example {name}: bytes left over");
        assert_eq!(
            encode(std::slice::from_ref(message)).as_ref(),
            bytes.as_slice(),
            "example {name}"
        );
    }
    // The millimetres the document states for the profile example.
    let Message::Profile(p) = &expected[1].1 else {
        unreachable!()
    };
    let profile = p.to_profile();
    let stated = [mm(-1.25, 250.0), None, mm(0.075, 249.82), mm(0.15, 249.805)];
    for (got, want) in profile.points_sensor.iter().zip(stated) {
        match (got, want) {
            (Some(g), Some(w)) => assert!((g - w).norm() < 1e-9, "{g:?} vs {w:?}"),
            (None, None) => {}
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(profile.frame_counter, 42);
}

//! `protocol/robot.md`'s poll budget against the codec: the bytes of one poll (STATE + JOINTS,
//! worst case for six axes) and the table of line times derived from them.

use bytes::BytesMut;
use scpcal::devices::robot::codec::encode_line;
use scpcal::devices::robot::config::SettleConfig;
use scpcal::devices::robot::message::{Frame, Reply, Request};
use scpcal::devices::robot::{ControllerMode, ControllerState};

const DOC: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/robot.md"));

fn wire_bytes(body: &str) -> usize {
    let mut out = BytesMut::new();
    encode_line(body, &mut out).expect("a valid body");
    out.len()
}

#[test]
fn the_poll_budget_is_what_the_codec_writes() {
    let seq = 65_535;
    let state = ControllerState {
        servo_on: true,
        estop: false,
        mode: ControllerMode::Manual,
        fault_code: 0,
        in_motion: true,
    };
    let parts = [
        wire_bytes(
            &Frame {
                seq,
                message: Request::State,
            }
            .to_body(),
        ),
        wire_bytes(
            &Frame {
                seq,
                message: Reply::State(state),
            }
            .to_body(),
        ),
        wire_bytes(
            &Frame {
                seq,
                message: Request::ReadJoints,
            }
            .to_body(),
        ),
        wire_bytes(
            &Frame {
                seq,
                message: Reply::Joints(vec![-359.9999; 6]),
            }
            .to_body(),
        ),
    ];
    let per_poll: usize = parts.iter().sum();
    let stated = format!(
        "at most {per_poll} bytes on the wire (requests {} + {}, replies {} + {} bytes",
        parts[0], parts[2], parts[1], parts[3]
    );
    assert!(
        DOC.replace('\n', " ").contains(&stated),
        "robot.md should say: {stated}"
    );

    let settle = SettleConfig::default();
    assert!(DOC.contains(&format!(
        "poll_interval_ms` (default {} ms)",
        settle.poll_interval_ms
    )));
    let interval = settle.poll_interval_ms as f64;
    let reads = f64::from(settle.consecutive_reads);
    let fence = "```text example=poll-budget\n";
    let start = DOC.find(fence).expect("the table") + fence.len();
    let table = &DOC[start..start + DOC[start..].find("```").expect("the table ends")];
    let mut rows = 0;
    for line in table.lines().skip(1) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|s| s.parse().expect("a number"))
            .collect();
        let line_ms = per_poll as f64 * 10.0 / v[0] * 1000.0;
        let expected = [
            line_ms,
            1000.0 / (line_ms + interval),
            reads * (line_ms + interval),
        ];
        for (got, want) in v[1..].iter().zip(expected) {
            assert!((got - want).abs() <= 0.051, "{line}: {got} vs {want:.1}");
        }
        rows += 1;
    }
    assert_eq!(rows, 5);
}

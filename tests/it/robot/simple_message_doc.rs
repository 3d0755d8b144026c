//! Every hex example of `protocol/simple-message.md` decodes, names what it claims to be,
//! and re-encodes byte for byte (REP-I0006 Appendix A's included).

use bytes::BytesMut;
use scpcal::devices::robot::simple_message::frame::{ByteOrder, FrameCodec, WireFormat};
use scpcal::devices::robot::simple_message::message::{Body, Message, RobotMode, TriState};
use tokio_util::codec::Decoder;

const DOC: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/protocol/simple-message.md"
));

/// (name, format, bytes) of every ```hex block.
fn examples() -> Vec<(String, WireFormat, Vec<u8>)> {
    let mut out = Vec::new();
    let mut rest = DOC;
    while let Some(start) = rest.find("```hex\n") {
        let block = &rest[start + 7..];
        let end = block.find("```").expect("closed block");
        let mut lines = block[..end].lines();
        let title = lines.next().unwrap().trim_start_matches("# ");
        let (name, order) = title.split_once(": ").expect("name: order");
        let byte_order = match order {
            "little" => ByteOrder::Little,
            "big" => ByteOrder::Big,
            other => panic!("{name}: byte order {other}"),
        };
        let hex: String = lines.flat_map(|l| l.split_whitespace()).collect();
        let bytes = (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
            .collect();
        out.push((
            name.to_string(),
            WireFormat {
                byte_order,
                ..WireFormat::LITTLE_F32
            },
            bytes,
        ));
        rest = &block[end + 3..];
    }
    out
}

fn decode(format: WireFormat, bytes: &[u8]) -> Message {
    let mut buf = BytesMut::from(bytes);
    let frame = FrameCodec::new(format)
        .decode(&mut buf)
        .unwrap()
        .expect("a whole frame");
    assert!(buf.is_empty(), "one frame, nothing left");
    let message = Message::decode(&frame, format).unwrap();
    let mut again = BytesMut::new();
    message.encode(format).encode(format, &mut again).unwrap();
    assert_eq!(&again[..], bytes, "re-encodes byte for byte");
    message
}

#[test]
fn every_documented_frame_decodes_and_re_encodes_exactly() {
    let all = examples();
    assert!(all.len() >= 16, "{} examples", all.len());
    for (name, format, bytes) in &all {
        let m = decode(*format, bytes);
        let expected_type = match name.as_str() {
            n if n.contains("joint-position") || n == "fanuc-reply" => 10,
            n if n.contains("status") => 13,
            n if n.starts_with("motoman-point") => 14,
            n if n.contains("feedback") => 15,
            n if n.contains("start-traj-mode") => 2001,
            n if n.contains("busy") => 2002,
            _ => 11,
        };
        assert_eq!(m.msg_type, expected_type, "{name}");
    }
}

#[test]
fn rep_i0006_appendix_a_says_what_the_rep_says() {
    let all = examples();
    let get = |n: &str| {
        let (_, f, b) = all.iter().find(|(name, _, _)| name == n).expect(n);
        decode(*f, b)
    };
    let Body::JointPosition { joints_rad, .. } = get("rep-i0006-joint-position").body else {
        panic!("JOINT_POSITION")
    };
    assert!(
        (joints_rad[0] - -0.000036919).abs() < 1e-9,
        "{joints_rad:?}"
    );
    assert!((joints_rad[5] - -0.000086886).abs() < 1e-9);
    assert_eq!(joints_rad[6..], [0.0; 4]);
    let Body::JointTrajPt(p) = get("rep-i0006-joint-traj-pt").body else {
        panic!("JOINT_TRAJ_PT")
    };
    assert_eq!(p.sequence, 1);
    assert!((p.joints_rad[3] - -std::f64::consts::PI).abs() < 1e-6);
    assert!((p.velocity - 0.1).abs() < 1e-7 && p.duration_s == 5.0);
    let Body::Status(s) = get("rep-i0006-status").body else {
        panic!("STATUS")
    };
    assert_eq!(
        (
            s.drives_powered,
            s.e_stopped,
            s.in_motion,
            s.mode,
            s.motion_possible
        ),
        (
            TriState::On,
            TriState::Unknown,
            TriState::Off,
            RobotMode::Auto,
            TriState::On
        )
    );
    let Body::MotoMotionReply(r) = get("motoman-busy").body else {
        panic!("MOTO_MOTION_REPLY")
    };
    assert_eq!((r.sequence, r.command, r.result), (1, 14, 1));
    assert_eq!(get("abb-reply").body, Body::Empty);
}

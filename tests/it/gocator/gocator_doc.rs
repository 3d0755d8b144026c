//! `protocol/gocator.md`: its byte-exact examples decode to what the text says, and its
//! configuration example parses.

use bytes::BytesMut;
use scpcal::devices::sensor::gocator::control::{
    decode_frame, parse_i32, parse_timestamp, status, Command, ProtocolVersion, Reply, States,
    MAX_CONTROL_FRAME_LEN,
};
use scpcal::devices::sensor::gocator::stream::{DataMessage, GdpDecoder, GroupAssembler};
use scpcal::devices::sensor::gocator::GocatorFrame;
use tokio_util::codec::Decoder;

fn doc() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/gocator.md")).unwrap()
}

/// The lines of the fenced blocks whose info string is `tag`.
fn block(doc: &str, tag: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut inside = false;
    for line in doc.lines() {
        let t = line.trim_start();
        if let Some(info) = t.strip_prefix("```") {
            inside = !inside && info.trim() == tag;
            continue;
        }
        if inside {
            out.push(line.to_string());
        }
    }
    assert!(!out.is_empty(), "no ```{tag} block in protocol/gocator.md");
    out
}

/// The hex bytes of a line, without its direction mark and comment.
fn hex(line: &str) -> Vec<u8> {
    let data = line.split('#').next().unwrap_or("");
    let data = data.trim_start_matches(['>', '<', ' ']);
    data.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap_or_else(|e| panic!("{b:?} in {line:?}: {e}")))
        .collect()
}

#[test]
fn the_control_session_decodes() {
    let lines = block(&doc(), "hex gocator-control");
    let mut commands = Vec::new();
    let mut replies = Vec::new();
    for l in &lines {
        let t = l.trim_start();
        if t.starts_with('>') {
            commands.push(hex(t));
        } else if t.starts_with('<') {
            replies.push(hex(t));
        }
    }
    let expected = [
        Command::ProtocolVersion,
        Command::GetStates,
        Command::GetScanMode,
        Command::GetTimeStamp,
        Command::Trigger,
        Command::Trigger,
    ];
    assert_eq!(commands.len(), expected.len());
    for (bytes, command) in commands.iter().zip(expected) {
        assert_eq!(
            bytes.as_slice(),
            command.encode().as_slice(),
            "{}",
            command.name()
        );
    }
    let mut parsed = Vec::new();
    for r in &replies {
        let mut buf = BytesMut::from(&r[..]);
        let frame = decode_frame(&mut buf, MAX_CONTROL_FRAME_LEN)
            .unwrap()
            .unwrap();
        assert!(buf.is_empty(), "trailing bytes in {r:02x?}");
        parsed.push(Reply::from_frame(frame).unwrap());
    }
    let version = ProtocolVersion::parse(parsed[0].answer(Command::ProtocolVersion).unwrap());
    assert_eq!(
        version,
        Ok(ProtocolVersion {
            major: 101,
            minor: 4
        })
    );
    let states = States::parse(parsed[1].answer(Command::GetStates).unwrap()).unwrap();
    assert_eq!((states.sensor_state, states.alignment_state), (1, 0));
    assert_eq!(
        parse_i32(
            Command::GetScanMode,
            parsed[2].answer(Command::GetScanMode).unwrap()
        ),
        Ok(2)
    );
    assert_eq!(
        parse_timestamp(parsed[3].answer(Command::GetTimeStamp).unwrap()),
        Ok(123_450_000)
    );
    assert_eq!(parsed[4].answer(Command::Trigger), Ok(&[][..]));
    assert_eq!(parsed[5].status, status::INVALID_STATE);
    assert!(parsed[5]
        .answer(Command::Trigger)
        .unwrap_err()
        .to_string()
        .contains("Invalid State"));
}

#[test]
fn the_data_group_and_the_health_message_decode() {
    let d = doc();
    let bytes: Vec<u8> = block(&d, "hex gocator-data")
        .iter()
        .flat_map(|l| hex(l))
        .collect();
    let mut decoder = GdpDecoder::new("data");
    let mut groups = GroupAssembler::new();
    let mut buf = BytesMut::from(&bytes[..]);
    let mut done = Vec::new();
    while let Some(f) = decoder.decode(&mut buf).unwrap() {
        if let Some(g) = groups.push("data", f).unwrap() {
            done.push(g);
        }
    }
    assert!(buf.is_empty());
    assert_eq!(done.len(), 1);
    let stamp = done[0].stamp.unwrap();
    assert_eq!(
        (stamp.frame_index, stamp.timestamp_us, stamp.serial),
        (41, 123_456_789, 54321)
    );
    let profile = done[0].profile.as_ref().unwrap();
    assert_eq!((profile.attr_size, profile.width), (40, 4));
    let frame = GocatorFrame {
        standoff_mm: 275.0,
        x_sign: 1,
    };
    let p = frame.profile(&profile.points_mm());
    let expect = [
        Some((-75.0, 150.0)),
        None,
        Some((-74.85, 400.0)),
        Some((-74.775, 275.0)),
    ];
    for (got, want) in p.iter().zip(expect) {
        match (got, want) {
            (Some(g), Some((y, z))) => {
                assert!((g.x - y).abs() < 1e-9 && (g.y - z).abs() < 1e-9, "{g:?}")
            }
            (None, None) => {}
            other => panic!("{other:?}"),
        }
    }

    let bytes: Vec<u8> = block(&d, "hex gocator-health")
        .iter()
        .flat_map(|l| hex(l))
        .collect();
    let mut buf = BytesMut::from(&bytes[..]);
    let f = GdpDecoder::new("health").decode(&mut buf).unwrap().unwrap();
    assert!(f.last);
    let DataMessage::Health(h) = f.message else {
        panic!("{:?}", f.message)
    };
    let t = h.temperatures();
    assert_eq!((t.len(), t[0].name, t[0].celsius), (1, "internal", 45.25));
}

#[test]
fn the_configuration_example_parses() {
    let d = doc();
    let toml_text = block(&d, "toml").join("\n");
    let parsed: toml::Value = toml::from_str(&toml_text).unwrap();
    let sensor = parsed["links"]["sensor"].clone();
    let config: scpcal::devices::sensor::SensorLinkConfig = sensor.try_into().unwrap();
    config.validate().unwrap();
    let g = config.gocator.unwrap();
    assert_eq!(
        (g.standoff_mm, g.data_port, g.health_port),
        (275.0, 3196, 3194)
    );
}

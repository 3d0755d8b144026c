//! The bodies of the fuzz targets: one function per decoder that takes any bytes, feeds them
//! to the decoder the way the daemon does, and panics if an invariant breaks (a panic inside
//! the decoder is of course also a failure).
//!
//! The same file is compiled into the proptests (`tests/it/decoders/mod.rs`, run by CI on stable)
//! and into the cargo-fuzz targets (`fuzz/fuzz_targets/*.rs`, `#[path]`-included), so the
//! coverage-guided fuzzer and the test suite check exactly the same things.
//!
//! Invariants, for every decoder:
//! - no panic, whatever the bytes;
//! - bounded buffers: a stream decoder never holds more than its cap plus one read;
//! - every refusal is an error whose text is non-empty (and, where it echoes input, bounded);
//! - what is accepted survives a write-read round trip (the daemon writes what it read).

use bytes::BytesMut;
use scpcal::daemon::config;
use scpcal::daemon::operator::protocol::{parse_request, ErrorCode};
use scpcal::devices::robot::codec::{
    check_line, HostCodec, LineCodec, RobotSideCodec, MAX_LINE_LEN,
};
use scpcal::devices::robot::message::{Frame, Reply, Request};
use scpcal::devices::sensor::codec::{SensorCodec, MAX_FRAME_LEN};
use scpcal::format::dataset::Dataset;
use std::fmt::Display;
use tokio_util::codec::{Decoder, Encoder};

/// The longest error text a decoder may produce for hostile input: errors go to logs and to
/// operators, so an attacker must not be able to make them arbitrarily long.
pub const MAX_ERROR_TEXT: usize = 2048;

fn assert_error_text(error: &impl Display, what: &str) {
    let text = error.to_string();
    assert!(!text.trim().is_empty(), "{what}: empty error text");
    assert!(
        text.len() <= MAX_ERROR_TEXT,
        "{what}: error text of {} bytes: {}...",
        text.len(),
        &text[..text.char_indices().nth(200).map_or(text.len(), |(i, _)| i)]
    );
}

/// Splits `data` into the chunks a socket might deliver: the first byte picks the chunk size
/// (1..=256), so the fuzzer explores byte-at-a-time delivery as well as large reads.
fn chunks(data: &[u8]) -> (usize, std::slice::Chunks<'_, u8>) {
    let (size, rest) = match data.split_first() {
        Some((&b, rest)) => (usize::from(b) + 1, rest),
        None => (1, data),
    };
    (size, rest.chunks(size))
}

/// `protocol/robot.md`: the line framing and both message directions.
pub fn robot_codec(data: &[u8]) {
    let (size, pieces) = chunks(data);
    let mut lines = LineCodec::default();
    let mut host = HostCodec::default();
    let mut robot = RobotSideCodec::default();
    let (mut a, mut b, mut c) = (BytesMut::new(), BytesMut::new(), BytesMut::new());
    let mut line_items = Vec::new();
    let mut host_items = 0usize;
    for piece in pieces {
        for buf in [&mut a, &mut b, &mut c] {
            buf.extend_from_slice(piece);
        }
        while let Some(item) = lines
            .decode(&mut a)
            .expect("bad data is an item, not an error")
        {
            line_items.push(item);
        }
        while let Some(item) = host.decode(&mut b).expect("bad data is an item") {
            check_frame_item(&item, "host");
            host_items += 1;
        }
        while let Some(item) = robot.decode(&mut c).expect("bad data is an item") {
            check_frame_item(&item, "robot side");
        }
        for buf in [&a, &b, &c] {
            assert!(
                buf.len() <= MAX_LINE_LEN + 1 + size,
                "robot codec holds {} bytes (cap {MAX_LINE_LEN} + one read of {size})",
                buf.len()
            );
        }
    }
    while let Some(item) = lines.decode_eof(&mut a).expect("eof") {
        line_items.push(item);
    }
    while let Some(item) = host.decode_eof(&mut b).expect("eof") {
        check_frame_item(&item, "host");
        host_items += 1;
    }
    while let Some(item) = robot.decode_eof(&mut c).expect("eof") {
        check_frame_item(&item, "robot side");
    }
    assert!(
        a.is_empty() && b.is_empty() && c.is_empty(),
        "bytes left after eof"
    );
    // The typed codecs see exactly the lines the line codec sees.
    assert_eq!(
        host_items,
        line_items.len(),
        "host codec and line codec disagree"
    );
    for item in &line_items {
        match item {
            Ok(body) => {
                // A body that passed the checks is sendable again, byte for byte.
                let mut out = BytesMut::new();
                scpcal::devices::robot::codec::encode_line(body, &mut out)
                    .expect("an accepted body can be sent again");
                assert_eq!(check_line(&out[..out.len() - 1]), Ok(body.as_str()));
            }
            Err(e) => assert_error_text(e, "robot line"),
        }
    }
    // The whole input as one line, and as a body, straight to the parsers.
    if let Err(e) = check_line(data) {
        assert_error_text(&e, "robot check_line");
    }
    let text = String::from_utf8_lossy(data);
    if let Err(e) = Frame::<Request>::parse_body(&text) {
        assert_error_text(&e, "robot request body");
    }
    if let Err(e) = Frame::<Reply>::parse_body(&text) {
        assert_error_text(&e, "robot reply body");
    }
}

fn check_frame_item<M: scpcal::devices::robot::message::WireMessage>(
    item: &Result<Frame<M>, scpcal::devices::robot::codec::FrameError>,
    side: &str,
) {
    if let Err(e) = item {
        assert_error_text(e, side);
    }
}

/// `protocol/sensor.md`: binary frames with a declared length.
pub fn sensor_codec(data: &[u8]) {
    let (size, pieces) = chunks(data);
    let mut codec = SensorCodec::new();
    let mut buf = BytesMut::new();
    let mut messages = Vec::new();
    let mut fed = 0usize;
    for piece in pieces {
        buf.extend_from_slice(piece);
        fed += piece.len();
        loop {
            match codec.decode(&mut buf) {
                Ok(Some(message)) => messages.push(message),
                Ok(None) => break,
                Err(e) => panic!("the sensor decoder must not fail on data: {e}"),
            }
        }
        // Waiting for a body happens only for a header that is possible, so never for more
        // than the largest frame, whatever length a header declares.
        assert!(
            buf.len() < MAX_FRAME_LEN,
            "sensor codec holds {} bytes waiting (largest frame {MAX_FRAME_LEN})",
            buf.len()
        );
        assert!(
            buf.capacity() <= 2 * (MAX_FRAME_LEN + size) + 64,
            "sensor codec reserved {} bytes",
            buf.capacity()
        );
    }
    loop {
        match codec.decode_eof(&mut buf) {
            Ok(Some(message)) => messages.push(message),
            Ok(None) => break,
            Err(e) => panic!("the sensor decoder must not fail at eof: {e}"),
        }
    }
    assert!(buf.is_empty(), "{} bytes left after eof", buf.len());
    let stats = codec.stats();
    assert_eq!(stats.frames, messages.len() as u64);
    let mut decoded_bytes = 0usize;
    for message in &messages {
        // Whatever was accepted is a message the encoder can write, and it reads back the same.
        let mut out = BytesMut::new();
        SensorCodec::new()
            .encode(message, &mut out)
            .unwrap_or_else(|e| panic!("accepted {} cannot be re-encoded: {e}", message.name()));
        decoded_bytes += out.len();
        let back = SensorCodec::new().decode(&mut out).expect("re-decode");
        assert_eq!(
            back.as_ref(),
            Some(message),
            "round trip of {}",
            message.name()
        );
    }
    // Every byte is accounted for: dropped while scanning, or part of a frame.
    if stats.malformed == 0 {
        assert_eq!(
            stats.skipped_bytes as usize + decoded_bytes,
            fed,
            "bytes fed vs skipped + decoded ({stats:?})"
        );
    }
}

/// `protocol/operator.md`: one request line.
pub fn operator_request(data: &[u8]) {
    match parse_request(data) {
        Ok(request) => {
            // The line the client library would send for it reads back as the same request.
            let line = request.to_line();
            let back = parse_request(&line[..line.len() - 1])
                .unwrap_or_else(|e| panic!("re-encoded request refused: {:?}", e.error));
            assert_eq!(back, request, "round trip");
        }
        Err(e) => {
            assert!(
                matches!(
                    e.error.code,
                    ErrorCode::InvalidUtf8
                        | ErrorCode::BadJson
                        | ErrorCode::BadRequest
                        | ErrorCode::UnknownCommand
                ),
                "a parse error with code {:?}",
                e.error.code
            );
            assert_error_text(&e.error.message, "operator request");
            // The error reply is itself one valid JSON line.
            let reply = e.into_reply().to_line();
            assert_eq!(reply.iter().filter(|&&b| b == b'\n').count(), 1);
            serde_json::from_slice::<serde_json::Value>(&reply).expect("error reply is JSON");
        }
    }
}

/// `protocol/dataset.md`: a whole dataset file.
pub fn dataset(data: &[u8]) {
    match Dataset::from_json_bytes(data) {
        Ok(dataset) => {
            // The daemon writes what it read (a resumed campaign): that file must read again.
            let text = dataset
                .to_json_string()
                .expect("an accepted dataset can be written");
            let again = Dataset::from_json_str(&text)
                .unwrap_or_else(|e| panic!("a written dataset is refused: {e}"));
            assert_eq!(again.data.samples.len(), dataset.data.samples.len());
            assert_eq!(again.data.placements, dataset.data.placements);
        }
        Err(e) => assert_error_text(&e, "dataset"),
    }
}

/// The campaign journal (`protocol/journal.md`): never a panic; what is read is every
/// complete line, each of which writes and reads back the same; a torn tail is at the end.
pub fn journal(data: &[u8]) {
    match scpcal::format::journal::decode(data) {
        Ok(read) => {
            assert!(read.complete_len <= data.len());
            assert_eq!(read.torn.is_some(), read.complete_len < data.len());
            if read.complete_len > 0 {
                assert_eq!(data[read.complete_len - 1], b'\n', "ends at a line's end");
            }
            let mut again = read.header.to_line();
            for s in &read.samples {
                again.push_str(
                    &scpcal::format::journal::encode_sample(s)
                        .expect("an accepted sample can be written"),
                );
            }
            let reread = scpcal::format::journal::decode(again.as_bytes())
                .unwrap_or_else(|e| panic!("a written journal is refused: {e}"));
            assert_eq!(reread.samples.len(), read.samples.len());
            assert!(reread.torn.is_none());
        }
        Err(e) => assert_error_text(&e, "journal"),
    }
}

/// The daemon's configuration file (`config/scpcal.toml`).
pub fn config(data: &[u8]) {
    const FILE: &str = "fuzz.toml";
    let Ok(text) = std::str::from_utf8(data) else {
        // `config::load` refuses non-UTF-8 before parsing; parse the readable part instead.
        let valid = std::str::from_utf8(data)
            .map_err(|e| e.valid_up_to())
            .unwrap_err();
        return config(&data[..valid]);
    };
    match config::parse(text, FILE) {
        Ok(settings) => {
            // A valid file names a default campaign that exists.
            assert!(settings.campaigns.contains_key(&settings.campaign.default));
        }
        Err(e) => {
            assert_error_text(&e, "config");
            let shown = e.to_string();
            assert!(shown.starts_with(FILE), "the error names the file: {shown}");
            if let config::ConfigError::Invalid { line, .. } = e {
                let lines = text.lines().count().max(1);
                assert!(line <= lines + 1, "line {line} of a {lines}-line file");
            }
        }
    }
}

/// `protocol/simple-message.md`: the length-prefixed framing and every message body. The
/// first byte picks the wire format (bit 0 big-endian, bit 1 eight-byte reals) and the read
/// size (bits 2-7, plus one: 1..=64 bytes per read). A framing error ends the stream (there is no way to resync);
/// until then every frame is within the cap and every decoded message re-encodes stably.
pub fn simple_message(data: &[u8]) {
    use scpcal::devices::robot::simple_message::frame::{
        ByteOrder, FrameCodec, RealBytes, WireFormat,
    };
    use scpcal::devices::robot::simple_message::message::Message;
    let (selector, rest) = match data.split_first() {
        Some((&b, rest)) => (b, rest),
        None => (0, data),
    };
    let format = WireFormat {
        byte_order: if selector & 1 == 0 {
            ByteOrder::Little
        } else {
            ByteOrder::Big
        },
        real_bytes: if selector & 2 == 0 {
            RealBytes::Four
        } else {
            RealBytes::Eight
        },
    };
    let size = usize::from(selector >> 2) + 1;
    let pieces = rest.chunks(size);
    let mut codec = FrameCodec::new(format);
    let mut buf = BytesMut::new();
    for piece in pieces {
        buf.extend_from_slice(piece);
        loop {
            match codec.decode(&mut buf) {
                Ok(Some(frame)) => {
                    assert!(
                        12 + frame.body.len() <= format.max_length(),
                        "frame over the cap"
                    );
                    match Message::decode(&frame, format) {
                        Ok(message) => {
                            let once = message.encode(format);
                            let again = Message::decode(&once, format)
                                .expect("an encoded message decodes")
                                .encode(format);
                            assert_eq!(once, again, "re-encoding is stable");
                        }
                        Err(e) => assert_error_text(&e, "simple_message body"),
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    assert_error_text(&e, "simple_message framing");
                    return;
                }
            }
        }
        assert!(
            buf.len() <= format.max_length() + 4 + size,
            "simple_message buffer grew to {}",
            buf.len()
        );
    }
}

/// `protocol/ur.md`: RTDE framing, both package directions, the link's recipe, and the mock
/// UR controller's URScript reader.
pub fn ur_rtde(data: &[u8]) {
    use scpcal::devices::robot::ur::rtde::{
        ClientPackage, ControllerPackage, RawPackage, RtdeCodec, MAX_PACKAGE_LEN,
    };
    use scpcal::devices::robot::ur::state::UrState;
    use scpcal::mock::ur::script::{parse_program, take_program};

    let check_package = |raw: &RawPackage| {
        match ClientPackage::decode(raw) {
            // What was read is written back and reads the same (a tolerated trailing comma in
            // a variable list is not written back).
            Ok(p) => {
                let again = p.encode().expect("re-encodes");
                assert_eq!(ClientPackage::decode(&again).expect("decodes again"), p);
            }
            Err(e) => assert_error_text(&e, "RTDE client package"),
        }
        match ControllerPackage::decode(raw) {
            Ok(p) => {
                let again = p.encode().expect("re-encodes");
                assert_eq!(ControllerPackage::decode(&again).expect("decodes again"), p);
                if let ControllerPackage::Data { recipe_id, body } = &p {
                    let recipe = UrState::recipe(*recipe_id);
                    match recipe.decode(*recipe_id, body) {
                        Ok(values) => {
                            assert_eq!(recipe.encode(&values).expect("re-encodes"), *body);
                            let state = UrState::from_values(&values).expect("the link's recipe");
                            let _ = state.controller_state(0.05);
                        }
                        Err(e) => assert_error_text(&e, "RTDE data package"),
                    }
                }
            }
            Err(e) => assert_error_text(&e, "RTDE controller package"),
        }
    };
    let (size, pieces) = chunks(data);
    let mut codec = RtdeCodec;
    let mut buffer = BytesMut::new();
    'stream: for piece in pieces {
        buffer.extend_from_slice(piece);
        loop {
            match codec.decode(&mut buffer) {
                Ok(Some(raw)) => check_package(&raw),
                Ok(None) => break,
                Err(e) => {
                    assert_error_text(&e, "RTDE framing");
                    break 'stream;
                }
            }
        }
        assert!(
            buffer.len() <= MAX_PACKAGE_LEN + size,
            "RTDE buffer grew to {}",
            buffer.len()
        );
    }
    let mut rest = data;
    while let Some((program, used)) = take_program(rest) {
        assert!(used > 0 && used <= rest.len());
        if let Err(e) = parse_program(&program) {
            assert_error_text(&e, "URScript");
        }
        rest = &rest[used..];
    }
}

/// `protocol/export.md`: a solve report read by `scpcal export --dataset-result`; whatever it
/// accepts, every format exports (finite numbers in, text out) or refuses with a named error.
pub fn export_source(data: &[u8]) {
    use scpcal::export::{export, source, ExportFormat, ExportInput, Provenance, TargetSettings};
    match source::from_solve_report(data) {
        Ok(cal) => {
            let input = ExportInput {
                t_flange_sensor: cal.t_flange_sensor,
                tcp_offset_sensor_mm: Some([0.0, 0.0, 225.0]),
                kinematic_changes: cal.kinematic_changes,
                provenance: Provenance {
                    source: "fuzz.json".into(),
                    campaign: None,
                    method: cal.method,
                    t_flange_sensor_std: cal.t_flange_sensor_std,
                },
                target: TargetSettings::default(),
            };
            for format in ExportFormat::ALL {
                match export(&input, format) {
                    Ok(text) => assert!(!text.is_empty(), "{format}: empty export"),
                    Err(e) => assert_error_text(&e, "export"),
                }
            }
        }
        Err(e) => assert_error_text(&e, "export source"),
    }
}

/// `protocol/genicam.md`: the GenICam 3D payload decoders. The first four bytes choose the
/// pixel format, width, height and Scan3d flags, the rest is the payload; the whole input is
/// also walked as chunk data in both byte orders and split into two multipart parts.
pub fn genicam_payload(data: &[u8]) {
    use scpcal::devices::sensor::genicam::payload::{
        decode, read_chunk_field, select_parts, split_chunks, ChunkField, Coordinate, Endianness,
        PartView, PixelFormat, Scan3dParams, MAX_CHUNKS,
    };
    let byte = |i: usize| data.get(i).copied().unwrap_or(0);
    let format = PixelFormat::ALL[usize::from(byte(0)) % PixelFormat::ALL.len()];
    let width = u64::from(byte(1)) + u64::from(byte(3) & 0x80) * 64;
    let height = if byte(2) == 0xFF {
        u64::MAX
    } else {
        u64::from(byte(2) % 4)
    };
    let flags = byte(3);
    let coordinate = |bit: u8| Coordinate {
        scale: if flags & bit != 0 { -0.25 } else { 0.01 },
        offset: f64::from(flags),
        invalid_raw: (flags & (bit << 3) != 0).then_some(0.0),
    };
    let params = Scan3dParams {
        a: coordinate(1),
        b: coordinate(2),
        c: coordinate(4),
        unit_mm: if flags & 0x40 != 0 { 25.4 } else { 1.0 },
    };
    let payload = data.get(4..).unwrap_or(&[]);
    match decode(format, width, height, payload, &params) {
        Ok(d) => {
            assert_eq!(d.points.len() as u64, width * height);
            assert_eq!(payload.len(), d.points.len() * format.bytes_per_point());
            for p in d.points.iter().flatten() {
                assert!(p.iter().all(|v| v.is_finite()), "{p:?}");
            }
            assert_eq!(d.row(d.rows - 1).len(), d.width);
        }
        Err(e) => assert_error_text(&e, "genicam decode"),
    }
    for order in [Endianness::Big, Endianness::Little] {
        match split_chunks(data, order) {
            Ok(chunks) => {
                assert!(chunks.len() <= MAX_CHUNKS);
                let mut end = data.len();
                for c in &chunks {
                    // Each chunk ends where its trailer starts, walking back from the end.
                    assert_eq!(c.start + c.len + 8, end);
                    end = c.start;
                    let field = ChunkField {
                        chunk_id: c.id,
                        offset: usize::from(byte(0) % 16),
                        bytes: if byte(1) % 2 == 0 { 4 } else { 8 },
                        order,
                    };
                    if let Err(e) = read_chunk_field(data, &chunks, &field) {
                        assert_error_text(&e, "genicam chunk field");
                    }
                }
                assert_eq!(end, 0);
            }
            Err(e) => assert_error_text(&e, "genicam chunks"),
        }
    }
    let half = payload.len() / 2;
    let pfnc =
        |i: usize| u32::from_le_bytes([byte(i), byte(i + 1), 0x10 | (byte(i + 2) & 0x2F), 0x01]);
    let parts = [
        PartView {
            pixel_format: pfnc(0),
            width,
            height,
            data: &payload[..half],
        },
        PartView {
            pixel_format: pfnc(2),
            width,
            height,
            data: &payload[half..],
        },
    ];
    match select_parts(&parts) {
        Ok(s) => {
            if let Err(e) = decode(s.format, s.width, s.height, &s.data, &params) {
                assert_error_text(&e, "genicam multipart decode");
            }
        }
        Err(e) => assert_error_text(&e, "genicam multipart"),
    }
}

/// Every command `scpcal ctl` can send, one per [`Command`] variant: the first byte of an
/// [`operator_reply`] input picks the one the reply answers.
pub fn reply_commands() -> Vec<scpcal::daemon::api::Command> {
    use scpcal::daemon::api::Command;
    vec![
        Command::Status,
        Command::Start { campaign: None },
        Command::Continue,
        Command::Abort,
        Command::Resume,
        Command::Result { campaign: None },
        Command::Accept { force: false },
        Command::Reject,
        Command::History,
        Command::Rollback {
            calibration: "cal-0001".into(),
        },
        Command::Teach {
            placement: "P1".into(),
        },
        Command::Verify,
        // Appended, not inserted: the seed corpus's first bytes index this list.
        Command::Stop,
        Command::Check,
    ]
}

/// `protocol/operator.md`, the client's side: one reply line or subscription line from the
/// daemon, read the way `scpcal ctl` reads it. The first byte picks the command the reply
/// answers. Whatever is accepted as a typed reply writes back to the same typed reply
/// (`Reply::from_wire` is the inverse of the engine's serialisation), and a stream line
/// writes a line that reads back as the same kind.
pub fn operator_reply(data: &[u8]) {
    use scpcal::daemon::api::Reply as TypedReply;
    use scpcal::daemon::operator::protocol::{Reply as WireReply, StreamLine};
    let commands = reply_commands();
    let (command, line) = match data.split_first() {
        Some((&b, rest)) => (&commands[usize::from(b) % commands.len()], rest),
        None => (&commands[0], data),
    };
    match serde_json::from_slice::<WireReply>(line) {
        Ok(wire) => match wire.into_result() {
            Ok(result) => match TypedReply::from_wire(command, result) {
                Ok(typed) => {
                    // Through a `Value`, not text, so the numbers are carried exactly.
                    let value = serde_json::to_value(&typed).expect("a typed reply serialises");
                    let again = TypedReply::from_wire(command, value).unwrap_or_else(|e| {
                        panic!("{}: the reply it wrote is refused: {e}", command.name())
                    });
                    assert_eq!(again, typed, "{}: round trip", command.name());
                }
                Err(e) => assert_error_text(&e, "typed reply"),
            },
            Err(e) => assert_error_text(&e.message, "reply error"),
        },
        Err(e) => assert_error_text(&e, "reply line"),
    }
    match StreamLine::parse(line) {
        Ok(stream_line) => {
            let written = stream_line.to_line();
            assert_eq!(written.last(), Some(&b'\n'));
            let again = StreamLine::parse(&written[..written.len() - 1])
                .unwrap_or_else(|e| panic!("a stream line it wrote is refused: {e}"));
            // The same kind of line (numbers printed and read back may differ in the last
            // bit: serde_json parses floats best-effort without `float_roundtrip`).
            let kind = |l: &StreamLine| -> Option<String> {
                let v: serde_json::Value =
                    serde_json::from_slice(&l.to_line()).expect("stream lines are JSON");
                v.get("event").and_then(|e| e.as_str()).map(str::to_owned)
            };
            assert_eq!(kind(&again), kind(&stream_line), "stream line round trip");
        }
        Err(e) => assert_error_text(&e, "stream line"),
    }
}

/// `protocol/modbus.md`: a PLC's register writes and reads, as the server applies them to
/// the command handshake. The bytes are read as operations `[kind, addr hi, addr lo, n,
/// n × (value hi, value lo)]` against a job in one of four states (`kind` picks which).
/// Invariants: no panic; a command is accepted only with a sequence number that is new and
/// not 0, and only when the job's state allows it; reads return what they were asked for.
pub fn modbus_writes(data: &[u8]) {
    use scpcal::daemon::api::{CampaignStatus, Phase, Status};
    use scpcal::daemon::job::Job;
    use scpcal::daemon::plc::modbus::map::{ir, Handshake};
    let status_in = |phase: Option<Phase>| Status {
        campaign: phase.map(|phase| CampaignStatus {
            id: "000001-default".into(),
            name: "default".into(),
            phase,
            placement: 0,
            placement_name: "A".into(),
            placements: 2,
            samples: 1,
            planned: 4,
            reason: None,
            prediction: None,
        }),
        ..Status::default()
    };
    let phases = [
        None,
        Some(Phase::Measuring),
        Some(Phase::WaitingForJig),
        Some(Phase::AwaitingDecision),
    ];
    let mut h = Handshake::default();
    let mut rest = data;
    while rest.len() >= 4 {
        let (kind, addr, n) = (rest[0], u16::from_be_bytes([rest[1], rest[2]]), rest[3]);
        rest = &rest[4..];
        let take = (2 * n as usize).min(rest.len() & !1);
        let values: Vec<u16> = rest[..take]
            .chunks(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect();
        rest = &rest[take..];
        let status = status_in(phases[(kind >> 2) as usize % 4]);
        let job = Job::of(&status);
        let before = h.input_registers(&job, &status, 0, 0);
        match kind & 3 {
            0 | 1 => match h.write(addr, &values, &job) {
                Ok(Some(accepted)) => {
                    assert_ne!(accepted.sequence, 0);
                    assert_ne!(accepted.sequence, before[ir::COMMAND_ACK as usize]);
                    assert!(
                        job.allows(accepted.command),
                        "{accepted:?} in {:?}",
                        job.state
                    );
                }
                Ok(None) => {}
                Err(refusal) => assert!(matches!(refusal.code(), 1 | 2 | 3 | 6)),
            },
            2 => {
                if let Ok(read) = h.read_holding(addr, n as u16, &before) {
                    assert_eq!(read.len(), n as usize);
                }
            }
            _ => {
                if let Ok(read) =
                    scpcal::daemon::plc::modbus::map::read_slice(&before, addr, n as u16)
                {
                    assert_eq!(read.len(), n as usize);
                }
            }
        }
        assert_eq!(
            h.input_registers(&job, &status, 0, 0).len(),
            ir::COUNT as usize
        );
    }
}

/// `protocol/opcua.md`'s users file (`[opcua] users_file`): any text parses to users or to an
/// error naming its line; a file that parses parses again the same.
pub fn opcua_users(data: &[u8]) {
    use scpcal::daemon::plc::opcua::settings::parse_users;
    let valid = match std::str::from_utf8(data) {
        Ok(t) => t,
        // The loader refuses non-UTF-8 before parsing; parse the readable part instead.
        Err(e) => std::str::from_utf8(&data[..e.valid_up_to()]).unwrap(),
    };
    match parse_users(valid) {
        Ok(users) => {
            assert!(users.len() <= valid.lines().count());
            assert_eq!(parse_users(valid).map(|u| u.len()), Ok(users.len()));
            for u in &users {
                assert!(!u.name.is_empty() && !u.name.contains(':'), "{u:?}");
                assert!(format!("{u:?}").contains("redacted"));
            }
        }
        Err(e) => {
            let n: usize = e
                .strip_prefix("line ")
                .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("the error names its line: {e}"));
            assert!(n >= 1 && n <= valid.lines().count(), "{e}");
        }
    }
}

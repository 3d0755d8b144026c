//! The bodies of the Gocator fuzz targets (`fuzz/fuzz_targets/gocator_*.rs`, `#[path]`-included)
//! and of the proptests in `tests/it/gocator/gocator_decoders.rs`: one function per channel that
//! takes any bytes, feeds them to the decoders the way the link does (in chunks of a size the
//! first byte picks), and panics if an invariant breaks.
//!
//! Invariants: no panic; a fault's text says to close and reconnect; nothing buffered beyond
//! the largest decoded message plus one read; every accepted profile has `width` points, non-zero
//! scales and finite millimetres, and survives an encode-decode round trip.

use bytes::BytesMut;
use scpcal::devices::sensor::gocator::control::{
    decode_frame, parse_i32, parse_timestamp, Command, ProtocolVersion, Reply, States, SystemInfo,
    MAX_CONTROL_FRAME_LEN,
};
use scpcal::devices::sensor::gocator::gdp::MAX_DECODED_MESSAGE_LEN;
use scpcal::devices::sensor::gocator::stream::{
    decode_body, DataMessage, GdpDecoder, GroupAssembler,
};
use scpcal::devices::sensor::gocator::GocatorFrame;
use tokio_util::codec::Decoder;

const MAX_ERROR_TEXT: usize = 2048;

fn assert_fault_text(text: &str) {
    assert!(
        !text.trim().is_empty() && text.len() <= MAX_ERROR_TEXT,
        "{text}"
    );
}

/// The chunk size from the first byte (1..=256) and the rest.
fn chunked(data: &[u8]) -> (usize, &[u8]) {
    match data.split_first() {
        Some((&b, rest)) => (usize::from(b) + 1, rest),
        None => (1, data),
    }
}

fn check_message(message: &DataMessage) {
    match message {
        DataMessage::Profile(p) => {
            assert_eq!(p.raw.len(), p.width as usize);
            assert!(p.x_scale_nm > 0 && p.z_scale_nm > 0);
            let frame = GocatorFrame {
                standoff_mm: 275.0,
                x_sign: -1,
            };
            for q in frame.profile(&p.points_mm()).iter().flatten() {
                assert!(q.x.is_finite() && q.y.is_finite());
            }
            // Round trip: what was accepted encodes to bytes that decode to the same profile
            // (the attribute bytes past 32 are not kept, so compare without them).
            let bytes = p.encode(true);
            let again = decode_body(p.kind.id(), &bytes[6..]);
            match again {
                DataMessage::Profile(q) => {
                    assert_eq!(q.raw, p.raw);
                    assert_eq!((q.x_scale_nm, q.z_offset_um), (p.x_scale_nm, p.z_offset_um));
                }
                other => panic!("re-encoded profile decodes as {other:?}"),
            }
        }
        DataMessage::Health(h) => {
            for t in h.temperatures() {
                assert!(t.celsius.is_finite());
            }
        }
        DataMessage::Bad { error, .. } => assert_fault_text(&error.to_string()),
        DataMessage::Stamp(_) | DataMessage::Other { .. } => {}
    }
}

/// A data (or health) channel: the stream decoder and the group assembler.
pub fn gocator_data(data: &[u8]) {
    let (size, rest) = chunked(data);
    let mut decoder = GdpDecoder::new("data");
    let mut groups = GroupAssembler::new();
    let mut buf = BytesMut::new();
    'stream: for chunk in rest.chunks(size) {
        buf.extend_from_slice(chunk);
        loop {
            match decoder.decode(&mut buf) {
                Ok(Some(framed)) => {
                    check_message(&framed.message);
                    match groups.push("data", framed) {
                        Ok(_) => {}
                        Err(fault) => {
                            assert!(fault.to_string().contains("close and reconnect"));
                            break 'stream;
                        }
                    }
                }
                Ok(None) => break,
                Err(fault) => {
                    let text = fault.to_string();
                    assert_fault_text(&text);
                    assert!(text.contains("close and reconnect"), "{text}");
                    break 'stream;
                }
            }
        }
        assert!(
            buf.len() <= MAX_DECODED_MESSAGE_LEN + size,
            "{} buffered",
            buf.len()
        );
    }
    // Every body decoder on the raw bytes too (the first byte picks the type).
    let kind = u16::from(data.first().copied().unwrap_or(0) % 8);
    check_message(&decode_body(kind, rest));
}

/// A control channel: replies as the link reads them, every parser on every body.
pub fn gocator_control(data: &[u8]) {
    let (size, rest) = chunked(data);
    let mut buf = BytesMut::new();
    'stream: for chunk in rest.chunks(size) {
        buf.extend_from_slice(chunk);
        loop {
            match decode_frame(&mut buf, MAX_CONTROL_FRAME_LEN) {
                Ok(Some(frame)) => {
                    assert!(frame.body.len() + 6 <= MAX_CONTROL_FRAME_LEN);
                    if let Ok(reply) = Reply::from_frame(frame) {
                        for command in Command::ALL {
                            if let Err(e) = reply.answer(command) {
                                assert_fault_text(&e.to_string());
                            }
                        }
                        let p = &reply.payload;
                        let _ = ProtocolVersion::parse(p);
                        if let Ok(info) = SystemInfo::parse(p) {
                            assert!(info.local.model.len() <= 32 * 3);
                            assert!(SystemInfo::parse(&info.encode()).is_ok());
                        }
                        if let Ok(states) = States::parse(p) {
                            assert_eq!(States::parse(&states.encode(0)), Ok(states));
                        }
                        let _ = parse_timestamp(p);
                        let _ = parse_i32(Command::GetScanMode, p);
                    }
                }
                Ok(None) => break,
                Err(fault) => {
                    assert_fault_text(&fault.to_string());
                    break 'stream;
                }
            }
        }
        assert!(buf.len() <= MAX_CONTROL_FRAME_LEN + size);
    }
}

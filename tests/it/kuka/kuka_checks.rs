//! The invariants of the KUKA decoders under hostile input, shared by the proptests
//! (`tests/it/kuka/kuka_decoders.rs`) and the cargo-fuzz targets `kuka_eki` and `kuka_kvp`: never a
//! panic, every refusal a short non-empty message, and what is read is written back the same.

use bytes::BytesMut;
use scpcal::devices::robot::kuka::eki::{self, EkiCommand};
use scpcal::devices::robot::kuka::krl_value::{KrlValue, MAX_VALUE_LEN};
use scpcal::devices::robot::kuka::kvp::{KvpClientCodec, KvpServerCodec};
use scpcal::devices::robot::kuka::xml::{parse_document, Parsed, XmlStreamCodec};
use tokio_util::codec::Decoder;

fn assert_error_text(error: &impl std::fmt::Display, what: &str) {
    let text = error.to_string();
    assert!(!text.trim().is_empty(), "{what}: empty error text");
    assert!(
        text.len() <= 600,
        "{what}: error text of {} bytes",
        text.len()
    );
}

/// The first byte picks the chunk size a socket delivers (1..=256).
fn chunks(data: &[u8]) -> std::slice::Chunks<'_, u8> {
    match data.split_first() {
        Some((&b, rest)) => rest.chunks(usize::from(b) + 1),
        None => data.chunks(1),
    }
}

/// EthernetKRL: the stream cutter in pieces, the documents as states and commands.
pub fn kuka_eki(data: &[u8]) {
    let mut codec = XmlStreamCodec;
    let mut buffer = BytesMut::new();
    'stream: for piece in chunks(data) {
        buffer.extend_from_slice(piece);
        loop {
            match codec.decode(&mut buffer) {
                Ok(Some(doc)) => {
                    let text = doc.to_xml();
                    match parse_document(text.as_bytes()) {
                        Ok(Parsed::Document { element, .. }) => assert_eq!(element, doc),
                        other => panic!("a written document reads back: {other:?}"),
                    }
                    match eki::parse_state(&doc) {
                        // Written with six decimals: it reads back, not bit for bit.
                        Ok(state) => {
                            assert!(eki::parse_state(&eki::state_document(&state)).is_ok())
                        }
                        Err(e) => assert_error_text(&e, "EKI state"),
                    }
                    match EkiCommand::from_document(&doc) {
                        Ok(EkiCommand::Stop) => {}
                        Ok(c) => {
                            let _ = c.to_document().to_xml();
                        }
                        Err(e) => assert_error_text(&e, "EKI command"),
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    assert_error_text(&e, "EKI stream");
                    break 'stream;
                }
            }
        }
    }
    if let Err(e) = parse_document(data) {
        assert_error_text(&e, "EKI document");
    }
}

/// KUKAVARPROXY: both directions' framing in pieces, and the bytes as a KRL value.
pub fn kuka_kvp(data: &[u8]) {
    let (mut client, mut server) = (KvpClientCodec, KvpServerCodec);
    let (mut a, mut b) = (BytesMut::new(), BytesMut::new());
    let (mut a_done, mut b_done) = (false, false);
    for piece in chunks(data) {
        if !a_done {
            a.extend_from_slice(piece);
            loop {
                match client.decode(&mut a) {
                    Ok(Some(answer)) => {
                        let mut again = BytesMut::new();
                        answer.encode(&mut again).expect("a read answer re-encodes");
                        assert_eq!(client.decode(&mut again).ok().flatten(), Some(answer));
                    }
                    Ok(None) => break,
                    Err(e) => {
                        assert_error_text(&e, "KVP answer");
                        a_done = true;
                        break;
                    }
                }
            }
        }
        if !b_done {
            b.extend_from_slice(piece);
            loop {
                match server.decode(&mut b) {
                    Ok(Some(Ok(request))) => {
                        let mut again = BytesMut::new();
                        request
                            .encode(&mut again)
                            .expect("a read request re-encodes");
                        assert_eq!(
                            server
                                .decode(&mut again)
                                .ok()
                                .flatten()
                                .and_then(Result::ok),
                            Some(request)
                        );
                    }
                    Ok(Some(Err((_, e)))) => assert_error_text(&e, "KVP request"),
                    Ok(None) => break,
                    Err(e) => {
                        assert_error_text(&e, "KVP framing");
                        b_done = true;
                        break;
                    }
                }
            }
        }
    }
    let text = String::from_utf8_lossy(data);
    match KrlValue::parse(&text) {
        Ok(value) => {
            let written = value.to_krl();
            if written.len() <= MAX_VALUE_LEN {
                assert_eq!(KrlValue::parse(&written), Ok(value));
            }
        }
        Err(e) => assert_error_text(&e, "KRL value"),
    }
}

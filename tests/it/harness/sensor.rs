//! Helpers of the laser sensor tests (`tests/it/sensor/`): the jig and the standard view
//! (`core::testkit`), the crossings it gives, and the sensor codec driven in pieces.
//!
//! Poses: `trans-rz-ry-rx` (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`), mm and degrees.

use bytes::BytesMut;
use scpcal::core::jig::{Crossing, Jig};
use scpcal::core::pose::Iso3;
use scpcal::devices::sensor::codec::{CodecStats, Message, SensorCodec};
use tokio_util::codec::{Decoder, Encoder};

pub fn jig() -> Jig {
    Jig::ideal(60.0, 80.0).unwrap()
}

/// The pose of the jig tests: the sheet across the middle of the jig, tilted.
pub fn t_sensor_jig() -> Iso3 {
    scpcal::core::testkit::standard_view().to_isometry()
}

pub fn true_crossings() -> [Crossing; 5] {
    jig().crossings(&t_sensor_jig()).unwrap()
}

pub fn encode(messages: &[Message]) -> BytesMut {
    let mut codec = SensorCodec::new();
    let mut bytes = BytesMut::new();
    for m in messages {
        codec.encode(m, &mut bytes).unwrap();
    }
    bytes
}

/// Everything the decoder gets out of `bytes` delivered in pieces of the given sizes, ending
/// with the end of the stream.
pub fn decode_in_pieces(
    bytes: &[u8],
    piece: impl Fn(usize) -> usize,
) -> (Vec<Message>, CodecStats) {
    let mut codec = SensorCodec::new();
    let mut buf = BytesMut::new();
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let end = at.saturating_add(piece(at).max(1)).min(bytes.len());
        buf.extend_from_slice(&bytes[at..end]);
        at = end;
        while let Some(m) = codec.decode(&mut buf).unwrap() {
            out.push(m);
        }
    }
    while let Some(m) = codec.decode_eof(&mut buf).unwrap() {
        out.push(m);
    }
    (out, codec.stats())
}

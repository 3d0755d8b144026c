//! simple_message framing: a length prefix, a three-field header, a body. No sync bytes and no
//! checksum (REP-I0006, "Bytestream Layout"), so a length that cannot be right means the
//! stream has lost its place for good: the decoder reports it once and the link must be
//! closed and reopened.
//!
//! Byte order and the width of a `shared_real` are per controller ([`WireFormat`]);
//! `shared_int` is always 4 bytes.

use bytes::{Buf, BufMut, Bytes, BytesMut};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use tokio_util::codec::{Decoder, Encoder};

/// Bytes of the header (msg_type, comm_type, reply_code), counted in the length prefix.
pub const HEADER_LEN: usize = 12;
/// Bytes of the length prefix itself (not counted in its own value).
pub const PREFIX_LEN: usize = 4;
/// The most joints any joint array carries (REP-I0006: always ten, unused ones zero).
pub const MAX_JOINTS: usize = 10;

/// Byte order of every field on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ByteOrder {
    Little,
    Big,
}

/// Width of `shared_real`: `float32` or `float64`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum RealBytes {
    Four,
    Eight,
}

impl TryFrom<u8> for RealBytes {
    type Error = String;
    fn try_from(n: u8) -> Result<Self, String> {
        match n {
            4 => Ok(RealBytes::Four),
            8 => Ok(RealBytes::Eight),
            other => Err(format!("real_bytes must be 4 or 8, not {other}")),
        }
    }
}

impl From<RealBytes> for u8 {
    fn from(r: RealBytes) -> u8 {
        match r {
            RealBytes::Four => 4,
            RealBytes::Eight => 8,
        }
    }
}

impl RealBytes {
    /// Bytes per real.
    pub fn bytes(self) -> usize {
        usize::from(u8::from(self))
    }
}

/// How one controller lays out its numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireFormat {
    pub byte_order: ByteOrder,
    pub real_bytes: RealBytes,
}

impl WireFormat {
    pub const LITTLE_F32: WireFormat = WireFormat {
        byte_order: ByteOrder::Little,
        real_bytes: RealBytes::Four,
    };
    pub const BIG_F32: WireFormat = WireFormat {
        byte_order: ByteOrder::Big,
        real_bytes: RealBytes::Four,
    };

    /// The largest length prefix any message this crate knows can carry: Motoman's
    /// JOINT_FEEDBACK_EX for four groups (`4 + 4 x (4 + 4 + real + 30 x real)` body bytes).
    /// Anything above it is not a message but a stream out of step.
    pub fn max_length(self) -> usize {
        let r = self.real_bytes.bytes();
        HEADER_LEN + 4 + 4 * (8 + r + 3 * MAX_JOINTS * r)
    }

    pub fn put_int(self, out: &mut BytesMut, v: i32) {
        match self.byte_order {
            ByteOrder::Little => out.put_i32_le(v),
            ByteOrder::Big => out.put_i32(v),
        }
    }

    pub fn put_real(self, out: &mut BytesMut, v: f64) {
        match (self.byte_order, self.real_bytes) {
            (ByteOrder::Little, RealBytes::Four) => out.put_f32_le(v as f32),
            (ByteOrder::Big, RealBytes::Four) => out.put_f32(v as f32),
            (ByteOrder::Little, RealBytes::Eight) => out.put_f64_le(v),
            (ByteOrder::Big, RealBytes::Eight) => out.put_f64(v),
        }
    }

    /// A value as the wire carries it (f32 rounding where reals are 4 bytes).
    pub fn as_sent(self, v: f64) -> f64 {
        match self.real_bytes {
            RealBytes::Four => f64::from(v as f32),
            RealBytes::Eight => v,
        }
    }

    /// The largest wire value not above `v`: a speed fraction rounded to f32 must not end up
    /// above the cap it was checked against.
    pub fn as_sent_down(self, v: f64) -> f64 {
        match self.real_bytes {
            RealBytes::Four => {
                let mut r = v as f32;
                while r.is_finite() && f64::from(r) > v {
                    r = f32_step(r, false);
                }
                f64::from(r)
            }
            RealBytes::Eight => v,
        }
    }

    /// The smallest wire value not below `v`: a segment time rounded to f32 must not make
    /// the move faster than the one checked.
    pub fn as_sent_up(self, v: f64) -> f64 {
        match self.real_bytes {
            RealBytes::Four => {
                let mut r = v as f32;
                while r.is_finite() && f64::from(r) < v {
                    r = f32_step(r, true);
                }
                f64::from(r)
            }
            RealBytes::Eight => v,
        }
    }
}

/// The adjacent f32 above (`up`) or below a finite `r` (`f32::next_up` / `next_down` are
/// newer than the crate's MSRV).
fn f32_step(r: f32, up: bool) -> f32 {
    if r == 0.0 {
        let tiny = f32::from_bits(1);
        return if up { tiny } else { -tiny };
    }
    let bits = r.to_bits();
    let away_from_zero = (r > 0.0) == up;
    f32::from_bits(if away_from_zero { bits + 1 } else { bits - 1 })
}

/// `comm_type` (REP-I0006, "Communication Types").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommType {
    Topic,
    ServiceRequest,
    ServiceReply,
}

impl CommType {
    pub fn code(self) -> i32 {
        match self {
            CommType::Topic => 1,
            CommType::ServiceRequest => 2,
            CommType::ServiceReply => 3,
        }
    }

    pub fn from_code(code: i32) -> Option<Self> {
        match code {
            1 => Some(CommType::Topic),
            2 => Some(CommType::ServiceRequest),
            3 => Some(CommType::ServiceReply),
            _ => None,
        }
    }
}

/// `reply_code` (REP-I0006, "Reply Codes").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyCode {
    /// Also "unused": the value for topics and requests.
    Invalid,
    Success,
    Failure,
}

impl ReplyCode {
    pub fn code(self) -> i32 {
        match self {
            ReplyCode::Invalid => 0,
            ReplyCode::Success => 1,
            ReplyCode::Failure => 2,
        }
    }

    pub fn from_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(ReplyCode::Invalid),
            1 => Some(ReplyCode::Success),
            2 => Some(ReplyCode::Failure),
            _ => None,
        }
    }
}

/// One frame: the header fields as received (unchecked) and the body bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawFrame {
    pub msg_type: i32,
    pub comm_type: i32,
    pub reply_code: i32,
    pub body: Bytes,
}

impl RawFrame {
    /// Prefix, header and body as bytes.
    pub fn encode(&self, format: WireFormat, out: &mut BytesMut) -> Result<(), FrameError> {
        let length = HEADER_LEN + self.body.len();
        if length > format.max_length() {
            return Err(FrameError::TooLong {
                length: length as i64,
                max: format.max_length(),
            });
        }
        out.reserve(PREFIX_LEN + length);
        format.put_int(out, length as i32);
        format.put_int(out, self.msg_type);
        format.put_int(out, self.comm_type);
        format.put_int(out, self.reply_code);
        out.extend_from_slice(&self.body);
        Ok(())
    }
}

/// Why the byte stream cannot be read on. Each one ends the link: without sync bytes there
/// is no way to find the next frame.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FrameError {
    #[error("length prefix {length} is above the largest simple_message ({max} bytes): the stream is out of step and cannot resynchronise, so the link is closed and reopened")]
    TooLong { length: i64, max: usize },
    #[error("length prefix {length} is shorter than the 12-byte header: the stream is out of step and cannot resynchronise, so the link is closed and reopened")]
    TooShort { length: i64 },
    #[error("the link closed in the middle of a frame ({buffered} bytes buffered)")]
    Truncated { buffered: usize },
    #[error("i/o: {0}")]
    Io(String),
}

impl From<std::io::Error> for FrameError {
    fn from(e: std::io::Error) -> Self {
        FrameError::Io(e.to_string())
    }
}

/// tokio-util codec for [`RawFrame`]s in one [`WireFormat`].
#[derive(Debug, Clone, Copy)]
pub struct FrameCodec {
    pub format: WireFormat,
}

impl FrameCodec {
    pub fn new(format: WireFormat) -> Self {
        FrameCodec { format }
    }

    fn read_int(&self, bytes: &[u8]) -> i32 {
        let mut a = [0u8; 4];
        a.copy_from_slice(&bytes[..4]);
        match self.format.byte_order {
            ByteOrder::Little => i32::from_le_bytes(a),
            ByteOrder::Big => i32::from_be_bytes(a),
        }
    }
}

impl Decoder for FrameCodec {
    type Item = RawFrame;
    type Error = FrameError;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<RawFrame>, FrameError> {
        if src.len() < PREFIX_LEN {
            return Ok(None);
        }
        let length = i64::from(self.read_int(src));
        if length < HEADER_LEN as i64 {
            return Err(FrameError::TooShort { length });
        }
        let max = self.format.max_length();
        if length > max as i64 {
            return Err(FrameError::TooLong { length, max });
        }
        let length = length as usize;
        if src.len() < PREFIX_LEN + length {
            src.reserve(PREFIX_LEN + length - src.len());
            return Ok(None);
        }
        src.advance(PREFIX_LEN);
        let msg_type = self.read_int(&src[0..]);
        let comm_type = self.read_int(&src[4..]);
        let reply_code = self.read_int(&src[8..]);
        src.advance(HEADER_LEN);
        let body = src.split_to(length - HEADER_LEN).freeze();
        Ok(Some(RawFrame {
            msg_type,
            comm_type,
            reply_code,
            body,
        }))
    }

    fn decode_eof(&mut self, src: &mut BytesMut) -> Result<Option<RawFrame>, FrameError> {
        match self.decode(src)? {
            Some(frame) => Ok(Some(frame)),
            None if src.is_empty() => Ok(None),
            None => Err(FrameError::Truncated {
                buffered: src.len(),
            }),
        }
    }
}

impl Encoder<&RawFrame> for FrameCodec {
    type Error = FrameError;

    fn encode(&mut self, frame: &RawFrame, dst: &mut BytesMut) -> Result<(), FrameError> {
        frame.encode(self.format, dst)
    }
}

/// Reads fields from a body in a [`WireFormat`]; every read is bounds-checked.
pub struct BodyReader<'a> {
    format: WireFormat,
    bytes: &'a [u8],
}

impl<'a> BodyReader<'a> {
    pub fn new(format: WireFormat, bytes: &'a [u8]) -> Self {
        BodyReader { format, bytes }
    }

    pub fn remaining(&self) -> usize {
        self.bytes.len()
    }

    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        if self.bytes.len() < N {
            return None;
        }
        let mut a = [0u8; N];
        a.copy_from_slice(&self.bytes[..N]);
        self.bytes = &self.bytes[N..];
        Some(a)
    }

    pub fn int(&mut self) -> Option<i32> {
        let a = self.take::<4>()?;
        Some(match self.format.byte_order {
            ByteOrder::Little => i32::from_le_bytes(a),
            ByteOrder::Big => i32::from_be_bytes(a),
        })
    }

    pub fn real(&mut self) -> Option<f64> {
        match self.format.real_bytes {
            RealBytes::Four => {
                let a = self.take::<4>()?;
                Some(f64::from(match self.format.byte_order {
                    ByteOrder::Little => f32::from_le_bytes(a),
                    ByteOrder::Big => f32::from_be_bytes(a),
                }))
            }
            RealBytes::Eight => {
                let a = self.take::<8>()?;
                Some(match self.format.byte_order {
                    ByteOrder::Little => f64::from_le_bytes(a),
                    ByteOrder::Big => f64::from_be_bytes(a),
                })
            }
        }
    }

    pub fn reals(&mut self) -> Option<[f64; MAX_JOINTS]> {
        let mut out = [0.0; MAX_JOINTS];
        for v in &mut out {
            *v = self.real()?;
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_round_trips_in_both_byte_orders_and_widths() {
        for byte_order in [ByteOrder::Little, ByteOrder::Big] {
            for real_bytes in [RealBytes::Four, RealBytes::Eight] {
                let format = WireFormat {
                    byte_order,
                    real_bytes,
                };
                let frame = RawFrame {
                    msg_type: 13,
                    comm_type: 1,
                    reply_code: 0,
                    body: Bytes::from_static(&[1, 2, 3, 4]),
                };
                let mut buf = BytesMut::new();
                frame.encode(format, &mut buf).unwrap();
                assert_eq!(buf.len(), 20);
                let mut codec = FrameCodec::new(format);
                let mut partial = buf.split_to(7);
                assert_eq!(codec.decode(&mut partial).unwrap(), None);
                partial.unsplit(buf);
                assert_eq!(codec.decode(&mut partial).unwrap(), Some(frame));
                assert!(partial.is_empty());
            }
        }
    }

    #[test]
    fn impossible_lengths_are_loss_of_sync() {
        let mut codec = FrameCodec::new(WireFormat::LITTLE_F32);
        let mut short = BytesMut::from(&11i32.to_le_bytes()[..]);
        assert_eq!(
            codec.decode(&mut short),
            Err(FrameError::TooShort { length: 11 })
        );
        let mut huge = BytesMut::from(&i32::MAX.to_le_bytes()[..]);
        let err = codec.decode(&mut huge).unwrap_err();
        assert!(err.to_string().contains("cannot resynchronise"), "{err}");
        let mut negative = BytesMut::from(&(-1i32).to_le_bytes()[..]);
        assert!(codec.decode(&mut negative).is_err());
    }
}

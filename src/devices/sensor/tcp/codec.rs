//! The wire format of `protocol/sensor.md`: messages and a hand-written tokio-util codec.
//!
//! Every frame is a fixed 12-byte header (magic `SCPS`, version, kind, reserved, body length),
//! the body, and a CRC-32 over header and body; all integers little-endian. The decoder checks
//! the header on its own before it waits for a body, so an impossible length is never
//! allocated: it is loss of sync, and the decoder drops a byte and scans for the next magic.
//! It never returns an error for bad data (tokio-util ends a stream after a decoder error);
//! everything it drops is counted in [`CodecStats`]. The messages themselves are
//! `tcp/message.rs` (re-exported here).

use crate::core::profile::MAX_PROFILE_POINTS;
use bytes::{Buf, BufMut, BytesMut};
use tokio_util::codec::{Decoder, Encoder};

pub use super::message::{
    counts_to_mm, mm_to_counts, Message, ReplyKind, WireFivePoints, WirePoint, WireProfile,
    INVALID, MAX_UNIT_NM,
};

/// The four bytes every frame starts with (`SCPS`).
pub const MAGIC: [u8; 4] = *b"SCPS";
/// The protocol version this codec speaks.
pub const VERSION: u8 = 1;
/// Header bytes before the body.
pub const HEADER_LEN: usize = 12;
/// CRC bytes after the body.
pub const CRC_LEN: usize = 4;
/// Bytes of a profile body before its points.
pub const PROFILE_HEAD_LEN: usize = 28;
/// Bytes of one point `(y, z)`.
pub const POINT_LEN: usize = 8;
/// The largest frame on the wire: a profile of [`MAX_PROFILE_POINTS`] points.
pub const MAX_FRAME_LEN: usize =
    HEADER_LEN + PROFILE_HEAD_LEN + POINT_LEN * MAX_PROFILE_POINTS + CRC_LEN;

const KIND_TRIGGER: u8 = 0x01;
const KIND_PROFILE: u8 = 0x02;
const KIND_FIVE_POINTS: u8 = 0x03;
const KIND_PING: u8 = 0x04;
const KIND_PONG: u8 = 0x05;
const TRIGGER_BODY_LEN: usize = 8;
const FIVE_POINTS_BODY_LEN: usize = 24 + 5 * POINT_LEN;
const PING_BODY_LEN: usize = 4;
const PONG_BODY_LEN: usize = 12;

/// What the decoder dropped, for the link's statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CodecStats {
    /// Frames decoded.
    pub frames: u64,
    /// Times the decoder lost sync (each run of skipped bytes counts once).
    pub sync_losses: u64,
    /// Bytes dropped while looking for a frame.
    pub skipped_bytes: u64,
    /// Frames whose CRC did not match.
    pub crc_failures: u64,
    /// Frames with a good CRC but an impossible body (point count not matching the length,
    /// unit zero, unknown reply kind): a broken sender.
    pub malformed: u64,
}

impl CodecStats {
    /// Field-wise sum (statistics of several connections).
    pub fn add(&mut self, other: &CodecStats) {
        self.frames += other.frames;
        self.sync_losses += other.sync_losses;
        self.skipped_bytes += other.skipped_bytes;
        self.crc_failures += other.crc_failures;
        self.malformed += other.malformed;
    }
}

/// A message that cannot be put on the wire.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("sensor link I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("profile of {points} points, the protocol allows at most {max}")]
    TooManyPoints { points: usize, max: usize },
    #[error("unit of {0} nm per count, the protocol allows 1..={MAX_UNIT_NM}")]
    BadUnit(u32),
}

/// The codec of `protocol/sensor.md`, for both ends of the link.
#[derive(Debug, Clone)]
pub struct SensorCodec {
    max_points: usize,
    stats: CodecStats,
    in_sync: bool,
}

impl Default for SensorCodec {
    fn default() -> Self {
        SensorCodec::new()
    }
}

impl SensorCodec {
    pub fn new() -> Self {
        SensorCodec::with_max_points(MAX_PROFILE_POINTS)
    }

    /// A codec that refuses profiles of more than `max_points` (capped at
    /// [`MAX_PROFILE_POINTS`]).
    pub fn with_max_points(max_points: usize) -> Self {
        SensorCodec {
            max_points: max_points.min(MAX_PROFILE_POINTS),
            stats: CodecStats::default(),
            in_sync: true,
        }
    }

    pub fn stats(&self) -> CodecStats {
        self.stats
    }

    fn skip(&mut self, src: &mut BytesMut, n: usize) {
        src.advance(n);
        self.stats.skipped_bytes += n as u64;
        if self.in_sync {
            self.stats.sync_losses += 1;
            self.in_sync = false;
        }
    }

    /// The body length a header announces, if the header is possible at all.
    fn check_header(&self, header: &[u8]) -> Option<(u8, usize)> {
        let version = header[4];
        let kind = header[5];
        let reserved = u16::from_le_bytes([header[6], header[7]]);
        let body_len = u32::from_le_bytes([header[8], header[9], header[10], header[11]]);
        let body_len = usize::try_from(body_len).ok()?;
        if version != VERSION || reserved != 0 {
            return None;
        }
        let fits = match kind {
            KIND_TRIGGER => body_len == TRIGGER_BODY_LEN,
            KIND_FIVE_POINTS => body_len == FIVE_POINTS_BODY_LEN,
            KIND_PING => body_len == PING_BODY_LEN,
            KIND_PONG => body_len == PONG_BODY_LEN,
            KIND_PROFILE => body_len
                .checked_sub(PROFILE_HEAD_LEN)
                .is_some_and(|p| p % POINT_LEN == 0 && p / POINT_LEN <= self.max_points),
            _ => false,
        };
        fits.then_some((kind, body_len))
    }
}

/// Reads little-endian fields from a body whose length the header check fixed.
struct Fields<'a>(&'a [u8]);

impl Fields<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let (head, rest) = self.0.split_first_chunk::<N>()?;
        self.0 = rest;
        Some(*head)
    }
    fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|b| b[0])
    }
    fn u32(&mut self) -> Option<u32> {
        self.take().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> Option<u64> {
        self.take().map(u64::from_le_bytes)
    }
    fn point(&mut self) -> Option<WirePoint> {
        let y = i32::from_le_bytes(self.take()?);
        let z = i32::from_le_bytes(self.take()?);
        Some((y != INVALID && z != INVALID).then_some([y, z]))
    }
    fn unit(&mut self) -> Option<u32> {
        self.u32().filter(|u| (1..=MAX_UNIT_NM).contains(u))
    }
}

/// The message in a CRC-checked body; `None` when the body is impossible.
fn parse_body(kind: u8, body: &[u8]) -> Option<Message> {
    let mut f = Fields(body);
    let message = match kind {
        KIND_TRIGGER => {
            let trigger_id = f.u32()?;
            let reply = match f.u8()? {
                0 => ReplyKind::Profile,
                1 => ReplyKind::FivePoints,
                _ => return None,
            };
            if f.take::<3>()? != [0; 3] {
                return None;
            }
            Message::Trigger { trigger_id, reply }
        }
        KIND_PROFILE => {
            let trigger_id = f.u32()?;
            let frame_counter = f.u64()?;
            let timestamp_us = f.u64()?;
            let unit_nm = f.unit()?;
            let count = usize::try_from(f.u32()?).ok()?;
            if count.checked_mul(POINT_LEN)? != f.0.len() {
                return None;
            }
            let points = (0..count).map(|_| f.point()).collect::<Option<Vec<_>>>()?;
            Message::Profile(WireProfile {
                trigger_id,
                frame_counter,
                timestamp_us,
                unit_nm,
                points,
            })
        }
        KIND_FIVE_POINTS => {
            let trigger_id = f.u32()?;
            let frame_counter = f.u64()?;
            let timestamp_us = f.u64()?;
            let unit_nm = f.unit()?;
            let mut points = [None; 5];
            for p in points.iter_mut() {
                *p = f.point()?;
            }
            Message::FivePoints(WireFivePoints {
                trigger_id,
                frame_counter,
                timestamp_us,
                unit_nm,
                points,
            })
        }
        KIND_PING => Message::Ping { nonce: f.u32()? },
        KIND_PONG => Message::Pong {
            nonce: f.u32()?,
            timestamp_us: f.u64()?,
        },
        _ => return None,
    };
    f.0.is_empty().then_some(message)
}

impl Decoder for SensorCodec {
    type Item = Message;
    type Error = CodecError;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<Message>, CodecError> {
        loop {
            match src.windows(MAGIC.len()).position(|w| w == MAGIC) {
                Some(0) => {}
                Some(at) => self.skip(src, at),
                None => {
                    // Keep a tail that may be the start of the next magic.
                    let keep = (1..MAGIC.len())
                        .rev()
                        .find(|&k| src.ends_with(&MAGIC[..k]))
                        .unwrap_or(0);
                    let drop = src.len() - keep;
                    if drop > 0 {
                        self.skip(src, drop);
                    }
                    return Ok(None);
                }
            }
            if src.len() < HEADER_LEN {
                return Ok(None);
            }
            let Some((kind, body_len)) = self.check_header(&src[..HEADER_LEN]) else {
                self.skip(src, 1);
                continue;
            };
            // body_len is at most a maximal profile body: no overflow, bounded reserve.
            let total = HEADER_LEN + body_len + CRC_LEN;
            if src.len() < total {
                src.reserve(total - src.len());
                return Ok(None);
            }
            let crc_at = total - CRC_LEN;
            let stored = u32::from_le_bytes([
                src[crc_at],
                src[crc_at + 1],
                src[crc_at + 2],
                src[crc_at + 3],
            ]);
            if crc32(&src[..crc_at]) != stored {
                self.stats.crc_failures += 1;
                self.skip(src, 1);
                continue;
            }
            let frame = src.split_to(total);
            match parse_body(kind, &frame[HEADER_LEN..crc_at]) {
                Some(message) => {
                    self.in_sync = true;
                    self.stats.frames += 1;
                    return Ok(Some(message));
                }
                None => self.stats.malformed += 1,
            }
        }
    }

    fn decode_eof(&mut self, src: &mut BytesMut) -> Result<Option<Message>, CodecError> {
        // At the end nothing more will come: a header still waiting for its body was cut off
        // or fake (announcing more than is left); drop a byte and look further, until the
        // buffer is used up.
        loop {
            if let Some(message) = self.decode(src)? {
                return Ok(Some(message));
            }
            if src.is_empty() {
                return Ok(None);
            }
            self.skip(src, 1);
        }
    }
}

impl Encoder<&Message> for SensorCodec {
    type Error = CodecError;

    fn encode(&mut self, message: &Message, dst: &mut BytesMut) -> Result<(), CodecError> {
        let (kind, body_len) = match message {
            Message::Trigger { .. } => (KIND_TRIGGER, TRIGGER_BODY_LEN),
            Message::Profile(p) => {
                if p.points.len() > self.max_points {
                    return Err(CodecError::TooManyPoints {
                        points: p.points.len(),
                        max: self.max_points,
                    });
                }
                check_unit(p.unit_nm)?;
                (KIND_PROFILE, PROFILE_HEAD_LEN + POINT_LEN * p.points.len())
            }
            Message::FivePoints(p) => {
                check_unit(p.unit_nm)?;
                (KIND_FIVE_POINTS, FIVE_POINTS_BODY_LEN)
            }
            Message::Ping { .. } => (KIND_PING, PING_BODY_LEN),
            Message::Pong { .. } => (KIND_PONG, PONG_BODY_LEN),
        };
        let start = dst.len();
        dst.reserve(HEADER_LEN + body_len + CRC_LEN);
        dst.put_slice(&MAGIC);
        dst.put_u8(VERSION);
        dst.put_u8(kind);
        dst.put_u16_le(0);
        // body_len <= MAX_FRAME_LEN, far below u32::MAX.
        dst.put_u32_le(body_len as u32);
        let put_point = |dst: &mut BytesMut, p: &WirePoint| {
            let [y, z] = p.unwrap_or([INVALID, INVALID]);
            dst.put_i32_le(y);
            dst.put_i32_le(z);
        };
        match message {
            Message::Trigger { trigger_id, reply } => {
                dst.put_u32_le(*trigger_id);
                dst.put_u8(*reply as u8);
                dst.put_slice(&[0; 3]);
            }
            Message::Profile(p) => {
                dst.put_u32_le(p.trigger_id);
                dst.put_u64_le(p.frame_counter);
                dst.put_u64_le(p.timestamp_us);
                dst.put_u32_le(p.unit_nm);
                dst.put_u32_le(p.points.len() as u32);
                for point in &p.points {
                    put_point(dst, point);
                }
            }
            Message::FivePoints(p) => {
                dst.put_u32_le(p.trigger_id);
                dst.put_u64_le(p.frame_counter);
                dst.put_u64_le(p.timestamp_us);
                dst.put_u32_le(p.unit_nm);
                for point in &p.points {
                    put_point(dst, point);
                }
            }
            Message::Ping { nonce } => dst.put_u32_le(*nonce),
            Message::Pong {
                nonce,
                timestamp_us,
            } => {
                dst.put_u32_le(*nonce);
                dst.put_u64_le(*timestamp_us);
            }
        }
        let crc = crc32(&dst[start..]);
        dst.put_u32_le(crc);
        Ok(())
    }
}

impl Encoder<Message> for SensorCodec {
    type Error = CodecError;

    fn encode(&mut self, message: Message, dst: &mut BytesMut) -> Result<(), CodecError> {
        self.encode(&message, dst)
    }
}

fn check_unit(unit_nm: u32) -> Result<(), CodecError> {
    if (1..=MAX_UNIT_NM).contains(&unit_nm) {
        Ok(())
    } else {
        Err(CodecError::BadUnit(unit_nm))
    }
}

/// CRC-32/ISO-HDLC (the CRC of zlib, Ethernet and PNG): reflected polynomial `0xEDB88320`,
/// initial value and final XOR `0xFFFFFFFF`. TCP's own 16-bit checksum is weak and vendor
/// bridges relay frames through more hops; the CRC turns a corrupt frame into a counted loss
/// instead of a wrong measurement.
pub fn crc32(bytes: &[u8]) -> u32 {
    !bytes.iter().fold(!0u32, |crc, &b| {
        CRC_TABLE[usize::from((crc as u8) ^ b)] ^ (crc >> 8)
    })
}

const CRC_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};

#[cfg(test)]
mod tests {
    use super::*;

    fn profile(n: usize) -> Message {
        Message::Profile(WireProfile {
            trigger_id: 9,
            frame_counter: 1234,
            timestamp_us: 5_000_000,
            unit_nm: 1000,
            points: (0..n)
                .map(|k| (k % 3 != 0).then_some([k as i32 * 75 - 1000, 250_000 + k as i32]))
                .collect(),
        })
    }

    fn encode(m: &Message) -> BytesMut {
        let mut b = BytesMut::new();
        SensorCodec::new().encode(m, &mut b).unwrap();
        b
    }

    #[test]
    fn crc_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn round_trip_and_exact_length() {
        let m = profile(10);
        let mut b = encode(&m);
        assert_eq!(b.len(), HEADER_LEN + PROFILE_HEAD_LEN + 80 + CRC_LEN);
        let mut codec = SensorCodec::new();
        assert_eq!(codec.decode(&mut b).unwrap(), Some(m));
        assert!(b.is_empty());
        assert_eq!(codec.stats().frames, 1);
        assert_eq!(codec.stats().sync_losses, 0);
    }

    #[test]
    fn impossible_length_is_loss_of_sync_not_a_wait() {
        let mut b = BytesMut::new();
        b.put_slice(&MAGIC);
        b.put_slice(&[VERSION, KIND_PROFILE, 0, 0]);
        b.put_u32_le(u32::MAX);
        let good = encode(&Message::Ping { nonce: 5 });
        b.put_slice(&good);
        let mut codec = SensorCodec::new();
        assert_eq!(
            codec.decode(&mut b).unwrap(),
            Some(Message::Ping { nonce: 5 })
        );
        assert_eq!(codec.stats().sync_losses, 1);
        assert_eq!(codec.stats().skipped_bytes, 12);
        assert!(b.capacity() < 4096, "{}", b.capacity());
    }

    #[test]
    fn corrupt_byte_fails_the_crc_and_the_next_frame_is_found() {
        let mut b = encode(&profile(4));
        b[HEADER_LEN + 30] ^= 0x40;
        b.put_slice(&encode(&Message::Ping { nonce: 1 }));
        let mut codec = SensorCodec::new();
        assert_eq!(
            codec.decode(&mut b).unwrap(),
            Some(Message::Ping { nonce: 1 })
        );
        assert_eq!(codec.stats().crc_failures, 1);
        assert_eq!(codec.stats().sync_losses, 1);
    }

    #[test]
    fn point_count_disagreeing_with_length_is_malformed() {
        let mut b = encode(&profile(2));
        // Claim 3 points in a body that holds 2, and fix the CRC: a broken sender.
        let count_at = HEADER_LEN + 24;
        b[count_at] = 3;
        let crc_at = b.len() - CRC_LEN;
        let crc = crc32(&b[..crc_at]).to_le_bytes();
        b[crc_at..].copy_from_slice(&crc);
        let mut codec = SensorCodec::new();
        assert_eq!(codec.decode(&mut b).unwrap(), None);
        assert_eq!(codec.stats().malformed, 1);
        assert!(b.is_empty());
    }

    #[test]
    fn encoder_refuses_what_the_decoder_would() {
        let mut codec = SensorCodec::with_max_points(8);
        let mut b = BytesMut::new();
        assert!(matches!(
            codec.encode(&profile(9), &mut b),
            Err(CodecError::TooManyPoints { points: 9, max: 8 })
        ));
        let Message::Profile(mut p) = profile(1) else {
            unreachable!()
        };
        p.unit_nm = 0;
        assert!(matches!(
            codec.encode(&Message::Profile(p), &mut b),
            Err(CodecError::BadUnit(0))
        ));
        assert!(b.is_empty());
    }

    #[test]
    fn millimetre_conversion_rounds_and_refuses_out_of_range() {
        assert_eq!(mm_to_counts(1.2345, 1000), Some(1235));
        assert_eq!(mm_to_counts(-0.0004, 1000), Some(0));
        assert_eq!(mm_to_counts(3000.0, 1000), Some(3_000_000));
        assert_eq!(mm_to_counts(3.0e6, 1000), None);
        assert_eq!(mm_to_counts(-2200.0, 1), None);
        assert_eq!(mm_to_counts(f64::NAN, 1000), None);
        assert!((counts_to_mm(250_000, 1000) - 250.0).abs() < 1e-12);
        assert!((counts_to_mm(4, 250) - 0.001).abs() < 1e-15);
    }
}

//! Reading a Gocator data or health channel: a tokio-util decoder that frames the Gocator
//! Data Protocol ([`super::gdp`]), decodes the bodies of the types scpcal reads
//! ([`super::data`], [`super::health`]) and collects messages into groups by the
//! last-of-group flag.
//!
//! Bounds: a size field below the header or above [`MAX_MESSAGE_LEN`] (or, for the types
//! decoded here, above [`MAX_DECODED_MESSAGE_LEN`]) is a [`DataFault`]: the stream is out of
//! step and must be closed and reopened. Messages of other types are skipped by their size as
//! they arrive, never buffered. A well-framed message whose body is impossible becomes
//! [`DataMessage::Bad`]: counted, its group dropped, the stream goes on.

use super::data::{decode_profile, decode_stamp, ProfileKind, ProfileMsg, Stamp, StampMsg};
use super::gdp::{
    kind, BodyError, LAST_IN_GROUP, MAX_DECODED_MESSAGE_LEN, MAX_GROUP_MESSAGES, MAX_MESSAGE_LEN,
    MESSAGE_HEAD_LEN,
};
use super::health::{decode_health, HealthMsg};
use bytes::{Buf, BytesMut};
use tokio_util::codec::Decoder;

/// What one message on a data or health channel is.
#[derive(Debug, Clone, PartialEq)]
pub enum DataMessage {
    Stamp(StampMsg),
    Profile(ProfileMsg),
    Health(HealthMsg),
    /// A type not decoded here, skipped by its size.
    Other {
        kind: u16,
    },
    /// A decoded type whose body is impossible.
    Bad {
        kind: u16,
        error: BodyError,
    },
}

/// A message and its place in its group.
#[derive(Debug, Clone, PartialEq)]
pub struct Framed {
    pub last: bool,
    pub message: DataMessage,
}

/// The body of a message of type `kind` (the bytes after `control`).
pub fn decode_body(kind: u16, body: &[u8]) -> DataMessage {
    let result = match kind {
        kind::STAMP => decode_stamp(body).map(DataMessage::Stamp),
        kind::PROFILE_POINT_CLOUD => {
            decode_profile(ProfileKind::PointCloud, body).map(DataMessage::Profile)
        }
        kind::UNIFORM_PROFILE => {
            decode_profile(ProfileKind::Uniform, body).map(DataMessage::Profile)
        }
        kind::HEALTH => decode_health(body).map(DataMessage::Health),
        _ => return DataMessage::Other { kind },
    };
    result.unwrap_or_else(|error| DataMessage::Bad { kind, error })
}
/// A data or health stream that cannot be read on: close the connection and reopen it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DataFault {
    #[error("Gocator {channel} channel: size field {size} is below the 6-byte header: the stream is out of step; close and reconnect")]
    TooShort { channel: &'static str, size: u32 },
    #[error("Gocator {channel} channel: size field {size} of a {} message (type {kind}) is above the largest such message ({max} bytes): the stream is out of step; close and reconnect", kind::name(*kind))]
    TooLong {
        channel: &'static str,
        size: u32,
        kind: u16,
        max: usize,
    },
    #[error("Gocator {channel} channel: more than {MAX_GROUP_MESSAGES} messages without a last-of-group flag: the stream is out of step; close and reconnect")]
    EndlessGroup { channel: &'static str },
    #[error("Gocator data or health channel: {0}")]
    Io(String),
}

impl From<std::io::Error> for DataFault {
    fn from(e: std::io::Error) -> Self {
        DataFault::Io(e.to_string())
    }
}

/// What the decoder saw, for the link's statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GdpStats {
    pub messages: u64,
    /// Messages of types not decoded here, skipped by their size.
    pub skipped: u64,
    pub skipped_bytes: u64,
    /// Decoded types with impossible bodies.
    pub bad: u64,
}

/// The tokio-util decoder of one data or health channel.
#[derive(Debug, Clone)]
pub struct GdpDecoder {
    channel: &'static str,
    /// A message being skipped: its control word and the bytes still to drop.
    skipping: Option<(u16, usize)>,
    stats: GdpStats,
}

impl GdpDecoder {
    /// `channel` names the channel in faults (`"data"`, `"health"`).
    pub fn new(channel: &'static str) -> Self {
        GdpDecoder {
            channel,
            skipping: None,
            stats: GdpStats::default(),
        }
    }

    pub fn stats(&self) -> GdpStats {
        self.stats
    }

    fn framed(&mut self, control: u16, message: DataMessage) -> Framed {
        self.stats.messages += 1;
        match message {
            DataMessage::Other { .. } => self.stats.skipped += 1,
            DataMessage::Bad { .. } => self.stats.bad += 1,
            _ => {}
        }
        Framed {
            last: control & LAST_IN_GROUP != 0,
            message,
        }
    }
}

impl Decoder for GdpDecoder {
    type Item = Framed;
    type Error = DataFault;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<Framed>, DataFault> {
        if let Some((control, left)) = self.skipping {
            let n = left.min(src.len());
            src.advance(n);
            self.stats.skipped_bytes += n as u64;
            if n < left {
                self.skipping = Some((control, left - n));
                return Ok(None);
            }
            self.skipping = None;
            let kind = control & !LAST_IN_GROUP;
            return Ok(Some(self.framed(control, DataMessage::Other { kind })));
        }
        let Some(head) = src.first_chunk::<MESSAGE_HEAD_LEN>() else {
            return Ok(None);
        };
        let size = u32::from_le_bytes([head[0], head[1], head[2], head[3]]);
        let control = u16::from_le_bytes([head[4], head[5]]);
        let kind = control & !LAST_IN_GROUP;
        let len = usize::try_from(size).unwrap_or(usize::MAX);
        if len < MESSAGE_HEAD_LEN {
            return Err(DataFault::TooShort {
                channel: self.channel,
                size,
            });
        }
        let max = if kind::decoded(kind) {
            MAX_DECODED_MESSAGE_LEN
        } else {
            MAX_MESSAGE_LEN
        };
        if len > max {
            return Err(DataFault::TooLong {
                channel: self.channel,
                size,
                kind,
                max,
            });
        }
        if !kind::decoded(kind) {
            src.advance(MESSAGE_HEAD_LEN);
            self.skipping = Some((control, len - MESSAGE_HEAD_LEN));
            return self.decode(src);
        }
        if src.len() < len {
            src.reserve(len - src.len());
            return Ok(None);
        }
        let message = decode_body(kind, &src[MESSAGE_HEAD_LEN..len]);
        src.advance(len);
        Ok(Some(self.framed(control, message)))
    }
}

/// One group (a measurement): what scpcal takes from it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Group {
    pub stamp: Option<Stamp>,
    /// The first profile of the group.
    pub profile: Option<ProfileMsg>,
    /// The first impossible body in the group, if any.
    pub bad: Option<String>,
    /// Types seen that are not decoded here (first 16, no repeats).
    pub other_kinds: Vec<u16>,
    pub messages: usize,
}

/// Collects messages into groups by the last-of-group flag.
#[derive(Debug, Default)]
pub struct GroupAssembler {
    current: Group,
}

impl GroupAssembler {
    pub fn new() -> Self {
        GroupAssembler::default()
    }

    /// Add one message; the group when it was the last one.
    pub fn push(
        &mut self,
        channel: &'static str,
        framed: Framed,
    ) -> Result<Option<Group>, DataFault> {
        let g = &mut self.current;
        g.messages += 1;
        if g.messages > MAX_GROUP_MESSAGES {
            self.current = Group::default();
            return Err(DataFault::EndlessGroup { channel });
        }
        match framed.message {
            DataMessage::Stamp(s) => {
                g.stamp.get_or_insert(s.first);
            }
            DataMessage::Profile(p) => {
                if g.profile.is_none() {
                    g.profile = Some(p);
                }
            }
            DataMessage::Health(_) => {}
            DataMessage::Other { kind } => {
                if g.other_kinds.len() < 16 && !g.other_kinds.contains(&kind) {
                    g.other_kinds.push(kind);
                }
            }
            DataMessage::Bad { kind, error } => {
                g.bad
                    .get_or_insert_with(|| format!("{} message: {error}", self::kind::name(kind)));
            }
        }
        Ok(framed.last.then(|| std::mem::take(&mut self.current)))
    }
}

//! The Gocator Data Protocol (GDP) framing that the data channel (TCP 3196, [`super::data`])
//! and the health channel (TCP 3194, [`super::health`]) share: the message header, the type
//! ids, the bounds, and why a well-framed body is unusable. [`super::stream`] reads both
//! channels with it.
//!
//! Each message is `u32 size (including itself) | u16 control | body`, little-endian; bit 15
//! of `control` marks the last message of a group, bits 0-14 are the type. Sources (layouts,
//! not code): GoSdk 4.2.5.17 (MIT) in beta-robots/gocator_3100 @a1992f4 —
//! `go_sdk/GoSdk/Internal/GoSerializer.c` (`GoSerializer_VReadObject` l. 112: a `k32u` size
//! including itself per item, read until the last flag; `GoSerializer_ReadTypeId` l. 176:
//! `id = typeId & 0x7FFF`, `isLast = typeId >> 15`), `Messages/GoDataTypes.c` (type ids
//! l. 81-2797), `Messages/GoHealth.c`.

/// `u32 size | u16 control`.
pub const MESSAGE_HEAD_LEN: usize = 6;
/// Bit 15 of `control`: the last message of a group.
pub const LAST_IN_GROUP: u16 = 0x8000;
/// The largest message of a type decoded here (1 MiB; a profile of four arrays of
/// [`crate::core::profile::MAX_PROFILE_POINTS`] points is 256 KiB).
pub const MAX_DECODED_MESSAGE_LEN: usize = 1 << 20;
/// The largest message of any type (64 MiB: a surface or a video frame is skipped, not
/// buffered, but a size field beyond this is not a message).
pub const MAX_MESSAGE_LEN: usize = 64 << 20;
/// The messages one group may hold before the stream counts as out of step.
pub const MAX_GROUP_MESSAGES: usize = 1024;

/// Message types (the `"godat"` ids of `GoDataTypes.c`, `GoHealth.c`).
pub mod kind {
    pub const HEALTH: u16 = 0;
    pub const STAMP: u16 = 1;
    pub const VIDEO: u16 = 2;
    pub const RANGE: u16 = 3;
    pub const RANGE_INTENSITY: u16 = 4;
    pub const PROFILE_POINT_CLOUD: u16 = 5;
    pub const UNIFORM_PROFILE: u16 = 6;
    pub const PROFILE_INTENSITY: u16 = 7;
    pub const SURFACE: u16 = 8;
    pub const SURFACE_INTENSITY: u16 = 9;
    pub const MEASUREMENT: u16 = 10;
    pub const ALIGNMENT: u16 = 11;

    /// The types the `data` and `health` modules decode (their size is bounded by the tighter
    /// limit).
    pub fn decoded(kind: u16) -> bool {
        matches!(kind, HEALTH | STAMP | PROFILE_POINT_CLOUD | UNIFORM_PROFILE)
    }

    pub fn name(kind: u16) -> &'static str {
        match kind {
            HEALTH => "health",
            STAMP => "stamp",
            VIDEO => "video",
            RANGE => "range",
            RANGE_INTENSITY => "range intensity",
            PROFILE_POINT_CLOUD => "profile point cloud",
            UNIFORM_PROFILE => "uniform profile",
            PROFILE_INTENSITY => "profile intensity",
            SURFACE => "surface",
            SURFACE_INTENSITY => "surface intensity",
            MEASUREMENT => "measurement",
            ALIGNMENT => "alignment",
            _ => "other",
        }
    }
}
/// `u32 size | u16 control | body`.
pub fn encode_message(kind: u16, last: bool, body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(MESSAGE_HEAD_LEN + body.len());
    out.extend_from_slice(&((MESSAGE_HEAD_LEN + body.len()) as u32).to_le_bytes());
    let control = (kind & !LAST_IN_GROUP) | if last { LAST_IN_GROUP } else { 0 };
    out.extend_from_slice(&control.to_le_bytes());
    out.extend_from_slice(body);
    out
}

/// Why a well-framed message's body cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BodyError {
    #[error("{kind} message of {len} bytes ends inside its header")]
    Truncated { kind: &'static str, len: usize },
    #[error("stamp message with no stamp")]
    NoStamp,
    #[error("stamp size {0} below the 56 bytes of a stamp")]
    StampSize(u16),
    #[error("{kind} attribute size {size} below the 32 bytes of the format")]
    AttrSize { kind: &'static str, size: u16 },
    #[error("{kind} with no array (count 0)")]
    NoArray { kind: &'static str },
    #[error("{kind} of {width} points per array, at most {max} taken")]
    TooWide {
        kind: &'static str,
        width: u32,
        max: usize,
    },
    #[error("{kind} declares {count} arrays of {width} points, {need} bytes, but carries {got}")]
    Short {
        kind: &'static str,
        count: u32,
        width: u32,
        need: u64,
        got: usize,
    },
    #[error("{kind} with a zero scale")]
    ZeroScale { kind: &'static str },
}

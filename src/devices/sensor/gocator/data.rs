//! The Gocator data channel (TCP 3196): the messages of a measurement group, as pure
//! decoders and encoders over the framing of [`super::gdp`].
//!
//! A measurement is a group: a stamp (type 1) and the data, here a profile point cloud
//! (type 5) or a uniform (resampled) profile (type 6). Sources (layouts, not code): GoSdk
//! 4.2.5.17 (MIT) in beta-robots/gocator_3100 @a1992f4 — `Messages/GoDataTypes.c`
//! (`GoStampMsg_ReadV1` l. 198; `GoProfileMsg_ReadV5` l. 1036; `GoResampledProfileMsg_ReadV6`
//! l. 1253: `AdvanceRead(attrSize - 32)` skips attributes a newer firmware added); the
//! Gocator 2100 manual p. 617 (profile attributes up to 40 bytes in firmware 6: `streamStep`,
//! `streamStepId`), master-800 manual p. 489 (stamp).
//!
//! A body that is impossible is a [`BodyError`]: [`super::stream`] counts it and drops its
//! group, the stream goes on.

use super::gdp::{encode_message, kind, BodyError};
use super::le::Reader;
use crate::core::profile::MAX_PROFILE_POINTS;

/// The smallest stamp record (`GO_STAMP_MSG_STAMP_SIZE_1_56`).
pub const STAMP_SIZE: u16 = 56;
/// The attribute bytes after `attributeSize` that this decoder reads
/// (`GO_PROFILE_MSG_ATTR_5_32`, `GO_RESAMPLED_PROFILE_MSG_ATTR_6_32`).
pub const PROFILE_ATTR_SIZE: u16 = 32;
/// The value of a 16-bit coordinate that marks no data (`k16S_NULL`, manual p. 295).
pub const INVALID_16: i16 = i16::MIN;

/// One acquisition stamp (the first of a stamp message).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stamp {
    /// Counts up from zero, one per frame.
    pub frame_index: u64,
    /// Microseconds (manual master-800 p. 489; see `protocol/gocator.md` on the unit).
    pub timestamp_us: u64,
    pub encoder: i64,
    pub encoder_at_z: i64,
    /// Digital input bits.
    pub status: u64,
    /// The (main) sensor's serial number.
    pub serial: u32,
}

/// A stamp message: `u32 count | u16 stampSize | u8 source | u8 reserved | stamps`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StampMsg {
    /// 0 main, 1 buddy.
    pub source: u8,
    pub count: u32,
    /// The first stamp (a measurement group carries one).
    pub first: Stamp,
}

/// Which of the two profile types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProfileKind {
    /// Type 5: `(x, z)` per point (`kPoint16s`), in camera order.
    PointCloud,
    /// Type 6: `z` per point on a uniform `x` grid: `x_i = xOffset + i · xScale`.
    Uniform,
}

impl ProfileKind {
    pub fn id(self) -> u16 {
        match self {
            ProfileKind::PointCloud => kind::PROFILE_POINT_CLOUD,
            ProfileKind::Uniform => kind::UNIFORM_PROFILE,
        }
    }

    fn values_per_point(self) -> usize {
        match self {
            ProfileKind::PointCloud => 2,
            ProfileKind::Uniform => 1,
        }
    }
}

/// A profile message: the attributes and the first array's raw 16-bit values.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProfileMsg {
    pub kind: ProfileKind,
    /// The attribute bytes the sender declared (32 in firmware 4, 40 in 6.x).
    pub attr_size: u16,
    /// Number of arrays (one per source; scpcal takes the first).
    pub count: u32,
    /// Points per array.
    pub width: u32,
    pub x_scale_nm: u32,
    pub z_scale_nm: u32,
    pub x_offset_um: i32,
    pub z_offset_um: i32,
    /// 0 top, 1 bottom, 2 top left, 3 top right.
    pub source: u8,
    pub exposure_ns: u32,
    /// Type 5 only (a reserved byte in type 6).
    pub camera_index: u8,
    /// The first array: `[x, z]` (point cloud) or `[i, z]` (uniform, `i` the column index),
    /// [`INVALID_16`] where there is no data.
    pub raw: Vec<[i16; 2]>,
}

impl ProfileMsg {
    /// The first array in millimetres of the Gocator's own frame, `(X, Z)`; `None` for a
    /// point without data (`0x8000` in `z`, or in `x` of a point cloud).
    pub fn points_mm(&self) -> Vec<Option<(f64, f64)>> {
        let x_scale = f64::from(self.x_scale_nm) * 1e-6;
        let z_scale = f64::from(self.z_scale_nm) * 1e-6;
        let x_offset = f64::from(self.x_offset_um) * 1e-3;
        let z_offset = f64::from(self.z_offset_um) * 1e-3;
        self.raw
            .iter()
            .enumerate()
            .map(|(i, &[x, z])| {
                if z == INVALID_16 {
                    return None;
                }
                let x_mm = match self.kind {
                    ProfileKind::PointCloud if x == INVALID_16 => return None,
                    ProfileKind::PointCloud => x_offset + f64::from(x) * x_scale,
                    ProfileKind::Uniform => x_offset + i as f64 * x_scale,
                };
                Some((x_mm, z_offset + f64::from(z) * z_scale))
            })
            .collect()
    }

    /// The message on the wire, with `attr_size` attribute bytes (the ones past 32 written as
    /// `streamStep = 2`, `streamStepId = 0` when there is room, zeros after).
    pub fn encode(&self, last: bool) -> Vec<u8> {
        let attr_size = self.attr_size.max(PROFILE_ATTR_SIZE);
        let mut body = Vec::with_capacity(2 + usize::from(attr_size) + 4 * self.raw.len());
        body.extend_from_slice(&attr_size.to_le_bytes());
        body.extend_from_slice(&1u32.to_le_bytes());
        body.extend_from_slice(&(self.raw.len() as u32).to_le_bytes());
        body.extend_from_slice(&self.x_scale_nm.to_le_bytes());
        body.extend_from_slice(&self.z_scale_nm.to_le_bytes());
        body.extend_from_slice(&self.x_offset_um.to_le_bytes());
        body.extend_from_slice(&self.z_offset_um.to_le_bytes());
        body.push(self.source);
        body.extend_from_slice(&self.exposure_ns.to_le_bytes());
        body.push(match self.kind {
            ProfileKind::PointCloud => self.camera_index,
            ProfileKind::Uniform => 0,
        });
        body.extend_from_slice(&[0, 0]);
        let mut extra = usize::from(attr_size - PROFILE_ATTR_SIZE);
        if extra >= 8 {
            body.extend_from_slice(&2i32.to_le_bytes());
            body.extend_from_slice(&0i32.to_le_bytes());
            extra -= 8;
        }
        body.resize(body.len() + extra, 0);
        for [x, z] in &self.raw {
            if self.kind == ProfileKind::PointCloud {
                body.extend_from_slice(&x.to_le_bytes());
            }
            body.extend_from_slice(&z.to_le_bytes());
        }
        encode_message(self.kind.id(), last, &body)
    }
}
impl StampMsg {
    pub fn encode(&self, last: bool) -> Vec<u8> {
        let s = &self.first;
        let mut body = Vec::with_capacity(8 + usize::from(STAMP_SIZE));
        body.extend_from_slice(&1u32.to_le_bytes());
        body.extend_from_slice(&STAMP_SIZE.to_le_bytes());
        body.extend_from_slice(&[self.source, 0]);
        body.extend_from_slice(&s.frame_index.to_le_bytes());
        body.extend_from_slice(&s.timestamp_us.to_le_bytes());
        body.extend_from_slice(&s.encoder.to_le_bytes());
        body.extend_from_slice(&s.encoder_at_z.to_le_bytes());
        body.extend_from_slice(&s.status.to_le_bytes());
        body.extend_from_slice(&s.serial.to_le_bytes());
        body.extend_from_slice(&[0; 12]);
        encode_message(kind::STAMP, last, &body)
    }
}

pub(super) fn decode_stamp(body: &[u8]) -> Result<StampMsg, BodyError> {
    let mut r = Reader::new(body);
    let truncated = || BodyError::Truncated {
        kind: "stamp",
        len: body.len(),
    };
    let count = r.u32().ok_or_else(truncated)?;
    let size = r.u16().ok_or_else(truncated)?;
    let source = r.u8().ok_or_else(truncated)?;
    r.u8().ok_or_else(truncated)?;
    if size < STAMP_SIZE {
        return Err(BodyError::StampSize(size));
    }
    if count == 0 {
        return Err(BodyError::NoStamp);
    }
    let need = u64::from(count) * u64::from(size);
    if need > r.remaining() as u64 {
        return Err(BodyError::Short {
            kind: "stamp",
            count,
            width: 1,
            need,
            got: r.remaining(),
        });
    }
    let (frame_index, timestamp_us, encoder, encoder_at_z, status, serial) =
        match (r.u64(), r.u64(), r.i64(), r.i64(), r.u64(), r.u32()) {
            (Some(a), Some(b), Some(c), Some(d), Some(e), Some(f)) => (a, b, c, d, e, f),
            _ => return Err(truncated()),
        };
    Ok(StampMsg {
        source,
        count,
        first: Stamp {
            frame_index,
            timestamp_us,
            encoder,
            encoder_at_z,
            status,
            serial,
        },
    })
}

pub(super) fn decode_profile(which: ProfileKind, body: &[u8]) -> Result<ProfileMsg, BodyError> {
    let name = kind::name(which.id());
    let mut r = Reader::new(body);
    let truncated = || BodyError::Truncated {
        kind: name,
        len: body.len(),
    };
    let attr_size = r.u16().ok_or_else(truncated)?;
    if attr_size < PROFILE_ATTR_SIZE {
        return Err(BodyError::AttrSize {
            kind: name,
            size: attr_size,
        });
    }
    let mut attrs = Reader::new(r.bytes(usize::from(attr_size)).ok_or_else(truncated)?);
    let fields = (|| {
        Some((
            attrs.u32()?,
            attrs.u32()?,
            attrs.u32()?,
            attrs.u32()?,
            attrs.i32()?,
            attrs.i32()?,
            attrs.u8()?,
            attrs.u32()?,
            attrs.u8()?,
        ))
    })();
    // The 32 bytes were checked present; attributes past them are skipped by the size.
    let Some((
        count,
        width,
        x_scale_nm,
        z_scale_nm,
        x_offset_um,
        z_offset_um,
        source,
        exposure_ns,
        camera,
    )) = fields
    else {
        return Err(truncated());
    };
    if count == 0 {
        return Err(BodyError::NoArray { kind: name });
    }
    if width as usize > MAX_PROFILE_POINTS {
        return Err(BodyError::TooWide {
            kind: name,
            width,
            max: MAX_PROFILE_POINTS,
        });
    }
    let per_point = 2 * which.values_per_point() as u64;
    let need = u64::from(count) * u64::from(width) * per_point;
    if need > r.remaining() as u64 {
        return Err(BodyError::Short {
            kind: name,
            count,
            width,
            need,
            got: r.remaining(),
        });
    }
    if x_scale_nm == 0 || z_scale_nm == 0 {
        return Err(BodyError::ZeroScale { kind: name });
    }
    let mut raw = Vec::with_capacity(width as usize);
    for i in 0..width as usize {
        let point = match which {
            ProfileKind::PointCloud => [r.i16(), r.i16()],
            ProfileKind::Uniform => [Some(i.min(i16::MAX as usize) as i16), r.i16()],
        };
        match point {
            [Some(x), Some(z)] => raw.push([x, z]),
            _ => return Err(truncated()),
        }
    }
    Ok(ProfileMsg {
        kind: which,
        attr_size,
        count,
        width,
        x_scale_nm,
        z_scale_nm,
        x_offset_um,
        z_offset_um,
        source,
        exposure_ns,
        camera_index: if which == ProfileKind::PointCloud {
            camera
        } else {
            0
        },
        raw,
    })
}

//! Pure decoders of the GenICam 3D payloads a GigE Vision line profiler sends: one buffer of
//! `width × height` points (one profile per row) in a PFNC `Coord3D_*` pixel format.
//!
//! Byte layouts (GenICam PFNC 2.x, multi-byte values little-endian on GigE Vision):
//! - `Coord3D_C16` (0x011000B8): one `u16` C per point; A is uniform, `column · scale_A +
//!   offset_A` (SFNC "rectified" output), B is `row · scale_B + offset_B`.
//! - `Coord3D_AC16` (0x022000BB): `u16 A, u16 C` per point, interleaved.
//! - `Coord3D_AC16_Planar` (0x022000BC): all A of the buffer, then all C.
//! - `Coord3D_C32f` (0x012000BF): one `f32` C per point, A and B as for C16.
//! - `Coord3D_ABC32f` (0x026000C0): `f32 A, f32 B, f32 C` per point.
//!
//! PFNC values from `AravisProject/aravis:src/arvenums.h` (0.8.26). A raw value is turned into
//! a length with the device's `Scan3dCoordinateScale`/`Scan3dCoordinateOffset` of its
//! coordinate; a raw value equal to `Scan3dInvalidDataValue` (when `Scan3dInvalidDataFlag` is
//! set) marks the point invalid, and so does a float that is not finite. A multipart buffer
//! (SICK's GigE Vision 2.x streams) is reduced to one of these layouts by [`select_parts`].
//! Every function here takes any bytes and answers with data or a typed error, never a panic.

use crate::core::profile::MAX_PROFILE_POINTS;

/// The most profiles one buffer may carry (rows); real devices batch at most a few thousand.
pub const MAX_ROWS: usize = 65_536;
/// The most points one buffer may carry: a bound on what a header can make us allocate.
pub const MAX_BUFFER_POINTS: usize = 1 << 24;

/// The 3D pixel formats the link decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    Coord3dC16,
    Coord3dAc16,
    Coord3dAc16Planar,
    Coord3dC32f,
    Coord3dAbc32f,
}

/// PFNC values of formats a profiler may offer that the link refuses, to name them.
const KNOWN_UNSUPPORTED: [(u32, &str); 12] = [
    (0x0108_0001, "Mono8"),
    (0x0110_0007, "Mono16"),
    (0x0110_0005, "Mono12"),
    (0x010C_0047, "Mono12p"),
    (0x0108_00B1, "Coord3D_C8"),
    (0x010C_00DA, "Coord3D_C12p"),
    (0x0110_00B6, "Coord3D_A16"),
    (0x0110_00B7, "Coord3D_B16"),
    (0x0230_00B9, "Coord3D_ABC16"),
    (0x0230_00BA, "Coord3D_ABC16_Planar"),
    (0x0260_00C1, "Coord3D_ABC32f_Planar"),
    (0x0240_00C2, "Coord3D_AC32f"),
];

impl PixelFormat {
    pub const ALL: [PixelFormat; 5] = [
        PixelFormat::Coord3dC16,
        PixelFormat::Coord3dAc16,
        PixelFormat::Coord3dAc16Planar,
        PixelFormat::Coord3dC32f,
        PixelFormat::Coord3dAbc32f,
    ];

    /// The PFNC value on the wire (GVSP leader, `PixelFormat` register).
    pub const fn pfnc(self) -> u32 {
        match self {
            PixelFormat::Coord3dC16 => 0x0110_00B8,
            PixelFormat::Coord3dAc16 => 0x0220_00BB,
            PixelFormat::Coord3dAc16Planar => 0x0220_00BC,
            PixelFormat::Coord3dC32f => 0x0120_00BF,
            PixelFormat::Coord3dAbc32f => 0x0260_00C0,
        }
    }

    /// The GenICam name (the `PixelFormat` enumeration entry).
    pub const fn name(self) -> &'static str {
        match self {
            PixelFormat::Coord3dC16 => "Coord3D_C16",
            PixelFormat::Coord3dAc16 => "Coord3D_AC16",
            PixelFormat::Coord3dAc16Planar => "Coord3D_AC16_Planar",
            PixelFormat::Coord3dC32f => "Coord3D_C32f",
            PixelFormat::Coord3dAbc32f => "Coord3D_ABC32f",
        }
    }

    /// Bytes of one point.
    pub const fn bytes_per_point(self) -> usize {
        match self {
            PixelFormat::Coord3dC16 => 2,
            PixelFormat::Coord3dAc16 | PixelFormat::Coord3dAc16Planar => 4,
            PixelFormat::Coord3dC32f => 4,
            PixelFormat::Coord3dAbc32f => 12,
        }
    }

    /// The format a PFNC value names; other values are refused, by name where we know it.
    pub fn from_pfnc(value: u32) -> Result<Self, PayloadError> {
        if let Some(f) = Self::ALL.into_iter().find(|f| f.pfnc() == value) {
            return Ok(f);
        }
        let name = KNOWN_UNSUPPORTED
            .iter()
            .find(|(v, _)| *v == value)
            .map(|(_, n)| *n);
        Err(PayloadError::UnsupportedFormat { pfnc: value, name })
    }

    /// The format a GenICam name names (exact spelling).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }
}

/// One coordinate's conversion from raw value to length in the device's distance unit:
/// `raw · scale + offset`, and the raw value that means "no data" when the device flags one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coordinate {
    pub scale: f64,
    pub offset: f64,
    pub invalid_raw: Option<f64>,
}

impl Coordinate {
    pub const IDENTITY: Coordinate = Coordinate {
        scale: 1.0,
        offset: 0.0,
        invalid_raw: None,
    };

    fn convert(&self, raw: f64) -> Option<f64> {
        if !raw.is_finite() || self.invalid_raw == Some(raw) {
            return None;
        }
        let v = raw * self.scale + self.offset;
        v.is_finite().then_some(v)
    }
}

/// The device's `Scan3dCoordinate*` settings for A, B and C, plus the length of one distance
/// unit in millimetres (1 for Millimeter, 25.4 for Inch).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scan3dParams {
    pub a: Coordinate,
    pub b: Coordinate,
    pub c: Coordinate,
    pub unit_mm: f64,
}

impl Scan3dParams {
    fn check(&self) -> Result<(), PayloadError> {
        let ok = |c: &Coordinate| c.scale.is_finite() && c.scale != 0.0 && c.offset.is_finite();
        if !(ok(&self.a) && ok(&self.b) && ok(&self.c)) {
            return Err(PayloadError::BadScan3d(
                "every Scan3dCoordinateScale must be finite and non-zero, every offset finite",
            ));
        }
        if !(self.unit_mm.is_finite() && self.unit_mm > 0.0) {
            return Err(PayloadError::BadScan3d(
                "the distance unit must be positive",
            ));
        }
        Ok(())
    }
}

/// One decoded point: A, B, C in millimetres.
pub type DevicePoint = [f64; 3];

/// One buffer, decoded: `rows` profiles of `width` points each, row after row.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedBuffer {
    pub width: usize,
    pub rows: usize,
    pub points: Vec<Option<DevicePoint>>,
}

impl DecodedBuffer {
    /// The points of profile `row` (0-based; the last row is the newest profile).
    pub fn row(&self, row: usize) -> &[Option<DevicePoint>] {
        let start = row.saturating_mul(self.width).min(self.points.len());
        let end = start.saturating_add(self.width).min(self.points.len());
        &self.points[start..end]
    }
}

/// Why a payload is not a measurement.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PayloadError {
    #[error("pixel format 0x{pfnc:08X}{} is not a supported 3D format (Coord3D_C16, Coord3D_AC16, Coord3D_AC16_Planar, Coord3D_C32f, Coord3D_ABC32f)", .name.map(|n| format!(" ({n})")).unwrap_or_default())]
    UnsupportedFormat {
        pfnc: u32,
        name: Option<&'static str>,
    },
    #[error("a buffer of {width} x {height} points: each profile must hold 1..={max_width} points and a buffer 1..={max_rows} profiles", max_width = MAX_PROFILE_POINTS, max_rows = MAX_ROWS)]
    BadSize { width: u64, height: u64 },
    #[error(
        "{format} payload of {got} bytes for {width} x {height} points: {expected} bytes expected"
    )]
    WrongLength {
        format: &'static str,
        width: usize,
        height: usize,
        expected: usize,
        got: usize,
    },
    #[error("Scan3d settings: {0}")]
    BadScan3d(&'static str),
    #[error("multipart buffer: {0}")]
    Multipart(String),
    #[error("chunk data: {0}")]
    Chunk(String),
}

fn check_size(width: u64, height: u64) -> Result<(usize, usize), PayloadError> {
    let bad = || PayloadError::BadSize { width, height };
    let w = usize::try_from(width).map_err(|_| bad())?;
    let h = usize::try_from(height).map_err(|_| bad())?;
    if !(1..=MAX_PROFILE_POINTS).contains(&w)
        || !(1..=MAX_ROWS).contains(&h)
        || w.saturating_mul(h) > MAX_BUFFER_POINTS
    {
        return Err(bad());
    }
    Ok((w, h))
}

fn u16_at(data: &[u8], i: usize) -> f64 {
    f64::from(u16::from_le_bytes([data[2 * i], data[2 * i + 1]]))
}

fn f32_at(data: &[u8], i: usize) -> f64 {
    let b = &data[4 * i..4 * i + 4];
    f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Decode one buffer of `width × height` points in `format`. The payload must have exactly
/// the size the format and geometry call for: a short buffer is incomplete, a long one is
/// not what the device said it sends.
pub fn decode(
    format: PixelFormat,
    width: u64,
    height: u64,
    data: &[u8],
    params: &Scan3dParams,
) -> Result<DecodedBuffer, PayloadError> {
    params.check()?;
    let (w, h) = check_size(width, height)?;
    let n = w * h;
    let expected = n * format.bytes_per_point();
    if data.len() != expected {
        return Err(PayloadError::WrongLength {
            format: format.name(),
            width: w,
            height: h,
            expected,
            got: data.len(),
        });
    }
    let unit = params.unit_mm;
    let uniform_a = |i: usize| params.a.convert((i % w) as f64);
    let uniform_b = |i: usize| params.b.convert((i / w) as f64);
    let point = |a: Option<f64>, b: Option<f64>, c: Option<f64>| match (a, b, c) {
        (Some(a), Some(b), Some(c)) => Some([a * unit, b * unit, c * unit]),
        _ => None,
    };
    let points = (0..n)
        .map(|i| match format {
            PixelFormat::Coord3dC16 => point(
                uniform_a(i),
                uniform_b(i),
                params.c.convert(u16_at(data, i)),
            ),
            PixelFormat::Coord3dC32f => point(
                uniform_a(i),
                uniform_b(i),
                params.c.convert(f32_at(data, i)),
            ),
            PixelFormat::Coord3dAc16 => point(
                params.a.convert(u16_at(data, 2 * i)),
                uniform_b(i),
                params.c.convert(u16_at(data, 2 * i + 1)),
            ),
            PixelFormat::Coord3dAc16Planar => point(
                params.a.convert(u16_at(data, i)),
                uniform_b(i),
                params.c.convert(u16_at(data, n + i)),
            ),
            PixelFormat::Coord3dAbc32f => point(
                params.a.convert(f32_at(data, 3 * i)),
                params.b.convert(f32_at(data, 3 * i + 1)),
                params.c.convert(f32_at(data, 3 * i + 2)),
            ),
        })
        .collect();
    Ok(DecodedBuffer {
        width: w,
        rows: h,
        points,
    })
}

/// One part of a (GigE Vision 2.x multipart) buffer, as the transport reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartView<'a> {
    pub pixel_format: u32,
    pub width: u64,
    pub height: u64,
    pub data: &'a [u8],
}

/// The PFNC values of the single-coordinate 16-bit planes a multipart buffer may carry.
pub const COORD3D_A16: u32 = 0x0110_00B6;
pub const COORD3D_C16: u32 = PixelFormat::Coord3dC16.pfnc();

/// The 3D data of a buffer, as one payload [`decode`] takes.
#[derive(Debug, Clone, PartialEq)]
pub struct Selected {
    pub format: PixelFormat,
    pub width: u64,
    pub height: u64,
    pub data: Vec<u8>,
    /// Parts that carried no 3D coordinates (reflectance, scatter, confidence): ignored.
    pub ignored_parts: usize,
}

/// Reduce the parts of one buffer to the 3D payload: the one part in a supported 3D format,
/// or a `Coord3D_A16` and a `Coord3D_C16` part of the same size joined into the planar AC16
/// layout. Intensity-like parts are ignored; anything ambiguous is refused.
pub fn select_parts(parts: &[PartView<'_>]) -> Result<Selected, PayloadError> {
    let mut full = Vec::new();
    let (mut a16, mut c16) = (Vec::new(), Vec::new());
    let mut ignored = 0;
    for part in parts {
        match PixelFormat::from_pfnc(part.pixel_format) {
            Ok(_) if part.pixel_format == COORD3D_C16 => c16.push(part),
            Ok(f) => full.push((f, part)),
            Err(_) if part.pixel_format == COORD3D_A16 => a16.push(part),
            Err(_) => ignored += 1,
        }
    }
    let refuse = |what: String| Err(PayloadError::Multipart(what));
    match (full.as_slice(), a16.as_slice(), c16.as_slice()) {
        ([(format, part)], [], []) => Ok(Selected {
            format: *format,
            width: part.width,
            height: part.height,
            data: part.data.to_vec(),
            ignored_parts: ignored,
        }),
        ([], [], [c]) => Ok(Selected {
            format: PixelFormat::Coord3dC16,
            width: c.width,
            height: c.height,
            data: c.data.to_vec(),
            ignored_parts: ignored,
        }),
        ([], [a], [c]) => {
            if (a.width, a.height) != (c.width, c.height) || a.data.len() != c.data.len() {
                return refuse(format!(
                    "Coord3D_A16 part of {}x{} ({} bytes) and Coord3D_C16 part of {}x{} ({} bytes) do not match",
                    a.width, a.height, a.data.len(), c.width, c.height, c.data.len()
                ));
            }
            let mut data = Vec::with_capacity(a.data.len() * 2);
            data.extend_from_slice(a.data);
            data.extend_from_slice(c.data);
            Ok(Selected {
                format: PixelFormat::Coord3dAc16Planar,
                width: c.width,
                height: c.height,
                data,
                ignored_parts: ignored,
            })
        }
        ([], [], []) => refuse(format!(
            "none of its {} parts carries 3D coordinates in a supported format",
            parts.len()
        )),
        _ => refuse(format!(
            "{} full 3D parts, {} Coord3D_A16 and {} Coord3D_C16 planes: which one is the profile is ambiguous",
            full.len(),
            a16.len(),
            c16.len()
        )),
    }
}

/// The byte order of chunk trailers and chunk values (GigE Vision: big-endian).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endianness {
    Big,
    Little,
}

/// One chunk of a chunk-data payload: its id and where its data lies in the payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chunk {
    pub id: u32,
    pub start: usize,
    pub len: usize,
}

/// The most chunks one payload may hold (a bound on the walk).
pub const MAX_CHUNKS: usize = 256;

/// Split a GigE Vision chunk-data payload: every chunk's data is followed by an 8-byte
/// trailer `chunk id u32, data length u32`; the walk starts from the end of the payload
/// (`AravisProject/aravis:src/arvbuffer.c`, `arv_buffer_get_chunk_data`). Returned newest
/// trailer first, i.e. from the end. Lengths that run past the start are refused.
pub fn split_chunks(payload: &[u8], order: Endianness) -> Result<Vec<Chunk>, PayloadError> {
    let read = |b: &[u8]| {
        let b = [b[0], b[1], b[2], b[3]];
        match order {
            Endianness::Big => u32::from_be_bytes(b),
            Endianness::Little => u32::from_le_bytes(b),
        }
    };
    let mut chunks = Vec::new();
    let mut end = payload.len();
    while end > 0 {
        if end < 8 {
            return Err(PayloadError::Chunk(format!(
                "{end} bytes left before the last trailer: not a trailer (8 bytes)"
            )));
        }
        if chunks.len() == MAX_CHUNKS {
            return Err(PayloadError::Chunk(format!(
                "more than {MAX_CHUNKS} chunks"
            )));
        }
        let id = read(&payload[end - 8..end - 4]);
        let len = read(&payload[end - 4..end]) as usize;
        let data_end = end - 8;
        if len > data_end {
            return Err(PayloadError::Chunk(format!(
                "chunk 0x{id:08X} claims {len} bytes, only {data_end} precede its trailer"
            )));
        }
        chunks.push(Chunk {
            id,
            start: data_end - len,
            len,
        });
        end = data_end - len;
    }
    Ok(chunks)
}

/// Where a value sits in a chunk: the device's XML says it (`ChunkTimestamp`, AT's
/// `ChunkAcqInfo`); we are told it by configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkField {
    pub chunk_id: u32,
    /// Byte offset of the value inside the chunk's data.
    pub offset: usize,
    /// 4 or 8 bytes.
    pub bytes: usize,
    pub order: Endianness,
}

/// Read an unsigned value from the chunks of `payload`.
pub fn read_chunk_field(
    payload: &[u8],
    chunks: &[Chunk],
    field: &ChunkField,
) -> Result<u64, PayloadError> {
    let chunk = chunks
        .iter()
        .find(|c| c.id == field.chunk_id)
        .ok_or_else(|| PayloadError::Chunk(format!("no chunk 0x{:08X}", field.chunk_id)))?;
    if !matches!(field.bytes, 4 | 8) || field.offset.saturating_add(field.bytes) > chunk.len {
        return Err(PayloadError::Chunk(format!(
            "a {}-byte value at offset {} does not fit chunk 0x{:08X} of {} bytes",
            field.bytes, field.offset, field.chunk_id, chunk.len
        )));
    }
    let at = chunk.start + field.offset;
    let mut b = [0u8; 8];
    let src = &payload[at..at + field.bytes];
    Ok(match (field.order, field.bytes) {
        (Endianness::Big, 4) => u64::from(u32::from_be_bytes([src[0], src[1], src[2], src[3]])),
        (Endianness::Little, 4) => u64::from(u32::from_le_bytes([src[0], src[1], src[2], src[3]])),
        (Endianness::Big, _) => {
            b.copy_from_slice(src);
            u64::from_be_bytes(b)
        }
        (Endianness::Little, _) => {
            b.copy_from_slice(src);
            u64::from_le_bytes(b)
        }
    })
}

#[cfg(test)]
mod tests;

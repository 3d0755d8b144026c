//! What a GenICam 3D profiler puts in its buffers: sheet points `(y, z)` of `{P}` as raw
//! `Coord3D_*` values of the device's own axes and calibration. The inverse of the link's
//! decoding; pure, so a round trip can be property-tested without libaravis.

use crate::devices::sensor::genicam::payload::{Coordinate, PixelFormat, Scan3dParams};
use crate::devices::sensor::genicam::profile::{AxisMapping, AxisTerm, DeviceAxis};
use nalgebra::Vector2;

/// The raw value that marks "no data" in the 16-bit formats the peer sends.
pub const INVALID_RAW_16: u16 = 0;

/// The device coordinate of one sheet coordinate: `axis = sign · (sheet − offset)`.
fn device_value(term: &AxisTerm, sheet: f64) -> f64 {
    f64::from(term.sign) * (sheet - term.offset_mm)
}

/// The device's A, B, C (in its distance unit) of a sheet point.
fn device_point(p: &Vector2<f64>, axes: &AxisMapping, unit_mm: f64) -> [f64; 3] {
    let mut out = [0.0; 3];
    let index = |a: DeviceAxis| match a {
        DeviceAxis::A => 0,
        DeviceAxis::B => 1,
        DeviceAxis::C => 2,
    };
    out[index(axes.y.axis)] = device_value(&axes.y, p.x) / unit_mm;
    out[index(axes.z.axis)] = device_value(&axes.z, p.y) / unit_mm;
    out
}

fn raw16(value: f64, c: &Coordinate) -> Option<u16> {
    let raw = ((value - c.offset) / c.scale).round();
    (raw.is_finite() && raw >= 1.0 && raw <= f64::from(u16::MAX)).then_some(raw as u16)
}

fn raw32f(value: f64, c: &Coordinate) -> f32 {
    ((value - c.offset) / c.scale) as f32
}

/// The payload of `rows` profiles (all of equal length) in `format`. A point the format cannot
/// hold (out of the 16-bit range) is sent as invalid, like a device at the edge of its range.
pub fn encode_rows(
    format: PixelFormat,
    rows: &[Vec<Option<Vector2<f64>>>],
    params: &Scan3dParams,
    axes: &AxisMapping,
) -> Vec<u8> {
    let points: Vec<Option<[f64; 3]>> = rows
        .iter()
        .flatten()
        .map(|p| p.as_ref().map(|p| device_point(p, axes, params.unit_mm)))
        .collect();
    let n = points.len();
    let mut out = Vec::with_capacity(n * format.bytes_per_point());
    let c16 = |p: &Option<[f64; 3]>| {
        p.and_then(|p| raw16(p[2], &params.c))
            .unwrap_or(INVALID_RAW_16)
    };
    let ac16 = |p: &Option<[f64; 3]>| match p
        .and_then(|p| Some((raw16(p[0], &params.a)?, raw16(p[2], &params.c)?)))
    {
        Some(pair) => pair,
        None => (INVALID_RAW_16, INVALID_RAW_16),
    };
    let f32s = |p: &Option<[f64; 3]>| match p {
        Some(p) => [
            raw32f(p[0], &params.a),
            raw32f(p[1], &params.b),
            raw32f(p[2], &params.c),
        ],
        None => [f32::NAN; 3],
    };
    match format {
        PixelFormat::Coord3dC16 => {
            for p in &points {
                out.extend_from_slice(&c16(p).to_le_bytes());
            }
        }
        PixelFormat::Coord3dAc16 => {
            for p in &points {
                let (a, c) = ac16(p);
                out.extend_from_slice(&a.to_le_bytes());
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        PixelFormat::Coord3dAc16Planar => {
            let pairs: Vec<(u16, u16)> = points.iter().map(ac16).collect();
            for (a, _) in &pairs {
                out.extend_from_slice(&a.to_le_bytes());
            }
            for (_, c) in &pairs {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        PixelFormat::Coord3dC32f => {
            for p in &points {
                out.extend_from_slice(&f32s(p)[2].to_le_bytes());
            }
        }
        PixelFormat::Coord3dAbc32f => {
            for p in &points {
                for v in f32s(p) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
    }
    out
}

/// The calibration a device with these axes reports for `format`, given the lateral grid of
/// its columns (`y` of column 0 and the pitch, mm): uniform A for the C-only formats, a
/// 5 µm A and 10 µm C for the 16-bit ones, plain values for the float ones. `None` when the
/// C-only formats are asked of axes that do not put `y` on A.
pub fn calibration(
    format: PixelFormat,
    axes: &AxisMapping,
    y_first_mm: f64,
    pitch_mm: f64,
    unit_mm: f64,
) -> Option<Scan3dParams> {
    let sy = f64::from(axes.y.sign);
    let invalid16 = Some(f64::from(INVALID_RAW_16));
    let uniform_a = Coordinate {
        scale: sy * pitch_mm / unit_mm,
        offset: sy * (y_first_mm - axes.y.offset_mm) / unit_mm,
        invalid_raw: None,
    };
    let c16 = Coordinate {
        scale: 0.01 / unit_mm,
        offset: 0.0,
        invalid_raw: invalid16,
    };
    let plain = Coordinate::IDENTITY;
    let (a, c) = match format {
        PixelFormat::Coord3dC16 | PixelFormat::Coord3dC32f if axes.y.axis != DeviceAxis::A => {
            return None
        }
        PixelFormat::Coord3dC16 => (uniform_a, c16),
        PixelFormat::Coord3dC32f => (uniform_a, plain),
        PixelFormat::Coord3dAc16 | PixelFormat::Coord3dAc16Planar => (
            Coordinate {
                scale: 0.005 / unit_mm,
                offset: -160.0 / unit_mm,
                invalid_raw: None,
            },
            c16,
        ),
        PixelFormat::Coord3dAbc32f => (plain, plain),
    };
    Some(Scan3dParams {
        a,
        b: plain,
        c,
        unit_mm,
    })
}

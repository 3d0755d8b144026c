//! Byte fixtures of every supported layout, written out by hand from the PFNC layouts (not
//! produced by our own encoder), including the multipart and chunk layouts the aravis
//! emulator cannot send.

use super::*;

fn params(a: (f64, f64), c: (f64, f64), invalid_c: Option<f64>) -> Scan3dParams {
    Scan3dParams {
        a: Coordinate {
            scale: a.0,
            offset: a.1,
            invalid_raw: None,
        },
        b: Coordinate::IDENTITY,
        c: Coordinate {
            scale: c.0,
            offset: c.1,
            invalid_raw: invalid_c,
        },
        unit_mm: 1.0,
    }
}

#[test]
fn c16_one_profile_uniform_a_scaled_c_and_invalid_zero() {
    // 3 points: raw C 0x2710 (10000), 0x0000 (invalid), 0x4E20 (20000), little-endian.
    let data = [0x10, 0x27, 0x00, 0x00, 0x20, 0x4E];
    let p = params((0.5, -1.0), (0.01, 100.0), Some(0.0));
    let d = decode(PixelFormat::Coord3dC16, 3, 1, &data, &p).unwrap();
    assert_eq!((d.width, d.rows), (3, 1));
    assert_eq!(d.points[0], Some([-1.0, 0.0, 200.0]));
    assert_eq!(d.points[1], None);
    assert_eq!(d.points[2], Some([0.0, 0.0, 300.0]));
}

#[test]
fn c16_two_profiles_rows_carry_b_and_the_last_row_is_addressable() {
    let data = [1, 0, 2, 0, 3, 0, 4, 0];
    let mut p = params((1.0, 0.0), (1.0, 0.0), None);
    p.b = Coordinate {
        scale: 0.2,
        offset: 5.0,
        invalid_raw: None,
    };
    let d = decode(PixelFormat::Coord3dC16, 2, 2, &data, &p).unwrap();
    assert_eq!(d.row(1), &[Some([0.0, 5.2, 3.0]), Some([1.0, 5.2, 4.0])]);
    assert!(d.row(7).is_empty());
}

#[test]
fn ac16_interleaved_and_planar_give_the_same_points() {
    // Points (A, C) raw: (100, 2000), (0xFFFF invalid A, 3000).
    let interleaved = [0x64, 0x00, 0xD0, 0x07, 0xFF, 0xFF, 0xB8, 0x0B];
    let planar = [0x64, 0x00, 0xFF, 0xFF, 0xD0, 0x07, 0xB8, 0x0B];
    let mut p = params((0.1, -5.0), (0.1, 0.0), None);
    p.a.invalid_raw = Some(65535.0);
    let a = decode(PixelFormat::Coord3dAc16, 2, 1, &interleaved, &p).unwrap();
    let b = decode(PixelFormat::Coord3dAc16Planar, 2, 1, &planar, &p).unwrap();
    assert_eq!(a, b);
    let first = a.points[0].unwrap();
    assert!((first[0] - 5.0).abs() < 1e-12 && (first[2] - 200.0).abs() < 1e-12);
    assert_eq!(a.points[1], None);
}

#[test]
fn c32f_and_abc32f_nan_is_invalid_and_inch_becomes_mm() {
    // C32f: 1.5 (0x3FC00000), NaN (0x7FC00000).
    let c32 = [0x00, 0x00, 0xC0, 0x3F, 0x00, 0x00, 0xC0, 0x7F];
    let mut p = params((1.0, 0.0), (1.0, 0.0), None);
    p.unit_mm = 25.4;
    let d = decode(PixelFormat::Coord3dC32f, 2, 1, &c32, &p).unwrap();
    assert_eq!(d.points[0], Some([0.0, 0.0, 38.099999999999994]));
    assert_eq!(d.points[1], None);
    // ABC32f: (2.0, -1.0, 250.0) = 0x40000000, 0xBF800000, 0x437A0000.
    let abc = [
        0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x80, 0xBF, 0x00, 0x00, 0x7A, 0x43,
    ];
    let p = params((1.0, 0.0), (1.0, 0.0), None);
    let d = decode(PixelFormat::Coord3dAbc32f, 1, 1, &abc, &p).unwrap();
    assert_eq!(d.points[0], Some([2.0, -1.0, 250.0]));
}

#[test]
fn wrong_sizes_formats_and_settings_are_named() {
    let p = params((1.0, 0.0), (1.0, 0.0), None);
    let e = decode(PixelFormat::Coord3dC16, 3, 1, &[0; 5], &p).unwrap_err();
    assert!(e.to_string().contains("6 bytes expected"), "{e}");
    assert!(matches!(
        decode(PixelFormat::Coord3dC16, 0, 1, &[], &p),
        Err(PayloadError::BadSize { .. })
    ));
    assert!(matches!(
        decode(PixelFormat::Coord3dC16, u64::MAX, u64::MAX, &[], &p),
        Err(PayloadError::BadSize { .. })
    ));
    let mut zero = p;
    zero.c.scale = 0.0;
    assert!(matches!(
        decode(PixelFormat::Coord3dC16, 1, 1, &[0, 0], &zero),
        Err(PayloadError::BadScan3d(_))
    ));
    let e = PixelFormat::from_pfnc(0x0108_0001).unwrap_err();
    assert!(e.to_string().contains("Mono8"), "{e}");
    let e = PixelFormat::from_pfnc(0xDEAD_BEEF).unwrap_err();
    assert!(e.to_string().contains("0xDEADBEEF"), "{e}");
    for f in PixelFormat::ALL {
        assert_eq!(PixelFormat::from_pfnc(f.pfnc()).unwrap(), f);
        assert_eq!(PixelFormat::from_name(f.name()), Some(f));
        // PFNC: bits per pixel in bits 16..24.
        assert_eq!(((f.pfnc() >> 16) & 0xFF) as usize, 8 * f.bytes_per_point());
    }
}

#[test]
fn multipart_range_with_reflectance_and_separate_a_c_planes() {
    let range = [0x10, 0x27, 0x20, 0x4E];
    let reflectance = [7u8, 9];
    let parts = [
        PartView {
            pixel_format: 0x0108_0001, // Mono8 reflectance (SICK Ruler3000 component)
            width: 2,
            height: 1,
            data: &reflectance,
        },
        PartView {
            pixel_format: COORD3D_C16,
            width: 2,
            height: 1,
            data: &range,
        },
    ];
    let s = select_parts(&parts).unwrap();
    assert_eq!(s.format, PixelFormat::Coord3dC16);
    assert_eq!((s.width, s.height, s.ignored_parts), (2, 1, 1));
    assert_eq!(s.data, range);

    let a_plane = [0x64, 0x00, 0xC8, 0x00];
    let parts = [
        PartView {
            pixel_format: COORD3D_A16,
            width: 2,
            height: 1,
            data: &a_plane,
        },
        PartView {
            pixel_format: COORD3D_C16,
            width: 2,
            height: 1,
            data: &range,
        },
    ];
    let s = select_parts(&parts).unwrap();
    assert_eq!(s.format, PixelFormat::Coord3dAc16Planar);
    assert_eq!(s.data, [0x64, 0x00, 0xC8, 0x00, 0x10, 0x27, 0x20, 0x4E]);
    let p = params((1.0, 0.0), (1.0, 0.0), None);
    let d = decode(s.format, s.width, s.height, &s.data, &p).unwrap();
    assert_eq!(d.points[1], Some([200.0, 0.0, 20000.0]));

    let mismatched = [
        parts[0],
        PartView {
            width: 1,
            ..parts[1]
        },
    ];
    assert!(select_parts(&mismatched).is_err());
    let two_ranges = [parts[1], parts[1]];
    assert!(select_parts(&two_ranges)
        .unwrap_err()
        .to_string()
        .contains("ambiguous"));
    assert!(select_parts(&[]).is_err());
}

/// An AT-style payload with chunks (C2 manual p.40): the image chunk, then `ChunkAcqInfo`
/// (32 bytes: 64-bit timestamp, 32-bit frame counter, 32-bit trigger coordinate, ...), each
/// followed by its big-endian trailer (id, length).
fn at_chunk_payload() -> Vec<u8> {
    let mut p = vec![0x10, 0x27, 0x20, 0x4E]; // image: two C16 points
    p.extend_from_slice(&[0, 0, 0, 1, 0, 0, 0, 4]); // trailer: image chunk id 1, 4 bytes
    let mut acq = Vec::new();
    acq.extend_from_slice(&0x0000_0123_4567_89ABu64.to_be_bytes());
    acq.extend_from_slice(&4242u32.to_be_bytes());
    acq.extend_from_slice(&[0; 20]);
    p.extend_from_slice(&acq);
    p.extend_from_slice(&[0x66, 0x66, 0x00, 0x01, 0, 0, 0, 32]); // id 0x66660001, 32 bytes
    p
}

#[test]
fn chunks_split_from_the_end_and_fields_read() {
    let payload = at_chunk_payload();
    let chunks = split_chunks(&payload, Endianness::Big).unwrap();
    assert_eq!(
        chunks,
        [
            Chunk {
                id: 0x6666_0001,
                start: 12,
                len: 32
            },
            Chunk {
                id: 1,
                start: 0,
                len: 4
            }
        ]
    );
    let field = |offset, bytes| ChunkField {
        chunk_id: 0x6666_0001,
        offset,
        bytes,
        order: Endianness::Big,
    };
    assert_eq!(
        read_chunk_field(&payload, &chunks, &field(0, 8)).unwrap(),
        0x0000_0123_4567_89AB
    );
    assert_eq!(
        read_chunk_field(&payload, &chunks, &field(8, 4)).unwrap(),
        4242
    );
    assert!(read_chunk_field(&payload, &chunks, &field(30, 4)).is_err());
    assert!(read_chunk_field(
        &payload,
        &chunks,
        &ChunkField {
            chunk_id: 9,
            ..field(0, 4)
        }
    )
    .is_err());
    let image = &chunks[1];
    let d = decode(
        PixelFormat::Coord3dC16,
        2,
        1,
        &payload[image.start..image.start + image.len],
        &params((1.0, 0.0), (1.0, 0.0), None),
    )
    .unwrap();
    assert_eq!(d.points[1].unwrap()[2], 20000.0);
}

#[test]
fn bad_chunk_trailers_are_refused() {
    let mut payload = at_chunk_payload();
    let n = payload.len();
    payload[n - 1] = 200; // the last chunk claims 200 bytes
    assert!(split_chunks(&payload, Endianness::Big)
        .unwrap_err()
        .to_string()
        .contains("claims 200 bytes"));
    assert!(split_chunks(&[1, 2, 3], Endianness::Big).is_err());
    assert_eq!(split_chunks(&[], Endianness::Little).unwrap(), []);
    // Little-endian trailers (a device whose XML says so) walk the same way.
    let le = [9, 9, 1, 0, 0, 0, 2, 0, 0, 0];
    assert_eq!(
        split_chunks(&le, Endianness::Little).unwrap(),
        [Chunk {
            id: 1,
            start: 0,
            len: 2
        }]
    );
    // Zero-length chunks cannot make the walk loop: each costs 8 bytes.
    let zeros = vec![0u8; 8 * (MAX_CHUNKS + 1)];
    assert!(split_chunks(&zeros, Endianness::Big).is_err());
}

//! The Gocator Protocol decoders (`src/devices/sensor/gocator/`): the fuzz targets' checks on
//! arbitrary and mutated input, round trips, the bounds, and the byte layouts of LMI's own
//! GoSdk writers.
//!
//! GoSdk's C sources cannot be built in CI (no registry CI reaches carries them; see
//! `protocol/gocator.md`, "Checked against LMI's GoSdk"), so [`sdk`] rebuilds, field by field,
//! what GoSdk 4.2.5.17's serializers put on the wire (MIT; beta-robots/gocator_3100 @a1992f4,
//! `go_sdk/GoSdk/...`, lines cited at each writer) and checks the decoders read back every
//! field. GoSdk's readers are the inverse of these writers (`..._ReadV1`, `_ReadV5`, `_ReadV6`,
//! `_ReadV0`, same files), which is what the sensor firmware's messages must satisfy.

pub mod checks;

use bytes::BytesMut;
use proptest::prelude::*;
use scpcal::devices::sensor::gocator::control::{
    decode_frame, encode_reply, status, Command, ControlFault, ProtocolVersion, Reply, States,
    SystemInfo, MAX_CONTROL_FRAME_LEN,
};
use scpcal::devices::sensor::gocator::data::{
    ProfileKind, ProfileMsg, Stamp, StampMsg, INVALID_16,
};
use scpcal::devices::sensor::gocator::gdp::{kind, MAX_DECODED_MESSAGE_LEN};
use scpcal::devices::sensor::gocator::health::{HealthMsg, Indicator};
use scpcal::devices::sensor::gocator::stream::{
    decode_body, DataFault, DataMessage, GdpDecoder, GroupAssembler,
};
use std::path::Path;
use tokio_util::codec::Decoder;

use super::gocator_sdk as sdk;

fn near(got: Option<(f64, f64)>, want: (f64, f64)) {
    let (x, z) = got.unwrap_or_else(|| panic!("no point where {want:?} was expected"));
    assert!(
        (x - want.0).abs() < 1e-9 && (z - want.1).abs() < 1e-9,
        "{x} {z} vs {want:?}"
    );
}

fn decode_all(bytes: &[u8], chunk: usize) -> Result<Vec<DataMessage>, DataFault> {
    let mut decoder = GdpDecoder::new("data");
    let mut buf = BytesMut::new();
    let mut out = Vec::new();
    for c in bytes.chunks(chunk.max(1)) {
        buf.extend_from_slice(c);
        while let Some(framed) = decoder.decode(&mut buf)? {
            out.push(framed.message);
        }
    }
    Ok(out)
}

#[test]
fn the_decoders_read_what_gosdk_writes() {
    // A group as GoSdk serializes a GoDataSet: stamp, then a point cloud with the last flag.
    let mut group = sdk::item(1, false, &sdk::stamp(0, 41, 123_456_789, -5, 90210));
    let cloud = [-1000i16, 2000, INVALID_16, INVALID_16, 1500, -300];
    group.extend(sdk::item(
        5,
        true,
        &sdk::profile(false, [5000, 6000], [-75_000, 0], &cloud),
    ));
    let messages = decode_all(&group, 7).unwrap();
    let DataMessage::Stamp(s) = &messages[0] else {
        panic!("{messages:?}")
    };
    assert_eq!(
        s.first,
        Stamp {
            frame_index: 41,
            timestamp_us: 123_456_789,
            encoder: -5,
            encoder_at_z: -7,
            status: 0x11,
            serial: 90210,
        }
    );
    let DataMessage::Profile(p) = &messages[1] else {
        panic!("{messages:?}")
    };
    assert_eq!(
        (p.kind, p.width, p.camera_index, p.exposure_ns),
        (ProfileKind::PointCloud, 3, 1, 4000)
    );
    let mm = p.points_mm();
    // X = -75 mm + (-1000 × 5 µm) = -80 mm; Z = 0 + 2000 × 6 µm = 12 mm.
    near(mm[0], (-80.0, 12.0));
    assert_eq!(mm[1], None);
    near(mm[2], (-67.5, -1.8));

    // The uniform profile: x from the index.
    let uniform = sdk::item(
        6,
        true,
        &sdk::profile(
            true,
            [100_000, 1000],
            [-1000, 200_000],
            &[10, INVALID_16, -10],
        ),
    );
    let DataMessage::Profile(u) = &decode_all(&uniform, 1).unwrap()[0] else {
        panic!()
    };
    let mm = u.points_mm();
    near(mm[0], (-1.0, 200.01));
    assert_eq!(mm[1], None);
    near(mm[2], (-0.8, 199.99));

    // Health: the internal temperature in centidegrees.
    let health = sdk::item(
        0,
        true,
        &sdk::health(&[(2002, 0, 4525), (2017, 0, 3600), (2404, 0, -150)]),
    );
    let DataMessage::Health(h) = &decode_all(&health, 3).unwrap()[0] else {
        panic!()
    };
    let t = h.temperatures();
    assert_eq!(t.len(), 2);
    assert_eq!((t[0].name, t[0].celsius), ("internal", 45.25));
    assert_eq!((t[1].name, t[1].celsius), ("projector", -1.5));
}

#[test]
fn the_encoders_write_what_gosdk_writes() {
    // scpcal's mock encodes with the same layout (attribute size 32 here; 40 is firmware 6's).
    let p = ProfileMsg {
        kind: ProfileKind::PointCloud,
        attr_size: 32,
        count: 1,
        width: 3,
        x_scale_nm: 5000,
        z_scale_nm: 6000,
        x_offset_um: -75_000,
        z_offset_um: 0,
        source: 0,
        exposure_ns: 4000,
        camera_index: 1,
        raw: vec![[-1000, 2000], [INVALID_16, INVALID_16], [1500, -300]],
    };
    let cloud = [-1000i16, 2000, INVALID_16, INVALID_16, 1500, -300];
    assert_eq!(
        p.encode(true),
        sdk::item(
            5,
            true,
            &sdk::profile(false, [5000, 6000], [-75_000, 0], &cloud)
        )
    );
    let s = StampMsg {
        source: 0,
        count: 1,
        first: Stamp {
            frame_index: 41,
            timestamp_us: 123_456_789,
            encoder: -5,
            encoder_at_z: -7,
            status: 0x11,
            serial: 90210,
        },
    };
    assert_eq!(
        s.encode(false),
        sdk::item(1, false, &sdk::stamp(0, 41, 123_456_789, -5, 90210))
    );
    let h = HealthMsg {
        source: 0,
        indicators: vec![Indicator {
            id: 2002,
            instance: 0,
            value: 4525,
        }],
    };
    assert_eq!(
        h.encode(true),
        sdk::item(0, true, &sdk::health(&[(2002, 0, 4525)]))
    );
}

#[test]
fn control_replies_follow_gosdk_and_the_manual() {
    // GoControl_GetProtocolVersion (GoControl.c l. 349-372): Read8u major, Read8u minor;
    // GoSdk 4.2 calls a sensor compatible when the major equals 101 (GoSdkDef.x.h l. 14).
    let bytes = encode_reply(0x4511, status::OK, &[101, 4]);
    let mut buf = BytesMut::from(&bytes[..]);
    let reply = Reply::from_frame(
        decode_frame(&mut buf, MAX_CONTROL_FRAME_LEN)
            .unwrap()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(
        ProtocolVersion::parse(reply.answer(Command::ProtocolVersion).unwrap()),
        Ok(ProtocolVersion {
            major: 101,
            minor: 4
        })
    );
    // GoControl_GetStates (l. 959-988): u32 count, then sensorState, loginType,
    // alignmentReference, alignmentState, ... as 32-bit values.
    let mut states = 11u32.to_le_bytes().to_vec();
    for v in [1i32, 0, 0, 1, 0, 0, 99, 0, 0, 0, 0] {
        states.extend_from_slice(&v.to_le_bytes());
    }
    let s = States::parse(&states).unwrap();
    assert_eq!((s.sensor_state, s.alignment_state), (1, 1));
    // GoSensorInfo_Read (GoSensorInfo.c l. 44-87): id, address[4], modelName[32],
    // firmware[4], state, role, buddyId; then GoControl_GetSensorInfo's remoteCount (l. 908).
    let mut info = 12345u32.to_le_bytes().to_vec();
    info.extend_from_slice(&[192, 168, 1, 10]);
    let mut model = [0u8; 32];
    model[..4].copy_from_slice(b"2340");
    info.extend_from_slice(&model);
    info.extend_from_slice(&[4, 8, 2, 29]);
    for v in [0i32, 0, 0, 0] {
        info.extend_from_slice(&v.to_le_bytes());
    }
    let i = SystemInfo::parse(&info).unwrap();
    assert_eq!(
        (
            i.local.device_id,
            i.local.model.as_str(),
            i.local.firmware_text()
        ),
        (12345, "2340", "4.8.2.29".into())
    );
}

#[test]
fn size_fields_beyond_the_largest_message_are_faults_that_say_reconnect() {
    // A profile claiming 2 MiB.
    let mut huge = ((MAX_DECODED_MESSAGE_LEN + 1) as u32)
        .to_le_bytes()
        .to_vec();
    huge.extend_from_slice(&(0x8000u16 | 5).to_le_bytes());
    let fault = decode_all(&huge, 64).unwrap_err();
    assert!(
        matches!(fault, DataFault::TooLong { kind: 5, .. }),
        "{fault}"
    );
    assert!(fault.to_string().contains("close and reconnect"), "{fault}");
    // Below the header.
    let fault = decode_all(&[3, 0, 0, 0, 1, 0], 64).unwrap_err();
    assert!(fault.to_string().contains("close and reconnect"), "{fault}");
    // Any type beyond 64 MiB.
    let mut beyond = u32::MAX.to_le_bytes().to_vec();
    beyond.extend_from_slice(&8u16.to_le_bytes());
    assert!(matches!(
        decode_all(&beyond, 64),
        Err(DataFault::TooLong { kind: 8, .. })
    ));
    // Control: a 4 GiB reply.
    let mut buf = BytesMut::from(&[0xF0, 0xFF, 0xFF, 0xFF, 0x11, 0x45][..]);
    let fault = decode_frame(&mut buf, MAX_CONTROL_FRAME_LEN).unwrap_err();
    assert!(matches!(fault, ControlFault::TooLong { .. }));
    assert!(fault.to_string().contains("close and reconnect"));
}

#[test]
fn unknown_types_are_skipped_by_their_size_without_buffering_them() {
    // A 3 MB "surface" message, delivered in 4 KiB reads, then a stamp: the decoder never
    // holds more than one read.
    let size = 3_000_000usize;
    let mut stream = (size as u32).to_le_bytes().to_vec();
    stream.extend_from_slice(&kind::SURFACE.to_le_bytes());
    stream.resize(size, 0xAB);
    stream.extend(sdk::item(1, true, &sdk::stamp(0, 1, 2, 3, 4)));
    let mut decoder = GdpDecoder::new("data");
    let mut buf = BytesMut::new();
    let mut seen = Vec::new();
    for c in stream.chunks(4096) {
        buf.extend_from_slice(c);
        while let Some(f) = decoder.decode(&mut buf).unwrap() {
            seen.push(f);
        }
        assert!(buf.len() <= 4096 + 64);
    }
    assert_eq!(seen.len(), 2);
    assert_eq!(
        seen[0].message,
        DataMessage::Other {
            kind: kind::SURFACE
        }
    );
    assert!(matches!(seen[1].message, DataMessage::Stamp(_)) && seen[1].last);
    assert_eq!(decoder.stats().skipped_bytes, (size - 6) as u64);
}

#[test]
fn newer_attributes_are_skipped_by_the_attribute_size() {
    // Firmware 6.x sends 40 attribute bytes (streamStep, streamStepId; 2100 manual p. 617),
    // a future one may send more: the points start after attributeSize bytes.
    for attr_size in [32u16, 40, 64, 1000] {
        let p = ProfileMsg {
            kind: ProfileKind::Uniform,
            attr_size,
            count: 1,
            width: 2,
            x_scale_nm: 1000,
            z_scale_nm: 1000,
            x_offset_um: 0,
            z_offset_um: 0,
            source: 0,
            exposure_ns: 1,
            camera_index: 0,
            raw: vec![[0, 7], [1, -7]],
        };
        let bytes = p.encode(true);
        let DataMessage::Profile(q) = decode_body(6, &bytes[6..]) else {
            panic!("attr {attr_size}")
        };
        assert_eq!((q.attr_size, q.raw.clone()), (attr_size, p.raw.clone()));
    }
    // Below 32 is refused, by name.
    let mut short = sdk::profile(true, [1, 1], [0, 0], &[1]);
    short[0] = 30;
    let DataMessage::Bad { error, .. } = decode_body(6, &short) else {
        panic!()
    };
    assert!(error.to_string().contains("attribute size 30"), "{error}");
}

#[test]
fn groups_end_at_the_last_flag() {
    let mut stream = sdk::item(1, false, &sdk::stamp(0, 9, 100, 0, 1));
    stream.extend(sdk::item(kind::PROFILE_INTENSITY, false, &[0; 40]));
    stream.extend(sdk::item(
        6,
        true,
        &sdk::profile(true, [1000, 1000], [0, 0], &[1, 2, 3]),
    ));
    stream.extend(sdk::item(1, true, &sdk::stamp(0, 10, 200, 0, 1)));
    let mut decoder = GdpDecoder::new("data");
    let mut groups = GroupAssembler::new();
    let mut buf = BytesMut::from(&stream[..]);
    let mut done = Vec::new();
    while let Some(f) = decoder.decode(&mut buf).unwrap() {
        if let Some(g) = groups.push("data", f).unwrap() {
            done.push(g);
        }
    }
    assert_eq!(done.len(), 2);
    assert_eq!(done[0].stamp.unwrap().frame_index, 9);
    assert_eq!(done[0].profile.as_ref().unwrap().width, 3);
    assert_eq!(done[0].other_kinds, vec![kind::PROFILE_INTENSITY]);
    assert!(done[1].profile.is_none());
}

// ---------------------------------------------------------------------------------------------
// Proptests and the seed corpora.

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn profile_strategy() -> impl Strategy<Value = ProfileMsg> {
    (
        any::<bool>(),
        32u16..=80,
        1u32..=100_000,
        1u32..=100_000,
        any::<i32>(),
        any::<i32>(),
        proptest::collection::vec(any::<[i16; 2]>(), 0..300),
    )
        .prop_map(|(uniform, attr_size, xs, zs, xo, zo, mut raw)| {
            let kind = if uniform {
                for (i, p) in raw.iter_mut().enumerate() {
                    p[0] = i as i16;
                }
                ProfileKind::Uniform
            } else {
                ProfileKind::PointCloud
            };
            ProfileMsg {
                kind,
                attr_size,
                count: 1,
                width: raw.len() as u32,
                x_scale_nm: xs,
                z_scale_nm: zs,
                x_offset_um: xo,
                z_offset_um: zo,
                source: 0,
                exposure_ns: 0,
                camera_index: 0,
                raw,
            }
        })
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn profiles_round_trip_in_any_chunking(p in profile_strategy(), frame in any::<u64>(), chunk in 1usize..300) {
        let stamp = StampMsg { source: 0, count: 1, first: Stamp { frame_index: frame, ..Stamp::default() } };
        let mut bytes = stamp.encode(false);
        bytes.extend(p.encode(true));
        let messages = decode_all(&bytes, chunk).unwrap();
        prop_assert_eq!(messages.len(), 2);
        prop_assert_eq!(&messages[0], &DataMessage::Stamp(stamp));
        let DataMessage::Profile(q) = &messages[1] else { panic!("{:?}", messages[1]) };
        prop_assert_eq!(&q.raw, &p.raw);
        prop_assert_eq!((q.x_scale_nm, q.z_scale_nm, q.x_offset_um, q.z_offset_um), (p.x_scale_nm, p.z_scale_nm, p.x_offset_um, p.z_offset_um));
        prop_assert_eq!(q.points_mm().iter().filter(|p| p.is_some()).count(),
            p.raw.iter().filter(|[x, z]| *z != INVALID_16 && (p.kind == ProfileKind::Uniform || *x != INVALID_16)).count());
    }

    #[test]
    fn data_channel_arbitrary_bytes(data in proptest::collection::vec(any::<u8>(), 0..2048)) {
        checks::gocator_data(&data);
    }

    #[test]
    fn control_channel_arbitrary_bytes(data in proptest::collection::vec(any::<u8>(), 0..1024)) {
        checks::gocator_control(&data);
    }

    #[test]
    fn mutated_seeds(pick in any::<usize>(), flips in proptest::collection::vec((any::<usize>(), 1u8..=255), 1..6), cut in any::<usize>()) {
        let seeds = seed_files("gocator_data");
        let mut data = seeds[pick % seeds.len()].clone();
        for (at, x) in flips {
            let n = data.len().max(1);
            if let Some(b) = data.get_mut(at % n) { *b ^= x; }
        }
        let keep = data.len() - cut % (data.len() + 1) / 2;
        data.truncate(keep);
        checks::gocator_data(&data);
        checks::gocator_control(&data);
    }
}

fn seed_files(target: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/seeds")
        .join(target);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

#[test]
fn the_fuzz_seeds_pass_the_checks() {
    for (target, check) in [
        ("gocator_data", checks::gocator_data as fn(&[u8])),
        ("gocator_control", checks::gocator_control),
    ] {
        let seeds = seed_files(target);
        assert!(!seeds.is_empty(), "fuzz/seeds/{target} is empty");
        for s in seeds {
            check(&s);
        }
    }
}

/// Writes the seed corpora (run by hand: `SCPCAL_WRITE_GOCATOR_SEEDS=1 cargo test --test it
/// gocator_decoders::write_seeds`); the files are committed.
#[test]
fn write_seeds() {
    if std::env::var_os("SCPCAL_WRITE_GOCATOR_SEEDS").is_none() {
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds");
    let mut group = sdk::item(1, false, &sdk::stamp(0, 41, 123_456_789, -5, 90210));
    group.extend(sdk::item(
        5,
        true,
        &sdk::profile(
            false,
            [5000, 6000],
            [-75_000, 0],
            &[-1000, 2000, INVALID_16, INVALID_16, 1500, -300],
        ),
    ));
    let uniform = sdk::item(
        6,
        true,
        &sdk::profile(
            true,
            [75_000, 6000],
            [-75_000, 0],
            &[100, INVALID_16, -100, 7],
        ),
    );
    let health = sdk::item(
        0,
        true,
        &sdk::health(&[(2002, 0, 4525), (2404, 0, 3900), (2017, 0, 77)]),
    );
    let skipped = sdk::item(kind::VIDEO, true, &[1, 2, 3, 4, 5, 6, 7, 8]);
    let data: [(&str, Vec<u8>); 4] = [
        ("stamp-point-cloud", [vec![255u8], group].concat()),
        ("uniform", [vec![3u8], uniform].concat()),
        ("health", [vec![0u8], health].concat()),
        ("skipped-video", [vec![16u8], skipped].concat()),
    ];
    let control: [(&str, Vec<u8>); 3] = [
        (
            "version",
            [vec![255u8], encode_reply(0x4511, 1, &[101, 4])].concat(),
        ),
        (
            "states",
            [
                vec![2u8],
                encode_reply(
                    0x4525,
                    1,
                    &States {
                        sensor_state: 1,
                        login: 0,
                        alignment_reference: 0,
                        alignment_state: 0,
                    }
                    .encode(5),
                ),
            ]
            .concat(),
        ),
        (
            "timestamp-refused",
            [
                vec![0u8],
                encode_reply(0x100A, 1, &77u64.to_le_bytes()),
                encode_reply(0x4510, -1000, &[]),
            ]
            .concat(),
        ),
    ];
    for (target, files) in [
        ("gocator_data", &data[..]),
        ("gocator_control", &control[..]),
    ] {
        std::fs::create_dir_all(root.join(target)).unwrap();
        for (name, bytes) in files {
            std::fs::write(root.join(target).join(name), bytes).unwrap();
        }
    }
}

//! The laser sensor link end to end: the protocol document's examples, the codec under split,
//! corrupt and arbitrary input, the client against the mock over TCP with every scripted fault,
//! and the profile-to-five-points extraction on simulated profiles.

use bytes::{BufMut, BytesMut};
use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use scpcal::core::jig::{Crossing, FivePoints, Jig, StringId};
use scpcal::core::pose::{Iso3, Pose6};
use scpcal::core::profile::{
    extract_five_points, label_reported_points, render_profile, render_strings, ExtractionError,
    ExtractionSettings, LineEnd, Profile, ProfileStyle,
};
use scpcal::devices::backoff::Backoff;
use scpcal::devices::sensor::codec::{
    crc32, CodecStats, Message, ReplyKind, SensorCodec, WireFivePoints, WirePoint, WireProfile,
    HEADER_LEN, MAGIC, MAX_FRAME_LEN,
};
use scpcal::devices::sensor::{
    LineSensor, Measurement, ReconnectBackoff, SensorError, SensorLinkConfig, SensorMode,
    TcpLineSensor,
};
use scpcal::mock::sensor::{CrossingSource, MockSensor, MockSensorConfig};
use std::sync::Arc;
use tokio_util::codec::{Decoder, Encoder};

fn jig() -> Jig {
    Jig::ideal(60.0, 80.0).unwrap()
}

/// The pose of the jig tests: the sheet across the middle of the jig, tilted.
fn t_sensor_jig() -> Iso3 {
    Pose6 {
        x: -40.0,
        y: 0.0,
        z: 200.0,
        rx: 3.0,
        ry: 12.0,
        rz: -8.0,
    }
    .to_isometry()
}

fn true_crossings() -> [Crossing; 5] {
    jig().crossings(&t_sensor_jig()).unwrap()
}

fn encode(messages: &[Message]) -> BytesMut {
    let mut codec = SensorCodec::new();
    let mut bytes = BytesMut::new();
    for m in messages {
        codec.encode(m, &mut bytes).unwrap();
    }
    bytes
}

/// Everything the decoder gets out of `bytes` delivered in pieces of the given sizes, ending
/// with the end of the stream.
fn decode_in_pieces(bytes: &[u8], piece: impl Fn(usize) -> usize) -> (Vec<Message>, CodecStats) {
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

mod protocol {
    use super::*;

    /// The `hex example=<name>` blocks of protocol/sensor.md.
    fn examples() -> Vec<(String, Vec<u8>)> {
        let doc =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/sensor.md"))
                .unwrap();
        let mut out = Vec::new();
        let mut current: Option<(String, Vec<u8>)> = None;
        for line in doc.lines() {
            if let Some(name) = line.strip_prefix("```hex example=") {
                current = Some((name.trim().to_string(), Vec::new()));
            } else if line.starts_with("```") {
                out.extend(current.take());
            } else if let Some((_, bytes)) = current.as_mut() {
                for h in line.split_whitespace() {
                    bytes.push(u8::from_str_radix(h, 16).unwrap());
                }
            }
        }
        out
    }

    fn mm(y: f64, z: f64) -> Option<Vector2<f64>> {
        Some(Vector2::new(y, z))
    }

    #[test]
    fn protocol_examples_decode() {
        let expected = [
            (
                "trigger-profile",
                Message::Trigger {
                    trigger_id: 7,
                    reply: ReplyKind::Profile,
                },
            ),
            (
                "profile",
                Message::Profile(WireProfile {
                    trigger_id: 7,
                    frame_counter: 42,
                    timestamp_us: 123_456_789,
                    unit_nm: 1000,
                    points: vec![
                        Some([-1250, 250_000]),
                        None,
                        Some([75, 249_820]),
                        Some([150, 249_805]),
                    ],
                }),
            ),
            (
                "trigger-five-points",
                Message::Trigger {
                    trigger_id: 8,
                    reply: ReplyKind::FivePoints,
                },
            ),
            (
                "five-points",
                Message::FivePoints(WireFivePoints {
                    trigger_id: 8,
                    frame_counter: 43,
                    timestamp_us: 123_556_789,
                    unit_nm: 1000,
                    points: [
                        Some([-31_480, 233_120]),
                        Some([-15_020, 216_700]),
                        Some([1_210, 200_340]),
                        Some([15_890, 216_950]),
                        Some([30_440, 233_410]),
                    ],
                }),
            ),
            ("ping", Message::Ping { nonce: 9 }),
            (
                "pong",
                Message::Pong {
                    nonce: 9,
                    timestamp_us: 123_600_000,
                },
            ),
        ];
        let examples = examples();
        let names: Vec<&str> = examples.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, expected.iter().map(|(n, _)| *n).collect::<Vec<_>>());
        for ((name, bytes), (_, message)) in examples.iter().zip(&expected) {
            let mut codec = SensorCodec::new();
            let mut buf = BytesMut::from(bytes.as_slice());
            let decoded = codec.decode(&mut buf).unwrap();
            assert_eq!(decoded.as_ref(), Some(message), "example {name}");
            assert!(buf.is_empty(), "example {name}: bytes left over");
            assert_eq!(
                encode(std::slice::from_ref(message)).as_ref(),
                bytes.as_slice(),
                "example {name}"
            );
        }
        // The millimetres the document states for the profile example.
        let Message::Profile(p) = &expected[1].1 else {
            unreachable!()
        };
        let profile = p.to_profile();
        let stated = [mm(-1.25, 250.0), None, mm(0.075, 249.82), mm(0.15, 249.805)];
        for (got, want) in profile.points_sensor.iter().zip(stated) {
            match (got, want) {
                (Some(g), Some(w)) => assert!((g - w).norm() < 1e-9, "{g:?} vs {w:?}"),
                (None, None) => {}
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(profile.frame_counter, 42);
    }
}

mod codec {
    use super::*;
    use proptest::prelude::*;

    fn some_messages() -> Vec<Message> {
        let mut rng = StdRng::seed_from_u64(11);
        let profile =
            render_profile(&true_crossings(), &ProfileStyle::default(), &mut rng).unwrap();
        vec![
            Message::Ping { nonce: 1 },
            Message::Profile(WireProfile::from_profile(3, 1000, &profile)),
            Message::Trigger {
                trigger_id: 4,
                reply: ReplyKind::FivePoints,
            },
            Message::FivePoints(WireFivePoints {
                trigger_id: 4,
                frame_counter: 8,
                timestamp_us: 9,
                unit_nm: 250,
                points: [Some([1, 2]), Some([3, 4]), Some([5, 6]), None, None],
            }),
            Message::Pong {
                nonce: 1,
                timestamp_us: u64::MAX,
            },
        ]
    }

    #[test]
    fn frames_split_at_every_byte_decode_the_same() {
        // Small messages only, so every split point of the whole stream can be tried.
        let mut messages = some_messages();
        messages.remove(1);
        let bytes = encode(&messages);
        for split in 0..=bytes.len() {
            let (got, stats) =
                decode_in_pieces(&bytes, |at| if at == 0 { split } else { usize::MAX });
            assert_eq!(got, messages, "split at {split}");
            assert_eq!(stats.sync_losses, 0);
        }
        let (got, _) = decode_in_pieces(&bytes, |_| 1);
        assert_eq!(got, messages);
    }

    #[test]
    fn a_large_profile_arrives_byte_by_byte() {
        let messages = some_messages();
        let bytes = encode(&messages);
        assert!(bytes.len() > 16_000);
        let (got, stats) = decode_in_pieces(&bytes, |_| 1);
        assert_eq!(got, messages);
        assert_eq!(stats.frames, 5);
        // Pieces of 7 bytes: every frame boundary falls inside a piece at some point.
        let (got, _) = decode_in_pieces(&bytes, |_| 7);
        assert_eq!(got, messages);
    }

    #[test]
    fn impossible_lengths_are_refused_without_waiting_or_allocating() {
        let ping = encode(&[Message::Ping { nonce: 77 }]);
        let header = |kind: u8, body_len: u32| {
            let mut b = BytesMut::new();
            b.put_slice(&MAGIC);
            b.put_slice(&[1, kind, 0, 0]);
            b.put_u32_le(body_len);
            b
        };
        let cases = [
            header(0x02, u32::MAX),        // 4 GiB profile
            header(0x02, 28 + 8 * 16_385), // one point over the cap
            header(0x02, 28 + 8 * 3 + 1),  // not a whole number of points
            header(0x02, 20),              // shorter than a profile's head
            header(0x01, 9),               // a trigger is 8 bytes
            header(0x09, 4),               // unknown kind
        ];
        for (i, mut bytes) in cases.into_iter().enumerate() {
            bytes.extend_from_slice(&ping);
            let mut codec = SensorCodec::new();
            let mut buf = bytes;
            let got = codec.decode(&mut buf).unwrap();
            assert_eq!(got, Some(Message::Ping { nonce: 77 }), "case {i}");
            assert_eq!(codec.stats().sync_losses, 1, "case {i}");
            assert!(buf.capacity() <= 4096, "case {i}: {}", buf.capacity());
        }
        // A receiver with a lower cap refuses a profile the default one accepts.
        let mut rng = StdRng::seed_from_u64(5);
        let profile =
            render_profile(&true_crossings(), &ProfileStyle::default(), &mut rng).unwrap();
        let mut bytes = encode(&[Message::Profile(WireProfile::from_profile(
            1, 1000, &profile,
        ))]);
        bytes.extend_from_slice(&ping);
        let mut small = SensorCodec::with_max_points(1000);
        assert_eq!(
            small.decode(&mut bytes).unwrap(),
            Some(Message::Ping { nonce: 77 })
        );
        assert!(small.stats().skipped_bytes > 16_000);
    }

    #[test]
    fn garbage_then_frames_resyncs_and_counts_once_per_run() {
        let messages = some_messages();
        let mut rng = StdRng::seed_from_u64(3);
        let mut bytes = BytesMut::new();
        let mut expected_losses = 0;
        for m in &messages {
            let junk: Vec<u8> = (0..rng.random_range(1..200))
                .map(|_| rng.random_range(0..=255u8))
                .filter(|b| *b != b'S')
                .collect();
            expected_losses += u64::from(!junk.is_empty());
            bytes.extend_from_slice(&junk);
            bytes.extend_from_slice(&encode(std::slice::from_ref(m)));
        }
        let (got, stats) = decode_in_pieces(&bytes, |at| 1 + at % 13);
        assert_eq!(got, messages);
        assert_eq!(stats.sync_losses, expected_losses);
    }

    fn wire_point() -> impl Strategy<Value = WirePoint> {
        prop_oneof![
            1 => Just(None),
            4 => (i32::MIN + 1..=i32::MAX, i32::MIN + 1..=i32::MAX).prop_map(|(y, z)| Some([y, z])),
        ]
    }

    fn message() -> impl Strategy<Value = Message> {
        prop_oneof![
            (any::<u32>(), any::<bool>()).prop_map(|(trigger_id, five)| Message::Trigger {
                trigger_id,
                reply: if five {
                    ReplyKind::FivePoints
                } else {
                    ReplyKind::Profile
                },
            }),
            (
                any::<u32>(),
                any::<u64>(),
                any::<u64>(),
                1u32..=1_000_000,
                proptest::collection::vec(wire_point(), 0..64)
            )
                .prop_map(
                    |(trigger_id, frame_counter, timestamp_us, unit_nm, points)| {
                        Message::Profile(WireProfile {
                            trigger_id,
                            frame_counter,
                            timestamp_us,
                            unit_nm,
                            points,
                        })
                    }
                ),
            (
                any::<u32>(),
                any::<u64>(),
                any::<u64>(),
                1u32..=1_000_000,
                proptest::array::uniform5(wire_point())
            )
                .prop_map(
                    |(trigger_id, frame_counter, timestamp_us, unit_nm, points)| {
                        Message::FivePoints(WireFivePoints {
                            trigger_id,
                            frame_counter,
                            timestamp_us,
                            unit_nm,
                            points,
                        })
                    }
                ),
            any::<u32>().prop_map(|nonce| Message::Ping { nonce }),
            (any::<u32>(), any::<u64>()).prop_map(|(nonce, timestamp_us)| Message::Pong {
                nonce,
                timestamp_us
            }),
        ]
    }

    /// Garbage made to look like the protocol: random bytes, magics, plausible headers.
    fn nasty_bytes() -> impl Strategy<Value = Vec<u8>> {
        let chunk = prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..40),
            Just(MAGIC.to_vec()),
            (1u8..=5, 0u32..200).prop_map(|(kind, len)| {
                let mut h = MAGIC.to_vec();
                h.extend_from_slice(&[1, kind, 0, 0]);
                h.extend_from_slice(&len.to_le_bytes());
                h
            }),
        ];
        proptest::collection::vec(chunk, 0..12).prop_map(|chunks| chunks.concat())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn round_trip(messages in proptest::collection::vec(message(), 1..6)) {
            let bytes = encode(&messages);
            let (got, stats) = decode_in_pieces(&bytes, |at| 1 + at % 29);
            prop_assert_eq!(got, messages);
            prop_assert_eq!(stats.sync_losses, 0);
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048), piece in 1usize..64) {
            let (_, stats) = decode_in_pieces(&bytes, |_| piece);
            prop_assert!(stats.skipped_bytes <= bytes.len() as u64);
        }

        #[test]
        fn a_frame_after_nasty_garbage_is_still_found(junk in nasty_bytes(), m in message(), piece in 1usize..64) {
            let mut bytes = junk.clone();
            bytes.extend_from_slice(&encode(std::slice::from_ref(&m)));
            let (got, stats) = decode_in_pieces(&bytes, |_| piece);
            prop_assert!(got.contains(&m), "{:?}", got);
            prop_assert!(stats.skipped_bytes as usize <= junk.len() + MAX_FRAME_LEN);
        }

        #[test]
        fn one_flipped_bit_never_yields_a_wrong_frame(m in message(), at in any::<prop::sample::Index>(), bit in 0u8..8) {
            let mut bytes = encode(std::slice::from_ref(&m)).to_vec();
            let i = at.index(bytes.len());
            bytes[i] ^= 1 << bit;
            let (got, stats) = decode_in_pieces(&bytes, |_| bytes.len());
            prop_assert!(got.is_empty(), "{:?}", got);
            prop_assert!(stats.sync_losses >= 1);
        }
    }

    #[test]
    fn crc_is_over_header_and_body() {
        let bytes = encode(&[Message::Ping { nonce: 9 }]);
        let n = bytes.len();
        assert_eq!(
            crc32(&bytes[..n - 4]).to_le_bytes().as_slice(),
            &bytes[n - 4..]
        );
        assert_eq!(n, HEADER_LEN + 4 + 4);
    }
}

mod link {
    use super::*;
    use scpcal::mock::sensor::MockSensorFaults;
    use std::time::Duration;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio::net::TcpListener;

    /// The jig as the mock sees it: fixed at the test pose.
    fn fixed_source() -> CrossingSource {
        let crossings = true_crossings();
        Arc::new(move || Some(crossings))
    }

    /// Trigger and ping timeout of the tests: short, so a test with a few missed triggers
    /// stays around a second, yet far above a normal answer's few milliseconds on a loaded
    /// machine.
    const TIMEOUT_MS: u64 = 250;

    fn config(addr: std::net::SocketAddr, mode: SensorMode) -> SensorLinkConfig {
        SensorLinkConfig {
            mode,
            connect_timeout_ms: 500,
            trigger_timeout_ms: TIMEOUT_MS,
            trigger_retries: 2,
            ping_timeout_ms: TIMEOUT_MS,
            backoff: Backoff::new(Duration::from_millis(10), Duration::from_millis(40), 2.0, 4)
                .unwrap(),
            ..SensorLinkConfig::new(addr.to_string())
        }
    }

    async fn mock() -> (MockSensor, MockSensorFaults) {
        let mock = MockSensor::spawn(fixed_source(), MockSensorConfig::default())
            .await
            .unwrap();
        let faults = mock.faults();
        (mock, faults)
    }

    fn profile_of(m: Measurement) -> Profile {
        match m {
            Measurement::Profile(p) => p,
            other => panic!("expected a profile, got {other:?}"),
        }
    }

    /// Largest distance of extracted points from the true crossings, mm.
    fn error_mm(points: &FivePoints, truth: &[Crossing; 5]) -> f64 {
        StringId::ALL
            .iter()
            .map(|id| (points[id.index()] - truth[id.index()].yz_sensor).norm())
            .fold(0.0, f64::max)
    }

    #[tokio::test]
    async fn profiles_arrive_with_rising_frame_counters_and_give_the_five_points() {
        let (mock, _) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
        let mut last = 0;
        for _ in 0..3 {
            let p = profile_of(sensor.trigger().await.unwrap());
            assert!(p.frame_counter > last);
            last = p.frame_counter;
            assert_eq!(p.points_sensor.len(), 2001);
            let e = extract_five_points(&p, &jig(), &ExtractionSettings::default()).unwrap();
            let err = error_mm(&e.points, &true_crossings());
            assert!(err < 0.15, "{err}");
        }
        let s = sensor.stats();
        assert_eq!(
            (s.triggers_sent, s.measurements, s.missed_replies),
            (3, 3, 0)
        );
        assert_eq!(mock.stats().triggers, 3);
        let pong = sensor.ping().await.unwrap();
        assert!(pong.round_trip < Duration::from_millis(TIMEOUT_MS));
    }

    #[tokio::test]
    async fn five_points_mode_reports_the_strings_for_the_host_to_label() {
        let (mock, _) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::FivePoints)).unwrap();
        let Measurement::FivePoints(reported) = sensor.trigger().await.unwrap() else {
            panic!("expected five points");
        };
        assert_eq!(reported.points_sensor.len(), 5);
        let e = label_reported_points(&reported, &jig(), &ExtractionSettings::default()).unwrap();
        // 0.03 mm noise per coordinate, 1 µm counts.
        let err = error_mm(&e.points, &true_crossings());
        assert!(err < 0.15, "{err}");
    }

    #[tokio::test]
    async fn missed_triggers_are_retried_after_the_timeout() {
        let (mock, faults) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
        faults.miss_triggers(2);
        let started = tokio::time::Instant::now();
        sensor.trigger().await.unwrap();
        assert!(started.elapsed() >= Duration::from_millis(2 * TIMEOUT_MS));
        let s = sensor.stats();
        assert_eq!(
            (s.triggers_sent, s.missed_replies, s.measurements),
            (3, 2, 1)
        );
        assert_eq!(mock.stats().triggers, 3);
        assert_eq!(mock.stats().frames, 1);
    }

    #[tokio::test]
    async fn a_sensor_that_stops_answering_gives_a_clear_error() {
        let (mock, faults) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
        sensor.trigger().await.unwrap();
        faults.set_silent(true);
        let err = sensor.trigger().await.unwrap_err();
        match &err {
            SensorError::NoMeasurement {
                attempts, missed, ..
            } => assert_eq!((*attempts, *missed), (3, 3)),
            other => panic!("{other:?}"),
        }
        let text = err.to_string();
        let expected = format!("3 triggers of {TIMEOUT_MS} ms each: 3 unanswered");
        assert!(text.contains(&expected), "{text}");
        assert!(matches!(
            sensor.ping().await,
            Err(SensorError::PingTimeout {
                timeout_ms: TIMEOUT_MS,
                ..
            })
        ));
        // Answering again: the next call (on a fresh connection) measures.
        faults.set_silent(false);
        sensor.trigger().await.unwrap();
        let s = sensor.stats();
        assert_eq!((s.reconnects, s.link_losses), (1, 0));
    }

    #[tokio::test]
    async fn a_repeated_frame_is_not_a_new_measurement() {
        let (mock, faults) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
        let first = profile_of(sensor.trigger().await.unwrap());
        faults.repeat_frames(1);
        let second = profile_of(sensor.trigger().await.unwrap());
        assert!(second.frame_counter > first.frame_counter);
        assert_ne!(second.points_sensor, first.points_sensor);
        let s = sensor.stats();
        assert_eq!((s.repeated_frames, s.missed_replies), (1, 1));
        assert_eq!(mock.stats().replies, 3);
    }

    #[tokio::test]
    async fn a_late_answer_is_never_taken_for_the_next_call() {
        let (mock, faults) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
        faults.delay_replies(1);
        // Attempt 1 (frame 1) is held and arrives with attempt 2's answer (frame 2): frame 1
        // answers this call, frame 2 is left over.
        let first = profile_of(sensor.trigger().await.unwrap());
        assert_eq!(first.frame_counter, 1);
        // The next call must skip the left-over frame 2 and take frame 3.
        let second = profile_of(sensor.trigger().await.unwrap());
        assert_eq!(second.frame_counter, 3);
        assert_eq!(sensor.stats().stale_replies, 1);
        assert_eq!(sensor.stats().missed_replies, 1);
    }

    #[tokio::test]
    async fn a_corrupt_frame_is_dropped_and_the_trigger_retried() {
        let (mock, faults) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
        faults.corrupt_replies(1);
        let p = profile_of(sensor.trigger().await.unwrap());
        assert_eq!(p.frame_counter, 2);
        let s = sensor.stats();
        assert_eq!((s.missed_replies, s.measurements), (1, 1));
        assert!(s.codec.sync_losses >= 1, "{:?}", s.codec);
    }

    #[tokio::test]
    async fn garbage_before_an_answer_is_skipped() {
        let (mock, faults) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
        faults.send_garbage(3000);
        let p = profile_of(sensor.trigger().await.unwrap());
        assert_eq!(p.frame_counter, 1);
        let s = sensor.stats();
        assert_eq!(s.missed_replies, 0);
        assert_eq!(s.codec.sync_losses, 1);
        assert!(s.codec.skipped_bytes >= 3000, "{:?}", s.codec);
    }

    #[tokio::test]
    async fn a_dropped_link_is_reopened_and_the_trigger_resent() {
        let (mock, faults) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
        sensor.trigger().await.unwrap();
        faults.drop_link();
        // The mock has closed its end before the next trigger is sent.
        mock.wait_closed(1).await;
        sensor.trigger().await.unwrap();
        let s = sensor.stats();
        assert_eq!((s.reconnects, s.link_losses, s.measurements), (1, 1, 2));
        assert_eq!(mock.stats().connections, 2);
    }

    #[tokio::test]
    async fn a_missing_string_reaches_the_extraction_as_too_few_strings() {
        let (mock, faults) = mock().await;
        let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
        faults.missing_string(Some(StringId::Cp));
        let p = profile_of(sensor.trigger().await.unwrap());
        assert_eq!(
            extract_five_points(&p, &jig(), &ExtractionSettings::default()),
            Err(ExtractionError::TooFewStrings { found: 4 })
        );
        let mut five = TcpLineSensor::new(config(mock.addr(), SensorMode::FivePoints)).unwrap();
        let Measurement::FivePoints(reported) = five.trigger().await.unwrap() else {
            panic!("expected five points");
        };
        assert_eq!(reported.points_sensor.len(), 4);
        assert_eq!(
            label_reported_points(&reported, &jig(), &ExtractionSettings::default()),
            Err(ExtractionError::TooFewStrings { found: 4 })
        );
    }

    #[tokio::test]
    async fn a_sensor_that_is_gone_is_a_connect_error_after_the_backoff() {
        let (mock, _) = mock().await;
        let addr = mock.addr();
        // Returns once the listener is closed.
        mock.stop().await;
        let mut sensor = TcpLineSensor::new(config(addr, SensorMode::Profile)).unwrap();
        let started = tokio::time::Instant::now();
        match sensor.trigger().await {
            Err(SensorError::Connect { attempts: 4, .. }) => {}
            other => panic!("{other:?}"),
        }
        // Waits of 10, 20 and 40 ms between the four attempts.
        assert!(started.elapsed() >= Duration::from_millis(70));
    }

    /// A hand-rolled sensor that answers every trigger with five points, whatever was asked.
    #[tokio::test]
    async fn an_answer_of_the_wrong_kind_is_a_configuration_error() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        tokio::spawn(async move {
            let (mut stream, _) = listener.accept().await.unwrap();
            let mut buf = [0u8; 24];
            stream.read_exact(&mut buf).await.unwrap();
            let mut codec = SensorCodec::new();
            let Some(Message::Trigger { trigger_id, .. }) =
                codec.decode(&mut BytesMut::from(&buf[..])).unwrap()
            else {
                return;
            };
            let answer = Message::FivePoints(WireFivePoints {
                trigger_id,
                frame_counter: 1,
                timestamp_us: 0,
                unit_nm: 1000,
                points: [None; 5],
            });
            stream.write_all(&encode(&[answer])).await.unwrap();
            // Keep the connection open until the link closes it.
            let _ = stream.read(&mut [0u8; 1]).await;
        });
        let mut sensor = TcpLineSensor::new(config(addr, SensorMode::Profile)).unwrap();
        let err = sensor.trigger().await.unwrap_err();
        assert!(
            matches!(
                err,
                SensorError::WrongReply {
                    expected: "profile",
                    got: "five-points",
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn a_bad_config_is_refused_before_connecting() {
        let mut c = SensorLinkConfig::new("127.0.0.1:9");
        c.reconnect = Some(ReconnectBackoff {
            attempts: 0,
            ..ReconnectBackoff::default()
        });
        match TcpLineSensor::new(c) {
            Err(SensorError::Config(e)) => assert_eq!(e.field, "reconnect.attempts"),
            other => panic!("{:?}", other.err()),
        }
    }
}

mod extraction {
    use super::*;

    /// A random pose near the test pose in which the sheet meets all five strings well inside
    /// their ends and inside the field of view.
    fn random_crossings(rng: &mut StdRng) -> [Crossing; 5] {
        loop {
            let pose = Pose6 {
                x: rng.random_range(-60.0..-20.0),
                y: rng.random_range(-10.0..10.0),
                z: rng.random_range(170.0..260.0),
                rx: rng.random_range(-10.0..10.0),
                ry: rng.random_range(-15.0..15.0),
                rz: rng.random_range(-15.0..15.0),
            };
            let Ok(c) = jig().crossings(&pose.to_isometry()) else {
                continue;
            };
            let inside = c
                .iter()
                .all(|c| (0.05..0.95).contains(&c.fraction) && c.yz_sensor.x.abs() < 70.0);
            if inside {
                return c;
            }
        }
    }

    /// Extraction error over many simulated profiles with noise, dropouts, spurious points
    /// and the wall behind (the default style): per-coordinate RMS and the largest distance.
    #[test]
    fn simulated_profiles_give_the_true_crossings() {
        let mut rng = StdRng::seed_from_u64(2024);
        let style = ProfileStyle::default();
        let settings = ExtractionSettings::default();
        let (mut sum_y2, mut sum_z2, mut sum_z, mut worst, mut n) = (0.0, 0.0, 0.0, 0.0f64, 0);
        let profiles = 200;
        for _ in 0..profiles {
            let truth = random_crossings(&mut rng);
            let profile = render_profile(&truth, &style, &mut rng).unwrap();
            let e = extract_five_points(&profile, &jig(), &settings).unwrap();
            assert!(e.quality.background_clusters >= 1);
            for id in StringId::ALL {
                let d = e.points[id.index()] - truth[id.index()].yz_sensor;
                sum_y2 += d.x * d.x;
                sum_z2 += d.y * d.y;
                sum_z += d.y;
                worst = worst.max(d.norm());
                n += 1;
            }
        }
        let rms_y = (sum_y2 / n as f64).sqrt();
        let rms_z = (sum_z2 / n as f64).sqrt();
        // Mean depth error: what is left of the round string's near-surface bias (0.23 mm
        // before the correction).
        let mean_z = sum_z / n as f64;
        eprintln!(
            "extraction over {profiles} profiles: rms y {rms_y:.4} mm, rms z {rms_z:.4} mm, \
             mean z {mean_z:+.4} mm, worst {worst:.4} mm"
        );
        assert!(rms_y < 0.03 && rms_z < 0.03, "{rms_y} {rms_z}");
        assert!(mean_z.abs() < 0.01, "{mean_z}");
        assert!(worst < 0.1, "{worst}");
    }

    #[test]
    fn the_mirror_labelling_is_available() {
        let mut rng = StdRng::seed_from_u64(4);
        let truth = true_crossings();
        let profile = render_profile(&truth, &ProfileStyle::default(), &mut rng).unwrap();
        let settings = ExtractionSettings {
            orientation: scpcal::core::profile::LineOrientation::BAtPositiveY,
            ..ExtractionSettings::default()
        };
        let e = extract_five_points(&profile, &jig(), &settings).unwrap();
        let b = StringId::B.index();
        let c = StringId::C.index();
        assert!((e.points[b] - truth[c].yz_sensor).norm() < 0.1);
        let direct = e.labelled(settings.orientation.mirrored());
        assert!((direct[b] - truth[b].yz_sensor).norm() < 0.1);
    }

    fn clean_style() -> ProfileStyle {
        ProfileStyle {
            spurious_points: 0,
            dropout_probability: 0.0,
            ..ProfileStyle::default()
        }
    }

    fn extract(
        centres: &[Vector2<f64>],
        style: &ProfileStyle,
        jig: &Jig,
    ) -> Result<(), ExtractionError> {
        let mut rng = StdRng::seed_from_u64(9);
        let profile = render_strings(centres, style, &mut rng).unwrap();
        extract_five_points(&profile, jig, &ExtractionSettings::default()).map(|_| ())
    }

    fn centres() -> Vec<Vector2<f64>> {
        true_crossings().iter().map(|c| c.yz_sensor).collect()
    }

    #[test]
    fn each_failure_reason_is_named() {
        let style = clean_style();
        let jig = jig();

        let empty = ProfileStyle {
            background: None,
            ..clean_style()
        };
        assert!(matches!(
            extract(&[], &empty, &jig),
            Err(ExtractionError::NoValidPoints { .. })
        ));

        let mut four = centres();
        four.remove(StringId::A.index());
        assert_eq!(
            extract(&four, &style, &jig),
            Err(ExtractionError::TooFewStrings { found: 4 })
        );

        let mut six = centres();
        six.push(Vector2::new(50.0, 240.0));
        assert_eq!(
            extract(&six, &style, &jig),
            Err(ExtractionError::TooManyStrings { found: 6 })
        );

        // Two strings 0.6 mm apart read as one cluster about 1 mm wide; with a narrow width
        // limit that is too wide.
        let mut merged = centres();
        merged[StringId::Bp.index()] = merged[StringId::B.index()] + Vector2::new(0.6, -0.2);
        let mut rng = StdRng::seed_from_u64(9);
        let profile = render_strings(&merged, &style, &mut rng).unwrap();
        let narrow = ExtractionSettings {
            max_string_width_mm: 0.8,
            ..ExtractionSettings::default()
        };
        let got = extract_five_points(&profile, &jig, &narrow);
        assert!(
            matches!(
                got,
                Err(ExtractionError::ClusterTooWide { width_mm, .. }) if width_mm > 0.8 && width_mm < 1.2
            ),
            "{got:?}"
        );

        // A jig 90 mm wide cannot have the end strings 60-odd mm from A.
        let wide_jig = Jig::ideal(90.0, 80.0).unwrap();
        assert!(matches!(
            extract(&centres(), &style, &wide_jig),
            Err(ExtractionError::SpacingImplausible { end: LineEnd::LowY, min_mm, .. }) if min_mm == 88.5
        ));

        let mut bent = centres();
        bent[StringId::Cp.index()].y += 2.0;
        // C' pushed 2 mm deeper leaves the line A-C by 2 mm times the line's slope cosine.
        let along_ac = (bent[StringId::C.index()] - bent[StringId::A.index()]).normalize();
        let expected = 2.0 * along_ac.x.abs();
        let got = extract(&bent, &style, &jig);
        assert!(
            matches!(
                got,
                Err(ExtractionError::NotCollinear { end: LineEnd::HighY, offset_mm, .. })
                    if (offset_mm - expected).abs() < 0.05
            ),
            "{got:?}, expected an offset of {expected}"
        );

        // Seen from behind: depth mirrored, A the farthest.
        let behind: Vec<Vector2<f64>> = centres()
            .iter()
            .map(|c| Vector2::new(c.x, 450.0 - c.y))
            .collect();
        let no_wall = ProfileStyle {
            background: None,
            ..clean_style()
        };
        assert!(matches!(
            extract(&behind, &no_wall, &jig),
            Err(ExtractionError::DepthOrderImplausible { .. })
        ));
    }

    #[test]
    fn a_plate_in_front_of_the_strings_is_too_wide() {
        let mut rng = StdRng::seed_from_u64(10);
        let mut profile = render_profile(&true_crossings(), &clean_style(), &mut rng).unwrap();
        // A 5 mm plate edge at string depth near y = 60 mm, where there is only the wall.
        for p in profile.points_sensor.iter_mut().flatten() {
            if (58.0..63.0).contains(&p.x) {
                p.y = 220.0;
            }
        }
        assert!(matches!(
            extract_five_points(&profile, &jig(), &ExtractionSettings::default()),
            Err(ExtractionError::ClusterTooWide { y_mm, .. }) if (y_mm - 60.5).abs() < 0.1
        ));
    }
}

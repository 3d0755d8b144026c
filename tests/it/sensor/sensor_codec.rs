//! The sensor codec under split, corrupt and arbitrary input.

use crate::harness::sensor::*;
use bytes::{BufMut, BytesMut};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use scpcal::core::profile::{render_profile, ProfileStyle};
use scpcal::devices::sensor::codec::{
    crc32, Message, ReplyKind, SensorCodec, WireFivePoints, WirePoint, WireProfile, HEADER_LEN,
    MAGIC, MAX_FRAME_LEN,
};
use tokio_util::codec::Decoder;

use proptest::prelude::*;

fn some_messages() -> Vec<Message> {
    let mut rng = StdRng::seed_from_u64(11);
    let profile = render_profile(&true_crossings(), &ProfileStyle::default(), &mut rng).unwrap();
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
        let (got, stats) = decode_in_pieces(&bytes, |at| if at == 0 { split } else { usize::MAX });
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
    let profile = render_profile(&true_crossings(), &ProfileStyle::default(), &mut rng).unwrap();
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

//! Mutations of valid input (bit flips, truncations, splices, extreme numbers) and the
//! property tests that run every decoder's checks on them and on arbitrary bytes.

use super::lengths::{decode_all_sensor, ping, sensor_header};
use super::*;

/// One change to a valid input.
#[derive(Debug, Clone)]
enum Mutation {
    FlipBit {
        at: usize,
        bit: u8,
    },
    SetByte {
        at: usize,
        byte: u8,
    },
    Truncate {
        at: usize,
    },
    Delete {
        at: usize,
        len: usize,
    },
    Insert {
        at: usize,
        bytes: Vec<u8>,
    },
    Duplicate {
        at: usize,
        len: usize,
    },
    /// The start of this input followed by the tail of another example.
    Splice {
        at: usize,
        other: usize,
        from: usize,
    },
    /// The `nth` number in the text replaced by an extreme literal.
    Number {
        nth: usize,
        literal: &'static str,
    },
}

/// Numbers that break careless validation (TOML reads `nan` and `inf`; JSON refuses them).
const EXTREME: [&str; 12] = [
    "nan",
    "inf",
    "-inf",
    "1e309",
    "-1e309",
    "1e-320",
    "0",
    "-0",
    "18446744073709551616",
    "-9223372036854775809",
    "4294967295",
    "99999999999999999999999999999999999999",
];

fn mutation() -> impl Strategy<Value = Mutation> {
    let at = any::<usize>();
    prop_oneof![
        (at, 0u8..8).prop_map(|(at, bit)| Mutation::FlipBit { at, bit }),
        (at, any::<u8>()).prop_map(|(at, byte)| Mutation::SetByte { at, byte }),
        at.prop_map(|at| Mutation::Truncate { at }),
        (at, 1usize..64).prop_map(|(at, len)| Mutation::Delete { at, len }),
        (at, proptest::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(at, bytes)| Mutation::Insert { at, bytes }),
        (at, 1usize..256).prop_map(|(at, len)| Mutation::Duplicate { at, len }),
        (at, any::<usize>(), any::<usize>()).prop_map(|(at, other, from)| Mutation::Splice {
            at,
            other,
            from
        }),
        (any::<usize>(), proptest::sample::select(EXTREME.to_vec()))
            .prop_map(|(nth, literal)| Mutation::Number { nth, literal }),
    ]
}

/// Applies `mutations` in order to `examples[pick]`.
fn mutate(examples: &[Vec<u8>], pick: usize, mutations: &[Mutation]) -> Vec<u8> {
    let mut data = examples[pick % examples.len()].clone();
    for m in mutations {
        let n = data.len();
        let pos = |at: usize| if n == 0 { 0 } else { at % (n + 1) };
        match m {
            Mutation::FlipBit { at, bit } if n > 0 => data[at % n] ^= 1 << bit,
            Mutation::SetByte { at, byte } if n > 0 => data[at % n] = *byte,
            Mutation::Truncate { at } => data.truncate(pos(*at)),
            Mutation::Delete { at, len } => {
                let start = pos(*at);
                data.drain(start..(start + len).min(n));
            }
            Mutation::Insert { at, bytes } => {
                let start = pos(*at);
                data.splice(start..start, bytes.iter().copied());
            }
            Mutation::Duplicate { at, len } => {
                let start = pos(*at);
                let piece = data[start..(start + len).min(n)].to_vec();
                data.splice(start..start, piece);
            }
            Mutation::Splice { at, other, from } => {
                let other = &examples[other % examples.len()];
                data.truncate(pos(*at));
                let from = if other.is_empty() {
                    0
                } else {
                    from % other.len()
                };
                data.extend_from_slice(&other[from..]);
            }
            Mutation::Number { nth, literal } => {
                let spans = number_spans(&data);
                if !spans.is_empty() {
                    let (start, end) = spans[nth % spans.len()];
                    data.splice(start..end, literal.bytes());
                }
            }
            _ => {}
        }
    }
    data
}

/// Byte ranges of the decimal number literals in a text.
fn number_spans(data: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < data.len() {
        let starts = data[i].is_ascii_digit()
            || (data[i] == b'-' && data.get(i + 1).is_some_and(u8::is_ascii_digit));
        let after_word = i > 0 && (data[i - 1].is_ascii_alphanumeric() || data[i - 1] == b'_');
        if starts && !after_word {
            let start = i;
            i += 1;
            while i < data.len() && (data[i].is_ascii_digit() || b".eE+-".contains(&data[i])) {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}

fn mutated(examples: Vec<Vec<u8>>) -> impl Strategy<Value = Vec<u8>> {
    (any::<usize>(), proptest::collection::vec(mutation(), 1..6))
        .prop_map(move |(pick, ms)| mutate(&examples, pick, &ms))
}

fn bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(any::<u8>(), 0..max)
}

/// Mutations come from CI's fixed seed (proptest's default config is deterministic per test
/// name only with a persisted seed, so the case count is kept moderate and failures are
/// shrunk and printed with the input).
fn config_cases(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config_cases(256))]

    #[test]
    fn robot_codec_arbitrary_bytes(data in bytes(2048)) {
        checks::robot_codec(&data);
    }

    #[test]
    fn simple_message_arbitrary_bytes(data in bytes(2048)) {
        checks::simple_message(&data);
    }

    #[test]
    fn simple_message_mutated_examples(data in mutated(examples::simple_message())) {
        checks::simple_message(&data);
    }

    #[test]
    fn robot_codec_mutated_transcripts(data in mutated(examples::robot())) {
        checks::robot_codec(&data);
    }

    #[test]
    fn sensor_codec_arbitrary_bytes(data in bytes(4096)) {
        checks::sensor_codec(&data);
    }

    #[test]
    fn sensor_codec_mutated_examples(data in mutated(examples::sensor())) {
        checks::sensor_codec(&data);
    }

    /// A header with any kind and length, then noise, then a good frame: the good frame is
    /// always found and the buffer never waits for more than the largest frame.
    #[test]
    fn sensor_codec_any_declared_length_resyncs(
        kind in 0u8..8, body_len in prop_oneof![any::<u32>(), 0u32..200, Just(u32::MAX)],
        noise in bytes(64), chunk in 1usize..2000,
    ) {
        let mut data = sensor_header(kind, body_len);
        data.extend_from_slice(&noise);
        // Make the fake frame's CRC right for once, so only the length check can save us.
        let crc = crc32(&data).to_le_bytes();
        data.extend_from_slice(&crc);
        data.extend_from_slice(&ping(42));
        checks::sensor_codec(&data);
        let (messages, peak) = decode_all_sensor(&data, chunk);
        prop_assert!(messages.contains(&Message::Ping { nonce: 42 }), "{messages:?}");
        prop_assert!(peak < MAX_FRAME_LEN + chunk);
    }

    #[test]
    fn operator_arbitrary_bytes(data in bytes(1024)) {
        checks::operator_request(&data);
    }

    #[test]
    fn operator_mutated_requests(data in mutated(examples::operator())) {
        checks::operator_request(&data);
    }

    #[test]
    fn operator_reply_arbitrary_bytes(data in bytes(1024)) {
        checks::operator_reply(&data);
    }

    #[test]
    fn operator_mutated_replies(data in mutated(examples::operator_reply())) {
        checks::operator_reply(&data);
    }
}

proptest! {
    #![proptest_config(config_cases(128))]

    #[test]
    fn dataset_arbitrary_bytes(data in bytes(2048)) {
        checks::dataset(&data);
    }

    #[test]
    fn dataset_mutated_example(data in mutated(examples::dataset())) {
        checks::dataset(&data);
    }

    #[test]
    fn config_arbitrary_text(text in "\\PC{0,600}") {
        checks::config(text.as_bytes());
    }

    #[test]
    fn config_arbitrary_bytes(data in bytes(1024)) {
        checks::config(&data);
    }

    #[test]
    fn config_mutated_example(data in mutated(examples::config())) {
        checks::config(&data);
    }

    /// TOML-shaped noise: keys, tables and values the real file uses, in any order.
    #[test]
    fn config_toml_shaped_noise(lines in proptest::collection::vec(
        prop_oneof![
            Just("[robot]".to_owned()), Just("[jig]".to_owned()), Just("[sensor]".to_owned()),
            Just("[links.robot]".to_owned()), Just("[operator]".to_owned()),
            Just("[[campaigns.default.placements]]".to_owned()),
            "(side|height|joints|name|poses|retakes|listen|convention) = (-?[0-9]{1,25}(\\.[0-9]{0,3})?|nan|inf|\"[a-z:0-9.]{0,12}\"|\\[\\]|\\{\\})",
        ], 0..30)) {
        checks::config(lines.join("\n").as_bytes());
    }
}

proptest! {
    /// The Modbus handshake under arbitrary operations (`checks::modbus_writes`).
    #[test]
    fn modbus_writes_keep_their_invariants(data in proptest::collection::vec(any::<u8>(), 0..600)) {
        checks::modbus_writes(&data);
    }
}

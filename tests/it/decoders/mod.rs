//! Every decoder against hostile input: arbitrary bytes, near misses of the documented
//! examples (bit flips, truncations, splices, extreme numbers), and huge declared lengths.
//! The invariants live in [`checks`], shared with the cargo-fuzz targets in `fuzz/`; this
//! module is how CI runs them (stable, seeded, a few hundred cases each), and it also replays
//! the fuzz seed corpora (`fuzz/seeds/<target>/`) and any saved crash (`fuzz/regressions/`).

pub mod checks;

use bytes::{BufMut, BytesMut};
use proptest::prelude::*;
use scpcal::devices::robot::codec::{encode_line, HostCodec, MAX_LINE_LEN};
use scpcal::devices::sensor::codec::{crc32, Message, SensorCodec, MAX_FRAME_LEN, VERSION};
use std::path::{Path, PathBuf};
use tokio_util::codec::{Decoder, Encoder};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn read_doc(path: &str) -> String {
    std::fs::read_to_string(Path::new(ROOT).join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The contents of every fenced block whose info string starts with `tag`.
fn fenced(markdown: &str, tag: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in markdown.lines() {
        let fence = line.trim_start().strip_prefix("```");
        match (&mut current, fence) {
            (None, Some(info)) if info.trim().starts_with(tag) && !info.trim().is_empty() => {
                current = Some(String::new())
            }
            (Some(block), Some(_)) => {
                blocks.push(std::mem::take(block));
                current = None;
            }
            (Some(block), None) => {
                block.push_str(line);
                block.push('\n');
            }
            (None, _) => {}
        }
    }
    blocks
}

/// Lines of the transcripts in a protocol document, without their `> ` / `< ` marks.
fn transcript(doc: &str, direction: &str) -> Vec<Vec<u8>> {
    fenced(doc, "transcript")
        .iter()
        .flat_map(|b| b.lines().map(str::to_owned).collect::<Vec<_>>())
        .filter_map(|l| l.strip_prefix(direction).map(|l| l.as_bytes().to_vec()))
        .collect()
}

/// The documented examples of each decoder's input: the seeds of every mutation below.
pub mod examples {
    use super::*;

    /// Both directions of the robot transcript, each line with its LF, and the whole
    /// transcript as one stream.
    pub fn robot() -> Vec<Vec<u8>> {
        let doc = read_doc("protocol/robot.md");
        let mut lines: Vec<Vec<u8>> = ["> ", "< "]
            .iter()
            .flat_map(|d| transcript(&doc, d))
            .map(|mut l| {
                l.push(b'\n');
                l
            })
            .collect();
        assert!(lines.len() >= 28, "robot transcript: {} lines", lines.len());
        lines.push(lines.concat());
        lines
    }

    /// The hex examples of `protocol/sensor.md`, each a frame, and all of them as one stream.
    pub fn sensor() -> Vec<Vec<u8>> {
        let doc = read_doc("protocol/sensor.md");
        let mut frames: Vec<Vec<u8>> = fenced(&doc, "hex example=")
            .iter()
            .map(|block| {
                block
                    .split_whitespace()
                    .map(|h| u8::from_str_radix(h, 16).expect("hex byte"))
                    .collect()
            })
            .collect();
        assert_eq!(frames.len(), 6, "sensor examples");
        frames.push(frames.concat());
        frames
    }

    /// The client lines of the operator transcripts.
    pub fn operator() -> Vec<Vec<u8>> {
        let lines = transcript(&read_doc("protocol/operator.md"), "> ");
        assert!(
            lines.len() >= 15,
            "operator transcript: {} lines",
            lines.len()
        );
        lines
    }

    /// The daemon's lines of the operator transcripts (replies and subscription lines), each
    /// behind the byte that picks the command it answers (`checks::reply_commands`): the
    /// command of the request line before it, or `status` for stream lines.
    pub fn operator_reply() -> Vec<Vec<u8>> {
        let commands = checks::reply_commands();
        let mut out = Vec::new();
        for block in fenced(&read_doc("protocol/operator.md"), "transcript") {
            let mut pick = 0u8;
            for line in block.lines() {
                if let Some(request) = line.strip_prefix("> ") {
                    let name = serde_json::from_str::<serde_json::Value>(request)
                        .ok()
                        .and_then(|v| v.get("cmd").and_then(|c| c.as_str()).map(str::to_owned));
                    pick = commands
                        .iter()
                        .position(|c| Some(c.name()) == name.as_deref())
                        .map_or(0, |i| i as u8);
                } else if let Some(reply) = line.strip_prefix("< ") {
                    let mut input = vec![pick];
                    input.extend_from_slice(reply.as_bytes());
                    out.push(input);
                }
            }
        }
        assert!(out.len() >= 15, "operator replies: {} lines", out.len());
        out
    }

    pub fn dataset() -> Vec<Vec<u8>> {
        let blocks = fenced(&read_doc("protocol/dataset.md"), "json");
        assert_eq!(blocks.len(), 1, "dataset example");
        blocks.into_iter().map(String::into_bytes).collect()
    }

    /// The hex examples of `protocol/simple-message.md`, each behind the format byte the
    /// check reads first, and all little-endian ones as one stream.
    pub fn simple_message() -> Vec<Vec<u8>> {
        let doc = read_doc("protocol/simple-message.md");
        let mut out = Vec::new();
        let mut stream = vec![0u8];
        for block in fenced(&doc, "hex") {
            let mut lines = block.lines();
            let title = lines.next().unwrap_or_default();
            let big = title.ends_with(": big");
            let hex: String = lines.flat_map(|l| l.split_whitespace()).collect();
            let bytes: Vec<u8> = (0..hex.len() / 2)
                .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).expect("hex"))
                .collect();
            if !big {
                stream.extend_from_slice(&bytes);
            }
            let mut e = vec![u8::from(big)];
            e.extend(bytes);
            out.push(e);
        }
        out.push(stream);
        out
    }

    pub fn config() -> Vec<Vec<u8>> {
        vec![
            read_doc("config/scpcal.toml").into_bytes(),
            read_doc("config/reference.toml").into_bytes(),
        ]
    }
}

// ---------------------------------------------------------------------------------------------
// Mutations of valid input.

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

// ---------------------------------------------------------------------------------------------
// The examples themselves, the seed corpora and saved crashes.

#[test]
fn the_documented_examples_pass_the_checks() {
    for e in examples::robot() {
        checks::robot_codec(&e);
    }
    for e in examples::sensor() {
        checks::sensor_codec(&e);
    }
    for e in examples::operator() {
        checks::operator_request(&e);
    }
    for e in examples::operator_reply() {
        checks::operator_reply(&e);
    }
    for e in examples::dataset() {
        checks::dataset(&e);
    }
    for e in examples::config() {
        checks::config(&e);
    }
    assert!(examples::simple_message().len() >= 16);
    for e in examples::simple_message() {
        checks::simple_message(&e);
    }
    // And they are accepted, so the mutations start from valid input.
    for e in examples::dataset() {
        scpcal::format::dataset::Dataset::from_json_bytes(&e).expect("dataset example");
    }
    for e in examples::config() {
        let text = String::from_utf8(e).expect("utf-8");
        scpcal::daemon::config::parse(&text, "scpcal.toml").expect("config example");
    }
}

/// Every file under `fuzz/<dir>/<target>/`.
fn corpus(dir: &str, target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let path = Path::new(ROOT).join("fuzz").join(dir).join(target);
    let Ok(entries) = std::fs::read_dir(&path) else {
        return Vec::new();
    };
    let mut files: Vec<(PathBuf, Vec<u8>)> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .map(|p| {
            let data = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p, data)
        })
        .collect();
    files.sort();
    files
}

#[test]
fn the_fuzz_seeds_and_saved_crashes_pass_the_checks() {
    type Check = fn(&[u8]);
    let targets: &[(&str, Check)] = &[
        ("simple_message", checks::simple_message),
        ("robot_codec", checks::robot_codec),
        ("sensor_codec", checks::sensor_codec),
        ("operator_request", checks::operator_request),
        ("operator_reply", checks::operator_reply),
        ("dataset", checks::dataset),
        ("journal", checks::journal),
        ("config", checks::config),
        ("ur_rtde", checks::ur_rtde),
        ("export_source", checks::export_source),
        ("genicam_payload", checks::genicam_payload),
        ("modbus_writes", checks::modbus_writes),
    ];
    for (target, check) in targets {
        let seeds = corpus("seeds", target);
        assert!(!seeds.is_empty(), "fuzz/seeds/{target} is empty");
        for (path, data) in seeds.iter().chain(&corpus("regressions", target)) {
            let outcome = std::panic::catch_unwind(|| check(data));
            assert!(outcome.is_ok(), "{} fails the checks", path.display());
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Huge declared lengths and resynchronisation.

/// A sensor header claiming `body_len` bytes of `kind`.
fn sensor_header(kind: u8, body_len: u32) -> Vec<u8> {
    let mut h = Vec::with_capacity(12);
    h.extend_from_slice(b"SCPS");
    h.extend_from_slice(&[VERSION, kind, 0, 0]);
    h.extend_from_slice(&body_len.to_le_bytes());
    h
}

fn ping(nonce: u32) -> BytesMut {
    let mut b = BytesMut::new();
    SensorCodec::new()
        .encode(&Message::Ping { nonce }, &mut b)
        .expect("encode");
    b
}

fn decode_all_sensor(data: &[u8], chunk: usize) -> (Vec<Message>, usize) {
    let mut codec = SensorCodec::new();
    let mut buf = BytesMut::new();
    let mut out = Vec::new();
    let mut peak = 0;
    for piece in data.chunks(chunk.max(1)) {
        buf.extend_from_slice(piece);
        while let Some(m) = codec.decode(&mut buf).expect("no error on data") {
            out.push(m);
        }
        peak = peak.max(buf.len());
    }
    while let Some(m) = codec.decode_eof(&mut buf).expect("no error at eof") {
        out.push(m);
    }
    (out, peak)
}

#[test]
fn a_sensor_header_announcing_4_gib_costs_nothing_and_the_next_frame_is_found() {
    for kind in 0u8..=6 {
        let mut data = sensor_header(kind, u32::MAX);
        data.extend_from_slice(&[0xAB; 300]);
        data.extend_from_slice(&ping(77));
        let (messages, peak) = decode_all_sensor(&data, 64);
        assert_eq!(messages, vec![Message::Ping { nonce: 77 }], "kind {kind}");
        assert!(peak < 64 + 16, "kind {kind}: buffer peaked at {peak}");
    }
}

#[test]
fn a_profile_header_one_point_over_the_limit_is_not_waited_for() {
    let points = (MAX_FRAME_LEN - 12 - 28 - 4) / 8;
    let over = u32::try_from(28 + 8 * (points + 1)).expect("fits");
    let mut data = sensor_header(0x02, over);
    data.extend_from_slice(&ping(5));
    let (messages, peak) = decode_all_sensor(&data, 4096);
    assert_eq!(messages, vec![Message::Ping { nonce: 5 }]);
    assert!(peak <= data.len());
    // At the limit the header is possible: the decoder waits, and gives up only at the end.
    let at = u32::try_from(28 + 8 * points).expect("fits");
    let mut data = sensor_header(0x02, at);
    data.extend_from_slice(&ping(6));
    let (messages, _) = decode_all_sensor(&data, 4096);
    assert_eq!(messages, vec![Message::Ping { nonce: 6 }], "found at eof");
}

#[test]
fn an_endless_robot_line_is_refused_once_and_the_next_line_decodes() {
    let mut good = BytesMut::new();
    encode_line("7 OK", &mut good).expect("encode");
    for junk in [MAX_LINE_LEN + 2, 10_000, 1 << 20] {
        let mut codec = HostCodec::default();
        let mut buf = BytesMut::new();
        let mut items = Vec::new();
        let mut fed = 0;
        while fed < junk {
            let n = 4096.min(junk - fed);
            buf.put_bytes(b'9', n);
            fed += n;
            while let Some(item) = codec.decode(&mut buf).expect("item") {
                items.push(item);
            }
            assert!(buf.len() <= MAX_LINE_LEN + 1 + 4096);
        }
        buf.put_u8(b'\n');
        buf.extend_from_slice(&good);
        while let Some(item) = codec.decode(&mut buf).expect("item") {
            items.push(item);
        }
        assert_eq!(items.len(), 2, "{junk}: {items:?}");
        assert!(items[0].is_err());
        assert_eq!(items[1].as_ref().map(|f| f.seq), Ok(7));
    }
}

#[test]
fn huge_operator_requests_are_errors_with_short_messages() {
    let long = "x".repeat(60_000);
    let cases = [
        format!(r#"{{"cmd":"{long}"}}"#),
        format!(r#"{{"cmd":"status","{long}":1}}"#),
        format!(r#"{{"cmd":"teach","placement":"P","{long}":1}}"#),
        format!(r#"{{"cmd":"subscribe","{long}":1}}"#),
        format!(r#"{{"id":{},"cmd":"status"}}"#, "9".repeat(60_000)),
        format!(
            r#"{{"cmd":"rollback","calibration":{}}}"#,
            "9".repeat(60_000)
        ),
        format!(r#"{{"cmd":"teach","placement":["{long}"]}}"#),
        format!(r#"{{"cmd":"start","campaign":{{"{long}":"{long}"}}}}"#),
        "[".repeat(60_000),
        format!(r#"{{"cmd":"status","token":"{long}"}}"#),
    ];
    for case in &cases {
        checks::operator_request(case.as_bytes());
    }
}

#[test]
fn huge_dataset_contents_are_refused_with_short_messages() {
    let example = String::from_utf8(examples::dataset().remove(0)).expect("utf-8");
    let mut value: serde_json::Value = serde_json::from_str(&example).expect("json");
    let long = "x".repeat(100_000);
    let mut cases = Vec::new();
    let mut edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = value.clone();
        f(&mut v);
        cases.push(v.to_string());
    };
    edit(&|v| v["samples"][0]["id"] = long.clone().into());
    edit(&|v| v["samples"][0]["placement"] = long.clone().into());
    edit(&|v| v["samples"][0]["joints"] = vec![1.0; 10_000].into());
    edit(&|v| v["samples"][0]["raw_profile"] = vec![serde_json::json!([1.0, 2.0]); 20_000].into());
    edit(&|v| v["robot"]["joints"] = vec![v["robot"]["joints"][0].clone(); 1000].into());
    edit(&|v| v[long.as_str()] = 1.into());
    edit(&|v| v["format"] = long.clone().into());
    for case in &cases {
        let error = scpcal::format::dataset::Dataset::from_json_bytes(case.as_bytes())
            .expect_err("refused");
        checks::dataset(case.as_bytes());
        assert!(
            error.to_string().len() < 1000,
            "{}",
            error.to_string().len()
        );
    }
    value["samples"] = serde_json::Value::Array(Vec::new());
    checks::dataset(value.to_string().as_bytes());
}

#[test]
fn huge_config_values_are_refused_with_their_field() {
    let example = String::from_utf8(examples::config().remove(0)).expect("utf-8");
    let long = "x".repeat(100_000);
    let cases = [
        (
            "candidates = 500 }",
            "candidates = 18446744073709551615 }".to_owned(),
            "too large",
        ),
        ("count = 7,", "count = 100000000,".to_owned(), "count"),
        (
            "listen = \"127.0.0.1:7411\"",
            "listen = \"127.0.0.1:7411\"\nmax_line_bytes = 1099511627776".to_owned(),
            "max_line_bytes",
        ),
        (
            "retakes = 2",
            "retakes = 99999999999999".to_owned(),
            "retakes",
        ),
        (
            "default = \"default\"",
            format!("default = \"{long}\""),
            "campaign.default",
        ),
        (
            "directory = \"/var/lib/scpcal\"",
            format!(
                "directory = \"/var/lib/scpcal\"\nx = {}",
                "[".repeat(100_000)
            ),
            "t.toml",
        ),
        ("side = 60.0", "side = nan".to_owned(), "jig"),
        (
            "speed_percent = 10.0",
            "speed_percent = inf".to_owned(),
            "speed_percent",
        ),
    ];
    for (from, to, field) in cases {
        let text = example.replacen(from, &to, 1);
        assert_ne!(text, example, "the example changed: `{from}` is gone");
        let error = scpcal::daemon::config::parse(&text, "t.toml")
            .expect_err(from)
            .to_string();
        assert!(error.contains(field), "{from} -> {field}: {error:.300}");
        assert!(
            error.len() <= checks::MAX_ERROR_TEXT,
            "{} bytes",
            error.len()
        );
        checks::config(text.as_bytes());
    }
}

// ---------------------------------------------------------------------------------------------
// The property tests.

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

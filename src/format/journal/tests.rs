use super::*;
use crate::format::dataset::{PointsFile, Yz};
use proptest::prelude::*;

fn sample(id: &str, q: f64) -> SampleFile {
    let yz = |y: f64, z: f64| Yz([y, z]);
    SampleFile {
        id: id.into(),
        placement: "A".into(),
        joints: vec![q, 10.0, -5.0, 0.0, -60.0, 0.0],
        points: PointsFile {
            a: yz(1.8, 181.2),
            bp: yz(-14.1, 201.9),
            b: yz(-29.3, 224.6),
            cp: yz(16.2, 203.3),
            c: yz(31.0, 226.9),
        },
        timestamp: Some(1765620000.125),
        sensor_frame: Some(40211),
        sensor_temperatures: None,
        flange_pose_reported: None,
        raw_profile: None,
    }
}

fn journal_of(samples: &[SampleFile]) -> Vec<u8> {
    let mut text = JournalHeader::new("000001-default").to_line();
    for s in samples {
        text.push_str(&encode_sample(s).unwrap());
    }
    text.into_bytes()
}

#[test]
fn round_trip_keeps_every_sample() {
    let samples = vec![sample("A-01", -30.0), sample("A-02", -29.5)];
    let bytes = journal_of(&samples);
    let read = decode(&bytes).unwrap();
    assert_eq!(read.header, JournalHeader::new("000001-default"));
    assert_eq!(read.samples, samples);
    assert_eq!(read.complete_len, bytes.len());
    assert_eq!(read.torn, None);
}

#[test]
fn a_torn_last_line_is_dropped_and_reported() {
    let bytes = journal_of(&[sample("A-01", -30.0), sample("A-02", -29.5)]);
    let whole_first = journal_of(&[sample("A-01", -30.0)]).len();
    // Cut one byte short of the end: the second line lost its newline.
    let read = decode(&bytes[..bytes.len() - 1]).unwrap();
    assert_eq!(read.samples.len(), 1);
    assert_eq!(read.complete_len, whole_first);
    assert_eq!(
        read.torn,
        Some(TornTail {
            line: 3,
            bytes: bytes.len() - 1 - whole_first
        })
    );
}

#[test]
fn a_damaged_complete_line_is_refused_with_its_number() {
    let mut text = String::from_utf8(journal_of(&[sample("A-01", -30.0)])).unwrap();
    text.push_str("{\"id\":\"A-02\",\"placement\":\"A\"}\n");
    text.push_str(&encode_sample(&sample("A-03", -29.0)).unwrap());
    let e = decode(text.as_bytes()).unwrap_err().to_string();
    assert!(e.starts_with("line 3: "), "{e}");
    assert!(e.contains("joints"), "{e}");
}

#[test]
fn a_header_of_another_format_or_campaignless_is_refused() {
    assert_eq!(decode(b"").unwrap_err(), JournalError::NoHeader);
    assert_eq!(decode(b"{\"format\":").unwrap_err(), JournalError::NoHeader);
    let e = decode(b"{\"format\":\"scpcal.journal/2\",\"campaign\":\"c\",\"pose_convention\":\"trans-rz-ry-rx\"}\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("scpcal.journal/1"), "{e}");
    let e = decode(b"{\"format\":\"scpcal.journal/1\"}\n")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("line 1 (header)"), "{e}");
}

#[test]
fn a_later_line_with_the_same_id_replaces_the_earlier() {
    let bytes = journal_of(&[
        sample("A-01", -30.0),
        sample("A-02", -29.5),
        sample("A-02", -29.4),
    ]);
    let read = decode(&bytes).unwrap();
    assert_eq!(read.samples.len(), 2);
    assert_eq!(read.samples[1].joints[0], -29.4);
}

#[test]
fn encoding_refuses_what_the_reader_would() {
    let mut bad = sample("A-01", f64::NAN);
    assert!(encode_sample(&bad).is_err());
    bad = sample("A\n01", 0.0);
    assert!(encode_sample(&bad).is_err());
}

/// Numbers in 1/64 steps: exact in decimal, so a round trip compares equal bit for bit.
fn exact(range: std::ops::Range<i64>) -> impl Strategy<Value = f64> {
    range.prop_map(|v| v as f64 / 64.0)
}

fn any_sample() -> impl Strategy<Value = SampleFile> {
    (
        "[A-Z]-[0-9]{2}",
        prop::collection::vec(exact(-23_040..23_040), 6),
        prop::array::uniform10(exact(-32_000..32_000)),
        prop::option::of(exact(0..128_000_000_000)),
        prop::option::of(any::<u64>()),
        prop::option::of((
            prop::option::of(exact(-6_400..12_800)),
            prop::option::of(exact(-6_400..12_800)),
        )),
    )
        .prop_map(|(id, joints, p, timestamp, sensor_frame, temperatures)| {
            let yz = |i: usize| Yz([p[2 * i], p[2 * i + 1]]);
            SampleFile {
                placement: id[..1].to_string(),
                id,
                joints,
                points: PointsFile {
                    a: yz(0),
                    bp: yz(1),
                    b: yz(2),
                    cp: yz(3),
                    c: yz(4),
                },
                timestamp,
                sensor_frame,
                sensor_temperatures: temperatures.map(|(internal_c, laser_c)| {
                    crate::format::dataset::SensorTemperaturesFile {
                        internal_c,
                        laser_c,
                    }
                }),
                flange_pose_reported: None,
                raw_profile: None,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn never_panics_on_any_bytes(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = decode(&bytes);
    }

    #[test]
    fn never_panics_after_a_valid_header(tail in prop::collection::vec(any::<u8>(), 0..512)) {
        let mut bytes = JournalHeader::new("c").to_line().into_bytes();
        bytes.extend(tail);
        let _ = decode(&bytes);
    }

    /// A journal cut at any byte reads as exactly the lines completed before the cut: never an
    /// error past the header, never a half-read sample.
    #[test]
    fn a_cut_anywhere_reads_as_the_complete_lines(
        samples in prop::collection::vec(any_sample(), 1..6),
        cut in any::<prop::sample::Index>(),
    ) {
        // Distinct ids, so that every line is its own sample.
        let samples: Vec<SampleFile> = samples
            .into_iter()
            .enumerate()
            .map(|(i, mut s)| { s.id = format!("{}-{i}", s.id); s })
            .collect();
        let bytes = journal_of(&samples);
        let header = JournalHeader::new("000001-default").to_line().len();
        let at = header + cut.index(bytes.len() - header + 1);
        let read = decode(&bytes[..at]).unwrap();
        let complete = bytes[..at].iter().filter(|&&b| b == b'\n').count() - 1;
        prop_assert_eq!(&read.samples[..], &samples[..complete]);
        prop_assert_eq!(read.torn.is_some(), bytes[..at].last() != Some(&b'\n'));
        prop_assert_eq!(read.complete_len, bytes[..read.complete_len].len());
        prop_assert!(read.complete_len == at || read.torn.is_some());
    }

    #[test]
    fn round_trip(samples in prop::collection::vec(any_sample(), 0..6)) {
        let samples: Vec<SampleFile> = samples
            .into_iter()
            .enumerate()
            .map(|(i, mut s)| { s.id = format!("{}-{i}", s.id); s })
            .collect();
        let read = decode(&journal_of(&samples)).unwrap();
        prop_assert_eq!(read.samples, samples);
    }
}

/// `protocol/journal.md`'s example reads as it says: three samples, the fourth line torn.
#[test]
fn the_documented_example_reads_as_documented() {
    let doc = include_str!("../../../protocol/journal.md");
    let block = doc
        .split("```jsonl\n")
        .nth(1)
        .and_then(|rest| rest.split("\n```").next())
        .expect("the example block");
    let read = decode(block.as_bytes()).unwrap();
    assert_eq!(read.header, JournalHeader::new("000001-default"));
    let ids: Vec<&str> = read.samples.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(ids, ["A-01", "A-02", "B-01"]);
    assert_eq!(read.torn.as_ref().map(|t| t.line), Some(5));
    assert!(read.samples[1].flange_pose_reported.is_some());
    assert_eq!(
        read.samples[0]
            .sensor_temperatures
            .and_then(|t| t.internal_c),
        Some(41.87)
    );
    assert_eq!(read.samples[1].sensor_temperatures, None);
    // Every complete line is a sample the dataset reader accepts as well.
    for s in &read.samples {
        assert_eq!(
            decode_sample(0, encode_sample(s).unwrap().trim_end().as_bytes()),
            Ok(s.clone())
        );
    }
}

//! Huge declared lengths and resynchronisation: refused at once, without waiting or
//! allocating, and the next frame or line is found.

use super::*;

/// A sensor header claiming `body_len` bytes of `kind`.
pub(super) fn sensor_header(kind: u8, body_len: u32) -> Vec<u8> {
    let mut h = Vec::with_capacity(12);
    h.extend_from_slice(b"SCPS");
    h.extend_from_slice(&[VERSION, kind, 0, 0]);
    h.extend_from_slice(&body_len.to_le_bytes());
    h
}

pub(super) fn ping(nonce: u32) -> BytesMut {
    let mut b = BytesMut::new();
    SensorCodec::new()
        .encode(&Message::Ping { nonce }, &mut b)
        .expect("encode");
    b
}

pub(super) fn decode_all_sensor(data: &[u8], chunk: usize) -> (Vec<Message>, usize) {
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

//! `protocol/operator.md`'s transcripts and configuration parse as documented (the one
//! transcript reader; `operator_doc.rs` compares the same lines against a live daemon).

use scpcal::daemon::operator::protocol::{parse_request, ErrorCode, Reply, StreamLine};
use scpcal::daemon::operator::OperatorConfig;
use serde_json::Value;

// ---------------------------------------------------------------------------------------------
// The document's examples.

/// `(direction, line)` pairs from the ```transcript blocks of `protocol/operator.md`.
pub fn transcript_lines() -> Vec<(char, String)> {
    let doc = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/operator.md"));
    let mut lines = Vec::new();
    let mut inside = false;
    for line in doc.lines() {
        if line.starts_with("```") {
            inside = line.trim() == "```transcript";
            continue;
        }
        if inside {
            if let Some(rest) = line.strip_prefix("> ") {
                lines.push(('>', rest.to_owned()));
            } else if let Some(rest) = line.strip_prefix("< ") {
                lines.push(('<', rest.to_owned()));
            } else {
                panic!("transcript line without direction: {line}");
            }
        }
    }
    lines
}

#[test]
fn the_documented_transcripts_parse_as_documented() {
    let lines = transcript_lines();
    assert!(lines.len() > 30, "found {} transcript lines", lines.len());
    let (mut requests, mut replies, mut events) = (0, 0, 0);
    for (i, (direction, line)) in lines.iter().enumerate() {
        if *direction == '<' {
            let value: Value = serde_json::from_str(line).expect(line);
            if value.get("event").is_some() {
                StreamLine::parse(line.as_bytes()).expect(line);
                events += 1;
            } else {
                let _: Reply = serde_json::from_str(line).expect(line);
                replies += 1;
            }
            continue;
        }
        requests += 1;
        let parsed = parse_request(line.as_bytes());
        let reply: Reply = match lines.get(i + 1) {
            Some(('<', next)) => serde_json::from_str(next).expect(next),
            _ => panic!("request without reply: {line}"),
        };
        let protocol_error = reply.error.as_ref().is_some_and(|e| {
            matches!(
                e.code,
                ErrorCode::BadJson
                    | ErrorCode::BadRequest
                    | ErrorCode::InvalidUtf8
                    | ErrorCode::UnknownCommand
            )
        });
        match parsed {
            // The server's own errors are documented word for word.
            Err(error) => {
                assert!(protocol_error, "{line} fails to parse: {error:?}");
                assert_eq!(error.into_reply(), reply, "{line}");
            }
            Ok(request) => {
                assert!(!protocol_error, "{line} parses but is documented as bad");
                assert_eq!(request.id, reply.id, "{line}");
            }
        }
    }
    assert!(requests >= 15 && replies >= 15 && events >= 8);
}

#[test]
fn the_documented_configuration_parses_and_is_the_default() {
    let doc = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/operator.md"));
    let start = doc.find("```toml\n").expect("a toml block") + "```toml\n".len();
    let end = start + doc[start..].find("```").expect("block end");
    #[derive(serde::Deserialize)]
    struct File {
        operator: OperatorConfig,
    }
    let file: File = toml::from_str(&doc[start..end]).expect("documented configuration");
    assert_eq!(file.operator, OperatorConfig::default());
}

//! `protocol/mock-cell.md`: its example transcript, replayed against a running mock cell.

use scpcal::cli::mock_cell::control_command;
use scpcal::mock::cell::{MockCell, MockCellConfig};

fn transcript() -> Vec<(String, String)> {
    let doc = include_str!("../../protocol/mock-cell.md");
    let block = doc
        .split("```transcript\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("the document has a transcript block");
    let lines: Vec<&str> = block.lines().filter(|l| !l.trim().is_empty()).collect();
    lines
        .chunks(2)
        .map(|pair| {
            let request = pair[0]
                .strip_prefix("> ")
                .expect("request line starts with `> `");
            let reply = pair
                .get(1)
                .and_then(|l| l.strip_prefix("< "))
                .expect("reply line starts with `< `");
            (request.to_string(), reply.to_string())
        })
        .collect()
}

#[tokio::test]
async fn the_documented_transcript_holds() {
    let cell = MockCell::start(&MockCellConfig::default()).await.unwrap();
    let pairs = transcript();
    assert!(pairs.len() >= 10);
    for (request, expected) in pairs {
        let got = control_command(&request, &cell);
        if expected == "ok" || expected == "err" {
            assert_eq!(
                got.split_whitespace().next(),
                Some(expected.as_str()),
                "`{request}` -> `{got}`"
            );
        } else {
            assert_eq!(got, expected, "`{request}`");
        }
    }
    // The truth reply carries the documented format.
    let truth = control_command("truth", &cell);
    let json: serde_json::Value = serde_json::from_str(truth.strip_prefix("ok ").unwrap()).unwrap();
    assert_eq!(json["format"], "scpcal.truth/1");
    assert_eq!(json["pose_convention"], "trans-rz-ry-rx");
}

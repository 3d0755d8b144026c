//! Tests of `daemon/operator/protocol.rs`.

use super::*;
use crate::daemon::api::{CampaignStatus, Phase};
use proptest::prelude::*;
use serde_json::json;

fn parse(text: &str) -> Result<Request, RequestError> {
    parse_request(text.as_bytes())
}

fn code(text: &str) -> ErrorCode {
    parse(text).expect_err(text).error.code
}

#[test]
fn every_command_name_parses_with_its_fields() {
    let commands = [
        Command::Status,
        Command::Start {
            campaign: Some("default".into()),
        },
        Command::Start { campaign: None },
        Command::Continue,
        Command::Abort,
        Command::Stop,
        Command::Resume,
        Command::Result { campaign: None },
        Command::Accept { force: false },
        Command::Accept { force: true },
        Command::Reject,
        Command::History,
        Command::Rollback {
            calibration: "cal-1".into(),
        },
        Command::Teach {
            placement: "P2".into(),
        },
        Command::Verify,
        Command::Check,
        Command::Unattended { allow: true },
        Command::Unattended { allow: false },
    ];
    let mut names: Vec<&str> = commands.iter().map(Command::name).collect();
    names.dedup();
    names.push(SUBSCRIBE);
    assert_eq!(names, COMMAND_NAMES);
    for command in commands {
        let request = Request {
            id: Some(json!(3)),
            token: Some("secret-secret-secret".into()),
            body: RequestBody::Command(command.clone()),
        };
        let line = request.to_line();
        let parsed = parse_request(&line[..line.len() - 1]).expect("round trip");
        assert_eq!(parsed, request);
    }
}

#[test]
fn id_and_token_are_taken_out_before_the_command() {
    let request =
        parse(r#"{"id":"a7","cmd":"teach","placement":"P1","token":"t"}"#).expect("valid");
    assert_eq!(request.id, Some(json!("a7")));
    assert_eq!(request.token.as_deref(), Some("t"));
    assert_eq!(
        request.body,
        RequestBody::Command(Command::Teach {
            placement: "P1".into()
        })
    );
    let request = parse(r#"{"cmd":"subscribe"}"#).expect("valid");
    assert_eq!(request.body, RequestBody::Subscribe);
    assert_eq!(request.id, None);
}

#[test]
fn each_mistake_gets_its_own_code_and_keeps_the_id() {
    assert_eq!(
        parse_request(b"{\"cmd\":\"st\xffatus\"}")
            .expect_err("bad utf-8")
            .error
            .code,
        ErrorCode::InvalidUtf8
    );
    assert_eq!(code("{\"cmd\":"), ErrorCode::BadJson);
    assert_eq!(code(""), ErrorCode::BadJson);
    assert_eq!(code("[1,2]"), ErrorCode::BadRequest);
    assert_eq!(code("\"status\""), ErrorCode::BadRequest);
    assert_eq!(code(r#"{"id":[1]}"#), ErrorCode::BadRequest);
    assert_eq!(code(r#"{"id":1}"#), ErrorCode::BadRequest);
    assert_eq!(code(r#"{"cmd":5}"#), ErrorCode::BadRequest);
    assert_eq!(code(r#"{"cmd":"status","token":5}"#), ErrorCode::BadRequest);
    assert_eq!(code(r#"{"cmd":"fly"}"#), ErrorCode::UnknownCommand);
    let err = parse(r#"{"id":9,"cmd":"teach"}"#).expect_err("missing field");
    assert_eq!(err.id, Some(json!(9)));
    assert_eq!(err.error.code, ErrorCode::BadRequest);
    assert!(
        err.error.message.contains("placement"),
        "{}",
        err.error.message
    );
    let err = parse(r#"{"id":9,"cmd":"teach","placement":3}"#).expect_err("wrong type");
    assert!(
        err.error.message.contains("string"),
        "{}",
        err.error.message
    );
    let err = parse(r#"{"cmd":"status","speed":3}"#).expect_err("unknown field");
    assert!(err.error.message.contains("speed"), "{}", err.error.message);
    let err = parse(r#"{"cmd":"start","campaign":"a","speed":3}"#).expect_err("unknown");
    assert!(err.error.message.contains("speed"), "{}", err.error.message);
    let err = parse(r#"{"cmd":"subscribe","from":3}"#).expect_err("unknown");
    assert!(err.error.message.contains("from"), "{}", err.error.message);
}

#[test]
fn deep_nesting_and_huge_numbers_are_errors_not_crashes() {
    let deep = "[".repeat(100_000);
    assert_eq!(code(&deep), ErrorCode::BadJson);
    let deep_object = format!("{{\"cmd\":\"status\",\"x\":{}}}", "[".repeat(100_000));
    assert_eq!(code(&deep_object), ErrorCode::BadJson);
    assert_eq!(code(r#"{"id":1e999,"cmd":"status"}"#), ErrorCode::BadJson);
    let request = parse(r#"{"id":123456789012345678901234567890,"cmd":"status"}"#);
    // Too big for an integer, so read as a float: still a number id, echoed as such.
    let id = request.expect("a valid request").id.expect("an id");
    assert!(id.is_f64(), "{id}");
}

#[test]
fn an_unknown_command_name_is_clipped_in_the_message() {
    let long = "x".repeat(10_000);
    let err = parse(&format!(r#"{{"cmd":"{long}"}}"#)).expect_err("unknown");
    assert!(err.error.message.len() < 400, "{}", err.error.message.len());
}

#[test]
fn replies_and_stream_lines_round_trip() {
    let ok = Reply::success(Some(json!(1)), json!({"a": 1}));
    let back: Reply = serde_json::from_slice(&ok.to_line()).expect("reply");
    assert_eq!(back, ok);
    let err = Reply::failure(None, (&EngineError::WrongPhase("measuring".into())).into());
    let text = String::from_utf8(err.to_line()).expect("utf-8");
    assert_eq!(
        text,
        "{\"ok\":false,\"error\":{\"code\":\"wrong_phase\",\"message\":\"measuring\"}}\n"
    );
    let status = Status {
        robot: "ready".into(),
        sensor: "ready".into(),
        campaign: Some(CampaignStatus {
            id: "c1".into(),
            name: "default".into(),
            phase: Phase::Measuring,
            placement: 0,
            placement_name: "P1".into(),
            placements: 3,
            samples: 2,
            planned: 21,
            reason: None,
            prediction: None,
        }),
        active_calibration: None,
        outcomes: Default::default(),
    };
    for line in [
        StreamLine::Status(Box::new(status)),
        StreamLine::Lagged { missed: 12 },
        StreamLine::Shutdown,
        StreamLine::Engine(Event::Sample {
            campaign: "c1".into(),
            id: "s3".into(),
            samples: 3,
            planned: 21,
        }),
    ] {
        let bytes = line.to_line();
        assert_eq!(bytes.last(), Some(&b'\n'));
        let back = StreamLine::parse(&bytes).expect("stream line");
        assert_eq!(back, line);
    }
}

#[test]
fn unknown_error_codes_from_a_newer_server_still_parse() {
    let reply: Reply =
        serde_json::from_str(r#"{"ok":false,"error":{"code":"novel","message":"m"}}"#)
            .expect("reply");
    assert_eq!(
        reply.into_result().expect_err("error").code,
        ErrorCode::Unknown
    );
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = parse_request(&bytes);
    }

    #[test]
    fn json_shaped_text_never_panics(
        text in r#"\{("(id|cmd|token|campaign|placement|calibration)":("[a-z]{0,8}"|-?[0-9]{1,30}|null|true|\[\]|\{\}),?){0,5}\}"#
    ) {
        let _ = parse_request(text.as_bytes());
    }

    #[test]
    fn known_commands_with_junk_ids_never_panic(
        name in proptest::sample::select(COMMAND_NAMES.to_vec()),
        id in any::<i64>(),
        field in "[a-z_]{1,12}",
        value in "[ -~]{0,20}",
    ) {
        let line = json!({"id": id, "cmd": name, field: value}).to_string();
        let _ = parse_request(line.as_bytes());
    }
}

//! The operator server's commands through the test engine: every command round-trips, ids
//! are echoed, a hung or slow engine, and the token.

use crate::harness::fake_engine::*;
use crate::harness::raw::{code, Raw};
use scpcal::daemon::api::{Command, Phase};
use scpcal::daemon::operator::protocol::ErrorCode;
use scpcal::daemon::operator::{serve, OperatorClient, OperatorSettings, ServeError, Token};
use serde_json::{json, Value};
use std::time::Duration;
use tokio::net::TcpListener;

// ---------------------------------------------------------------------------------------------
// Commands.

#[tokio::test]
async fn every_command_round_trips_through_the_engine() {
    let server = start_server(ANSWERS, |_| {}).await;
    let engine = server.engine.clone();
    let mut client = OperatorClient::connect(server.addr).await.expect("connect");

    let status = client.call(Command::Status).await.expect("status");
    assert_eq!(status["active_calibration"], "cal-0002");
    assert_eq!(status["campaign"], Value::Null);
    let started = client
        .call(Command::Start {
            campaign: Some("night".into()),
        })
        .await
        .expect("start");
    assert_eq!(started["campaign"], "c-0001");
    let status = client.call(Command::Status).await.expect("status");
    assert_eq!(status["campaign"]["name"], "night");
    assert_eq!(status["campaign"]["phase"], "measuring");

    assert_eq!(
        refused_code(client.call(Command::Continue).await),
        ErrorCode::WrongPhase
    );
    engine.set_phase(Phase::WaitingForJig);
    assert_eq!(
        client.call(Command::Continue).await.expect("continue"),
        json!({"placement": "P2"})
    );
    assert_eq!(
        refused_code(client.call(Command::Resume).await),
        ErrorCode::WrongPhase
    );
    engine.set_phase(Phase::Paused);
    client.call(Command::Resume).await.expect("resume");
    let teach = client
        .call(Command::Teach {
            placement: "P2".into(),
        })
        .await
        .expect("teach");
    assert_eq!(teach["placement"], "P2");
    assert_eq!(
        client.call(Command::Verify).await.expect("verify")["max_deviation_mm"],
        0.04
    );
    let aborted = client.call(Command::Abort).await.expect("abort");
    assert_eq!(aborted["aborted"], true);
    let result = client
        .call(Command::Result { campaign: None })
        .await
        .expect("result");
    assert_eq!(result["result"]["report"]["sensor"]["z"], 150.04);
    assert_eq!(
        refused_code(
            client
                .call(Command::Result {
                    campaign: Some("c-0404".into())
                })
                .await
        ),
        ErrorCode::NotFound
    );
    assert_eq!(
        client
            .call(Command::Accept { force: true })
            .await
            .expect("accept")["calibration"],
        "cal-0003"
    );
    client.call(Command::Reject).await.expect("reject");
    let history = client.call(Command::History).await.expect("history");
    assert_eq!(history["active"], "cal-0002");
    client
        .call(Command::Rollback {
            calibration: "cal-0001".into(),
        })
        .await
        .expect("rollback");
    assert_eq!(
        refused_code(
            client
                .call(Command::Rollback {
                    calibration: "cal-0999".into()
                })
                .await
        ),
        ErrorCode::NotFound
    );

    // Everything but `status` reached the engine, once each, in order.
    let names: Vec<&str> = engine.received().iter().map(Command::name).collect();
    assert_eq!(
        names,
        [
            "start", "continue", "continue", "resume", "resume", "teach", "verify", "abort",
            "result", "result", "accept", "reject", "history", "rollback", "rollback"
        ]
    );
    server.shutdown().await.expect("clean shutdown");
}

#[tokio::test]
async fn ids_are_echoed_as_sent() {
    let server = start_server(ANSWERS, |_| {}).await;
    let mut raw = Raw::connect(server.addr).await;
    let reply = raw
        .reply(r#"{"id":7,"cmd":"start","campaign":"default"}"#)
        .await;
    assert_eq!(
        reply,
        json!({"id": 7, "ok": true, "result": {"campaign": "c-0001"}})
    );
    let reply = raw.reply(r#"{"id":"abc","cmd":"status"}"#).await;
    assert_eq!(reply["id"], "abc");
    assert_eq!(reply["ok"], true);
    let reply = raw.reply(r#"{"cmd":"status"}"#).await;
    assert!(reply.get("id").is_none(), "{reply}");
    // Requests may be pipelined; replies come in order.
    raw.send(b"{\"id\":1,\"cmd\":\"history\"}\r\n{\"id\":2,\"cmd\":\"verify\"}\n")
        .await;
    assert_eq!(raw.line().await.expect("reply")["id"], 1);
    assert_eq!(raw.line().await.expect("reply")["id"], 2);
}

#[tokio::test]
async fn a_hung_engine_gets_a_timeout_and_status_still_answers() {
    let server = start_server(HUNG, |s| s.engine_timeout = Duration::from_millis(200)).await;
    let mut client = OperatorClient::connect(server.addr).await.expect("connect");
    assert_eq!(
        refused_code(client.call(Command::Verify).await),
        ErrorCode::EngineTimeout
    );
    let status = client.call(Command::Status).await.expect("status");
    assert_eq!(status["robot"], "ready");
}

#[tokio::test]
async fn a_slow_answer_does_not_count_as_the_client_idling() {
    let server = start_server(SLOW, |s| s.idle_timeout = Duration::from_millis(300)).await;
    let mut client = OperatorClient::connect(server.addr).await.expect("connect");
    client.call(Command::Verify).await.expect("slow verify");
    client
        .call(Command::Verify)
        .await
        .expect("the connection is still open");
}

// ---------------------------------------------------------------------------------------------
// Token.

#[tokio::test]
async fn with_a_token_moving_commands_need_it_and_reading_ones_do_not() {
    let server = start_server(ANSWERS, with_token).await;
    let mut raw = Raw::connect(server.addr).await;

    let reply = raw.reply(r#"{"id":1,"cmd":"start"}"#).await;
    assert_eq!(code(&reply), "unauthorized", "{reply}");
    assert_eq!(reply["id"], 1);
    let reply = raw
        .reply(r#"{"cmd":"start","token":"5f0c3e9a1b7d42c8a6e0f1d2c3b4a597"}"#)
        .await;
    assert_eq!(code(&reply), "unauthorized", "{reply}");
    let reply = raw.reply(r#"{"cmd":"start","token":"short"}"#).await;
    assert_eq!(code(&reply), "unauthorized", "{reply}");
    let reply = raw
        .reply(&format!(r#"{{"cmd":"start","token":"{TOKEN}"}}"#))
        .await;
    assert_eq!(reply["ok"], true, "{reply}");

    for request in [
        r#"{"cmd":"continue"}"#,
        r#"{"cmd":"resume"}"#,
        r#"{"cmd":"accept"}"#,
        r#"{"cmd":"reject"}"#,
        r#"{"cmd":"rollback","calibration":"cal-0001"}"#,
        r#"{"cmd":"teach","placement":"P1"}"#,
        r#"{"cmd":"verify"}"#,
    ] {
        let reply = Raw::connect(server.addr).await.reply(request).await;
        assert_eq!(code(&reply), "unauthorized", "{request}: {reply}");
    }
    for request in [
        r#"{"cmd":"status"}"#,
        r#"{"cmd":"result"}"#,
        r#"{"cmd":"history"}"#,
        r#"{"cmd":"abort"}"#,
        r#"{"cmd":"subscribe"}"#,
    ] {
        let reply = Raw::connect(server.addr).await.reply(request).await;
        assert_eq!(reply["ok"], true, "{request}: {reply}");
    }
    // The refused commands never reached the engine.
    let names: Vec<&str> = server.engine.received().iter().map(Command::name).collect();
    assert_eq!(names, ["start", "result", "history", "abort"]);

    // The client library sends the token where it is needed.
    let token = Token::new(TOKEN).expect("token");
    let mut client = OperatorClient::connect(server.addr)
        .await
        .expect("connect")
        .with_token(Some(token));
    client
        .call(Command::Verify)
        .await
        .expect("verify with token");
}

#[tokio::test]
async fn serving_beyond_loopback_without_a_token_is_refused() {
    let listener = TcpListener::bind("0.0.0.0:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (handle, _engine) = spawn_engine(ANSWERS);
    let result = serve(
        listener,
        OperatorSettings::loopback(addr),
        handle,
        std::future::pending::<()>(),
    )
    .await;
    assert!(
        matches!(result, Err(ServeError::NonLoopbackWithoutToken { .. })),
        "{result:?}"
    );
}

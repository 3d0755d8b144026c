//! Hostile input to the operator server: malformed requests, repeated bad requests, an
//! oversized line, silent clients and slowloris, the connection limit, hundreds of connections.

use crate::harness::fake_engine::*;
use crate::harness::raw::{code, Raw};
use scpcal::daemon::api::{Command, Event};
use scpcal::daemon::operator::protocol::StreamLine;
use scpcal::daemon::operator::OperatorClient;
use serde_json::Value;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt};
use tokio::time::timeout;

// ---------------------------------------------------------------------------------------------
// Hostile input.

#[tokio::test]
async fn malformed_requests_get_errors_and_the_connection_goes_on() {
    let server = start_server(ANSWERS, |_| {}).await;
    let mut raw = Raw::connect(server.addr).await;
    let cases: [(&[u8], &str); 9] = [
        (b"status\n", "bad_json"),
        (b"{\"cmd\":\"st\xff\xfeatus\"}\n", "invalid_utf8"),
        (b"\xc3\x28\n", "invalid_utf8"),
        (b"[\"status\"]\n", "bad_request"),
        (b"42\n", "bad_request"),
        (b"{\"cmd\":\"fly\"}\n", "unknown_command"),
        (b"{\"id\":3,\"cmd\":\"teach\"}\n", "bad_request"),
        (b"{\"cmd\":\"teach\",\"placement\":[1]}\n", "bad_request"),
        (b"{\"cmd\":\"status\",\"speed\":100}\n", "bad_request"),
    ];
    for (bytes, expected) in cases {
        raw.send(bytes).await;
        let reply = raw.line().await.expect("an error reply");
        assert_eq!(
            code(&reply),
            expected,
            "{:?}: {reply}",
            String::from_utf8_lossy(bytes)
        );
        assert!(
            reply["error"]["message"]
                .as_str()
                .is_some_and(|m| !m.is_empty()),
            "{reply}"
        );
    }
    // Blank lines are ignored, and the connection still serves.
    raw.send(b"\n\r\n   \n").await;
    let reply = raw.reply(r#"{"id":99,"cmd":"status"}"#).await;
    assert_eq!(reply["id"], 99);
    assert_eq!(reply["ok"], true);
    assert!(server.engine.received().is_empty());
}

#[tokio::test]
async fn repeated_bad_requests_close_the_connection() {
    let server = start_server(ANSWERS, |s| s.max_bad_requests = 3).await;
    let mut raw = Raw::connect(server.addr).await;
    for _ in 0..3 {
        assert_eq!(code(&raw.reply("nonsense").await), "bad_json");
    }
    assert_eq!(code(&raw.reply("nonsense").await), "too_many_errors");
    assert!(raw.closes().await);
    // Others are not affected.
    let reply = Raw::connect(server.addr)
        .await
        .reply(r#"{"cmd":"status"}"#)
        .await;
    assert_eq!(reply["ok"], true);
}

#[tokio::test]
async fn an_oversized_line_is_refused_and_closes_the_connection() {
    let server = start_server(ANSWERS, |s| s.max_line_bytes = 1024).await;
    // A request of exactly the cap is fine.
    let mut raw = Raw::connect(server.addr).await;
    let head = r#"{"cmd":"status","id":""#;
    let filler = "x".repeat(1024 - head.len() - 2);
    let request = format!("{head}{filler}\"}}");
    assert_eq!(request.len(), 1024);
    assert_eq!(raw.reply(&request).await["ok"], true);
    // One byte more is not, and the server says so before closing.
    let mut too_long = vec![b'x'; 5000];
    too_long.push(b'\n');
    raw.send(&too_long).await;
    let reply = raw.line().await.expect("an error line");
    assert_eq!(code(&reply), "too_long", "{reply}");
    assert!(raw.closes().await);
    // Also when the line never ends.
    let mut raw = Raw::connect(server.addr).await;
    raw.send(&vec![b'{'; 3000]).await;
    assert_eq!(code(&raw.line().await.expect("an error line")), "too_long");
    assert!(raw.closes().await);
}

#[tokio::test]
async fn a_silent_client_and_a_slowloris_are_dropped_while_others_are_served() {
    let server = start_server(ANSWERS, |s| s.idle_timeout = Duration::from_millis(300)).await;
    let mut silent = Raw::connect(server.addr).await;
    let slow = Raw::connect(server.addr).await;
    let mut blank = Raw::connect(server.addr).await;
    let (mut slow_reader, mut slow_writer) = (slow.reader, slow.writer);
    let trickle = tokio::spawn(async move {
        // One byte of a never-ending request every 50 ms, until the server hangs up.
        for byte in std::iter::repeat(b'{') {
            if slow_writer.write_all(&[byte]).await.is_err() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    let blank_writer = tokio::spawn(async move {
        for _ in 0..200 {
            if blank.writer.write_all(b"\n").await.is_err() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        blank
    });
    // A well-behaved client is answered meanwhile.
    let mut good = OperatorClient::connect(server.addr).await.expect("connect");
    good.call(Command::History).await.expect("history");

    assert_eq!(
        code(&silent.line().await.expect("error line")),
        "idle_timeout"
    );
    assert!(silent.closes().await);

    let mut line = String::new();
    timeout(PATIENCE, slow_reader.read_line(&mut line))
        .await
        .expect("dropped in time")
        .expect("read");
    let reply: Value = serde_json::from_str(&line).expect("json");
    assert_eq!(code(&reply), "idle_timeout");
    timeout(PATIENCE, trickle)
        .await
        .expect("the trickle notices the close")
        .expect("task");

    let mut blank = timeout(PATIENCE, blank_writer)
        .await
        .expect("blank lines do not keep a connection")
        .expect("task");
    assert_eq!(
        code(&blank.line().await.expect("error line")),
        "idle_timeout"
    );

    // The good client has idled too long itself by now; a new one is served as ever.
    drop(good);
    let mut fresh = OperatorClient::connect(server.addr).await.expect("connect");
    fresh.call(Command::History).await.expect("served");
}

#[tokio::test]
async fn connections_beyond_the_limit_are_told_busy() {
    let server = start_server(ANSWERS, |s| s.max_connections = 2).await;
    let mut first = Raw::connect(server.addr).await;
    let mut second = Raw::connect(server.addr).await;
    assert_eq!(first.reply(r#"{"cmd":"status"}"#).await["ok"], true);
    assert_eq!(second.reply(r#"{"cmd":"status"}"#).await["ok"], true);
    let mut third = Raw::connect(server.addr).await;
    assert_eq!(code(&third.line().await.expect("busy line")), "busy");
    assert!(third.closes().await);
    drop(first);
    let mut fourth = Raw::connect_when_free(server.addr).await;
    assert_eq!(fourth.reply(r#"{"cmd":"history"}"#).await["ok"], true);
    assert_eq!(second.reply(r#"{"cmd":"history"}"#).await["ok"], true);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hundreds_of_connections_leave_the_campaign_and_its_watchers_alone() {
    let server = start_server(ANSWERS, |s| s.max_connections = 4).await;
    let mut watcher = OperatorClient::connect(server.addr)
        .await
        .expect("connect")
        .subscribe()
        .await
        .expect("subscribe");
    assert!(matches!(
        watcher.next().await.expect("status"),
        Some(StreamLine::Status(_))
    ));
    let mut operator = OperatorClient::connect(server.addr).await.expect("connect");
    operator
        .call(Command::Start { campaign: None })
        .await
        .expect("start");
    let mut held = Vec::new();
    for _ in 0..2 {
        let mut raw = Raw::connect(server.addr).await;
        assert_eq!(raw.reply(r#"{"cmd":"status"}"#).await["ok"], true);
        held.push(raw);
    }

    let mut flood = tokio::task::JoinSet::new();
    for _ in 0..200 {
        let addr = server.addr;
        flood.spawn(async move {
            let mut raw = Raw::connect(addr).await;
            let line = raw.line().await;
            line.map(|reply| code(&reply).to_owned())
        });
    }
    // The campaign goes on during the flood, and its watcher sees every sample.
    let engine = server.engine.clone();
    for n in 1..=50 {
        engine.emit(Event::Sample {
            campaign: "c-0001".into(),
            id: format!("s{n}"),
            samples: n,
            planned: 50,
        });
        tokio::task::yield_now().await;
    }
    let mut busy = 0;
    while let Some(outcome) = flood.join_next().await {
        assert_eq!(outcome.expect("task").as_deref(), Some("busy"));
        busy += 1;
    }
    assert_eq!(busy, 200);
    let mut samples = Vec::new();
    while samples.len() < 50 {
        match timeout(PATIENCE, watcher.next()).await.expect("events") {
            Ok(Some(StreamLine::Engine(Event::Sample { samples: n, .. }))) => samples.push(n),
            Ok(Some(StreamLine::Lagged { missed })) => panic!("watcher lagged by {missed}"),
            Ok(Some(_)) => {}
            other => panic!("stream ended: {other:?}"),
        }
    }
    assert_eq!(samples, (1..=50).collect::<Vec<_>>());
    operator
        .call(Command::Abort)
        .await
        .expect("abort still works");
}

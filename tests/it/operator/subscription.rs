//! Subscriptions: the status then events, paced routine progress, a lagging subscriber told
//! what it missed, a subscriber that stops reading dropped.

use crate::harness::fake_engine::*;
use crate::harness::raw::Raw;
use scpcal::daemon::api::{Command, Event, Phase};
use scpcal::daemon::handle::EVENT_BUFFER;
use scpcal::daemon::operator::protocol::StreamLine;
use scpcal::daemon::operator::OperatorClient;
use serde_json::json;
use std::time::Duration;
use tokio::io::AsyncReadExt;
use tokio::time::timeout;

// ---------------------------------------------------------------------------------------------
// Subscription.

#[tokio::test]
async fn subscribers_get_the_status_then_events_and_status_changes() {
    let server = start_server(ANSWERS, |_| {}).await;
    let engine = server.engine.clone();
    let mut raw = Raw::connect(server.addr).await;
    let ack = raw.reply(r#"{"id":5,"cmd":"subscribe"}"#).await;
    assert_eq!(
        ack,
        json!({"id": 5, "ok": true, "result": {"subscribed": true}})
    );
    let first = raw.line().await.expect("status line");
    assert_eq!(first["event"], "status");
    assert_eq!(first["status"]["active_calibration"], "cal-0002");
    let mut other = OperatorClient::connect(server.addr)
        .await
        .expect("connect")
        .subscribe()
        .await
        .expect("subscribe");
    assert!(matches!(
        other.next().await.expect("line"),
        Some(StreamLine::Status(_))
    ));

    // What a subscriber sends is ignored.
    raw.send(b"{\"cmd\":\"abort\"}\ngarbage\xff\n").await;
    let sample = Event::Sample {
        campaign: "c-0001".into(),
        id: "c-0001-s0001".into(),
        samples: 1,
        planned: 4,
    };
    engine.emit(sample.clone());
    let line = raw.line().await.expect("event");
    assert_eq!(
        line,
        json!({"event": "sample", "campaign": "c-0001", "id": "c-0001-s0001", "samples": 1, "planned": 4})
    );
    assert_eq!(
        other.next().await.expect("line"),
        Some(StreamLine::Engine(sample))
    );
    engine.status.send_modify(|s| s.robot = "moving".into());
    let line = raw.line().await.expect("status change");
    assert_eq!(line["event"], "status");
    assert_eq!(line["status"]["robot"], "moving");
    assert!(
        server.engine.received().is_empty(),
        "abort was not executed"
    );

    // At shutdown, subscribers are told and the stream ends.
    let stopping = tokio::spawn(server.shutdown());
    let mut saw_shutdown = false;
    while let Some(line) = timeout(PATIENCE, other.next())
        .await
        .expect("stream ends")
        .expect("line")
    {
        saw_shutdown |= line == StreamLine::Shutdown;
    }
    assert!(saw_shutdown);
    stopping.await.expect("task").expect("clean shutdown");
}

fn sample(n: usize) -> Event {
    Event::Sample {
        campaign: "c-0001".into(),
        id: format!("c-0001-s{n:04}"),
        samples: n,
        planned: 10,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn routine_progress_is_paced_and_everything_else_goes_out_at_once() {
    const INTERVAL: Duration = Duration::from_millis(3000);
    let server = start_server(ANSWERS, |s| s.stream_interval = INTERVAL).await;
    let engine = server.engine.clone();
    let mut raw = Raw::connect(server.addr).await;
    assert_eq!(raw.reply(r#"{"cmd":"subscribe"}"#).await["ok"], true);
    assert_eq!(raw.line().await.expect("status")["event"], "status");

    // A quiet stream's first sample goes out at once...
    engine.emit(sample(1));
    assert_eq!(raw.line().await.expect("sample 1")["samples"], 1);
    // ... the next one, within the interval, waits: not there a second later ...
    let held_at = tokio::time::Instant::now();
    engine.emit(sample(2));
    assert!(
        timeout(Duration::from_millis(1000), raw.line())
            .await
            .is_err(),
        "routine progress within the interval was not held"
    );
    // ... until a phase change, which takes it along, in order, at once.
    engine.emit(Event::Phase {
        campaign: "c-0001".into(),
        phase: Phase::WaitingForJig,
        reason: None,
    });
    let held = raw.line().await.expect("sample 2");
    let phase = raw.line().await.expect("phase");
    assert!(
        held_at.elapsed() < INTERVAL,
        "the phase change waited for the interval"
    );
    assert_eq!(held["samples"], 2);
    assert_eq!(phase["phase"], "waiting_for_jig");

    // Held progress goes out when the interval is over, with only the latest status.
    engine.emit(sample(3));
    engine.status.send_modify(|s| s.robot = "moving".into());
    engine.status.send_modify(|s| s.robot = "connected".into());
    assert!(timeout(Duration::from_millis(1000), raw.line())
        .await
        .is_err());
    assert_eq!(raw.line().await.expect("sample 3")["samples"], 3);
    let status = raw.line().await.expect("status");
    assert_eq!(status["event"], "status");
    assert_eq!(status["status"]["robot"], "connected");
}

#[tokio::test]
async fn a_lagging_subscriber_is_told_what_it_missed() {
    // A single-threaded runtime: while this test sends, the server's connection task cannot
    // run, so the subscriber falls behind by construction.
    let server = start_server(ANSWERS, |_| {}).await;
    let mut subscriber = OperatorClient::connect(server.addr)
        .await
        .expect("connect")
        .subscribe()
        .await
        .expect("subscribe");
    assert!(matches!(
        subscriber.next().await.expect("line"),
        Some(StreamLine::Status(_))
    ));
    let total = 3 * EVENT_BUFFER as u64;
    for n in 0..total {
        server.engine.emit(Event::Sample {
            campaign: "c-0001".into(),
            id: format!("s{n}"),
            samples: n as usize,
            planned: total as usize,
        });
    }
    let (mut missed, mut seen) = (0u64, 0u64);
    while missed + seen < total {
        match timeout(PATIENCE, subscriber.next()).await.expect("lines") {
            Ok(Some(StreamLine::Lagged { missed: n })) => missed += n,
            Ok(Some(StreamLine::Engine(Event::Sample { .. }))) => seen += 1,
            other => panic!("unexpected {other:?}"),
        }
    }
    assert!(missed > 0, "the subscriber should have lagged");
    assert_eq!(missed + seen, total);
    let mut client = OperatorClient::connect(server.addr).await.expect("connect");
    client.call(Command::History).await.expect("served");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_that_stops_reading_is_dropped_and_nobody_waits_for_it() {
    let server = start_server(ANSWERS, |s| {
        s.max_connections = 2;
        s.write_timeout = Duration::from_millis(300);
    })
    .await;
    let mut stalled = Raw::connect(server.addr).await;
    assert_eq!(stalled.reply(r#"{"cmd":"subscribe"}"#).await["ok"], true);
    assert_eq!(stalled.line().await.expect("status")["event"], "status");
    let mut operator = OperatorClient::connect(server.addr).await.expect("connect");

    // Far more than socket buffers hold; the stalled subscriber reads none of it for now.
    let reason = "x".repeat(128 * 1024);
    let count = 400;
    for n in 0..count {
        server.engine.emit(Event::Skipped {
            campaign: "c-0001".into(),
            pose: format!("p{n}"),
            reason: reason.clone(),
        });
    }
    operator
        .call(Command::History)
        .await
        .expect("served meanwhile");
    // The slot of the stalled subscriber frees up once the server gives up on it.
    let mut next = Raw::connect_when_free(server.addr).await;
    assert_eq!(next.reply(r#"{"cmd":"history"}"#).await["ok"], true);

    let mut received = 0usize;
    let mut scratch = vec![0u8; 1 << 16];
    loop {
        match timeout(PATIENCE, stalled.reader.read(&mut scratch))
            .await
            .expect("the stream ends")
        {
            Ok(0) | Err(_) => break,
            Ok(n) => received += n,
        }
    }
    assert!(
        received < count * reason.len(),
        "received {received} bytes: the subscriber was not dropped"
    );
}

//! Hostile operator clients against a RUNNING campaign: the real daemon (`service::run_on`)
//! against a mock cell, a token configured, the default campaign measuring; meanwhile rounds
//! of oversized lines, a slowloris, 300 connections at once, invalid UTF-8, wrong tokens and
//! garbage. Every one must be handled (an error line or a disconnect), and the campaign must
//! end exactly as the same campaign does undisturbed, next to it, on an identical cell.

use crate::harness::live::{run_campaign, LiveDaemon, Options, Outcome};
use crate::harness::raw::{code, Raw};
use scpcal::daemon::api::Phase;
use scpcal::daemon::operator::OperatorConfig;
use serde_json::Value;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt};
use tokio::time::timeout;

const TOKEN: &str = "b1e0c94f7a3d4e28a5f6c7d8e9f0a1b2";
/// Same length as the token, so the comparison cannot fail on the length alone.
const WRONG_TOKEN: &str = "b1e0c94f7a3d4e28a5f6c7d8e9f0a1b3";
const MAX_LINE_BYTES: usize = 4096;
const IDLE_TIMEOUT_MS: u64 = 800;
const MAX_BAD_REQUESTS: u32 = 8;
const MAX_CONNECTIONS: usize = 256;
const FLOOD: usize = 300;
/// What should happen soon; only a failing test waits this long.
const PATIENCE: Duration = Duration::from_secs(20);

fn options() -> Options {
    Options {
        // A cell in which every planned pose passes the quality gate (in those of seeds 1 and
        // 4 one view each is refused, and the campaign skips it).
        seed: 2,
        // Slow enough that the campaign measures for several seconds, so that every round
        // of attacks overlaps it.
        joint_speed_deg_s: 500.0,
        operator: OperatorConfig {
            listen: "127.0.0.1:0".parse().expect("address"),
            max_connections: MAX_CONNECTIONS,
            max_line_bytes: MAX_LINE_BYTES,
            idle_timeout_ms: IDLE_TIMEOUT_MS,
            max_bad_requests: MAX_BAD_REQUESTS,
            ..OperatorConfig::default()
        },
        token: Some(TOKEN.into()),
        ..Options::default()
    }
}

fn is_ok(reply: &Value) -> bool {
    reply["ok"] == Value::Bool(true)
}

/// How the flood's connections were answered.
#[derive(Debug, Default, Clone, Copy)]
struct FloodCounts {
    served: usize,
    busy: usize,
    /// Accepted, but the request came later than the idle timeout (a connection task that a
    /// loaded machine did not schedule in time): told so and closed.
    idle: usize,
}

/// 300 connections at once, each asking for status: served, told busy or timed out; never
/// ignored.
async fn flood(addr: SocketAddr) -> FloodCounts {
    // Each connection asks as soon as it is connected, and every served one then holds its
    // slot for a while, so the connections overlap and the later ones find the slots taken.
    // (No barrier before asking: on a loaded machine the connect phase of 300 connections can
    // outlast the idle timeout, and every accepted connection would be dropped as idle.)
    let mut tasks = Vec::new();
    for k in 0..FLOOD {
        tasks.push(tokio::spawn(async move {
            let mut c = Raw::connect(addr).await;
            c.send(format!("{{\"id\":{k},\"cmd\":\"status\"}}\n").as_bytes())
                .await;
            let reply = c.line().await.expect("a reply, not a silent close");
            if is_ok(&reply) {
                assert_eq!(reply["id"], k, "{reply}");
                assert!(reply["result"]["campaign"].is_object(), "{reply}");
                tokio::time::sleep(Duration::from_millis(1500)).await;
                return FloodCounts {
                    served: 1,
                    ..FloodCounts::default()
                };
            }
            assert!(c.closed().await, "{reply} closes the connection");
            match code(&reply) {
                "busy" => FloodCounts {
                    busy: 1,
                    ..FloodCounts::default()
                },
                "idle_timeout" => FloodCounts {
                    idle: 1,
                    ..FloodCounts::default()
                },
                other => panic!("flood connection {k}: {other}: {reply}"),
            }
        }));
    }
    let mut total = FloodCounts::default();
    for t in tasks {
        let c = t.await.expect("flood connection");
        total.served += c.served;
        total.busy += c.busy;
        total.idle += c.idle;
    }
    total
}

/// A line far over the cap, never ended: `too_long`, then the server closes.
async fn oversized(addr: SocketAddr) {
    let Raw {
        mut reader,
        mut writer,
    } = Raw::connect(addr).await;
    let junk = vec![b'{'; 16 * MAX_LINE_BYTES];
    let writer = async {
        writer.write_all(&junk).await.ok();
    };
    let reply = async {
        let mut line = String::new();
        timeout(PATIENCE, reader.read_line(&mut line))
            .await
            .expect("a reply in time")
            .expect("read");
        serde_json::from_str::<Value>(&line).expect("json")
    };
    let ((), reply) = tokio::join!(writer, reply);
    assert_eq!(code(&reply), "too_long", "{reply}");
}

/// One byte every 100 ms of a valid request: dropped at the idle timeout, not served.
async fn slowloris(addr: SocketAddr) {
    let Raw {
        mut reader,
        mut writer,
    } = Raw::connect(addr).await;
    let started = Instant::now();
    let drip = async {
        for &b in b"{\"id\":1,\"cmd\":\"status\"}\n" {
            tokio::time::sleep(Duration::from_millis(100)).await;
            if writer.write_all(&[b]).await.is_err() {
                return;
            }
        }
    };
    let answer = async {
        let mut line = String::new();
        timeout(PATIENCE, reader.read_line(&mut line))
            .await
            .expect("an answer in time")
            .expect("read");
        serde_json::from_str::<Value>(&line).expect("json")
    };
    let ((), reply) = tokio::join!(drip, answer);
    assert_eq!(code(&reply), "idle_timeout", "{reply}");
    let waited = started.elapsed();
    assert!(
        waited >= Duration::from_millis(IDLE_TIMEOUT_MS) && waited < Duration::from_secs(10),
        "dropped after {waited:?}"
    );
}

/// Not UTF-8: an error, and the connection goes on.
async fn invalid_utf8(addr: SocketAddr) {
    let mut c = Raw::connect(addr).await;
    c.send(b"{\"id\":1,\"cmd\":\"st\xff\xfeatus\"}\n").await;
    let reply = c.line().await.expect("reply");
    assert_eq!(code(&reply), "invalid_utf8", "{reply}");
    c.send(b"\xc3\x28\xa0\xa1\n").await;
    assert_eq!(code(&c.line().await.expect("reply")), "invalid_utf8");
    c.send(b"{\"id\":2,\"cmd\":\"status\"}\n").await;
    let reply = c.line().await.expect("reply");
    assert!(is_ok(&reply) && reply["id"] == 2, "{reply}");
}

/// Commands that move the robot or decide the campaign, with a wrong token or none.
async fn wrong_token(addr: SocketAddr) {
    let mut c = Raw::connect(addr).await;
    for (id, request) in [
        (
            1,
            format!(r#"{{"id":1,"cmd":"continue","token":"{WRONG_TOKEN}"}}"#),
        ),
        (2, r#"{"id":2,"cmd":"start"}"#.to_owned()),
        (
            3,
            format!(r#"{{"id":3,"cmd":"accept","token":"{WRONG_TOKEN}"}}"#),
        ),
        (4, r#"{"id":4,"cmd":"resume","token":""}"#.to_owned()),
        (
            5,
            format!(r#"{{"id":5,"cmd":"verify","token":"{TOKEN}x"}}"#),
        ),
    ] {
        c.send(format!("{request}\n").as_bytes()).await;
        let reply = c.line().await.expect("reply");
        assert_eq!(code(&reply), "unauthorized", "{request}: {reply}");
        assert_eq!(reply["id"], id);
    }
    // Still connected, still able to read status.
    c.send(b"{\"id\":9,\"cmd\":\"status\"}\n").await;
    assert!(is_ok(&c.line().await.expect("reply")));
}

/// Random bytes in lines: an error per line, then the connection is closed for good.
async fn garbage(addr: SocketAddr, seed: u64) {
    let mut c = Raw::connect(addr).await;
    let mut x = seed.max(1);
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut errors = 0;
    loop {
        let len = 1 + (next() % 200) as usize;
        let mut line: Vec<u8> = (0..len)
            .map(|_| next() as u8)
            .map(|b| if b == b'\n' { b'x' } else { b })
            .collect();
        // Never blank (blank lines are skipped, not errors).
        line[0] = b'#';
        line.push(b'\n');
        if !c.send(&line).await {
            break;
        }
        let Some(reply) = c.line().await else { break };
        assert!(!is_ok(&reply), "garbage accepted: {reply}");
        if code(&reply) == "too_many_errors" {
            assert!(c.closed().await, "too_many_errors closes");
            break;
        }
        assert!(
            ["bad_json", "invalid_utf8"].contains(&code(&reply)),
            "{reply}"
        );
        errors += 1;
        assert!(errors <= MAX_BAD_REQUESTS, "never closed");
    }
    assert_eq!(errors, MAX_BAD_REQUESTS);
}

/// One round of every attack but the flood, at once.
async fn round(addr: SocketAddr, seed: u64) {
    tokio::join!(
        oversized(addr),
        slowloris(addr),
        invalid_utf8(addr),
        wrong_token(addr),
        garbage(addr, seed),
    );
}

fn dataset_text(daemon: &LiveDaemon, outcome: &Outcome) -> String {
    let path = daemon
        .state
        .path()
        .join("state/campaigns")
        .join(&outcome.campaign)
        .join("dataset.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    // Everything but the host's receive time of each profile, which differs run to run.
    let mut dataset: serde_json::Value = serde_json::from_str(&text).expect("dataset JSON");
    for sample in dataset["samples"].as_array_mut().expect("samples") {
        sample
            .as_object_mut()
            .expect("a sample")
            .remove("timestamp");
    }
    serde_json::to_string_pretty(&dataset).expect("JSON")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_clients_leave_a_running_campaign_alone() {
    let attacked = LiveDaemon::start(&options()).await;
    let undisturbed = LiveDaemon::start(&options()).await;
    let addr = attacked.addr;

    let progress = AtomicUsize::new(0);
    let calm = AtomicUsize::new(0);
    let finished = Arc::new(AtomicBool::new(false));
    // Rounds of attacks until the campaign has finished measuring, and how many of them ended
    // while it was still measuring.
    let attacks = {
        let finished = finished.clone();
        let progress = &progress;
        async move {
            // From the first saved sample on: the campaign is measuring.
            while progress.load(Ordering::SeqCst) == 0 {
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            // The flood alone first (while it holds every slot, the others would only be
            // told `busy`), then the other attacks, round after round.
            let flood_counts = Some(flood(addr).await);
            let mut during = 0;
            let mut seed = 1;
            while !finished.load(Ordering::SeqCst) {
                round(addr, seed).await;
                seed += 1;
                if !finished.load(Ordering::SeqCst) {
                    during += 1;
                }
            }
            (during, flood_counts)
        }
    };
    let campaign = async {
        let outcome = run_campaign(&attacked, &progress).await;
        finished.store(true, Ordering::SeqCst);
        outcome
    };
    let (outcome, (during, flood_counts), reference) =
        tokio::join!(campaign, attacks, run_campaign(&undisturbed, &calm));

    eprintln!(
        "hostile: {during} rounds during a {:.1} s campaign (undisturbed {:.1} s); flood {:?}",
        outcome.total.as_secs_f64(),
        reference.total.as_secs_f64(),
        flood_counts
    );
    // Every attack was handled while the campaign measured.
    assert!(
        during >= 2,
        "only {during} rounds of attacks overlapped the campaign"
    );
    let flood = flood_counts.expect("the flood ran");
    assert_eq!(flood.served + flood.busy + flood.idle, FLOOD, "{flood:?}");
    assert!(flood.served > 0, "{flood:?}");

    // And the campaign went on as if nothing happened.
    let brief = |o: &Outcome| {
        format!(
            "{:?} {}/{} skipped {:?}",
            o.phase, o.samples, o.planned, o.skipped
        )
    };
    assert_eq!(
        reference.phase,
        Phase::AwaitingDecision,
        "{}",
        brief(&reference)
    );
    assert_eq!(
        outcome.phase,
        Phase::AwaitingDecision,
        "{}",
        brief(&outcome)
    );
    assert_eq!(outcome.planned, 21);
    assert_eq!(outcome.samples, outcome.planned, "{}", brief(&outcome));
    assert!(outcome.skipped.is_empty(), "{}", brief(&outcome));
    assert_eq!(outcome.samples, reference.samples, "{}", brief(&reference));
    assert_eq!(outcome.skipped, reference.skipped);
    // The same cell, the same poses, the same noise: the same samples and the same result.
    assert_eq!(
        dataset_text(&attacked, &outcome),
        dataset_text(&undisturbed, &reference)
    );
    let sensor =
        |o: &Outcome| o.result.as_ref().expect("result")["result"]["report"]["sensor"].clone();
    assert_eq!(sensor(&outcome), sensor(&reference));
    assert!(sensor(&outcome)["x"].is_number(), "{}", sensor(&outcome));

    // The daemon still serves operators normally afterwards.
    let status = attacked
        .client()
        .await
        .call(scpcal::daemon::api::Command::Status)
        .await
        .expect("status after the attacks");
    assert_eq!(status["campaign"]["phase"], "awaiting_decision");
    attacked.stop().await;
    undisturbed.stop().await;
}

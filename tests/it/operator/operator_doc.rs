//! `protocol/operator.md`'s examples against the real engine: a daemon on the mock cell runs
//! campaigns (a retake, a skipped pose, a restart and resume, an accept, a verify, a reject,
//! an abort), every reply and event it sends is kept, and each documented example must have
//! the shape of the live one: the same members, recursively, with values of the same JSON
//! type (`null` stands for any type: optional members are documented either way).
//!
//! [`EXAMPLES`] has one entry per documented example. A new command or event documented in
//! `operator.md` fails [`the_documented_examples_are_what_the_daemon_sends`] until it has an
//! entry here and the scenario produces it.

use crate::harness::raw::Raw;
use crate::harness::{config, start_cell, Daemon, RobotLink, PATIENCE, QUICK};
use crate::operator::transcripts::transcript_lines;
use scpcal::core::jig::StringId;
use scpcal::daemon::operator::protocol::StreamLine;
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet};
use std::net::SocketAddr;
use std::os::unix::fs::PermissionsExt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::AsyncBufReadExt;

/// The token of the document's transcript.
const TOKEN: &str = "5f0c3e9a1b7d42c8a6e0f1d2c3b4a596";

/// One documented example: `reply:<cmd>` (a successful reply to that command),
/// `error:<code>` (a refusal) or `event:<name>` (a subscription line); `cut` lists the
/// paths (dot-separated, from the line's top) where the document shows only some of the
/// members (each shown one must still be there, with its shape).
struct Example {
    key: &'static str,
    cut: &'static [&'static str],
}

const fn whole(key: &'static str) -> Example {
    Example { key, cut: &[] }
}

const EXAMPLES: &[Example] = &[
    whole("reply:status"),
    whole("reply:start"),
    whole("reply:continue"),
    whole("reply:teach"),
    whole("reply:resume"),
    Example {
        key: "reply:result",
        cut: &["result.result.report"],
    },
    whole("reply:accept"),
    whole("reply:reject"),
    whole("reply:history"),
    whole("reply:rollback"),
    whole("reply:verify"),
    whole("reply:abort"),
    whole("reply:check"),
    whole("reply:unattended"),
    whole("reply:stop"),
    whole("reply:subscribe"),
    whole("error:unauthorized"),
    whole("error:wrong_phase"),
    whole("error:bad_json"),
    whole("error:bad_request"),
    whole("error:unknown_command"),
    whole("event:status"),
    whole("event:phase"),
    whole("event:sample"),
    whole("event:retake"),
    whole("event:skipped"),
    whole("event:prediction"),
    whole("event:device"),
    whole("event:result"),
    whole("event:lagged"),
    whole("event:shutdown"),
];

/// A documented request and the reply shown after it.
struct Exchange {
    request: String,
    reply: Value,
}

/// The `transcript` blocks (read by [`transcript_lines`]): the exchanges, and the server lines
/// shown without a request.
fn documented() -> (Vec<Exchange>, Vec<Value>) {
    let (mut exchanges, mut alone) = (Vec::new(), Vec::new());
    let mut request: Option<String> = None;
    for (direction, line) in transcript_lines() {
        if direction == '>' {
            request = Some(line);
            continue;
        }
        let value: Value = serde_json::from_str(&line).unwrap_or_else(|e| panic!("{line}: {e}"));
        match request.take() {
            Some(request) => exchanges.push(Exchange {
                request,
                reply: value,
            }),
            None => alone.push(value),
        }
    }
    (exchanges, alone)
}

/// The key a line is filed under (see [`Example`]); `cmd` is the request's, if any.
fn key_of(line: &Value, cmd: Option<&str>) -> Option<String> {
    if let Some(event) = line.get("event").and_then(Value::as_str) {
        return Some(format!("event:{event}"));
    }
    if let Some(code) = line.pointer("/error/code").and_then(Value::as_str) {
        return Some(format!("error:{code}"));
    }
    match (line.get("ok"), cmd) {
        (Some(Value::Bool(true)), Some(cmd)) => Some(format!("reply:{cmd}")),
        _ => None,
    }
}

/// The documented example of each key (the first one shown).
fn documented_examples() -> BTreeMap<String, Value> {
    let (exchanges, alone) = documented();
    let mut out = BTreeMap::new();
    for e in &exchanges {
        let cmd = serde_json::from_str::<Value>(&e.request)
            .ok()
            .and_then(|r| r.get("cmd").and_then(Value::as_str).map(str::to_string));
        if let Some(key) = key_of(&e.reply, cmd.as_deref()) {
            out.entry(key).or_insert_with(|| e.reply.clone());
        }
    }
    for line in alone {
        // Closing errors and the invalid-UTF-8 reply come from the server's own tests
        // (`operator.rs`); only events are kept from the request-less lines.
        if line.get("event").is_some() {
            let key = key_of(&line, None).expect("an event");
            out.entry(key).or_insert(line);
        }
    }
    out
}

/// How `doc` differs in shape from `live`, as a list of `path: what` lines.
fn shape_differences(path: &str, doc: &Value, live: &Value, cut: &[&str], out: &mut Vec<String>) {
    let here = |p: &str| {
        if path.is_empty() {
            p.to_string()
        } else {
            format!("{path}.{p}")
        }
    };
    match (doc, live) {
        (Value::Null, _) | (_, Value::Null) => {}
        (Value::Object(d), Value::Object(l)) => {
            let (dk, lk): (BTreeSet<_>, BTreeSet<_>) = (d.keys().collect(), l.keys().collect());
            for k in dk.difference(&lk) {
                out.push(format!("{}: documented, not sent", here(k)));
            }
            if !cut.contains(&path) {
                for k in lk.difference(&dk) {
                    out.push(format!("{}: sent, not documented", here(k)));
                }
            }
            for k in dk.intersection(&lk) {
                shape_differences(&here(k), &d[*k], &l[*k], cut, out);
            }
        }
        (Value::Array(d), Value::Array(l)) => {
            if let Some(first) = l.first() {
                for (i, item) in d.iter().enumerate() {
                    shape_differences(&format!("{path}[{i}]"), item, first, cut, out);
                }
            }
        }
        (d, l) if kind(d) == kind(l) => {}
        (d, l) => out.push(format!("{path}: documented {}, sent {}", kind(d), kind(l))),
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Leaves that are not null: of two live lines of one key, the fuller is kept.
fn fullness(v: &Value) -> usize {
    match v {
        Value::Null => 0,
        Value::Object(m) => m.values().map(fullness).sum::<usize>() + 1,
        Value::Array(a) => a.iter().map(fullness).sum::<usize>() + 1,
        _ => 1,
    }
}

/// Every live line, by key.
#[derive(Default)]
struct Live(BTreeMap<String, Value>);

impl Live {
    fn keep(&mut self, key: String, line: Value) {
        let fuller = self
            .0
            .get(&key)
            .is_none_or(|old| fullness(&line) > fullness(old));
        if fuller {
            self.0.insert(key, line);
        }
    }
}

/// A connection that asks and files every reply.
struct Operator {
    raw: Raw,
    id: u64,
}

impl Operator {
    async fn connect(addr: SocketAddr) -> Operator {
        Operator {
            raw: Raw::connect(addr).await,
            id: 100,
        }
    }

    /// Sends `cmd` with `args` and the token; the successful reply is filed in `live`.
    async fn ask(&mut self, live: &mut Live, cmd: &str, args: Value) -> Value {
        self.id += 1;
        let mut request = json!({"id": self.id, "cmd": cmd, "token": TOKEN});
        if let (Some(r), Value::Object(a)) = (request.as_object_mut(), args) {
            r.extend(a);
        }
        let reply = self.raw.reply(&request.to_string()).await;
        assert_eq!(reply["ok"], true, "{cmd}: {reply}");
        live.keep(format!("reply:{cmd}"), reply.clone());
        reply
    }
}

/// A subscription read in the background; every line is kept.
struct Stream {
    lines: Arc<Mutex<Vec<Value>>>,
    cursor: usize,
    task: tokio::task::JoinHandle<()>,
}

impl Stream {
    async fn open(addr: SocketAddr, live: &mut Live) -> Stream {
        let mut raw = Raw::connect(addr).await;
        let ack = raw.reply(r#"{"id":1,"cmd":"subscribe"}"#).await;
        assert_eq!(ack["result"]["subscribed"], true, "{ack}");
        live.keep("reply:subscribe".into(), ack);
        let lines = Arc::new(Mutex::new(Vec::new()));
        let sink = lines.clone();
        // The whole connection moves into the task: dropping the write half would end the
        // subscription (the server reads the half-close as the peer leaving).
        let Raw { mut reader, writer } = raw;
        let task = tokio::spawn(async move {
            let _open = writer;
            let mut text = String::new();
            loop {
                text.clear();
                match reader.read_line(&mut text).await {
                    Ok(0) | Err(_) => return,
                    Ok(_) => {
                        let line: Value = serde_json::from_str(&text).expect("a JSON line");
                        sink.lock().unwrap().push(line);
                    }
                }
            }
        });
        Stream {
            lines,
            cursor: 0,
            task,
        }
    }

    /// Waits (bounded) for the next line after the last one found that matches `want`.
    async fn wait(&mut self, what: &str, want: impl Fn(&Value) -> bool) -> Value {
        let deadline = tokio::time::Instant::now() + PATIENCE;
        loop {
            {
                let lines = self.lines.lock().unwrap();
                if let Some(i) = (self.cursor..lines.len()).find(|i| want(&lines[*i])) {
                    self.cursor = i + 1;
                    return lines[i].clone();
                }
            }
            if tokio::time::Instant::now() >= deadline {
                let lines = self.lines.lock().unwrap();
                let seen: Vec<String> = lines.iter().map(Value::to_string).collect();
                panic!(
                    "waited too long for {what}; the stream said:\n{}",
                    seen.join("\n")
                );
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    async fn phase(&mut self, phases: &[&str]) -> String {
        let line = self
            .wait(&format!("phase {phases:?}"), |l| {
                l["event"] == "phase" && phases.iter().any(|p| l["phase"] == *p)
            })
            .await;
        line["phase"].as_str().unwrap().to_string()
    }

    /// Files every line seen in `live`, once the stream has ended.
    async fn file(self, live: &mut Live) {
        let _ = tokio::time::timeout(PATIENCE, self.task).await;
        for line in self.lines.lock().unwrap().iter() {
            if let Some(key) = key_of(line, None) {
                live.keep(key, line.clone());
            }
        }
    }
}

/// Moves the jig and continues until the campaign waits for a decision.
async fn drive(
    events: &mut Stream,
    op: &mut Operator,
    live: &mut Live,
    cell: &scpcal::mock::cell::MockCell,
) {
    loop {
        let phase = events
            .phase(&["waiting_for_jig", "awaiting_decision", "paused", "failed"])
            .await;
        match phase.as_str() {
            "waiting_for_jig" => {
                cell.next_placement().expect("a further placement");
                op.ask(live, "continue", json!({})).await;
            }
            "awaiting_decision" => return,
            other => panic!("the campaign stopped: {other}"),
        }
    }
}

/// Runs the scenario and returns every reply and event the daemon sent, by key.
async fn live_lines() -> Live {
    let mut live = Live::default();
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let token_file = dir.path().join("operator.token");
    std::fs::write(&token_file, TOKEN).unwrap();
    std::fs::set_permissions(&token_file, std::fs::Permissions::from_mode(0o600)).unwrap();
    let mut raw = config(&cell, &dir.path().join("state"), RobotLink::Tcp);
    raw.operator.token_file = Some(token_file);
    let daemon = Daemon::start(raw.clone()).await;
    let mut events = Stream::open(daemon.addr, &mut live).await;
    let mut op = Operator::connect(daemon.addr).await;

    // Idle: status, teach, and every documented refusal, sent as the document shows it.
    op.ask(&mut live, "status", json!({})).await;
    op.ask(&mut live, "teach", json!({"placement": "P2"})).await;
    op.ask(&mut live, "check", json!({})).await;
    op.ask(&mut live, "stop", json!({})).await;
    for e in documented().0 {
        if e.reply["ok"] == false {
            let reply = op.raw.reply(&e.request).await;
            if let Some(key) = key_of(&reply, None) {
                live.keep(key, reply);
            }
        }
    }

    // Trigger 2 misses a string (pose 2 is retaken); triggers 4 to 6 too (pose 3 is skipped).
    let faults = cell.sensor.faults();
    let switch = faults.clone();
    let triggers = Arc::new(AtomicU64::new(0));
    let counted = triggers.clone();
    faults.on_trigger(Some(Box::new(move |_| {
        let n = counted.fetch_add(1, Ordering::SeqCst) + 1;
        switch.missing_string(matches!(n, 2 | 4..=6).then_some(StringId::B));
    })));
    op.ask(&mut live, "start", json!({"campaign": QUICK})).await;
    events.phase(&["waiting_for_jig"]).await;
    op.ask(&mut live, "status", json!({})).await;
    faults.on_trigger(None);
    faults.missing_string(None);
    cell.next_placement().expect("placement 2");
    op.ask(&mut live, "continue", json!({})).await;
    // Stopped after the first sample of placement 2; started again, the campaign resumes.
    events
        .wait("a sample of placement 2", |l| {
            l["event"] == "sample" && l["samples"].as_u64() >= Some(3)
        })
        .await;
    daemon.stop().await;
    events.file(&mut live).await;

    let daemon = Daemon::start(raw.clone()).await;
    let mut events = Stream::open(daemon.addr, &mut live).await;
    let mut op = Operator::connect(daemon.addr).await;
    op.ask(&mut live, "resume", json!({})).await;
    drive(&mut events, &mut op, &mut live, &cell).await;
    op.ask(&mut live, "result", json!({})).await;
    // Forced: whether this short campaign passes `[acceptance]` is not what is shown here.
    let accepted = op.ask(&mut live, "accept", json!({"force": true})).await;
    let calibration = accepted["result"]["calibration"]
        .as_str()
        .unwrap()
        .to_string();
    op.ask(&mut live, "history", json!({})).await;
    op.ask(&mut live, "rollback", json!({"calibration": calibration}))
        .await;
    op.ask(&mut live, "verify", json!({})).await;
    op.ask(&mut live, "unattended", json!({"allow": true}))
        .await;

    // A second campaign is rejected, a third aborted (the jig back at the first placement).
    assert!(cell.move_jig_to(0));
    op.ask(&mut live, "start", json!({"campaign": QUICK})).await;
    drive(&mut events, &mut op, &mut live, &cell).await;
    op.ask(&mut live, "reject", json!({})).await;
    assert!(cell.move_jig_to(0));
    op.ask(&mut live, "start", json!({"campaign": QUICK})).await;
    events.wait("a sample", |l| l["event"] == "sample").await;
    op.ask(&mut live, "abort", json!({})).await;
    daemon.stop().await;
    events.file(&mut live).await;

    // `lagged` is the server's own line (a subscriber that fell behind), as it encodes it.
    let lagged = StreamLine::Lagged { missed: 12 }.to_line();
    live.keep(
        "event:lagged".into(),
        serde_json::from_slice(&lagged).unwrap(),
    );
    live
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_documented_examples_are_what_the_daemon_sends() {
    let doc = documented_examples();
    let live = live_lines().await;
    // What the daemon sent, one line per key, for whoever updates the document.
    let sent: Vec<String> = live.0.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let _ = std::fs::write(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/target/operator-live-lines.txt"
        ),
        sent.join("\n") + "\n",
    );
    let mut problems = Vec::new();
    let table: BTreeSet<&str> = EXAMPLES.iter().map(|e| e.key).collect();
    for key in doc.keys().filter(|k| !table.contains(k.as_str())) {
        problems.push(format!(
            "{key}: documented, but this test's table has no entry"
        ));
    }
    for example in EXAMPLES {
        let sent = live.0.get(example.key);
        let Some(shown) = doc.get(example.key) else {
            problems.push(format!(
                "{}: not documented; the daemon sends {}",
                example.key,
                sent.map_or("nothing".into(), Value::to_string)
            ));
            continue;
        };
        let Some(sent) = sent else {
            problems.push(format!("{}: the scenario never produced it", example.key));
            continue;
        };
        // `id` echoes the request's, whatever its type, and is left out by errors that close.
        let without_id = |v: &Value| {
            let mut v = v.clone();
            if let Some(m) = v.as_object_mut() {
                m.remove("id");
            }
            v
        };
        let mut differences = Vec::new();
        shape_differences(
            "",
            &without_id(shown),
            &without_id(sent),
            example.cut,
            &mut differences,
        );
        for d in differences {
            problems.push(format!("{}: {d}\n    sent: {sent}", example.key));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_shape_comparison_finds_what_differs() {
    let doc = json!({"a": 1, "b": {"c": "x", "d": [1.5]}, "e": null});
    let same = json!({"a": 2, "b": {"c": "y", "d": [2, 3]}, "e": {"f": 1}});
    let mut out = Vec::new();
    shape_differences("", &doc, &same, &[], &mut out);
    assert!(out.is_empty(), "{out:?}");
    let other = json!({"a": "1", "b": {"c": "x", "d": [true], "g": 1}, "e": null});
    shape_differences("", &doc, &other, &[], &mut out);
    assert_eq!(
        out,
        [
            "a: documented a number, sent a string",
            "b.g: sent, not documented",
            "b.d[0]: documented a number, sent a boolean",
        ]
    );
    out.clear();
    shape_differences("", &doc, &other, &["b"], &mut out);
    assert_eq!(out.len(), 2, "a cut object may leave members out: {out:?}");
}

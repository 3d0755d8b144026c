//! The daemon end to end over real sockets against the mock cell: full campaigns over TCP and
//! over a pseudo-terminal serial link, operator mistakes mid-campaign, abort mid-move,
//! accept/rollback history, SIGTERM mid-move, systemd notifications, the example
//! configuration and `scpcal demo`.

use super::daemon_harness::*;
use scpcal::daemon::api::{Command, Event, Phase};
use scpcal::daemon::operator::ClientError;
use scpcal::daemon::store::CalibrationRecord;
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};

/// Runs the default campaign to the decision, checks the disk, the result against the mock's
/// ground truth, and accepts it. Returns the campaign id.
pub(super) async fn full_campaign(cell: &scpcal::mock::cell::MockCell, daemon: &Daemon) -> String {
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    assert_eq!(
        cell.robot.counters().moves_received,
        0,
        "nothing moves before start"
    );
    let before = status(&mut control).await;
    assert_eq!(before.campaign, None);
    let started = control
        .call(Command::Start { campaign: None })
        .await
        .unwrap();
    let id = started["campaign"].as_str().unwrap().to_string();
    assert_eq!(drive(&mut events, &mut control, cell).await, End::Decision);

    let now = status(&mut control).await;
    assert_eq!(
        (now.robot.as_str(), now.sensor.as_str()),
        ("connected", "connected")
    );
    let campaign = now.campaign.expect("a campaign");
    assert_eq!(campaign.phase, Phase::AwaitingDecision);
    let (record, dataset) = on_disk(&daemon.state_dir, &id);
    let saved: BTreeSet<String> = events.saved.iter().cloned().collect();
    assert_eq!(
        sample_ids(&dataset),
        saved,
        "disk holds exactly what was reported"
    );
    assert_eq!(
        saved.len() + record.skipped.len(),
        21,
        "every pose measured or skipped"
    );
    assert!(saved.len() >= 18, "few skips: {:?}", record.skipped);

    let result = control
        .call(Command::Result { campaign: None })
        .await
        .unwrap();
    let found = result_sensor(&result);
    let truth = cell.truth().sensor;
    let d_pos =
        ((found.x - truth.x).powi(2) + (found.y - truth.y).powi(2) + (found.z - truth.z).powi(2))
            .sqrt();
    assert!(
        d_pos < 1.0,
        "SCP origin off by {d_pos} mm: {found:?} vs {truth:?}"
    );
    for (f, t) in [
        (found.rx, truth.rx),
        (found.ry, truth.ry),
        (found.rz, truth.rz),
    ] {
        assert!((f - t).abs() < 0.2, "{found:?} vs {truth:?}");
    }
    // The result carries its verdict, with the human report beside it; a failing one is
    // refused without --force and the history records the forcing.
    let verdict = result["result"]["report"]["verdict"]["verdict"]
        .as_str()
        .expect("the result carries a verdict")
        .to_string();
    assert!(
        result["report_text"]
            .as_str()
            .is_some_and(|t| t.contains(&format!("verdict: {verdict}"))),
        "{}",
        result["report_text"]
    );
    let passed = verdict == "pass";
    if !passed {
        let refused = control
            .call(Command::Accept { force: false })
            .await
            .expect_err("a failing result is refused");
        assert!(
            refused.to_string().contains("fails its verdict"),
            "{refused}"
        );
    }
    let accepted = control
        .call(Command::Accept { force: !passed })
        .await
        .unwrap();
    let history = control.call(Command::History).await.unwrap();
    assert_eq!(history["active"], accepted["calibration"]);
    assert_eq!(history["calibrations"][0]["verdict"], verdict.as_str());
    assert_eq!(history["calibrations"][0]["forced"], !passed);
    id
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_campaign_over_tcp_finds_the_true_sensor_pose() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let mut raw = config(&cell, dir.path(), RobotLink::Tcp);
    // A kinematic parameter as well, which the accepted calibration must carry.
    raw.estimator.params.push("alpha4".into());
    let daemon = Daemon::start(raw).await;
    full_campaign(&cell, &daemon).await;
    daemon.stop().await;

    let active: CalibrationRecord =
        serde_json::from_slice(&std::fs::read(dir.path().join("active.json")).unwrap()).unwrap();
    let robot = active
        .robot
        .expect("active.json names the identified robot parameters");
    assert_eq!(robot.len(), 1, "{robot:?}");
    let alpha4 = &robot[0];
    assert_eq!(
        (alpha4.name.as_str(), alpha4.unit.as_str()),
        ("alpha4", "deg")
    );
    let truth = cell.truth().robot[3].alpha;
    assert!(
        (alpha4.value - truth).abs() < 0.3,
        "alpha4 {} vs true {truth}",
        alpha4.value
    );
    assert!(alpha4.std.is_some_and(|s| s > 0.0 && s < 0.3), "{alpha4:?}");
    let summary = active.summary.expect("active.json has the summary");
    assert!(summary.samples_used >= 18, "{summary:?}");
    assert!(
        summary.rms_mm.is_some_and(|r| r > 0.0 && r < 0.2),
        "{summary:?}"
    );
    assert!(active.t_flange_sensor_std.is_some());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_campaign_over_a_pseudo_terminal_serial_link() {
    let cell = start_cell(3000.0, true).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Pty)).await;
    full_campaign(&cell, &daemon).await;
    assert_eq!(
        cell.robot.counters().connections,
        1,
        "only the pty link served the robot protocol"
    );
    daemon.stop().await;
}

/// Whoever hears an event and then asks for the status sees what the event announced: the
/// status is published before the event is sent. The engine runs on a thread of its own, so
/// an operator can be quicker than the engine's next step; the opposite order failed a full
/// campaign test once on a loaded machine, but the gap is microseconds, so this test catches
/// a regression only sometimes. The order itself is by construction (`Engine::announce`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_status_already_shows_what_an_event_announced() {
    let (cell, _dir, daemon) = cell_and_daemon(|_| {}).await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    let id = start_named(&mut control, QUICK).await;
    let (mut samples_checked, mut phases_checked) = (0, 0);
    loop {
        let event = events.next().await.expect("the event stream");
        let now = status(&mut control).await;
        let campaign = now.campaign.expect("a campaign in the status");
        assert_eq!(campaign.id, id);
        match event {
            Event::Sample { samples, .. } => {
                // Samples only grow: at least as many as the event announced.
                assert!(
                    campaign.samples >= samples,
                    "event: {samples} samples, status: {}",
                    campaign.samples
                );
                samples_checked += 1;
            }
            // Phases that wait for the operator cannot have moved on yet.
            Event::Phase { phase, .. }
                if matches!(phase, Phase::WaitingForJig | Phase::AwaitingDecision) =>
            {
                assert_eq!(campaign.phase, phase);
                phases_checked += 1;
                if phase == Phase::AwaitingDecision {
                    break;
                }
                cell.next_placement().expect("a further placement");
                control.call(Command::Continue).await.expect("continue");
            }
            Event::Phase {
                phase: phase @ (Phase::Paused | Phase::Failed | Phase::Aborted),
                reason,
                ..
            } => panic!("the campaign stopped: {phase:?} {reason:?}"),
            _ => {}
        }
    }
    assert!(samples_checked > 0 && phases_checked > 1);
    daemon.stop().await;
}

/// One raw request line and its reply, parsed.
async fn raw_exchange(
    reader: &mut BufReader<tokio::net::tcp::OwnedReadHalf>,
    writer: &mut tokio::net::tcp::OwnedWriteHalf,
    line: &[u8],
) -> Value {
    writer.write_all(line).await.unwrap();
    writer.write_all(b"\n").await.unwrap();
    let mut reply = String::new();
    tokio::time::timeout(PATIENCE, reader.read_line(&mut reply))
        .await
        .expect("a reply in time")
        .unwrap();
    serde_json::from_str(&reply).unwrap_or_else(|e| panic!("reply {reply:?}: {e}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn operator_mistakes_mid_campaign_are_answered_and_change_nothing() {
    // Slow motion, so that the mistakes all arrive while the robot moves to the second pose.
    let cell = start_cell(100.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    start_named(&mut control, QUICK).await;
    events.samples(1).await;
    let moves = cell.robot.counters().moves_received;

    let stream = tokio::net::TcpStream::connect(daemon.addr).await.unwrap();
    let (read, mut write) = stream.into_split();
    let mut read = BufReader::new(read);
    let cases: &[(&[u8], &str)] = &[
        (b"status", "bad_json"),
        (b"[\"status\"]", "bad_request"),
        (b"{\"id\": 1, \"cmd\": \"fly\"}", "unknown_command"),
        (b"{\"id\": 2, \"cmd\": \"teach\"}", "bad_request"),
        (
            b"{\"id\": 3, \"cmd\": \"start\", \"speed\": 100}",
            "bad_request",
        ),
        (b"{\"id\": 4, \"cmd\": \"status\"}\xff\xfe", "invalid_utf8"),
        (b"{\"id\": 5, \"cmd\": \"continue\"}", "wrong_phase"),
        (b"{\"id\": 6, \"cmd\": \"start\"}", "wrong_phase"),
        (b"{\"id\": 7, \"cmd\": \"accept\"}", "wrong_phase"),
        (b"{\"id\": 8, \"cmd\": \"resume\"}", "wrong_phase"),
        (b"{\"id\": 9, \"cmd\": \"verify\"}", "wrong_phase"),
        (
            b"{\"id\": 10, \"cmd\": \"rollback\", \"calibration\": \"x\"}",
            "wrong_phase",
        ),
    ];
    for (line, code) in cases {
        let reply = raw_exchange(&mut read, &mut write, line).await;
        assert_eq!(reply["ok"], false, "{reply}");
        assert_eq!(
            reply["error"]["code"],
            *code,
            "{}: {reply}",
            String::from_utf8_lossy(line)
        );
    }
    // The connection is still usable, the campaign is still measuring and nothing extra moved.
    let reply = raw_exchange(&mut read, &mut write, b"{\"id\": 11, \"cmd\": \"status\"}").await;
    assert_eq!(reply["ok"], true, "{reply}");
    assert_eq!(reply["result"]["campaign"]["phase"], "measuring", "{reply}");
    assert!(cell.robot.counters().moves_received <= moves + 1);
    events.samples(2).await;
    let id = status(&mut control).await.campaign.unwrap().id;
    control.call(Command::Abort).await.unwrap();
    let (_, dataset) = on_disk(&daemon.state_dir, &id);
    assert_eq!(sample_ids(&dataset).len(), events.saved.len());
    daemon.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abort_mid_move_sends_stop_and_keeps_every_sample() {
    // Slow motion: a wrist move of 10 degrees takes about a second.
    let cell = start_cell(100.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    let id = start_named(&mut control, QUICK).await;
    events.samples(1).await;
    let robot = cell.robot.clone();
    until("the next move", || robot.with_state(|s| s.in_motion())).await;
    let stops_before = cell.robot.counters().stops;
    let asked = tokio::time::Instant::now();
    let reply = control.call(Command::Abort).await.unwrap();
    assert_eq!(reply["aborted"], true);
    assert_eq!(reply["stop_sent"], true, "{reply}");
    let counters = cell.robot.counters();
    assert!(counters.stops > stops_before, "STOP reached the controller");
    assert!(counters.last_stop_at.unwrap() >= asked);
    assert!(
        !cell.robot.with_state(|s| s.in_motion()),
        "the robot stands still"
    );
    let still = NoMotionWindow::open(&cell, "after abort");
    let (phase, _) = events.phase(|p| p == Phase::Aborted).await;
    assert_eq!(phase, Phase::Aborted);
    let (record, dataset) = on_disk(&daemon.state_dir, &id);
    assert_eq!(record.phase, Phase::Aborted);
    let saved: BTreeSet<String> = events.saved.iter().cloned().collect();
    assert!(!saved.is_empty());
    assert_eq!(sample_ids(&dataset), saved, "every sample taken is kept");
    // Nothing moves after the abort, until the operator's next command.
    still.close(&cell);
    // A new campaign may start after an abort.
    start_named(&mut control, QUICK).await;
    control.call(Command::Abort).await.unwrap();
    daemon.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn accept_then_rollback_keeps_the_whole_history() {
    let (cell, dir, daemon) = cell_and_daemon(|_| {}).await;
    let mut control = daemon.client().await;
    let mut calibrations = Vec::new();
    for round in 0..2 {
        let mut events = daemon.events().await;
        start_named(&mut control, QUICK).await;
        assert_eq!(drive(&mut events, &mut control, &cell).await, End::Decision);
        let accepted = control.call(Command::Accept { force: true }).await.unwrap();
        calibrations.push(accepted["calibration"].as_str().unwrap().to_string());
        if round == 0 {
            // The operator puts the jig back at its first placement for the next campaign.
            assert!(cell.move_jig_to(0));
        }
    }
    let history = control.call(Command::History).await.unwrap();
    let ids: Vec<&str> = history["calibrations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["id"].as_str().unwrap())
        .collect();
    assert_eq!(
        ids,
        vec![calibrations[1].as_str(), calibrations[0].as_str()]
    );
    assert_eq!(history["active"], calibrations[1].as_str());

    let back = control
        .call(Command::Rollback {
            calibration: calibrations[0].clone(),
        })
        .await
        .unwrap();
    assert_eq!(back["active"], calibrations[0].as_str());
    let history = control.call(Command::History).await.unwrap();
    assert_eq!(history["active"], calibrations[0].as_str());
    assert_eq!(
        history["calibrations"].as_array().unwrap().len(),
        2,
        "nothing deleted"
    );
    let active: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("active.json")).unwrap()).unwrap();
    assert_eq!(active["id"], calibrations[0].as_str());
    assert_eq!(active["pose_convention"], "trans-rz-ry-rx");
    match control
        .call(Command::Rollback {
            calibration: "cal-999999".into(),
        })
        .await
    {
        Err(ClientError::Refused(e)) => assert!(e.message.contains("cal-999999"), "{e:?}"),
        other => panic!("rollback to nothing: {other:?}"),
    }
    daemon.stop().await;
}

#[test]
fn check_config_accepts_the_example_and_names_file_and_line_of_a_mistake() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = std::process::Command::new(scpcal_bin())
        .args(["check-config", "config/scpcal.toml"])
        .current_dir(root)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("config/scpcal.toml: ok"));

    let dir = tempfile::tempdir().unwrap();
    let bad = EXAMPLE.replacen("[state]\n", "[state]\ncolour = \"red\"\n", 1);
    assert_ne!(bad, EXAMPLE, "the example changed: update this test");
    let line = bad.lines().position(|l| l.starts_with("colour")).unwrap() + 1;
    let path = dir.path().join("broken.toml");
    std::fs::write(&path, &bad).unwrap();
    let out = std::process::Command::new(scpcal_bin())
        .arg("check-config")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78), "{out:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("{}:{line}:", path.display())) && stderr.contains("colour"),
        "{stderr}"
    );
    // `serve` refuses the same file with the same code, before anything starts.
    let out = std::process::Command::new(scpcal_bin())
        .arg("serve")
        .arg("--config")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78), "{out:?}");
}

#[test]
fn the_demo_runs_a_whole_campaign_and_prints_its_error() {
    let out = std::process::Command::new(scpcal_bin())
        .arg("demo")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with("error against the simulated truth: position "))
        .unwrap_or_else(|| panic!("no error line: {stdout}"));
    let mm: f64 = line["error against the simulated truth: position ".len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(mm < 1.0, "{line}");
    assert!(
        stdout.contains("accepted calibration cal-000001"),
        "{stdout}"
    );
    // A successful run prints nothing that reads as a failure, and names phases in words.
    assert!(
        !stdout.lines().any(|l| l.starts_with("error:")),
        "a line starts with `error:` on success: {stdout}"
    );
    assert!(stdout.contains("phase: waiting for jig"), "{stdout}");
    // The error line is the last one, and the verdict comes just before it.
    assert_eq!(stdout.lines().last(), Some(line), "{stdout}");
    let lines: Vec<&str> = stdout.lines().collect();
    let verdict = lines
        .iter()
        .rposition(|l| l.starts_with("verdict: "))
        .unwrap_or_else(|| panic!("no verdict line: {stdout}"));
    assert!(
        lines[verdict + 1..lines.len() - 1]
            .iter()
            .all(|l| l.starts_with("  - ")),
        "only the verdict's reasons between it and the last line: {stdout}"
    );
}

#[test]
fn demo_json_prints_only_json_on_stdout() {
    let out = std::process::Command::new(scpcal_bin())
        .args(["demo", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("stdout is not one JSON document ({e}): {stdout}"));
    let mm = summary["error"]["position_mm"]
        .as_f64()
        .expect("an error figure");
    assert!(mm < 1.0, "{summary}");
    assert_eq!(
        summary["accepted"]["calibration"], "cal-000001",
        "{summary}"
    );
    // The progress went to stderr.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("started campaign"), "{stderr}");
}

/// What systemd would receive: every datagram on the notify socket, read as it arrives (a
/// full socket queue blocks the sender, so nobody may stop reading).
struct Notifications {
    heard: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
    news: std::sync::Arc<tokio::sync::Notify>,
    path: PathBuf,
}

/// What the test itself sends to the socket to mark "everything before this was read".
const SENTINEL: &str = "TEST_SENTINEL=1";

impl Notifications {
    fn listen(path: &Path) -> Notifications {
        let sock = tokio::net::UnixDatagram::bind(path).unwrap();
        let heard = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let news = std::sync::Arc::new(tokio::sync::Notify::new());
        let (into, told) = (heard.clone(), news.clone());
        tokio::spawn(async move {
            let mut buf = vec![0u8; 4096];
            while let Ok(n) = sock.recv(&mut buf).await {
                into.lock()
                    .unwrap()
                    .push(String::from_utf8_lossy(&buf[..n]).into_owned());
                told.notify_waiters();
            }
        });
        Notifications {
            heard,
            news,
            path: path.to_path_buf(),
        }
    }

    /// Everything heard since the last call, once it satisfies `done` (waits for the
    /// datagrams, bounded by `PATIENCE`).
    async fn until(&self, what: &str, done: impl Fn(&[String]) -> bool) -> Vec<String> {
        let deadline = tokio::time::Instant::now() + PATIENCE;
        loop {
            // Registered before the check, so a datagram read in between still wakes it.
            let news = self.news.notified();
            {
                let mut heard = self.heard.lock().unwrap();
                if done(&heard) {
                    return std::mem::take(&mut *heard);
                }
            }
            if tokio::time::timeout_at(deadline, news).await.is_err() {
                panic!(
                    "waited too long for {what}: {:?}",
                    self.heard.lock().unwrap()
                );
            }
        }
    }

    /// Everything sent to the socket so far (by a process that has exited, say): the test
    /// sends a datagram of its own and waits for it, so all sent before it has been read.
    async fn all_sent(&self) -> Vec<String> {
        let me = tokio::net::UnixDatagram::unbound().unwrap();
        me.send_to(SENTINEL.as_bytes(), &self.path).await.unwrap();
        let mut heard = self
            .until("the test's own datagram", |h| {
                h.iter().any(|m| m == SENTINEL)
            })
            .await;
        heard.retain(|m| m != SENTINEL);
        heard
    }

    /// Everything heard in the next `period`: for a rate (watchdog pings per second), where the
    /// period is what is measured.
    async fn during(&self, period: Duration) -> Vec<String> {
        tokio::time::sleep(period).await;
        std::mem::take(&mut *self.heard.lock().unwrap())
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn systemd_is_told_ready_status_and_watchdog_and_sigterm_ends_it_cleanly() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("scpcal.toml");
    write_config(
        &config(&cell, &dir.path().join("state"), RobotLink::Tcp),
        &cfg,
    );
    let sock_path = dir.path().join("notify.sock");
    let heard = Notifications::listen(&sock_path);
    let env = [("NOTIFY_SOCKET", sock_path.display().to_string())];
    // WatchdogSec=0.4: pings every 200 ms.
    let mut daemon = ChildDaemon::spawn(&cfg, &env, Some(400_000)).await;

    let first = heard
        .until("READY=1", |h| {
            h.iter().any(|m| m.lines().any(|l| l == "READY=1"))
        })
        .await;
    let ready = first
        .iter()
        .position(|m| m.lines().any(|l| l == "READY=1"))
        .unwrap_or_else(|| panic!("no READY=1: {first:?}"));
    assert!(
        first[..ready].iter().all(|m| !m.contains("WATCHDOG=1")),
        "no watchdog ping before READY: {first:?}"
    );
    // READY means the operator port answers (it was bound before).
    let mut control = client(daemon.addr).await;
    assert_eq!(status(&mut control).await.campaign, None);

    let idle = heard.during(Duration::from_millis(1500)).await;
    let pings = idle.iter().filter(|m| m.contains("WATCHDOG=1")).count();
    assert!((4..=10).contains(&pings), "pings at ~200 ms: {idle:?}");
    assert!(
        idle.iter()
            .chain(&first)
            .any(|m| m.contains("STATUS=robot: not checked, sensor: not checked")),
        "{first:?} {idle:?}"
    );

    let mut events = Events::subscribe(daemon.addr).await;
    start_named(&mut control, QUICK).await;
    events.samples(2).await;
    assert_eq!(drive(&mut events, &mut control, &cell).await, End::Decision);
    let busy = heard
        .until("two pings and the campaign's STATUS", |h| {
            h.iter().filter(|m| m.contains("WATCHDOG=1")).count() >= 2
                && h.iter().any(|m| {
                    m.contains("STATUS=robot: connected, sensor: connected, campaign 000001-quick")
                })
        })
        .await;
    assert!(
        busy.iter().filter(|m| m.contains("WATCHDOG=1")).count() >= 2,
        "pings while measuring: {busy:?}"
    );
    assert!(
        busy.iter().any(
            |m| m.contains("STATUS=robot: connected, sensor: connected, campaign 000001-quick")
        ),
        "{busy:?}"
    );

    daemon.terminate();
    let exit = daemon.wait(Duration::from_secs(10)).await;
    assert!(exit.success(), "{exit}");
    let last = heard.all_sent().await;
    assert!(
        last.iter().any(|m| m.lines().any(|l| l == "STOPPING=1")),
        "{last:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_ready_when_the_state_directory_is_unusable() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    // A file where the state directory should be: not writable as a directory, even for root.
    let state = dir.path().join("state");
    std::fs::write(&state, b"not a directory").unwrap();
    let cfg = dir.path().join("scpcal.toml");
    write_config(&config(&cell, &state, RobotLink::Tcp), &cfg);
    let sock_path = dir.path().join("notify.sock");
    let heard = Notifications::listen(&sock_path);
    let out = tokio::process::Command::new(scpcal_bin())
        .arg("serve")
        .arg("--config")
        .arg(&cfg)
        .env("NOTIFY_SOCKET", &sock_path)
        .output()
        .await
        .unwrap();
    // A configuration error (78, in the unit's RestartPreventExitStatus), found by the same
    // validation `check-config` runs, so systemd does not restart-loop on it.
    assert_eq!(out.status.code(), Some(78), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("state.directory: ")
            && String::from_utf8_lossy(&out.stderr).contains("exists and is not a directory"),
        "{out:?}"
    );
    let heard = heard.all_sent().await;
    assert!(heard.iter().all(|m| !m.contains("READY=1")), "{heard:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_mid_move_sends_stop_persists_interrupted_and_resume_goes_on() {
    let cell = start_cell(100.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let cfg = dir.path().join("scpcal.toml");
    write_config(&config(&cell, &state, RobotLink::Tcp), &cfg);
    let mut daemon = ChildDaemon::spawn(&cfg, &[], None).await;
    let mut events = Events::subscribe(daemon.addr).await;
    let mut control = client(daemon.addr).await;
    let id = start_named(&mut control, QUICK).await;
    events.samples(1).await;
    let robot = cell.robot.clone();
    until("the next move", || robot.with_state(|s| s.in_motion())).await;
    let asked = tokio::time::Instant::now();
    daemon.terminate();
    let exit = daemon.wait(Duration::from_secs(10)).await;
    assert!(exit.success(), "{exit}");
    let counters = cell.robot.counters();
    assert!(
        counters.last_stop_at.is_some_and(|t| t >= asked),
        "STOP sent"
    );
    assert!(
        !cell.robot.with_state(|s| s.in_motion()),
        "the robot stands still"
    );
    let (record, dataset) = on_disk(&state, &id);
    assert_eq!(record.phase, Phase::Interrupted);
    let reason = record.reason.clone().unwrap_or_default();
    assert!(reason.contains("STOP was sent"), "{reason}");
    let saved: BTreeSet<String> = events.saved.iter().cloned().collect();
    assert_eq!(sample_ids(&dataset), saved);

    // Restart: the campaign is found interrupted with its samples; nothing moves by itself.
    let moves = cell.robot.counters().moves_received;
    let still = NoMotionWindow::open(&cell, "no move before resume");
    let daemon = ChildDaemon::spawn(&cfg, &[], None).await;
    let mut control = client(daemon.addr).await;
    let campaign = status(&mut control).await.campaign.expect("found");
    assert_eq!(campaign.phase, Phase::Interrupted);
    assert_eq!(campaign.samples, saved.len());
    let (_, want) = next_pose(&record, &dataset).expect("a pose left");
    still.close(&cell);
    control.call(Command::Resume).await.unwrap();
    let robot = cell.robot.clone();
    until("a move after resume", || {
        robot.counters().moves_received > moves
    })
    .await;
    let first = cell.robot.received_moves()[moves as usize].clone();
    assert!(
        max_diff(&first.joints_deg, &want) < 1e-6,
        "resumed at {:?}, expected {want:?}",
        first.joints_deg
    );
    control.call(Command::Abort).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_accept_cut_short_by_a_power_loss_is_not_recorded_twice() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let raw = config(&cell, dir.path(), RobotLink::Tcp);
    let daemon = Daemon::start(raw.clone()).await;
    let mut control = daemon.client().await;
    let mut events = daemon.events().await;
    let id = start_named(&mut control, QUICK).await;
    assert_eq!(drive(&mut events, &mut control, &cell).await, End::Decision);
    let accepted = control.call(Command::Accept { force: true }).await.unwrap();
    daemon.stop().await;
    // The power went after the calibration and active.json were written, before the
    // campaign record said accepted: put the record back as it was on disk then.
    let path = dir.path().join("campaigns").join(&id).join("campaign.json");
    let mut record: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    record["phase"] = "awaiting_decision".into();
    std::fs::write(&path, serde_json::to_vec_pretty(&record).unwrap()).unwrap();

    let daemon = Daemon::start(raw).await;
    let mut control = daemon.client().await;
    let found = status(&mut control).await.campaign.unwrap();
    assert_eq!(found.phase, Phase::AwaitingDecision);
    let again = control.call(Command::Accept { force: true }).await.unwrap();
    assert_eq!(again["calibration"], accepted["calibration"]);
    let history = control.call(Command::History).await.unwrap();
    assert_eq!(
        history["calibrations"].as_array().unwrap().len(),
        1,
        "{history}"
    );
    assert_eq!(history["active"], accepted["calibration"]);
    daemon.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn verify_checks_the_active_calibration_and_abort_stops_it_mid_move() {
    let cell = start_cell(1000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut control = daemon.client().await;
    let mut events = daemon.events().await;
    match control.call(Command::Verify).await {
        Err(ClientError::Refused(e)) => assert!(e.message.contains("accept one first"), "{e:?}"),
        other => panic!("verify without a calibration: {other:?}"),
    }
    start_named(&mut control, QUICK).await;
    assert_eq!(drive(&mut events, &mut control, &cell).await, End::Decision);
    control.call(Command::Accept { force: true }).await.unwrap();

    // The jig stays where the campaign ended; verify measures it from three poses.
    let checked = control.call(Command::Verify).await.unwrap();
    assert_eq!(checked["poses"], 3);
    let spread = checked["max_deviation_mm"].as_f64().unwrap();
    assert!(spread < 1.0, "the jig stands still within {spread} mm");

    // A second verify, aborted while it moves.
    let addr = daemon.addr;
    let verify = tokio::spawn(async move { client(addr).await.call(Command::Verify).await });
    let moves = cell.robot.counters().moves_received;
    let robot = cell.robot.clone();
    until("verify to move", || {
        robot.counters().moves_received > moves && robot.with_state(|s| s.in_motion())
    })
    .await;
    let asked = tokio::time::Instant::now();
    let reply = control.call(Command::Abort).await.unwrap();
    assert_eq!(reply["stop_sent"], true, "{reply}");
    assert!(cell.robot.counters().last_stop_at.unwrap() >= asked);
    assert!(!cell.robot.with_state(|s| s.in_motion()));
    match verify.await.unwrap() {
        Err(ClientError::Refused(e)) => assert!(e.message.contains("aborted"), "{e:?}"),
        other => panic!("the aborted verify answered {other:?}"),
    }
    // Verify stopped for good: nothing moves until the end of the test.
    let still = NoMotionWindow::open(&cell, "verify stopped for good");
    let mut control = daemon.client().await;
    let _ = status(&mut control).await;
    still.close(&cell);
    daemon.stop().await;
}

/// `check-config` and `serve` accept exactly the same files: each of a set of good and bad
/// files is fed to both (serve with its shutdown already asked for, so a good file starts and
/// stops at once). The joint limit beyond the robot client's cap is one `serve` used to refuse
/// after `check-config` had passed it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn check_config_and_serve_accept_the_same_files() {
    /// The sensor address of `config/scpcal.toml`.
    const SENSOR_ADDRESS: &str = "192.168.10.30:7500";
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let state_file = dir.path().join("a-file");
    std::fs::write(&state_file, "not a directory").unwrap();
    let good = EXAMPLE
        .replacen("listen = \"127.0.0.1:7411\"", "listen = \"127.0.0.1:0\"", 1)
        .replacen(
            "directory = \"/var/lib/scpcal\"",
            &format!("directory = {:?}", state.display().to_string()),
            1,
        );
    assert_ne!(good, EXAMPLE, "the example changed: update this test");
    let cases = [
        ("good", good.clone(), true),
        (
            "unknown key",
            good.replacen("[state]\n", "[state]\ncolour = 1\n", 1),
            false,
        ),
        (
            "limit beyond the client's cap",
            good.replacen("joint_max_deg = [170.0,", "joint_max_deg = [1e9,", 1)
                .replacen("joint_min_deg = [-170.0,", "joint_min_deg = [-1e9,", 1),
            false,
        ),
        (
            "non-loopback without a token",
            good.replacen("listen = \"127.0.0.1:0\"", "listen = \"0.0.0.0:0\"", 1),
            false,
        ),
        (
            "robust loss for the seed",
            good.replacen("method = \"ml\"", "method = \"seed\"", 1)
                .replacen("robust = \"none\"", "robust = \"huber:2\"", 1),
            false,
        ),
        (
            "sensor address without a port",
            good.replacen(
                &format!("address = {SENSOR_ADDRESS:?}"),
                &format!("address = {:?}", SENSOR_ADDRESS.split(':').next().unwrap()),
                1,
            ),
            false,
        ),
        (
            "state directory that is a file",
            good.replacen(
                &format!("directory = {:?}", state.display().to_string()),
                &format!("directory = {:?}", state_file.display().to_string()),
                1,
            ),
            false,
        ),
        (
            "acceptance criteria that cannot judge",
            format!("{good}\n[acceptance]\nvariance_factor_range = [3.0, 1.0]\n"),
            false,
        ),
    ];
    for (name, text, _) in &cases[1..] {
        assert_ne!(text, &good, "{name}: the example changed: update this test");
    }
    for (name, text, expected) in cases {
        let path = dir.path().join("scpcal.toml");
        std::fs::write(&path, &text).unwrap();
        let mut out = Vec::new();
        let checked = scpcal::cli::daemon::check_config(
            &scpcal::cli::daemon::CheckConfigArgs { file: path.clone() },
            &mut out,
        );
        let (_stop, stopped) = tokio::sync::watch::channel(true);
        let served = scpcal::daemon::service::serve_until(&path, stopped).await;
        assert_eq!(
            checked.is_ok(),
            expected,
            "{name}: check-config {checked:?}"
        );
        assert_eq!(served.is_ok(), expected, "{name}: serve {served:?}");
    }
}

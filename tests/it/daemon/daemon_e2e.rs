//! The daemon end to end over real sockets against the mock cell: full campaigns over TCP and
//! over a pseudo-terminal serial link, the status against the events, operator mistakes
//! mid-campaign, abort mid-move, accept/rollback history, SIGTERM mid-move and resume, an
//! accept cut short by a power loss, verify and its abort.

use crate::harness::raw::Raw;
use crate::harness::*;
use scpcal::daemon::api::{Command, Event, Phase};
use scpcal::daemon::operator::ClientError;
use scpcal::daemon::store::CalibrationRecord;
use serde_json::Value;
use std::collections::BTreeSet;
use std::time::Duration;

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

    let mut raw = Raw::connect(daemon.addr).await;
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
        let reply = raw.exchange(line).await;
        assert_eq!(reply["ok"], false, "{reply}");
        assert_eq!(
            reply["error"]["code"],
            *code,
            "{}: {reply}",
            String::from_utf8_lossy(line)
        );
    }
    // The connection is still usable, the campaign is still measuring and nothing extra moved.
    let reply = raw.exchange(b"{\"id\": 11, \"cmd\": \"status\"}").await;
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

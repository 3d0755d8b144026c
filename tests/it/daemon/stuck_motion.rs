//! Issue 17: a campaign never gets stuck behind a motion that outlived its STOP.
//!
//! A motion the daemon may have started (a MOVE without a confirmed outcome, or a STOP that did
//! not get through) is the daemon's to stop: `resume` stops it, waits for standstill and goes on.
//! A motion the daemon did not start (a jog at the pendant) is never stopped behind anyone's
//! back: preflight pauses and says so, and `scpcal ctl stop` is the operator's way to stop it.
//! The two reproductions of the issue run on the mock robot's fault hooks: a MOVE held on the
//! wire past its timeout, and STOPs that do not get through while the motion never settles.

use crate::harness::*;
use scpcal::daemon::api::{Command, Event, Phase};
use scpcal::daemon::config::RawConfig;
use scpcal::daemon::operator::OperatorClient;
use scpcal::mock::cell::MockCell;
use std::time::Duration;

/// How long the mock holds the MOVE: past the test configuration's 200 ms request timeout.
const HOLD: Duration = Duration::from_millis(500);

fn short_settle_deadline(raw: &mut RawConfig) {
    // Short, so a motion that never settles fails soon; long enough for an ordinary move on a
    // loaded CI machine (600 ms was not, once).
    raw.links.robot.settle.deadline_ms = 2000;
}

/// Starts the quick campaign and waits for it to pause: the event stream, the operator's
/// client and the reason of the pause.
async fn start_until_paused(daemon: &Daemon) -> (Events, OperatorClient, String) {
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    start_named(&mut control, QUICK).await;
    let (_, reason) = events.phase(|p| p == Phase::Paused).await;
    (events, control, reason.unwrap_or_default())
}

fn in_motion(cell: &MockCell) -> bool {
    cell.robot.with_state(|s| s.in_motion())
}

/// Reproduction 1: the MOVE to the second pose is held on the wire for 0.5 s. The daemon gives
/// up on it, sends STOP (which arrives first) and pauses; then the MOVE reaches the controller
/// and runs, and never settles. `resume` stops that motion and the campaign finishes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_move_delivered_after_its_timeout_is_stopped_on_resume_and_the_campaign_finishes() {
    let (cell, _dir, daemon) = cell_and_daemon(short_settle_deadline).await;
    let mut moves = 0u32;
    cell.robot.on_request(Some(Box::new(move |req, s| {
        if req.verb() != "MOVE" {
            return;
        }
        moves += 1;
        match moves {
            1 => s.script.hold_next_move = Some(HOLD),
            // The held MOVE, acted on now: its motion hunts and never settles.
            2 => s.script.never_settle = true,
            _ => s.script.never_settle = false,
        }
    })));
    let (mut events, mut control, reason) = start_until_paused(&daemon).await;
    assert!(reason.contains("MOVE may or may not"), "{reason}");
    until("the held MOVE to start its motion", || {
        cell.robot.counters().moves_started >= 2
    })
    .await;
    assert!(in_motion(&cell), "the late MOVE runs");
    let stops_before = cell.robot.counters().stops;
    control.call(Command::Resume).await.expect("resume");
    let end = drive(&mut events, &mut control, &cell).await;
    assert_eq!(end, End::Decision, "the campaign finishes after resume");
    assert!(
        cell.robot.counters().stops > stops_before,
        "resume sent STOP to the motion the daemon had started"
    );
    let received = cell.robot.counters().moves_received;
    assert_eq!(
        received,
        1 + QUICK_POSES as u64 * 3,
        "one MOVE per pose and the retaken one, none re-sent on the daemon's own initiative"
    );
    cell.robot.on_request(None);
    daemon.stop().await;
}

/// Reproduction 2: the motion to the second pose never settles and no STOP gets through (the
/// implementation's, then the engine's retries for a few seconds), so the campaign pauses
/// with "STOP could not be delivered". Once STOP gets through again, `resume` stops the motion
/// and the campaign finishes.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_motion_whose_stop_did_not_get_through_is_stopped_on_resume() {
    let (cell, _dir, daemon) = cell_and_daemon(short_settle_deadline).await;
    let mut moves = 0u32;
    cell.robot.on_request(Some(Box::new(move |req, s| {
        if req.verb() == "MOVE" {
            moves += 1;
            if moves == 2 {
                s.script.never_settle = true;
                s.script.ignore_stops = true;
            }
        }
    })));
    let (mut events, mut control, reason) = start_until_paused(&daemon).await;
    assert!(reason.contains("not settled"), "{reason}");
    assert!(reason.contains("STOP could not be delivered"), "{reason}");
    assert!(in_motion(&cell), "the motion goes on");
    assert_eq!(cell.robot.counters().stops, 0, "no STOP got through");
    cell.robot.on_request(None);
    cell.robot.faults(|f| {
        f.ignore_stops = false;
        f.never_settle = false;
    });
    control.call(Command::Resume).await.expect("resume");
    let end = drive(&mut events, &mut control, &cell).await;
    assert_eq!(end, End::Decision, "the campaign finishes after resume");
    assert!(cell.robot.counters().stops >= 1);
    daemon.stop().await;
}

/// A motion the daemon did not start pauses preflight without a STOP; `stop` (no campaign
/// step running) sends STOP and leaves the campaign paused; `stop` while measuring drops the
/// step and pauses; `resume` goes on to the end each time.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_jog_is_not_stopped_behind_the_operators_back_and_stop_pauses_without_ending() {
    let (cell, _dir, daemon) = cell_and_daemon(short_settle_deadline).await;
    // The second MOVE never settles until the settle deadline: `stop` finds the step running.
    let mut moves = 0u32;
    cell.robot.on_request(Some(Box::new(move |req, s| {
        if req.verb() == "MOVE" {
            moves += 1;
            s.script.never_settle = moves == 2;
        }
    })));
    // An operator jogging at the pendant: motion nobody on the wire commanded.
    cell.robot
        .with_state(|s| s.start_hunting(tokio::time::Instant::now()));
    let (mut events, mut control, reason) = start_until_paused(&daemon).await;
    assert!(reason.contains("not on the daemon's command"), "{reason}");
    assert_eq!(cell.robot.counters().stops, 0, "the jog was not stopped");
    assert!(in_motion(&cell));

    let reply = control.call(Command::Stop).await.expect("stop");
    assert_eq!(reply["stop_sent"], true, "{reply}");
    assert_eq!(reply["campaign_paused"], false, "{reply}");
    assert!(!in_motion(&cell), "the operator's STOP stopped it");
    let campaign = status(&mut control).await.campaign.expect("a campaign");
    assert_eq!(
        campaign.phase,
        Phase::Paused,
        "stop does not end the campaign"
    );

    control.call(Command::Resume).await.expect("resume");
    events.samples(1).await;
    // `stop` must find the step in the second MOVE's settle wait. Sent at once on the sample
    // event, it could reach a loaded engine before that MOVE went out; then the resumed
    // campaign's first MOVE was the second one and never settled (seen twice in full runs).
    crate::harness::until("the second MOVE", || {
        cell.robot.counters().moves_received >= 2
    })
    .await;
    let reply = control.call(Command::Stop).await.expect("stop");
    assert_eq!(reply["stop_sent"], true, "{reply}");
    assert_eq!(reply["campaign_paused"], true, "{reply}");
    let (_, reason) = events.phase(|p| p == Phase::Paused).await;
    assert!(
        reason
            .unwrap_or_default()
            .contains("stopped by the operator"),
        "the pause says who stopped"
    );
    control.call(Command::Resume).await.expect("resume");
    let end = drive(&mut events, &mut control, &cell).await;
    assert_eq!(end, End::Decision);
    cell.robot.on_request(None);
    daemon.stop().await;
}

/// An abort whose first STOP does not get through: subscribers hear it at once, the daemon
/// keeps trying, and the reply says how it went.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_abort_keeps_trying_stop_and_says_at_once_that_the_first_did_not_get_through() {
    let (cell, _dir, daemon) = cell_and_daemon(short_settle_deadline).await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    start_named(&mut control, QUICK).await;
    events.samples(1).await;
    cell.robot.faults(|f| f.ignore_stops = true);
    let addr = daemon.addr;
    let abort = tokio::spawn(async move { client(addr).await.call(Command::Abort).await });
    loop {
        match events.next().await.expect("the event stream goes on") {
            Event::StopNotDelivered { error, retrying_ms } => {
                assert!(error.contains("STOP"), "{error}");
                assert!(retrying_ms >= 1000, "{retrying_ms}");
                break;
            }
            Event::Phase {
                phase: Phase::Aborted,
                reason,
                ..
            } => {
                panic!("aborted before telling that STOP did not get through: {reason:?}")
            }
            _ => {}
        }
    }
    // The link recovers within the retry window: a later STOP gets through.
    cell.robot.faults(|f| f.ignore_stops = false);
    let reply = tokio::time::timeout(PATIENCE, abort)
        .await
        .expect("the abort is answered")
        .expect("the abort task")
        .expect("abort");
    assert_eq!(reply["aborted"], true, "{reply}");
    assert_eq!(reply["stop_sent"], true, "{reply}");
    assert!(reply["stop_attempts"].as_u64().unwrap_or(1) >= 2, "{reply}");
    assert!(reply["first_stop_error"].is_string(), "{reply}");
    assert!(cell.robot.counters().stops >= 1);
    loop {
        if let Event::StopRetried {
            delivered,
            attempts,
            ..
        } = events.next().await.expect("the event stream goes on")
        {
            assert!(delivered && attempts >= 2);
            break;
        }
    }
    daemon.stop().await;
}

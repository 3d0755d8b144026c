//! Scheduled checks (`[verify] every`, `unattended`) end to end, the daemon on a manual clock
//! (`daemon::clock::Clock::manual`): the engine runs on its own thread and runtime, so a
//! test's paused tokio time never reaches it; the test moves the engine's calendar clock
//! instead, and everything else (the campaign, the motion, the device timeouts) runs in real
//! time. Shown: a check that comes due where it must not move is skipped, logged in the job's
//! `scheduled_check`, and nothing moves (unattended motion not allowed; the robot not idle; a
//! campaign under way); where it is allowed, a sensor knocked on the flange after the
//! accepted campaign is caught by the check alone, nobody sending `verify`, an untouched one
//! passes, and a creep no single check flags is flagged by the trend.
//!
//! Each wait is on the state: the job is read, then the next line of a subscription (a status
//! change or an event) is awaited before reading it again.

use crate::harness::{
    config, drive, start_cell, start_named, Daemon, End, Events, RobotLink, PATIENCE, QUICK,
};
use scpcal::core::verify::{pose6, DriftVerdict};
use scpcal::daemon::api::{Command, Phase, ScheduledCheck, Verified};
use scpcal::daemon::clock::{Clock, ManualClock};
use scpcal::daemon::config::RawConfig;
use scpcal::daemon::operator::{OperatorClient, Subscription};
use scpcal::mock::cell::MockCell;
use std::time::Duration;

const EVERY: Duration = Duration::from_secs(3600);

/// A daemon on `raw` whose calendar clock is moved by the returned hand (starting at the wall
/// clock's now), scheduling a check every hour.
async fn scheduled_daemon(mut raw: RawConfig) -> (Daemon, ManualClock) {
    raw.verify.every = Some("1h".into());
    let now_ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_millis() as u64;
    let (clock, hand) = Clock::manual(now_ms);
    (Daemon::start_with_clock(raw, clock).await, hand)
}

/// A status subscription and a control connection: [`check_due`] reads the job on the one
/// and waits for a change on the other.
struct Watch {
    sub: Subscription,
    control: OperatorClient,
}

impl Watch {
    async fn open(daemon: &Daemon) -> Watch {
        Watch {
            sub: daemon.client().await.subscribe().await.expect("subscribe"),
            control: daemon.client().await,
        }
    }

    /// The job's `scheduled_check` (and `verify`) once the check that came due at or after
    /// `due_unix_s` has been handled.
    async fn check_due(&mut self, due_unix_s: u64) -> (ScheduledCheck, Option<Verified>) {
        loop {
            let status = self.control.call(Command::Status).await.expect("status");
            let job = &status["job"];
            if !job["scheduled_check"].is_null() && job["step"].is_null() {
                let check: ScheduledCheck =
                    serde_json::from_value(job["scheduled_check"].clone()).expect("shape");
                if check.unix_s >= due_unix_s {
                    let verify: Option<Verified> =
                        serde_json::from_value(job["verify"].clone()).expect("shape");
                    return (check, verify);
                }
            }
            tokio::time::timeout(PATIENCE, self.sub.next())
                .await
                .expect("a status change in time")
                .expect("the subscription reads")
                .expect("the subscription stays open");
        }
    }
}

/// Moves the clock past the next hourly check; returns when it came due, Unix seconds.
fn next_hour(hand: &ManualClock) -> u64 {
    hand.advance(EVERY + Duration::from_secs(1));
    hand.unix_ms() / 1000 - 1
}

/// Runs the quick campaign and accepts it: the active calibration the checks verify.
async fn calibrated(daemon: &Daemon, cell: &MockCell) {
    let mut control = daemon.client().await;
    let mut events = Events::subscribe(daemon.addr).await;
    start_named(&mut control, QUICK).await;
    assert_eq!(drive(&mut events, &mut control, cell).await, End::Decision);
    control.call(Command::Accept { force: true }).await.unwrap();
}

/// Asserts that a check came due, was skipped for a reason containing `because`, and that
/// nothing moved: the controller received no MOVE since `moves_before`. Returns the job's
/// `verify` (the last one since the daemon started).
fn assert_skipped(
    (check, verify): (ScheduledCheck, Option<Verified>),
    because: &str,
    cell: &MockCell,
    moves_before: u64,
) -> Option<Verified> {
    assert!(!check.ran, "{check:?}");
    let reason = check.reason.unwrap_or_default();
    assert!(reason.contains(because), "{reason}");
    assert_eq!(cell.robot.counters().moves_started, moves_before);
    verify
}

#[tokio::test]
async fn a_scheduled_check_not_allowed_is_skipped_and_nothing_moves() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let raw = config(&cell, dir.path(), RobotLink::Tcp);
    assert!(!raw.verify.unattended, "never allowed by default");
    let (daemon, hand) = scheduled_daemon(raw).await;
    let mut watch = Watch::open(&daemon).await;
    let due = next_hour(&hand);
    let seen = watch.check_due(due).await;
    let verify = assert_skipped(seen, "unattended = false", &cell, 0);
    assert!(verify.is_none(), "no verify ran: {verify:?}");
    assert!(cell.robot.received_moves().is_empty());
    daemon.stop().await;
}

#[tokio::test]
async fn a_scheduled_check_is_skipped_while_the_robot_is_not_ready_or_a_campaign_is_under_way() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let mut raw = config(&cell, dir.path(), RobotLink::Tcp);
    raw.verify.unattended = true;
    let (daemon, hand) = scheduled_daemon(raw).await;
    let mut watch = Watch::open(&daemon).await;
    calibrated(&daemon, &cell).await;

    // Drives off (a person at the pendant): the robot is not idle and ready.
    cell.robot.with_state(|s| s.servo_on = false);
    let moves = cell.robot.counters().moves_started;
    let due = next_hour(&hand);
    let seen = watch.check_due(due).await;
    let verify = assert_skipped(seen, "not idle and ready", &cell, moves);
    assert!(verify.is_none(), "no verify ran: {verify:?}");
    cell.robot.with_state(|s| s.servo_on = true);

    // A new campaign waiting for the jig to be moved: someone may be at the jig.
    assert!(cell.move_jig_to(0), "the jig back at the first placement");
    let mut control = daemon.client().await;
    let mut events = Events::subscribe(daemon.addr).await;
    start_named(&mut control, QUICK).await;
    events.phase(|p| p == Phase::WaitingForJig).await;
    let moves = cell.robot.counters().moves_started;
    let due = next_hour(&hand);
    let seen = watch.check_due(due).await;
    let verify = assert_skipped(seen, "waiting for jig", &cell, moves);
    assert!(verify.is_none(), "no verify ran: {verify:?}");
    control.call(Command::Abort).await.unwrap();
    daemon.stop().await;
}

#[tokio::test]
async fn an_untouched_sensor_passes_a_scheduled_check() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let mut raw = config(&cell, dir.path(), RobotLink::Tcp);
    raw.verify.unattended = true;
    let (daemon, hand) = scheduled_daemon(raw).await;
    let mut watch = Watch::open(&daemon).await;
    calibrated(&daemon, &cell).await;
    let moves = cell.robot.counters().moves_started;
    let due = next_hour(&hand);
    let (check, verify) = watch.check_due(due).await;
    assert!(check.ran && check.reason.is_none(), "{check:?}");
    let test = verify
        .expect("the scheduled check's reply")
        .test
        .expect("a test");
    assert_eq!(test.verdict, DriftVerdict::Ok, "{test:?}");
    assert!(cell.robot.counters().moves_started > moves, "it measured");
    daemon.stop().await;
}

#[tokio::test]
async fn a_bumped_sensor_is_caught_by_a_scheduled_check() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let mut raw = config(&cell, dir.path(), RobotLink::Tcp);
    raw.verify.unattended = true;
    let (daemon, hand) = scheduled_daemon(raw).await;
    let mut watch = Watch::open(&daemon).await;
    calibrated(&daemon, &cell).await;

    // Knocked by 0.5 mm along the flange's y and 0.1° about z, beyond the limits; nobody
    // sends verify.
    cell.mount.bump(&pose6([0.0, 0.5, 0.0, 0.0, 0.0, 0.1]));
    let moves_before = cell.robot.counters().moves_started;
    let due = next_hour(&hand);
    let (check, verify) = watch.check_due(due).await;
    assert!(check.ran, "{check:?}");
    assert_eq!(check.reason, None, "{check:?}");
    let verify = verify.expect("the scheduled check's reply");
    let test = verify.test.expect("a test");
    assert_eq!(test.verdict, DriftVerdict::Recalibrate, "{test:?}");
    assert!(
        (test.change.y - 0.5).abs() < 4.0 * test.change_std.y + 0.05,
        "estimated {} ± {} mm",
        test.change.y,
        test.change_std.y
    );
    assert!(cell.robot.counters().moves_started > moves_before);
    // Stored like an operator's verify, dated by the daemon's clock.
    let stored = scpcal::daemon::verifications::load_all(dir.path());
    assert!(
        stored.iter().any(|r| r.unix_s >= due
            && r.test
                .as_ref()
                .is_some_and(|t| t.verdict == DriftVerdict::Recalibrate)),
        "{stored:?}"
    );
    daemon.stop().await;
}

/// A bracket creeping at 0.004 mm/h along the flange's z, checked every hour for a day: no
/// single check flags it (the last one sees 0.09 mm), the trend over the stored verifications
/// does. The creep is put on the mount an hour's worth at a time, before each check (the mock
/// mount's own `creep` runs on tokio's time, which the manual clock does not move).
#[tokio::test]
async fn a_creep_no_single_check_flags_is_flagged_by_the_trend() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let mut raw = config(&cell, dir.path(), RobotLink::Tcp);
    raw.verify.unattended = true;
    let (daemon, hand) = scheduled_daemon(raw).await;
    let mut watch = Watch::open(&daemon).await;
    calibrated(&daemon, &cell).await;

    let mut verdicts = Vec::new();
    let mut last = None;
    for _ in 1..=24 {
        cell.mount.bump(&pose6([0.0, 0.0, 0.004, 0.0, 0.0, 0.0]));
        let due = next_hour(&hand);
        let (check, verify) = watch.check_due(due).await;
        assert!(check.ran && check.reason.is_none(), "{check:?}");
        let v = verify.expect("a verify reply");
        verdicts.push(v.test.as_ref().expect("a test").verdict);
        last = Some(v);
    }
    assert!(
        verdicts.iter().all(|v| *v == DriftVerdict::Ok),
        "a single check flagged it: {verdicts:?}"
    );
    let trend = last.and_then(|v| v.trend).expect("a trend");
    assert!(trend.verifications >= 20, "{trend:?}");
    assert_eq!(trend.creeping, vec!["z".to_string()], "{trend:?}");
    let per_day = 0.004 * 24.0;
    assert!(
        (trend.rate_per_day[2] - per_day).abs() < 4.0 * trend.rate_std_per_day[2],
        "{trend:?}"
    );

    // `ctl history --verifications --svg`: the plot shows z's trend line as the creeping one.
    let svg_path = dir.path().join("trend.svg");
    let args = scpcal::cli::ctl::CtlArgs {
        connect: daemon.addr.to_string(),
        token_file: None,
        json: false,
        command: scpcal::cli::ctl::CtlCommand::History {
            verifications: true,
            svg: Some(svg_path.clone()),
        },
    };
    let mut out = scpcal::cli::ctl::Output::new(Vec::new(), false);
    scpcal::cli::ctl::run_with(args, &mut out, std::future::pending::<()>())
        .await
        .expect("ctl history --verifications --svg");
    let svg = std::fs::read_to_string(&svg_path).expect("the plot written");
    let creeping: Vec<&str> = svg
        .split('<')
        .filter(|e| e.starts_with("line") && e.contains(r#"data-creeping="true""#))
        .collect();
    assert_eq!(creeping.len(), 1, "{creeping:?}");
    assert!(
        creeping[0].contains(r#"data-component="z""#),
        "{creeping:?}"
    );
    assert_eq!(
        svg.matches(r#"class="point" data-component="z""#).count(),
        24
    );
    daemon.stop().await;
}

/// The operator port's `unattended` command, with a token configured: allowing needs the
/// token, revoking does not; the check that comes due after `allow` runs (the file says
/// false), the one after `revoke` is skipped, saying it was revoked.
#[tokio::test]
async fn the_operator_allows_and_revokes_unattended_checks_at_run_time() {
    use scpcal::daemon::operator::{ClientError, Token};
    use std::os::unix::fs::PermissionsExt;
    const TOKEN: &str = "0123456789abcdef0123456789abcdef";
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let token_file = dir.path().join("operator.token");
    std::fs::write(&token_file, TOKEN).unwrap();
    std::fs::set_permissions(&token_file, std::fs::Permissions::from_mode(0o600)).unwrap();
    let mut raw = config(&cell, &dir.path().join("state"), RobotLink::Tcp);
    raw.operator.token_file = Some(token_file);
    assert!(!raw.verify.unattended);
    let (daemon, hand) = scheduled_daemon(raw).await;
    let mut watch = Watch::open(&daemon).await;
    let mut operator = daemon
        .client()
        .await
        .with_token(Some(Token::new(TOKEN).unwrap()));
    let mut anyone = daemon.client().await;
    let mut events = Events::subscribe(daemon.addr).await;
    start_named(&mut operator, QUICK).await;
    assert_eq!(
        drive(&mut events, &mut operator, &cell).await,
        End::Decision
    );
    operator
        .call(Command::Accept { force: true })
        .await
        .unwrap();

    match anyone.call(Command::Unattended { allow: true }).await {
        Err(ClientError::Refused(e)) => assert!(e.message.contains("token"), "{e:?}"),
        other => panic!("allowing without the token: {other:?}"),
    }
    let allowed = operator
        .call(Command::Unattended { allow: true })
        .await
        .expect("allowed with the token");
    assert_eq!(allowed["allowed"], true, "{allowed}");
    assert_eq!(allowed["source"], "command", "{allowed}");
    let due = next_hour(&hand);
    let (check, verify) = watch.check_due(due).await;
    assert!(check.ran && check.reason.is_none(), "{check:?}");
    assert!(verify.is_some());

    let revoked = anyone
        .call(Command::Unattended { allow: false })
        .await
        .expect("revoking needs no token");
    assert_eq!(revoked["allowed"], false, "{revoked}");
    let moves = cell.robot.counters().moves_started;
    let due = next_hour(&hand);
    let seen = watch.check_due(due).await;
    assert_skipped(seen, "revoked", &cell, moves);
    daemon.stop().await;
}

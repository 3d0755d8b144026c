//! A crash while a sample's journal line is still being flushed (`protocol/journal.md`, "The
//! flush behind the next move"): the flush runs while the robot moves to the next pose, the
//! sample is reported only once it is on disk, and a crash before that loses only that one
//! unreported sample, whose pose `resume` measures again.
//!
//! The flush is held in flight for as long as the test wants, without touching the daemon:
//! when the MOVE to the second pose reaches the mock controller, the test moves the journal
//! (header and first sample) aside and puts a named pipe in its place, so the daemon's append
//! of the second sample blocks opening it (a pipe with no reader) as a very slow disk would
//! hold it. (The first sample of a placement is flushed before anything else: the prediction
//! from it builds on it, so the overlap begins at the second pose.)

use crate::harness::*;
use scpcal::daemon::api::{Command, Phase};
use scpcal::format::journal::JOURNAL_FILE;
use std::path::{Path, PathBuf};

/// The only campaign directory of a fresh state directory.
fn campaign_dir(state: &Path) -> Option<PathBuf> {
    std::fs::read_dir(state.join("campaigns"))
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| p.is_dir())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_crash_with_a_flush_in_flight_loses_only_the_unreported_sample_and_resume_retakes_it() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let cfg = dir.path().join("scpcal.toml");
    write_config(&config(&cell, &state, RobotLink::Tcp), &cfg);

    // At the second MOVE (pose A-02's, before its sample exists) the journal becomes a pipe.
    let hook_state = state.clone();
    let mut moves = 0u32;
    cell.robot.on_request(Some(Box::new(move |req, _| {
        if req.verb() != "MOVE" {
            return;
        }
        moves += 1;
        if moves == 2 {
            let dir = campaign_dir(&hook_state).expect("the campaign's directory");
            std::fs::rename(dir.join(JOURNAL_FILE), dir.join("journal.aside"))
                .expect("the journal holds the first sample");
            let made = std::process::Command::new("mkfifo")
                .arg(dir.join(JOURNAL_FILE))
                .status()
                .expect("mkfifo runs");
            assert!(made.success(), "mkfifo: {made}");
        }
    })));

    let mut daemon = ChildDaemon::spawn(&cfg, &[], None).await;
    let mut events = Events::subscribe(daemon.addr).await;
    let mut control = client(daemon.addr).await;
    assert!(cell.move_jig_to(0));
    control
        .call(Command::Start {
            campaign: Some(QUICK.into()),
        })
        .await
        .expect("start");
    // The robot is sent on to the third pose while the second sample's flush is in flight.
    let robot = cell.robot.clone();
    until("the MOVE to the third pose", || {
        robot.counters().moves_received >= 3
    })
    .await;
    let shown = status(&mut control).await.campaign.expect("the campaign");
    assert_eq!(shown.phase, Phase::Measuring);
    assert_eq!(shown.samples, 1, "a sample not on disk is not counted");

    // The crash, the flush still in flight.
    daemon.kill();
    while events.next().await.is_some() {}
    assert_eq!(events.saved, ["A-01"], "only what is on disk is reported");
    let campaign = campaign_dir(&state).expect("the campaign's directory");
    let id = campaign
        .file_name()
        .and_then(|n| n.to_str())
        .expect("a campaign id")
        .to_string();
    // What the disk holds after such a power loss: the second line never reached it.
    std::fs::remove_file(campaign.join(JOURNAL_FILE)).expect("remove the pipe");
    std::fs::rename(campaign.join("journal.aside"), campaign.join(JOURNAL_FILE))
        .expect("the journal back");
    cell.robot.on_request(None);
    until("the robot to stop", || !robot.with_state(|s| s.in_motion())).await;
    let (record, on) = on_disk(&state, &id);
    assert_eq!(sample_ids(&on).into_iter().collect::<Vec<_>>(), ["A-01"]);
    let (first_id, first_joints) = next_pose(&record, &on).expect("a pose to measure");
    assert_eq!(first_id, record.sample_id(0, 1));

    // Restart: interrupted with the first sample, nothing moves until `resume`, which
    // measures the second pose again.
    let moves_before = cell.robot.counters().moves_received;
    let still = NoMotionWindow::open(&cell, "start-up after the crash");
    daemon = ChildDaemon::spawn(&cfg, &[], None).await;
    let mut events = Events::subscribe(daemon.addr).await;
    let mut control = client(daemon.addr).await;
    let found = status(&mut control).await.campaign.expect("the campaign");
    assert_eq!(found.id, id);
    assert_eq!(found.phase, Phase::Interrupted);
    assert_eq!(found.samples, 1);
    still.close(&cell);
    control.call(Command::Resume).await.expect("resume");
    until("the first move after resume", || {
        robot.counters().moves_received > moves_before
    })
    .await;
    let first = cell.robot.received_moves()[moves_before as usize].clone();
    assert!(
        max_diff(&first.joints_deg, &first_joints) < 1e-6,
        "resumed at {:?}, expected {first_id} {first_joints:?}",
        first.joints_deg
    );
    events.samples(1).await;
    assert_eq!(events.saved[0], first_id);
    let (_, after) = on_disk(&state, &id);
    assert!(sample_ids(&after).contains(&first_id));
    control.call(Command::Abort).await.expect("abort");
    daemon.kill();
}

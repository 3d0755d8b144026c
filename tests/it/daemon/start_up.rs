//! Issue 17's start-up findings: a sensor restarted while the daemon was idle costs no pause at
//! the next `start` (preflight reopens the stale connection once), and temporary files the
//! atomic writer left behind when it was killed are removed when the daemon starts.

use crate::harness::*;
use scpcal::daemon::api::{Command, Phase};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sensor_restarted_while_idle_costs_no_pause_at_the_next_start() {
    let (cell, _dir, daemon) = cell_and_daemon(|_| {}).await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    start_named(&mut control, QUICK).await;
    events.samples(1).await;
    control.call(Command::Abort).await.expect("abort");
    events.phase(|p| p == Phase::Aborted).await;
    let connections = cell.sensor.stats().connections;
    // The sensor restarts while the daemon is idle: its end of the connection closes.
    cell.sensor.faults().drop_link();
    // Until the close has reached the daemon's socket, so that the next preflight meets a
    // stale connection (what the test probes); the outcome asserted does not depend on it.
    let port = cell.sensor_addr().port();
    until("the daemon's sensor socket to see the close", || {
        half_closed_towards(port)
    })
    .await;
    start_named(&mut control, QUICK).await;
    // Panics if the campaign pauses first ("sensor link lost").
    let saved = events.saved.len();
    events.samples(saved + 1).await;
    assert!(
        cell.sensor.stats().connections > connections,
        "the daemon reopened the sensor connection"
    );
    daemon.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_atomic_writers_stale_temporaries_are_removed_at_start_up() {
    let (cell, dir, daemon) = cell_and_daemon(|_| {}).await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    let id = start_named(&mut control, QUICK).await;
    events.samples(1).await;
    daemon.stop().await;
    let campaign = dir.path().join("campaigns").join(&id);
    // The campaign's samples so far are in its journal (`dataset.json` comes at the end).
    let journal = campaign.join(scpcal::format::journal::JOURNAL_FILE);
    let dataset_before = std::fs::read(&journal).expect("the journal");
    // What a SIGKILL during a write leaves: the writer's `.NAME.tmpPID`, half-written.
    let stale = [
        campaign.join(".dataset.json.tmp4194301"),
        dir.path().join(".active.json.tmp77"),
    ];
    let foreign = [
        campaign.join("dataset.json.tmp5"),
        campaign.join(".dataset.json.tmpold"),
        dir.path().join("notes.txt"),
    ];
    for path in stale.iter().chain(&foreign) {
        std::fs::write(path, &dataset_before[..dataset_before.len() / 2]).expect("write");
    }
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut control = daemon.client().await;
    // The engine cleans up before it publishes the campaign it found on disk.
    let found = status(&mut control)
        .await
        .campaign
        .expect("the campaign on disk");
    assert_eq!(found.phase, Phase::Interrupted);
    for path in &stale {
        assert!(!path.exists(), "{} removed", path.display());
    }
    for path in &foreign {
        assert!(
            path.exists(),
            "{} is not the writer's and stays",
            path.display()
        );
    }
    assert_eq!(
        std::fs::read(&journal).expect("the journal"),
        dataset_before,
        "the samples themselves are untouched"
    );
    daemon.stop().await;
}

/// Whether a TCP socket of this machine connected to local port `port` is in CLOSE_WAIT: its
/// peer closed, it has not (Linux's `/proc/net/tcp`, where state 08 is CLOSE_WAIT; on a
/// system without it the wait is skipped).
fn half_closed_towards(port: u16) -> bool {
    let Ok(table) = std::fs::read_to_string("/proc/net/tcp") else {
        return true;
    };
    table.lines().skip(1).any(|line| {
        let fields: Vec<&str> = line.split_whitespace().collect();
        let remote_port = fields
            .get(2)
            .and_then(|r| r.rsplit_once(':'))
            .and_then(|(_, p)| u16::from_str_radix(p, 16).ok());
        remote_port == Some(port) && fields.get(3) == Some(&"08")
    })
}

/// A crash in the middle of a journal write leaves a torn last line: at the next start it is
/// dropped (never half-read) and cut off the file, the operator is told, and the campaign
/// resumes at the next pose, appending after the last complete line.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_torn_journal_line_is_dropped_and_the_campaign_resumes_after_the_last_whole_one() {
    let (cell, dir, daemon) = cell_and_daemon(|_| {}).await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    let id = start_named(&mut control, QUICK).await;
    // One sample, so that a pose of the placement is left (a second may be saved meanwhile).
    events.samples(1).await;
    daemon.stop().await;
    let journal = dir
        .path()
        .join("campaigns")
        .join(&id)
        .join(scpcal::format::journal::JOURNAL_FILE);
    let whole = std::fs::read(&journal).expect("the journal");
    let (_, before) = on_disk(dir.path(), &id);
    let saved = sample_ids(&before);
    assert!(!saved.is_empty() && saved.len() < QUICK_POSES, "{saved:?}");
    // What a power loss in the middle of the next sample's write leaves.
    let last_line = whole[..whole.len() - 1]
        .rsplit(|&b| b == b'\n')
        .next()
        .expect("a sample line")
        .to_vec();
    let mut torn = whole.clone();
    torn.extend_from_slice(&last_line[..last_line.len() / 2]);
    std::fs::write(&journal, &torn).expect("tear the journal");
    // A crash, not a clean stop: the record still says measuring (the clean stop above wrote
    // `interrupted`), as after a power loss.
    let record_path = dir.path().join("campaigns").join(&id).join("campaign.json");
    let mut record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&record_path).expect("campaign.json"))
            .expect("campaign.json parses");
    record["phase"] = "measuring".into();
    std::fs::write(&record_path, record.to_string()).expect("campaign.json");

    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut control = daemon.client().await;
    let found = status(&mut control)
        .await
        .campaign
        .expect("the campaign on disk");
    assert_eq!(found.phase, Phase::Interrupted);
    assert_eq!(found.samples, saved.len(), "the torn line is no sample");
    let reason = found.reason.unwrap_or_default();
    assert!(reason.contains("torn"), "{reason}");
    assert_eq!(
        std::fs::read(&journal).expect("the journal"),
        whole,
        "cut back to its last complete line"
    );
    let mut events = daemon.events().await;
    assert!(cell.move_jig_to(0));
    control.call(Command::Resume).await.expect("resume");
    events.samples(1).await;
    let (_, after) = on_disk(dir.path(), &id);
    let ids = sample_ids(&after);
    assert!(ids.is_superset(&saved), "{ids:?} keeps {saved:?}");
    // At least the one sample waited for; the campaign runs on, so more may be saved by now.
    assert!(ids.len() > saved.len(), "{ids:?} adds to {saved:?}");
    let bytes = std::fs::read(&journal).expect("the journal");
    let read = scpcal::format::journal::decode(&bytes).expect("a whole journal");
    assert!(read.torn.is_none());
    control.call(Command::Abort).await.expect("abort");
    daemon.stop().await;
}

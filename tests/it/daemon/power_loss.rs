//! Power loss: `scpcal serve` killed with SIGKILL at seeded random points of many campaigns.
//! After every kill the files on disk are checked (valid JSON of the documented formats,
//! every sample reported saved is there), the daemon is restarted, must not move on its own,
//! must report the campaign as interrupted, and on `resume` must go on at the next pose.

use crate::harness::*;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use scpcal::daemon::api::{Command, Event, Phase};
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

/// At least this many kills.
const KILLS: usize = 100;
/// Each kill comes this long (uniform) after the daemon was told to start, resume or continue.
const MAX_DELAY_MS: u64 = 300;

/// What the run has proved, for the report.
#[derive(Debug, Default)]
struct Tally {
    kills: usize,
    kills_while_moving: usize,
    kills_by_phase: BTreeMap<String, usize>,
    campaigns_started: usize,
    campaigns_finished: usize,
    resumes_checked_at_next_pose: usize,
    samples_checked: usize,
}

/// The operator's side between two kills: drives the campaign for `window`, answering jig
/// moves and decisions, and notes every sample reported saved.
async fn operate_for(
    window: Duration,
    events: &mut Events,
    control: &mut scpcal::daemon::operator::OperatorClient,
    cell: &scpcal::mock::cell::MockCell,
    reported: &mut BTreeMap<String, BTreeSet<String>>,
    tally: &mut Tally,
) {
    let deadline = tokio::time::Instant::now() + window;
    loop {
        let Ok(event) = tokio::time::timeout_at(deadline, events.next()).await else {
            return;
        };
        match event.expect("the daemon runs") {
            Event::Sample { campaign, id, .. } => {
                reported.entry(campaign).or_default().insert(id);
            }
            Event::Phase { phase, reason, .. } => match phase {
                Phase::WaitingForJig => {
                    cell.next_placement().expect("a next placement");
                    control.call(Command::Continue).await.expect("continue");
                }
                Phase::AwaitingDecision => {
                    control
                        .call(Command::Accept { force: true })
                        .await
                        .expect("accept");
                    tally.campaigns_finished += 1;
                    start_campaign(control, cell, tally).await;
                }
                Phase::Paused => {
                    // A clean cell should not pause; a quality-gate pause gets resumed.
                    assert!(
                        reason.as_deref().unwrap_or("").contains("quality gate")
                            || reason.as_deref().unwrap_or("").contains("does not see"),
                        "unexpected pause: {reason:?}"
                    );
                    control.call(Command::Resume).await.expect("resume");
                }
                Phase::Failed | Phase::Aborted => panic!("campaign ended: {phase:?} {reason:?}"),
                _ => {}
            },
            _ => {}
        }
    }
}

async fn start_campaign(
    control: &mut scpcal::daemon::operator::OperatorClient,
    cell: &scpcal::mock::cell::MockCell,
    tally: &mut Tally,
) {
    assert!(cell.move_jig_to(0));
    control
        .call(Command::Start {
            campaign: Some(QUICK.into()),
        })
        .await
        .expect("start");
    tally.campaigns_started += 1;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigkill_at_random_points_loses_nothing_and_resume_goes_on_at_the_next_pose() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let cfg = dir.path().join("scpcal.toml");
    write_config(&config(&cell, &state, RobotLink::Tcp), &cfg);
    let mut rng = StdRng::seed_from_u64(0x5eed_0001);
    let mut tally = Tally::default();
    let mut reported: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();

    let mut daemon = ChildDaemon::spawn(&cfg, &[], None).await;
    let mut events = Events::subscribe(daemon.addr).await;
    let mut control = client(daemon.addr).await;
    start_campaign(&mut control, &cell, &mut tally).await;
    while tally.kills < KILLS {
        let delay = Duration::from_millis(rng.random_range(0..=MAX_DELAY_MS));
        operate_for(
            delay,
            &mut events,
            &mut control,
            &cell,
            &mut reported,
            &mut tally,
        )
        .await;
        let moving = cell.robot.with_state(|s| s.in_motion());
        daemon.kill();
        tally.kills += 1;
        tally.kills_while_moving += usize::from(moving);
        // A kill leaves the controller finishing its last move; the operator waits for it.
        let robot = cell.robot.clone();
        until("the robot to stop", || !robot.with_state(|s| s.in_motion())).await;

        // The disk after the kill: valid files holding everything reported saved.
        let id = scpcal::daemon::store::Store::open(&state)
            .unwrap()
            .campaign_ids()
            .unwrap()
            .pop()
            .expect("a campaign");
        for (campaign, samples) in &reported {
            let (_, dataset) = on_disk(&state, campaign);
            let on_disk = sample_ids(&dataset);
            assert!(
                samples.is_subset(&on_disk),
                "kill {}: campaign {campaign} lost {:?}",
                tally.kills,
                samples.difference(&on_disk).collect::<Vec<_>>()
            );
            tally.samples_checked += samples.len();
        }
        let (record, dataset) = on_disk(&state, &id);
        *tally
            .kills_by_phase
            .entry(format!("{:?}", record.phase))
            .or_default() += 1;

        // Restart: found as it was (interrupted if it was running), nothing moves by itself
        // from here until the operator's next command.
        let moves = cell.robot.counters().moves_received;
        let still = NoMotionWindow::open(&cell, format!("kill {}: start-up", tally.kills));
        daemon = ChildDaemon::spawn(&cfg, &[], None).await;
        events = Events::subscribe(daemon.addr).await;
        control = client(daemon.addr).await;
        let Some(found) = status(&mut control).await.campaign else {
            still.close(&cell);
            // A finished campaign is history, not current.
            assert!(
                record.phase.is_terminal(),
                "kill {}: {record:?}",
                tally.kills
            );
            start_campaign(&mut control, &cell, &mut tally).await;
            continue;
        };
        assert_eq!(found.id, id);
        assert_eq!(found.samples, sample_ids(&dataset).len());
        let expected = match record.phase {
            Phase::Preflight | Phase::Measuring | Phase::Identifying | Phase::Paused => {
                Phase::Interrupted
            }
            other => other,
        };
        assert_eq!(found.phase, expected, "kill {}", tally.kills);

        match found.phase {
            Phase::Interrupted => {
                assert!(cell.move_jig_to(record.placement));
                still.close(&cell);
                control.call(Command::Resume).await.expect("resume");
                if let Some((pose, joints)) = next_pose(&record, &dataset) {
                    let robot = cell.robot.clone();
                    until("the first move after resume", || {
                        robot.counters().moves_received > moves
                    })
                    .await;
                    let first = cell.robot.received_moves()[moves as usize].clone();
                    assert!(
                        max_diff(&first.joints_deg, &joints) < 1e-6,
                        "kill {}: resumed at {:?}, expected pose {pose} {joints:?}",
                        tally.kills,
                        first.joints_deg
                    );
                    tally.resumes_checked_at_next_pose += 1;
                }
            }
            Phase::WaitingForJig => {
                assert!(cell.move_jig_to(record.placement + 1));
                still.close(&cell);
                control.call(Command::Continue).await.expect("continue");
            }
            Phase::AwaitingDecision => {
                still.close(&cell);
                control
                    .call(Command::Accept { force: true })
                    .await
                    .expect("accept");
                tally.campaigns_finished += 1;
                start_campaign(&mut control, &cell, &mut tally).await;
            }
            other => {
                still.close(&cell);
                panic!("after a restart the campaign is {other:?}")
            }
        }
    }
    daemon.kill();

    let report = format!(
        "power loss: {} SIGKILLs ({} while the robot moved) over {} campaigns ({} finished); \
         {} resumes checked to go on at the next pose; {} samples reported saved, every one \
         found on disk after every later kill ({} checks); phase on disk at the kill: {:?}\n",
        tally.kills,
        tally.kills_while_moving,
        tally.campaigns_started,
        tally.campaigns_finished,
        tally.resumes_checked_at_next_pose,
        reported.values().map(BTreeSet::len).sum::<usize>(),
        tally.samples_checked,
        tally.kills_by_phase
    );
    eprint!("{report}");
    write_figure("power-loss.txt", &report);
    assert!(tally.kills >= KILLS);
    assert!(tally.campaigns_finished >= 2, "{tally:?}");
    assert!(tally.resumes_checked_at_next_pose >= KILLS / 3, "{tally:?}");
}

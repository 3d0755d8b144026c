//! The engine's decisions, without devices: the quality gate's pause-or-skip, where a resume
//! goes, when a generated placement needs its plan.

use super::current::Current;
use super::measure::{end_of_placement, gate_failure};
use super::Next;
use crate::core::data::{CalibrationData, Sample};
use crate::core::jig::Jig;
use crate::daemon::api::Phase;
use crate::daemon::config::{self, Settings};
use crate::daemon::store::{CampaignRecord, PlannedPlacement, SkippedPose};
use crate::format::dataset::{Dataset, SampleExtras};
use nalgebra::Vector2;

const EXAMPLE: &str = include_str!("../../../config/scpcal.toml");

fn settings() -> Settings {
    config::parse(EXAMPLE, "config/scpcal.toml").expect("the example configuration")
}

/// A campaign of `poses` poses per placement over placements `A`, `B`, at `placement`, with
/// the samples `measured` (ids) taken.
fn campaign(name: &str, poses: &[usize], placement: usize, measured: &[&str]) -> Current {
    let plan: Vec<PlannedPlacement> = poses
        .iter()
        .enumerate()
        .map(|(i, n)| PlannedPlacement {
            name: ["A", "B", "C"][i].into(),
            poses_deg: vec![vec![0.0; 6]; *n],
        })
        .collect();
    let record = CampaignRecord {
        format: CampaignRecord::FORMAT.into(),
        id: "000001-x".into(),
        name: name.into(),
        created_unix_s: 0,
        phase: Phase::Measuring,
        reason: None,
        placement,
        plan: plan.clone(),
        skipped: vec![],
        gate_paused: vec![],
    };
    let s = settings();
    let samples = measured
        .iter()
        .map(|id| Sample {
            id: id.to_string(),
            placement: plan.iter().position(|p| id.starts_with(&p.name)).unwrap(),
            joints_rad: vec![0.0; 6],
            points: [Vector2::zeros(); 5],
        })
        .collect();
    let data = CalibrationData {
        robot_nominal: s.robot_nominal.clone(),
        jig: Jig::ideal(60.0, 80.0).unwrap(),
        t_flange_sensor_nominal: s.t_flange_sensor_nominal,
        placements: plan.iter().map(|p| p.name.clone()).collect(),
        samples,
    };
    Current::new(record, Dataset::new(data))
}

#[test]
fn the_first_pose_of_a_placement_failing_the_gate_pauses_once_then_is_skipped() {
    let mut cur = campaign("default", &[3, 3], 1, &["A-01", "A-02", "A-03"]);
    let pause = gate_failure(&mut cur, 0, "found 4 strings").expect("pauses");
    assert!(
        pause.contains("first pose of placement B does not see the jig"),
        "{pause}"
    );
    assert_eq!(cur.record.gate_paused, ["B-01"]);
    // After the operator looked, the same failure is a skip.
    assert_eq!(gate_failure(&mut cur, 0, "found 4 strings"), None);
}

#[test]
fn two_failures_in_a_row_pause_and_both_are_retaken() {
    let mut cur = campaign("default", &[4], 0, &["A-01"]);
    // One bad view is skipped.
    assert_eq!(gate_failure(&mut cur, 1, "ambiguous"), None);
    cur.record.skipped.push(SkippedPose {
        id: "A-02".into(),
        reason: "ambiguous".into(),
    });
    let pause = gate_failure(&mut cur, 2, "ambiguous").expect("a second in a row pauses");
    assert!(
        pause.starts_with("poses A-02 and A-03 failed the quality gate in a row"),
        "{pause}"
    );
    assert!(
        cur.record.skipped.is_empty(),
        "A-02 is withdrawn to be retaken"
    );
    assert_eq!(cur.record.gate_paused, ["A-02", "A-03"]);
    assert_eq!(cur.next_pose(), Some(1), "measuring resumes at A-02");
}

#[test]
fn resume_goes_to_preflight_unless_nothing_is_left_to_measure() {
    let mid = campaign("default", &[2, 2], 1, &["A-01", "A-02", "B-01"]);
    assert_eq!(mid.resume_phase(), Phase::Preflight);
    let mut done = campaign("default", &[2, 2], 1, &["A-01", "A-02", "B-01"]);
    done.record.skipped.push(SkippedPose {
        id: "B-02".into(),
        reason: "x".into(),
    });
    assert_eq!(done.next_pose(), None);
    assert_eq!(done.resume_phase(), Phase::Identifying);
    // An earlier placement with nothing left still waits for the jig, so it goes to preflight.
    let waiting = campaign("default", &[1, 1], 0, &["A-01"]);
    assert_eq!(waiting.resume_phase(), Phase::Preflight);
    assert!(matches!(
        end_of_placement(&waiting),
        Next::Phase(Phase::WaitingForJig, None)
    ));
    assert!(matches!(
        end_of_placement(&done),
        Next::Phase(Phase::Identifying, None)
    ));
}

#[test]
fn a_generated_placement_needs_its_plan_once_its_taught_pose_is_measured() {
    let s = settings();
    let generated = s
        .campaigns
        .iter()
        .find(|(_, c)| {
            c.iter()
                .all(|p| matches!(p.poses, config::PoseSource::Generated(_)))
        })
        .map(|(name, _)| name.clone())
        .expect("the example has a generated campaign");
    let before = campaign(&generated, &[1, 1, 1], 0, &[]);
    assert!(!before.needs_plan(&s), "the taught pose comes first");
    let after = campaign(&generated, &[1, 1, 1], 0, &["A-01"]);
    assert!(after.needs_plan(&s));
    let planned = campaign(&generated, &[7, 1, 1], 0, &["A-01"]);
    assert!(!planned.needs_plan(&s), "planned already");
    let explicit = campaign("default", &[1, 1], 0, &["A-01"]);
    assert!(!explicit.needs_plan(&s), "explicit poses are never planned");
}

#[test]
fn a_sample_whose_flush_failed_is_taken_back_and_its_pose_is_next_again() {
    let mut cur = campaign("default", &[3], 0, &["A-01"]);
    let sample = |id: &str| Sample {
        id: id.into(),
        placement: 0,
        joints_rad: vec![0.0; 6],
        points: [Vector2::zeros(); 5],
    };
    cur.push_sample(sample("A-02"), SampleExtras::default());
    assert_eq!(
        cur.next_pose(),
        Some(2),
        "A-02 counts as measured while it is flushed"
    );
    cur.drop_unsaved("A-01");
    assert_eq!(
        cur.dataset.data.samples.len(),
        2,
        "only the last sample is taken back"
    );
    cur.drop_unsaved("A-02");
    assert_eq!(cur.next_pose(), Some(1), "A-02 is measured again");
    assert_eq!(cur.dataset.data.samples.len(), 1);
    assert_eq!(cur.dataset.extras.samples.len(), 1);
}

mod motion {
    use super::super::motion::*;
    use crate::devices::robot::config::{Backoff, ClientSettings, Settle};
    use crate::devices::robot::transport::TcpConnector;
    use crate::devices::robot::RobotClient;
    use crate::devices::robot::{LimitError, MotionLimits, RobotError, StopOutcome};
    use crate::mock::robot::{MockRobot, MockRobotConfig, MockTcpServer};
    use std::time::Duration;

    fn deadline(stop: StopOutcome) -> RobotError {
        RobotError::SettleDeadline {
            deadline_ms: 600,
            max_error_deg: 0.4,
            in_motion: true,
            stop,
        }
    }

    #[test]
    fn what_a_failed_move_leaves_outstanding() {
        let lost = RobotError::Disconnected {
            endpoint: "127.0.0.1:1".into(),
            reason: "zero-byte read".into(),
        };
        assert!(
            !move_may_be_on_its_way(&lost),
            "a lost STATE before MOVE sends nothing"
        );
        let unconfirmed = RobotError::MoveUnconfirmed {
            cause: Box::new(lost),
        };
        assert!(move_may_be_on_its_way(&unconfirmed));
        assert_eq!(
            after_failed_settle(&deadline(StopOutcome::Acknowledged)),
            None
        );
        assert_eq!(after_failed_settle(&deadline(StopOutcome::Written)), None);
        assert!(matches!(
            after_failed_settle(&deadline(StopOutcome::Failed("no reply".into()))),
            Some(Outstanding::StopNotDelivered { error }) if error == "no reply"
        ));
        let timeout = RobotError::Timeout {
            verb: "STATE",
            timeout_ms: 200,
            attempts: 2,
        };
        assert!(matches!(
            after_failed_settle(&timeout),
            Some(Outstanding::UnconfirmedMove { .. })
        ));
        let refused = RobotError::Limit(LimitError::JointCount {
            expected: 6,
            got: 5,
        });
        assert_eq!(after_failed_settle(&refused), None);
    }

    async fn client_of(robot: &MockRobot) -> (MockTcpServer, RobotClient<TcpConnector>) {
        let server = robot.serve_tcp().await.expect("mock robot listens");
        let settings = ClientSettings {
            request_timeout: Duration::from_millis(100),
            connect_timeout: Duration::from_millis(200),
            read_retries: 0,
            backoff: Backoff::new(Duration::from_millis(5), Duration::from_millis(20), 2.0, 3)
                .expect("backoff"),
            settle: Settle {
                tolerance_deg: 0.01,
                consecutive_reads: 2,
                poll_interval: Duration::from_millis(5),
                deadline: Duration::from_millis(800),
            },
        };
        let limits = MotionLimits {
            joint_min_deg: vec![-170.0, -110.0, -140.0, -260.0, -110.0, -350.0],
            joint_max_deg: vec![170.0, 110.0, 140.0, 260.0, 110.0, 350.0],
            max_speed_pct: 50.0,
        };
        let connector = TcpConnector {
            address: server.addr().to_string(),
        };
        let client = RobotClient::new(connector, settings, limits).expect("client");
        (server, client)
    }

    fn hunting(robot: &MockRobot) {
        robot.with_state(|s| s.start_hunting(tokio::time::Instant::now()));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn stop_is_retried_until_it_gets_through_and_the_first_failure_told_at_once() {
        let robot = MockRobot::new(MockRobotConfig::default());
        let (_server, mut client) = client_of(&robot).await;
        hunting(&robot);
        robot.faults(|f| f.ignore_stops = true);
        let mut told = 0;
        let switch = robot.clone();
        let report = stop_with_retry(&mut client, |e| {
            told += 1;
            assert!(e.to_string().contains("STOP"), "{e}");
            // The link recovers: the next attempt gets through.
            switch.faults(|f| f.ignore_stops = false);
        })
        .await;
        assert_eq!(told, 1);
        assert!(report.delivered(), "{report}");
        assert_eq!(report.attempts, 2, "{report}");
        assert!(report.first_error.is_some());
        assert!(!robot.with_state(|s| s.in_motion()));
        assert_eq!(report.to_string(), "STOP was sent at attempt 2");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_stop_that_never_gets_through_is_given_up_after_the_window() {
        let robot = MockRobot::new(MockRobotConfig::default());
        let (_server, mut client) = client_of(&robot).await;
        hunting(&robot);
        robot.faults(|f| f.ignore_stops = true);
        let report = stop_with_retry(&mut client, |_| {}).await;
        assert!(!report.delivered());
        assert!(report.attempts > 1, "{report}");
        assert!(
            report
                .to_string()
                .starts_with("STOP could not be delivered ("),
            "{report}"
        );
        assert!(robot.with_state(|s| s.in_motion()), "still moving");
        match stop_and_wait_standstill(&mut client).await {
            Err(StandstillError::StopFailed(_)) => {}
            other => panic!("expected StopFailed, got {other:?}"),
        }
        robot.faults(|f| f.ignore_stops = false);
        let stop = stop_and_wait_standstill(&mut client)
            .await
            .expect("stopped once STOP gets through");
        assert_eq!(stop.attempts, 1);
        assert!(!robot.with_state(|s| s.in_motion()));
    }
}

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
use crate::format::dataset::Dataset;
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

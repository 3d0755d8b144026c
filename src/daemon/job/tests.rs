use super::*;
use crate::daemon::api::{CampaignStatus, Outcomes, ResultFigures};

fn campaign(phase: Phase) -> CampaignStatus {
    CampaignStatus {
        id: "000003-default".into(),
        name: "default".into(),
        phase,
        placement: 1,
        placement_name: "B".into(),
        placements: 3,
        samples: 7,
        planned: 21,
        reason: None,
        prediction: None,
    }
}

fn status(phase: Option<Phase>, verdict: Option<Outcome>) -> Status {
    Status {
        robot: "connected".into(),
        sensor: "connected".into(),
        campaign: phase.map(campaign),
        active_calibration: Some("cal-000002".into()),
        outcomes: Box::new(Outcomes {
            result: Some(ResultFigures {
                campaign: "000003-default".into(),
                t_flange_sensor: Pose6 {
                    x: -16.8,
                    y: -75.6,
                    z: 116.6,
                    rx: -1.5,
                    ry: 1.6,
                    rz: 22.6,
                },
                t_flange_sensor_std: None,
                verdict,
            }),
            calibration_accepted_unix_s: Some(1_797_602_992),
            verifying: false,
            verify: None,
            scheduled_check: None,
            unattended: Default::default(),
        }),
    }
}

#[test]
fn every_phase_maps_to_one_state_and_result_code() {
    use JobState as S;
    use ResultCode as R;
    let table = [
        (None, S::Idle, R::None),
        (Some(Phase::Preflight), S::Preparing, R::InProgress),
        (Some(Phase::Measuring), S::Running, R::InProgress),
        (Some(Phase::Identifying), S::Running, R::InProgress),
        (Some(Phase::WaitingForJig), S::WaitingForJig, R::InProgress),
        (Some(Phase::AwaitingDecision), S::Deciding, R::ResultPass),
        (Some(Phase::Accepted), S::Done, R::Accepted),
        (Some(Phase::Rejected), S::Done, R::Rejected),
        (Some(Phase::Aborted), S::Aborted, R::Aborted),
        (Some(Phase::Paused), S::Error, R::Paused),
        (Some(Phase::Interrupted), S::Error, R::Interrupted),
        (Some(Phase::Failed), S::Error, R::IdentificationFailed),
    ];
    for (phase, state, code) in table {
        let job = Job::of(&status(phase, Some(Outcome::Pass)));
        assert_eq!((job.state, job.result_code), (state, code), "{phase:?}");
        assert_eq!(job.state_code, state.code());
        assert_eq!(job.result_code_number, code.code());
    }
}

#[test]
fn codes_are_distinct_and_names_match_the_wire() {
    let states: std::collections::BTreeSet<u16> = JobState::ALL.iter().map(|s| s.code()).collect();
    assert_eq!(states.len(), JobState::ALL.len());
    let codes: std::collections::BTreeSet<u16> = ResultCode::ALL.iter().map(|s| s.code()).collect();
    assert_eq!(codes.len(), ResultCode::ALL.len());
    for s in JobState::ALL {
        assert_eq!(serde_json::to_value(s).unwrap(), s.name());
    }
    for c in ResultCode::ALL {
        assert_eq!(serde_json::to_value(c).unwrap(), c.name());
    }
    for c in JobCommand::ALL {
        assert_eq!(serde_json::to_value(c).unwrap(), c.name());
    }
}

#[test]
fn a_failing_result_is_decided_but_not_acceptable() {
    let job = Job::of(&status(Some(Phase::AwaitingDecision), Some(Outcome::Fail)));
    assert_eq!(job.result_code, ResultCode::ResultFail);
    assert!(!job.allows(JobCommand::Accept));
    assert!(job.allows(JobCommand::Reject));
    // A result of another campaign says nothing about this one's verdict.
    let mut other = status(Some(Phase::AwaitingDecision), Some(Outcome::Pass));
    other.outcomes.result.as_mut().unwrap().campaign = "000002-default".into();
    assert_eq!(Job::of(&other).result_code, ResultCode::ResultUnjudged);
}

#[test]
fn commands_fit_their_states_and_stopping_always_fits() {
    let allowed = |phase: Option<Phase>| {
        let job = Job::of(&status(phase, Some(Outcome::Pass)));
        // The unattended permission fits every state (asserted below).
        let permission = [JobCommand::AllowUnattended, JobCommand::RevokeUnattended];
        assert!(permission.iter().all(|c| job.allows(*c)), "{phase:?}");
        JobCommand::ALL
            .into_iter()
            .filter(|c| job.allows(*c) && !permission.contains(c))
            .map(JobCommand::name)
            .collect::<Vec<_>>()
    };
    assert_eq!(allowed(None), ["start", "abort", "stop", "verify"]);
    assert_eq!(allowed(Some(Phase::Measuring)), ["abort", "stop"]);
    assert_eq!(
        allowed(Some(Phase::WaitingForJig)),
        ["jig_moved", "abort", "stop"]
    );
    assert_eq!(
        allowed(Some(Phase::AwaitingDecision)),
        ["accept", "reject", "abort", "stop"]
    );
    assert_eq!(allowed(Some(Phase::Paused)), ["abort", "stop", "resume"]);
    assert_eq!(
        allowed(Some(Phase::Failed)),
        ["start", "abort", "stop", "verify"]
    );
    assert_eq!(
        allowed(Some(Phase::Accepted)),
        ["start", "abort", "stop", "verify"]
    );
}

#[test]
fn progress_handshake_and_figures() {
    let job = Job::of(&status(Some(Phase::WaitingForJig), None));
    assert_eq!(job.progress_permille, 333);
    assert!(job.jig_move_requested);
    assert_eq!(job.placement, Some(1));
    assert_eq!(job.placement_name.as_deref(), Some("B"));
    assert_eq!(job.job_id.as_deref(), Some("000003-default"));
    assert_eq!(job.recipe.as_deref(), Some("default"));
    let cal = job.calibration.expect("active calibration");
    assert_eq!(cal.id, "cal-000002");
    assert_eq!(cal.accepted_unix_s, Some(1_797_602_992));
    assert_eq!(job.result.expect("result").t_flange_sensor.z, 116.6);
}

#[test]
fn a_verify_shows_as_running_and_hides_the_jig_request() {
    let mut s = status(Some(Phase::WaitingForJig), None);
    s.outcomes.verifying = true;
    let job = Job::of(&s);
    assert_eq!(job.state, JobState::Running);
    assert_eq!(job.step, Some(Step::Verifying));
    assert!(!job.jig_move_requested);
    assert!(!job.allows(JobCommand::Start));
}

#[test]
fn the_operator_status_keeps_its_members_and_gains_the_job() {
    let s = status(Some(Phase::Measuring), None);
    let wire = serde_json::to_value(StatusWithJob::new(&s)).unwrap();
    for member in ["robot", "sensor", "campaign", "active_calibration", "job"] {
        assert!(wire.get(member).is_some(), "{member} in {wire}");
    }
    assert!(wire.get("outcomes").is_none());
    assert_eq!(wire["job"]["state"], "running");
    assert_eq!(wire["job"]["step"], "measuring");
    let back: Job = serde_json::from_value(wire["job"].clone()).unwrap();
    assert_eq!(back, Job::of(&s));
}

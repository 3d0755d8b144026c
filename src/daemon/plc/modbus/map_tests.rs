use super::*;
use crate::daemon::api::{CampaignStatus, Phase, Status};
use crate::daemon::job::{Job, JobState};
use proptest::prelude::*;

fn status(phase: Option<Phase>) -> Status {
    Status {
        robot: "connected".into(),
        sensor: "connected".into(),
        campaign: phase.map(|phase| CampaignStatus {
            id: "000003-default".into(),
            name: "default".into(),
            phase,
            placement: 0,
            placement_name: "A".into(),
            placements: 3,
            samples: 4,
            planned: 21,
            reason: None,
            prediction: None,
        }),
        active_calibration: None,
        outcomes: Default::default(),
    }
}

fn job(phase: Option<Phase>) -> Job {
    Job::of(&status(phase))
}

/// A handshake past its baseline (the PLC wrote 0 on connecting).
fn connected() -> Handshake {
    let mut h = Handshake::default();
    assert_eq!(h.write(HR_SEQUENCE, &[0], &job(None)), Ok(None));
    h
}

fn inputs(h: &Handshake, phase: Option<Phase>) -> Vec<u16> {
    h.input_registers(&job(phase), &status(phase), 7, 1_000)
}

#[test]
fn a_new_sequence_number_carries_one_command_and_a_repeat_none() {
    let mut h = connected();
    let idle = job(None);
    let first = h.write(HR_COMMAND, &[1, 5], &idle).expect("accepted");
    assert_eq!(
        first,
        Some(Accepted {
            sequence: 5,
            command: JobCommand::Start,
            campaign: None
        })
    );
    // The same write again (a PLC writing its outputs every cycle) starts nothing.
    assert_eq!(h.write(HR_COMMAND, &[1, 5], &idle), Ok(None));
    let r = inputs(&h, None);
    assert_eq!(r[ir::COMMAND_ACK as usize], 5);
    assert_eq!(
        r[ir::COMMAND_STATUS as usize],
        CommandStatus::Pending as u16
    );
    assert_eq!(r[ir::COMMAND_CODE as usize], 1);
    h.finished(5, CommandStatus::Done);
    assert_eq!(
        inputs(&h, None)[ir::COMMAND_STATUS as usize],
        CommandStatus::Done as u16
    );
}

#[test]
fn the_first_number_after_start_is_only_a_baseline() {
    let mut h = Handshake::default();
    assert_eq!(h.write(HR_COMMAND, &[1, 9], &job(None)), Ok(None));
    let r = inputs(&h, None);
    assert_eq!(r[ir::COMMAND_ACK as usize], 9);
    assert_eq!(
        r[ir::COMMAND_STATUS as usize],
        CommandStatus::Baseline as u16
    );
    assert!(h.write(HR_COMMAND, &[1, 10], &job(None)).unwrap().is_some());
}

#[test]
fn a_command_the_state_forbids_is_refused_and_its_number_consumed() {
    let mut h = connected();
    let running = job(Some(Phase::Measuring));
    assert_eq!(h.write(HR_COMMAND, &[1, 1], &running), Err(Refusal::Busy));
    let r = inputs(&h, Some(Phase::Measuring));
    assert_eq!(
        r[ir::COMMAND_STATUS as usize],
        CommandStatus::RefusedState as u16
    );
    // Later, with the state allowing it, the registers left as they were start nothing.
    assert_eq!(h.write(HR_COMMAND, &[1, 1], &job(None)), Ok(None));
    // Stop passes in any state.
    let stop = h.write(HR_COMMAND, &[6, 2], &running).expect("stop");
    assert_eq!(stop.map(|a| a.command), Some(JobCommand::Stop));
}

#[test]
fn malformed_writes_change_nothing() {
    let mut h = connected();
    let idle = job(None);
    assert_eq!(
        h.write(HOLDING_COUNT - 1, &[1, 2], &idle),
        Err(Refusal::IllegalAddress)
    );
    assert_eq!(
        h.write(INPUT_MIRROR, &[1], &idle),
        Err(Refusal::IllegalAddress)
    );
    assert_eq!(h.write(0, &[], &idle), Err(Refusal::IllegalValue));
    assert_eq!(
        h.read_holding(0, HOLDING_COUNT, &[]).unwrap(),
        vec![0; HOLDING_COUNT as usize]
    );
    // An unknown command number: refused, the number consumed.
    assert_eq!(
        h.write(HR_COMMAND, &[99, 3], &idle),
        Err(Refusal::IllegalValue)
    );
    assert_eq!(
        inputs(&h, None)[ir::COMMAND_STATUS as usize],
        CommandStatus::RefusedValue as u16
    );
}

#[test]
fn the_campaign_name_is_read_from_its_registers() {
    let mut h = connected();
    let idle = job(None);
    let name = campaign_registers("quick").unwrap();
    assert_eq!(name[0], u16::from_be_bytes(*b"qu"));
    h.write(HR_CAMPAIGN, &name, &idle).unwrap();
    let a = h.write(HR_COMMAND, &[1, 1], &idle).unwrap().unwrap();
    assert_eq!(a.campaign.as_deref(), Some("quick"));
    // Garbage after the NUL, or a character a campaign name cannot have: refused.
    let mut bad = campaign_registers("quick").unwrap();
    bad[10] = 0x4142;
    h.write(HR_CAMPAIGN, &bad, &idle).unwrap();
    assert_eq!(
        h.write(HR_COMMAND, &[1, 2], &idle),
        Err(Refusal::IllegalValue)
    );
    let mut spaced = campaign_registers("a b").unwrap();
    spaced[15] = 0;
    h.write(HR_CAMPAIGN, &spaced, &idle).unwrap();
    assert_eq!(
        h.write(HR_COMMAND, &[1, 3], &idle),
        Err(Refusal::IllegalValue)
    );
}

#[test]
fn the_input_registers_carry_the_job() {
    let h = connected();
    let r = inputs(&h, Some(Phase::WaitingForJig));
    assert_eq!(r.len(), ir::COUNT as usize);
    assert_eq!(r[ir::MAP_VERSION as usize], MAP_VERSION);
    assert_eq!(r[ir::HEARTBEAT as usize], 7);
    assert_eq!(r[ir::STATE as usize], JobState::WaitingForJig.code());
    assert_eq!(r[ir::FLAGS as usize] & flag::JIG_MOVE_REQUESTED, 1);
    assert_eq!(r[ir::POSES_DONE as usize], 4);
    assert_eq!(r[ir::PROGRESS_PERMILLE as usize], 190);
    assert!(float_at(&r, ir::SCP).is_nan(), "no result yet");
    assert_eq!(r[ir::CALIBRATION_AGE_S as usize], 0xFFFF);
    assert_eq!(ascii_at(&r, ir::JOB_ID, 16), "000003-default");
    // The mirror reads the same registers as holding registers.
    assert_eq!(
        h.read_holding(INPUT_MIRROR + 2, 3, &r).unwrap(),
        r[2..5].to_vec()
    );
    assert_eq!(
        h.read_holding(INPUT_MIRROR + ir::COUNT - 1, 2, &r),
        Err(Refusal::IllegalAddress)
    );
}

proptest! {
    /// Whatever a client writes, the handshake neither panics nor runs a command twice:
    /// every accepted command has a sequence number different from the one taken before it.
    #[test]
    fn arbitrary_writes_never_repeat_a_command(
        writes in proptest::collection::vec(
            (0u16..40, proptest::collection::vec(any::<u16>(), 0..20), 0usize..4),
            1..60,
        )
    ) {
        let phases = [None, Some(Phase::Measuring), Some(Phase::WaitingForJig), Some(Phase::AwaitingDecision)];
        let mut h = Handshake::default();
        for (addr, values, p) in writes {
            let j = job(phases[p]);
            let before = h.last_sequence;
            if let Ok(Some(a)) = h.write(addr, &values, &j) {
                // A command needs a baseline and a number other than the last one taken.
                prop_assert!(before.is_some());
                prop_assert_ne!(Some(a.sequence), before);
                prop_assert_ne!(a.sequence, 0);
                prop_assert!(j.allows(a.command));
            }
            let _ = h.read_holding(addr, values.len() as u16, &[]);
            let _ = inputs(&h, phases[p]);
        }
    }
}

#[test]
fn the_last_verify_test_fills_its_verdict_and_estimated_change() {
    let h = connected();
    let r = inputs(&h, None);
    assert_eq!(r[ir::VERIFY_TEST_VERDICT as usize], 0, "no verify yet");
    let none = f32::from_bits((u32::from(r[44]) << 16) | u32::from(r[45]));
    assert!(none.is_nan());
    // The verify reply of protocol/operator.md's transcript.
    let verified: crate::daemon::api::Verified = serde_json::from_str(
        r#"{"calibration":"cal-000003","poses":3,"max_deviation_mm":0.17,"threshold_mm":1.0,"verdict":"pass","test":{"verdict":"recalibrate","baseline":"fixed_jig","statistic":41.0,"degrees_of_freedom":6,"critical_value":16.81,"p_value":1e-7,"false_alarm_rate":0.01,"change":{"x":0.012,"y":0.5,"z":0.008,"rx":0.004,"ry":-0.006,"rz":0.1},"change_std":{"x":0.04,"y":0.035,"z":0.05,"rx":0.012,"ry":0.014,"rz":0.01},"held":[],"translation_change_mm":0.5002,"rotation_change_deg":0.1,"max_translation_change_mm":0.3,"max_rotation_change_deg":0.1,"share_of_limit":1.667,"reasons":[]}}"#,
    )
    .unwrap();
    let mut s = status(None);
    s.outcomes.verify = Some(verified);
    let r = h.input_registers(&Job::of(&s), &s, 7, 1_000);
    assert_eq!(r[ir::VERIFY_TEST_VERDICT as usize], 3);
    let at = ir::ESTIMATED_CHANGE_MM as usize;
    let mm = f32::from_bits((u32::from(r[at]) << 16) | u32::from(r[at + 1]));
    assert!((mm - 0.5002).abs() < 1e-6, "{mm}");
}

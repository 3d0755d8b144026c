//! `protocol/state.md`: every example parses with the types the daemon reads them with.

use scpcal::core::sim::TruthFile;
use scpcal::daemon::store::{CalibrationRecord, CampaignRecord};

fn json_blocks() -> Vec<&'static str> {
    include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/state.md"))
        .split("```json\n")
        .skip(1)
        .filter_map(|rest| rest.split("```").next())
        .collect()
}

#[test]
fn every_example_parses() {
    let blocks = json_blocks();
    assert_eq!(
        blocks.len(),
        4,
        "calibration, campaign, truth and verification examples"
    );
    let cal: CalibrationRecord = serde_json::from_str(blocks[0]).unwrap();
    assert_eq!(cal.format, CalibrationRecord::FORMAT);
    assert_eq!(cal.pose_convention, "trans-rz-ry-rx");
    let robot = cal
        .robot
        .expect("the example shows an identified robot parameter");
    assert!(robot.iter().all(|p| p.std.is_some() && !p.name.is_empty()));
    assert!(cal.summary.is_some(), "the example shows a summary");
    assert_eq!(
        (cal.verdict, cal.forced),
        (Some(scpcal::report::verdict::Outcome::Fail), true),
        "the example shows a forced acceptance"
    );
    let campaign: CampaignRecord = serde_json::from_str(blocks[1]).unwrap();
    assert_eq!(campaign.format, CampaignRecord::FORMAT);
    assert_eq!(campaign.sample_id(0, 2), "A-03");
    let truth: TruthFile = serde_json::from_str(blocks[2]).unwrap();
    assert_eq!(truth.format, TruthFile::FORMAT);
    let v: scpcal::daemon::verifications::VerificationRecord =
        serde_json::from_str(blocks[3]).unwrap();
    assert_eq!(v.format, "scpcal.verification/1");
    assert_eq!(
        v.test.map(|t| t.verdict),
        Some(scpcal::core::verify::DriftVerdict::Drift)
    );
}

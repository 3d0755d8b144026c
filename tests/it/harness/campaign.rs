//! The whole-campaign check every robot link runs the same way: the default campaign to the
//! decision, the disk against the events, the result against the mock cell's ground truth, and
//! the accept (forced when the verdict fails, and the history says so).

use super::*;
use scpcal::daemon::api::{Command, Phase};
use std::collections::BTreeSet;

/// Runs the default campaign to the decision, checks the disk, the result against the mock's
/// ground truth, and accepts it. Returns the campaign id.
pub async fn full_campaign(cell: &scpcal::mock::cell::MockCell, daemon: &Daemon) -> String {
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    assert_eq!(
        cell.robot.counters().moves_received,
        0,
        "nothing moves before start"
    );
    let before = status(&mut control).await;
    assert_eq!(before.campaign, None);
    let started = control
        .call(Command::Start { campaign: None })
        .await
        .unwrap();
    let id = started["campaign"].as_str().unwrap().to_string();
    assert_eq!(drive(&mut events, &mut control, cell).await, End::Decision);

    let now = status(&mut control).await;
    assert_eq!(
        (now.robot.as_str(), now.sensor.as_str()),
        ("connected", "connected")
    );
    let campaign = now.campaign.expect("a campaign");
    assert_eq!(campaign.phase, Phase::AwaitingDecision);
    let (record, dataset) = on_disk(&daemon.state_dir, &id);
    let saved: BTreeSet<String> = events.saved.iter().cloned().collect();
    assert_eq!(
        sample_ids(&dataset),
        saved,
        "disk holds exactly what was reported"
    );
    assert_eq!(
        saved.len() + record.skipped.len(),
        21,
        "every pose measured or skipped"
    );
    assert!(saved.len() >= 18, "few skips: {:?}", record.skipped);

    let result = control
        .call(Command::Result { campaign: None })
        .await
        .unwrap();
    let found = result_sensor(&result);
    let truth = cell.truth().sensor;
    let d_pos =
        ((found.x - truth.x).powi(2) + (found.y - truth.y).powi(2) + (found.z - truth.z).powi(2))
            .sqrt();
    assert!(
        d_pos < 1.0,
        "SCP origin off by {d_pos} mm: {found:?} vs {truth:?}"
    );
    for (f, t) in [
        (found.rx, truth.rx),
        (found.ry, truth.ry),
        (found.rz, truth.rz),
    ] {
        assert!((f - t).abs() < 0.2, "{found:?} vs {truth:?}");
    }
    // The result carries its verdict, with the human report beside it; a failing one is
    // refused without --force and the history records the forcing.
    let verdict = result["result"]["report"]["verdict"]["verdict"]
        .as_str()
        .expect("the result carries a verdict")
        .to_string();
    assert!(
        result["report_text"]
            .as_str()
            .is_some_and(|t| t.contains(&format!("verdict: {verdict}"))),
        "{}",
        result["report_text"]
    );
    let passed = verdict == "pass";
    if !passed {
        let refused = control
            .call(Command::Accept { force: false })
            .await
            .expect_err("a failing result is refused");
        assert!(
            refused.to_string().contains("fails its verdict"),
            "{refused}"
        );
    }
    let accepted = control
        .call(Command::Accept { force: !passed })
        .await
        .unwrap();
    let history = control.call(Command::History).await.unwrap();
    assert_eq!(history["active"], accepted["calibration"]);
    assert_eq!(history["calibrations"][0]["verdict"], verdict.as_str());
    assert_eq!(history["calibrations"][0]["forced"], !passed);
    id
}

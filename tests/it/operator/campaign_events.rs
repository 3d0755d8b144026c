//! What a campaign tells its operator and writes down, on the mock cell: an event for every
//! retake with its reason; the placement the jig must go to while the campaign waits for it;
//! the accuracy prediction and which jig poses it stands on (the simulated cell's at
//! preflight, this cell's once each placement's first sample is in); and dataset samples that
//! trace back to the sensor frame they came from.

use crate::harness::{config, on_disk, start_cell, status, Daemon, RobotLink, QUICK};
use scpcal::core::jig::StringId;
use scpcal::daemon::api::{Command, Event, Phase, Prediction, RefusalKind};
use scpcal::format::plan::JigPoseSource;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_quick_campaign_announces_retakes_the_next_placement_and_its_prediction() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    // The second trigger sees only four strings (string B hidden): its pose is retaken.
    let faults = cell.sensor.faults();
    let switch = faults.clone();
    let triggers = Arc::new(AtomicU64::new(0));
    let counted = triggers.clone();
    faults.on_trigger(Some(Box::new(move |_| {
        match counted.fetch_add(1, Ordering::SeqCst) + 1 {
            2 => switch.missing_string(Some(StringId::B)),
            _ => switch.missing_string(None),
        }
    })));
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    let id = crate::harness::start_named(&mut control, QUICK).await;

    let mut retakes = Vec::new();
    let mut predictions: Vec<Prediction> = Vec::new();
    let mut waits = 0;
    loop {
        match events.next().await.expect("the stream stays open") {
            Event::Retake {
                campaign,
                pose,
                retake,
                retakes: allowed,
                reason,
                message,
            } => {
                assert_eq!(campaign, id);
                retakes.push((pose, retake, allowed, reason, message));
            }
            Event::Prediction {
                campaign,
                prediction,
            } => {
                assert_eq!(campaign, id);
                // The status already shows what the event announces.
                let shown = status(&mut control).await.campaign.unwrap().prediction;
                assert!(shown.is_some(), "the status has a prediction");
                predictions.push(prediction);
            }
            Event::Phase {
                phase: Phase::WaitingForJig,
                ..
            } => {
                waits += 1;
                // The status names the placement the jig must now be moved to.
                let c = status(&mut control).await.campaign.unwrap();
                assert_eq!(c.phase, Phase::WaitingForJig);
                assert_eq!(c.placement, waits, "{c:?}");
                let (record, _) = on_disk(dir.path(), &id);
                assert_eq!(c.placement_name, record.plan[waits].name);
                cell.next_placement().expect("a further placement");
                let reply = control.call(Command::Continue).await.expect("continue");
                assert_eq!(reply["placement"], record.plan[waits].name.as_str());
            }
            Event::Phase {
                phase: Phase::AwaitingDecision,
                ..
            } => break,
            Event::Phase {
                phase: phase @ (Phase::Paused | Phase::Failed | Phase::Aborted),
                reason,
                ..
            } => panic!("the campaign stopped: {phase:?} {reason:?}"),
            _ => {}
        }
    }
    faults.on_trigger(None);
    assert_eq!(waits, 2, "three placements, two jig moves");

    // The refused trigger was retaken once, and the event says why. (Other poses may be
    // retaken too: the simulated cell has views the gate refuses now and then.)
    let (record, on_disk) = on_disk(dir.path(), &id);
    let dataset = on_disk.dataset.expect("a dataset");
    let at_a2: Vec<_> = retakes
        .iter()
        .filter(|r| r.0 == record.sample_id(0, 1))
        .collect();
    assert_eq!(at_a2.len(), 1, "{retakes:?}");
    let (_, retake, allowed, reason, message) = at_a2[0];
    assert_eq!((*retake, *allowed), (1, 2));
    assert_eq!(*reason, RefusalKind::PointsMissing);
    assert!(
        message.contains("found 4 string-like clusters"),
        "{message}"
    );

    // Preflight predicts from the simulated cell's jig poses and says so; each placement's
    // first sample then replaces its assumed jig pose by the measured one.
    assert_eq!(predictions.len(), 4, "{predictions:#?}");
    let preflight = &predictions[0];
    assert_eq!(preflight.stage, "preflight");
    assert!(preflight
        .jig_pose_source
        .iter()
        .all(|s| *s == JigPoseSource::SimulatedCell));
    assert!(
        preflight.basis.starts_with("simulated cell, not this cell"),
        "{}",
        preflight.basis
    );
    for (p, prediction) in predictions[1..].iter().enumerate() {
        assert_eq!(
            prediction.stage,
            format!("after {}", record.sample_id(p, 0))
        );
        let measured = prediction
            .jig_pose_source
            .iter()
            .take_while(|s| **s == JigPoseSource::Measured)
            .count();
        assert_eq!(measured, p + 1, "{prediction:?}");
        assert_eq!(prediction.is_of_this_cell(), p == 2, "{prediction:?}");
        assert!(prediction.sensor_origin_std_mm.is_some());
    }
    assert_eq!(predictions[3].basis, "this cell");
    let plan = scpcal::daemon::store::Store::open(dir.path())
        .unwrap()
        .load_plan(&id)
        .unwrap()
        .expect("plan.json");
    assert_eq!(plan.stage, predictions[3].stage);

    // Every sample traces back to its sensor frame and the time it was taken; the noise
    // figures the estimator weighed them with are in the file.
    let text = std::fs::read_to_string(dir.path().join("campaigns").join(&id).join("dataset.json"))
        .unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(
        json["noise"]["sensor_sigma_mm"].as_f64().unwrap() > 0.0,
        "{}",
        json["noise"]
    );
    let samples = json["samples"].as_array().unwrap();
    assert_eq!(
        samples.len() + record.skipped.len(),
        3 * crate::harness::QUICK_POSES
    );
    assert_eq!(dataset.extras.samples.len(), samples.len());
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    let mut frames = Vec::new();
    for s in samples {
        let t = s["timestamp"]
            .as_f64()
            .unwrap_or_else(|| panic!("no timestamp: {s}"));
        assert!(t > now - 3600.0 && t <= now, "timestamp {t}, now {now}");
        frames.push(
            s["sensor_frame"]
                .as_u64()
                .unwrap_or_else(|| panic!("no frame: {s}")),
        );
    }
    assert!(frames.windows(2).all(|w| w[0] < w[1]), "{frames:?}");
    // The retaken pose's sample is the frame after the refused one.
    assert_eq!(frames[1], frames[0] + 2, "{frames:?}");
    daemon.stop().await;
}

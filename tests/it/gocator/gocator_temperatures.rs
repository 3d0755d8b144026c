//! The Gocator health channel's temperatures are stored with every campaign sample
//! (`sensor_temperatures` in `protocol/dataset.md` and `protocol/journal.md`): over a mock
//! Gocator whose internal temperature drifts, each sample of the journal and of `dataset.json`
//! carries the temperature the health channel reported around it, rising along the campaign.

use crate::harness::*;
use scpcal::daemon::api::{Command, Event, Phase};

/// °C per minute: fast enough that a campaign of a few seconds sees it rise.
const DRIFT_C_PER_MIN: f64 = 600.0;
const START_C: f64 = 42.0;
/// The wire's resolution: centidegrees, rounded.
const WIRE_STEP_C: f64 = 0.01;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_campaign_sample_stores_the_drifting_gocator_temperature() {
    let (cell, gocator, _dir, daemon) = gocator_cell_and_daemon(|m| {
        m.health_period_ms = 10;
        m.temperature_c = START_C;
        m.temperature_drift_c_per_min = DRIFT_C_PER_MIN;
    })
    .await;
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    let id = start_named(&mut control, QUICK).await;
    // The mock's temperature as each sample was reported saved: no sample can carry a
    // temperature reported after that.
    let mut at_event = Vec::new();
    loop {
        match events.next().await {
            Some(Event::Sample { .. }) => at_event.push(gocator.temperature_c()),
            Some(Event::Phase { phase, reason, .. }) => match phase {
                Phase::WaitingForJig => {
                    cell.next_placement().expect("a further placement");
                    control.call(Command::Continue).await.expect("continue");
                }
                Phase::AwaitingDecision => break,
                Phase::Paused | Phase::Failed | Phase::Aborted | Phase::Interrupted => {
                    panic!("the campaign stopped: {phase:?} {reason:?}")
                }
                _ => {}
            },
            Some(_) => {}
            None => panic!("the event stream ended"),
        }
    }
    let (_, on_disk) = on_disk(&daemon.state_dir, &id);
    let stored: Vec<Option<f64>> = on_disk
        .samples
        .iter()
        .map(|s| s.sensor_temperatures.and_then(|t| t.internal_c))
        .collect();
    assert_eq!(stored.len(), at_event.len(), "one line per reported sample");
    // The first triggers can come before the connection's first health message (one health
    // period after it opens; with the mock's zero motion time, two triggers fitted in it under
    // load): those samples have no temperature, as the sensor had reported none. Once one
    // has a temperature, every later one must have.
    let first = stored
        .iter()
        .position(Option::is_some)
        .expect("a temperature");
    assert!(
        stored[first..].iter().all(Option::is_some),
        "a sample without a temperature after one with: {stored:?}"
    );
    let at_event = at_event[first..].to_vec();
    let journal: Vec<f64> = stored[first..]
        .iter()
        .map(|t| t.unwrap_or_else(|| panic!("a sample without a temperature: {stored:?}")))
        .collect();
    assert!(journal.len() >= 6, "{} samples", journal.len());
    for (k, (&stored, &then)) in journal.iter().zip(&at_event).enumerate() {
        assert!(
            stored >= START_C - WIRE_STEP_C && stored <= then + WIRE_STEP_C,
            "sample {k}: {stored} °C stored, the mock at {then} °C when it was reported"
        );
    }
    for (k, w) in journal.windows(2).enumerate() {
        assert!(
            w[1] >= w[0],
            "sample {}: {} °C after {} °C",
            k + 1,
            w[1],
            w[0]
        );
    }
    let rise = journal[journal.len() - 1] - journal[0];
    assert!(rise > 0.0, "no rise along the campaign: {journal:?}");
    // dataset.json, written once the data are complete, keeps them.
    let dataset = on_disk.dataset.expect("dataset.json at the decision");
    let in_dataset: Vec<Option<f64>> = dataset
        .extras
        .samples
        .iter()
        .map(|s| s.sensor_temperatures.and_then(|t| t.internal_c))
        .collect();
    assert_eq!(in_dataset, stored);
    println!(
        "gocator: {} samples, stored temperature {:.2} -> {:.2} °C (drift {DRIFT_C_PER_MIN} °C/min)",
        journal.len(),
        journal[0],
        journal[journal.len() - 1]
    );
    daemon.stop().await;
}

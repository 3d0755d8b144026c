//! A sensor connection dropped once, while the daemon triggers, is reopened and the trigger
//! resent within the same measurement: no pause, nothing retaken by the operator. (A lasting
//! loss, the connection refused until someone fixes it, pauses the campaign: `faults.rs`.) The
//! README's fault table states both.

use crate::harness::{config, drive, start_cell, Daemon, End, RobotLink, QUICK};
use scpcal::daemon::api::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_one_off_sensor_drop_is_ridden_out_without_a_pause() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let faults = cell.sensor.faults();
    let switch = faults.clone();
    let dropped = Arc::new(AtomicBool::new(false));
    let done = dropped.clone();
    faults.on_trigger(Some(Box::new(move |trigger| {
        if trigger >= 2 && !done.swap(true, Ordering::SeqCst) {
            // This trigger is never answered: its connection goes down under it.
            switch.miss_triggers(1);
            switch.drop_link();
        }
    })));
    let mut events = daemon.events().await;
    let mut control = daemon.client().await;
    control
        .call(Command::Start {
            campaign: Some(QUICK.into()),
        })
        .await
        .expect("start");
    let end = drive(&mut events, &mut control, &cell).await;
    assert_eq!(
        end,
        End::Decision,
        "the campaign ran through without a pause"
    );
    assert!(dropped.load(Ordering::SeqCst), "the drop was played");
    assert!(
        cell.sensor.stats().connections >= 2,
        "the daemon reopened the sensor connection"
    );
    faults.on_trigger(None);
    daemon.stop().await;
}

//! `ctl verify` as a test (`core::verify`) against the mock cell: after an accepted campaign
//! an untouched sensor passes, and the same sensor knocked on the flange (the cell's
//! `bump-sensor`) is caught with its estimated change; the reply keeps its old members.

use crate::harness::{config, drive, start_cell, start_named, Daemon, End, RobotLink, QUICK};
use scpcal::cli::ctl::print::format_reply;
use scpcal::core::verify::{pose6, BaselineKind, DriftVerdict};
use scpcal::daemon::api::{Command, Reply};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_untouched_sensor_passes_and_a_bumped_one_is_caught_by_verify() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut control = daemon.client().await;
    let mut events = daemon.events().await;
    start_named(&mut control, QUICK).await;
    assert_eq!(drive(&mut events, &mut control, &cell).await, End::Decision);
    control.call(Command::Accept { force: true }).await.unwrap();

    let verify = |v: serde_json::Value| match Reply::from_wire(&Command::Verify, v.clone()) {
        Ok(Reply::Verified(v)) => v,
        other => panic!("verify answered {other:?}: {v}"),
    };
    // Untouched: the jig stood still since the campaign's last placement.
    let untouched = verify(control.call(Command::Verify).await.unwrap());
    let test = untouched.test.clone().unwrap_or_else(|| {
        panic!("no test: {:?}", untouched.test_error);
    });
    assert_eq!(test.baseline, BaselineKind::FixedJig, "{test:?}");
    assert_eq!(test.verdict, DriftVerdict::Ok, "{test:?}");
    assert_eq!(test.degrees_of_freedom, 6);
    assert!(test.p_value >= test.false_alarm_rate, "{test:?}");
    // The old members are there as before.
    assert_eq!(untouched.poses, 3);
    assert!(untouched.max_deviation_mm < untouched.threshold_mm);
    let text = format_reply(&Command::Verify, &Reply::Verified(untouched));
    assert!(text.contains("test         ok (statistic"), "{text}");

    // Knocked by 0.5 mm along the flange's y and 0.1° about z: beyond the limits.
    cell.mount.bump(&pose6([0.0, 0.5, 0.0, 0.0, 0.0, 0.1]));
    let bumped = verify(control.call(Command::Verify).await.unwrap());
    let test = bumped.test.clone().expect("a test");
    assert_eq!(test.verdict, DriftVerdict::Recalibrate, "{test:?}");
    assert!(test.p_value < 1e-6, "{test:?}");
    assert!(
        (test.change.y - 0.5).abs() < 4.0 * test.change_std.y + 0.05,
        "estimated {} ± {} mm",
        test.change.y,
        test.change_std.y
    );
    assert!(
        (test.change.rz - 0.1).abs() < 4.0 * test.change_std.rz + 0.02,
        "estimated {} ± {}°",
        test.change.rz,
        test.change_std.rz
    );
    let text = format_reply(&Command::Verify, &Reply::Verified(bumped));
    assert!(text.contains("test         recalibrate"), "{text}");
    assert!(text.contains("changed significantly"), "{text}");
    daemon.stop().await;
}
